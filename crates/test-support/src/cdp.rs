//! Headless chromium driven over the DevTools protocol (a WebSocket), for the browser test:
//! evaluate an expression in the page, take a screenshot. `--dump-dom` cannot be used: with
//! the live stream open the page never finishes loading in virtual time.

use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tungstenite::{Message, WebSocket};

/// A headless chromium with one page attached over the DevTools protocol; closed on drop.
pub struct Chromium {
    child: Child,
    ws: WebSocket<TcpStream>,
    session: String,
    next_id: u64,
    _profile: tempfile::TempDir,
}

impl Chromium {
    /// Starts headless chromium on `url` with a fresh profile, and attaches to its page.
    pub fn launch(url: &str, width: u32, height: u32) -> Self {
        let profile = tempfile::tempdir().expect("a profile directory");
        let child = Command::new("chromium")
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--hide-scrollbars",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg(format!("--window-size={width},{height}"))
            .arg(url)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromium starts");
        let (port, path) = wait_for_port(profile.path());
        let stream = TcpStream::connect(("127.0.0.1", port)).expect("DevTools port");
        stream
            .set_read_timeout(Some(Duration::from_secs(20)))
            .unwrap();
        let (ws, _) = tungstenite::client(format!("ws://127.0.0.1:{port}{path}"), stream)
            .expect("DevTools WebSocket");
        let mut c = Self {
            child,
            ws,
            session: String::new(),
            next_id: 0,
            _profile: profile,
        };
        let targets = c.call("Target.getTargets", json!({}), false);
        let target = targets["targetInfos"]
            .as_array()
            .and_then(|t| t.iter().find(|t| t["type"] == "page"))
            .and_then(|t| t["targetId"].as_str())
            .expect("a page target")
            .to_owned();
        let attached = c.call(
            "Target.attachToTarget",
            json!({ "targetId": target, "flatten": true }),
            false,
        );
        c.session = attached["sessionId"]
            .as_str()
            .expect("a session")
            .to_owned();
        c
    }

    fn call(&mut self, method: &str, params: Value, in_page: bool) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if in_page {
            msg["sessionId"] = json!(self.session);
        }
        self.ws
            .send(Message::text(msg.to_string()))
            .expect("send to DevTools");
        loop {
            let m = self.ws.read().expect("a DevTools message");
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(t.as_str()).expect("DevTools JSON");
            if v["id"] == id {
                assert!(v["error"].is_null(), "{method}: {}", v["error"]);
                return v["result"].clone();
            }
        }
    }

    /// Evaluates `expr` in the page; its value as JSON.
    pub fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({ "expression": expr, "returnByValue": true }),
            true,
        );
        assert!(
            r["exceptionDetails"].is_null(),
            "{expr}: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    /// Evaluates `expr` every 100 ms until it is neither `null` nor `false` (at most 30 s:
    /// then it panics naming `what`); that value.
    pub fn wait_for(&mut self, expr: &str, what: &str) -> Value {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let v = self.eval(expr);
            if v != Value::Null && v != false {
                return v;
            }
            assert!(Instant::now() < deadline, "the page never showed {what}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// On the monitor's status page (crates/monitor): the stream connects, and the cycle count
    /// and the IPOC shown change within 0.8 s (a producer must be publishing).
    pub fn assert_monitor_values_change(&mut self) {
        const CYCLES: &str = "(() => { const e = document.getElementById('cycles'); \
                              const t = e ? e.textContent : ''; \
                              return /^[0-9]+$/.test(t) ? Number(t) : null; })()";
        let first = self.wait_for(CYCLES, "a cycle count").as_u64();
        self.wait_for(
            "document.getElementById('conn').textContent === 'live'",
            "the stream connected",
        );
        let ipoc1 = self.eval("document.getElementById('ipoc').textContent");
        std::thread::sleep(Duration::from_millis(800));
        let second = self.eval(CYCLES).as_u64();
        let ipoc2 = self.eval("document.getElementById('ipoc').textContent");
        assert!(
            second > first,
            "the cycle count on the page went from {first:?} to {second:?}"
        );
        assert_ne!(ipoc1, ipoc2, "the IPOC on the page changed");
    }

    /// A PNG of the page.
    pub fn screenshot(&mut self) -> Vec<u8> {
        let r = self.call(
            "Page.captureScreenshot",
            json!({ "format": "png", "captureBeyondViewport": true }),
            true,
        );
        data_encoding::BASE64
            .decode(r["data"].as_str().expect("image data").as_bytes())
            .expect("base64 image")
    }
}

impl Drop for Chromium {
    fn drop(&mut self) {
        self.next_id += 1;
        let msg = json!({ "id": self.next_id, "method": "Browser.close" });
        let _ = self.ws.send(Message::text(msg.to_string()));
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Chromium writes the DevTools port and the browser's WebSocket path into the profile.
fn wait_for_port(profile: &Path) -> (u16, String) {
    let file = profile.join("DevToolsActivePort");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(text) = std::fs::read_to_string(&file) {
            let mut lines = text.lines();
            if let (Some(port), Some(path)) = (lines.next(), lines.next())
                && let Ok(port) = port.trim().parse()
            {
                return (port, path.trim().to_owned());
            }
        }
        assert!(
            Instant::now() < deadline,
            "chromium did not open its DevTools port"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
