//! The live monitor end to end (issue 16): `fsw-rsi serve --monitor` driven by `fsw-rsi sim`
//! (`/metrics` read twice and the cycle counter grows, `/status` against the plan, a hundred
//! stream clients of which half leave mid-stream, the page in headless chromium with its live
//! values changing), and `fsw-rsi experiment --monitor` with the simulator's ground truth.
//!
//! With `FSW_MONITOR_SCREENSHOT=PATH` the experiment's browser test also writes a screenshot
//! of the page during the run there (docs/monitor-experiment.png is made so).

use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use test_support::cdp::Chromium;
use test_support::http::{EventStream, get};

use crate::support::{BIN, MONITOR_MARKER, Process, ServeProcess};

/// `fsw-rsi sim` against `server`, paced in real time on the 4 ms cycle at 3000 mm/min (about
/// 1700 cycles, 7 s), its output discarded.
fn start_sim(server: SocketAddr) -> Child {
    Command::new(BIN)
        .args(["sim", "--server", &server.to_string()])
        .args(["--pace", "realtime", "--cycle-ms", "4", "--speed", "3000"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start fsw-rsi sim")
}

/// Stops the simulated controller (SIGINT: it ends its run) and waits for it.
fn stop_sim(mut sim: Child) {
    // SAFETY: signalling our own child process.
    unsafe {
        libc::kill(sim.id() as i32, libc::SIGINT);
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = sim.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = sim.kill();
    let _ = sim.wait();
}

/// Polls `f` every 20 ms until it gives a value (at most `within`).
fn wait_until<T>(what: &str, within: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + within;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "never saw {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The value of an unlabelled sample in a Prometheus text exposition.
fn metric(body: &str, name: &str) -> f64 {
    body.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
        .unwrap_or_else(|| panic!("no sample {name} in /metrics:\n{body}"))
}

fn cycles_total(monitor: SocketAddr) -> f64 {
    let r = get(monitor, "/metrics");
    assert_eq!(r.status, 200);
    assert!(
        r.header("content-type")
            .is_some_and(|t| t.starts_with("text/plain")),
        "{:?}",
        r.header("content-type")
    );
    metric(&r.body, "fsw_rsi_cycles_total")
}

fn status(monitor: SocketAddr) -> Value {
    let r = get(monitor, "/status");
    assert_eq!(r.status, 200, "{}", r.body);
    serde_json::from_str(&r.body).expect("/status is JSON")
}

#[test]
fn serve_monitor_metrics_grow_status_matches_the_plan_and_a_hundred_clients_come_and_go() {
    let server = ServeProcess::start(&["--monitor", "127.0.0.1:0", "--json"]);
    let mon = server.monitor_addr();
    assert!(mon.ip().is_loopback());
    let before = status(mon);
    assert_eq!(before["state"], "idle", "{before}");
    assert_eq!(before["counts"]["cycles"], 0);
    let plan = plan::paper_plan();
    assert_eq!(before["plan"]["sha256"], plan.sha256());
    assert!(
        before["config"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["role"] == "ethernet config"),
        "{before}"
    );

    let sim = start_sim(server.addr);
    let first = wait_until("cycles on /metrics", Duration::from_secs(20), || {
        let c = cycles_total(mon);
        (c >= 20.0).then_some(c)
    });
    std::thread::sleep(Duration::from_millis(300));
    let second = cycles_total(mon);
    assert!(
        second > first,
        "fsw_rsi_cycles_total went from {first} to {second}"
    );

    // Once ramped in (250 cycles, 1 s), the correction sent is the plan's at the record's
    // path parameter: u and the correction come from the same cycle.
    let st = wait_until("a cycle past the ramp-in", Duration::from_secs(20), || {
        let s = status(mon);
        let r = &s["latest"];
        let settled = s["state"] == "correcting"
            && r["flags"]["ramping_in"] == false
            && r["flags"]["limited_total"] == false
            && r["flags"]["limited_rate"] == false;
        settled.then_some(s)
    });
    let r = &st["latest"];
    let u = r["u"].as_f64().expect("u");
    assert!((0.0..=1.0).contains(&u), "u {u}");
    let want = plan::PlanEvaluator::new(&plan).correction_at_u(u).values;
    for (i, axis) in ["x", "y", "z", "a", "b", "c"].iter().enumerate() {
        let got = r["correction"][axis].as_f64().expect("a correction");
        assert!(
            (got - want[i]).abs() < 1e-6,
            "{axis}: sent {got}, the plan at u = {u} has {}",
            want[i]
        );
    }
    // The reported position is on the paper's path (x from 1522.5 to 777.2 mm).
    let x = r["position_mm"]["x"].as_f64().expect("position x");
    assert!((700.0..1600.0).contains(&x), "x {x}");
    // The simulated controller reports its Delay count (late replies: on a loaded machine
    // some are, so only its presence is checked).
    assert!(r["delay"].as_u64().is_some(), "no Delay: {r}");
    assert!(r["residual_mm"].as_f64().is_some_and(f64::is_finite), "{r}");
    let t = r["turnaround_ns"].as_u64().expect("turnaround");
    assert!(t > 0 && t < 1_000_000_000, "turnaround {t} ns");
    assert!(st["turnaround"]["count"].as_u64().unwrap() > 0);

    // A hundred stream clients; each gets samples.
    let mut clients: Vec<EventStream> = (0..100).map(|_| EventStream::open(mon)).collect();
    for (i, c) in clients.iter_mut().enumerate() {
        let samples = c.samples(1, Duration::from_secs(10));
        assert!(!samples.is_empty(), "client {i} got no sample");
    }
    assert_eq!(status(mon)["stream"]["clients"], 100);
    // Half leave in the middle of the stream: the rest go on, the endpoints stay up.
    for c in clients.drain(..50) {
        c.leave();
    }
    wait_until(
        "the clients that left counted out",
        Duration::from_secs(10),
        || (status(mon)["stream"]["clients"] == 50).then_some(()),
    );
    for c in &mut clients {
        assert!(!c.samples(2, Duration::from_secs(10)).is_empty());
    }
    let page = get(mon, "/");
    assert_eq!(page.status, 200);
    assert!(page.body.contains("monitor.js"), "{}", page.body);
    assert_eq!(get(mon, "/monitor.js").status, 200);
    let third = cycles_total(mon);
    assert!(third > second, "the loop went on: {second} then {third}");
    for c in clients {
        c.leave();
    }

    stop_sim(sim);
    let out = server.interrupt();
    let v: Value = serde_json::from_str(out.trim()).expect("--json: stdout is one JSON object");
    let replied = v["replied"].as_u64().unwrap();
    assert!(replied > 0);
    assert_eq!(v["received"], v["replied"], "every telegram answered: {v}");
    // Every reply was published; no reader fell a ring behind.
    assert_eq!(v["monitor"]["published"], replied, "{v}");
    assert_eq!(v["monitor"]["missed"], 0, "{v}");
}

#[test]
fn serve_monitor_page_in_headless_chromium_shows_live_values() {
    if !test_support::require_tools(
        "serve_monitor_page_in_headless_chromium_shows_live_values",
        &["chromium"],
        "apt-get install -y chromium",
    ) {
        return;
    }
    let server = ServeProcess::start(&["--monitor", "127.0.0.1:0"]);
    let mon = server.monitor_addr();
    let sim = start_sim(server.addr);
    wait_until("cycles on /metrics", Duration::from_secs(20), || {
        (cycles_total(mon) > 0.0).then_some(())
    });
    let mut page = Chromium::launch(&format!("http://{mon}/"), 1400, 1250);
    page.assert_monitor_values_change();
    assert_eq!(page.eval("state.plan.axes.join(',')"), "y,z,b");
    let sha = page.eval("document.querySelector('#files td.sha').textContent");
    assert_eq!(sha, plan::paper_plan().sha256());
    drop(page);
    stop_sim(sim);
    server.interrupt();
}

/// `fsw-rsi experiment --monitor` as a process, returned once the monitor's startup line is out.
fn start_experiment(out: &std::path::Path, extra: &[&str]) -> Process {
    let dir = out.display().to_string();
    let mut args = vec!["experiment", "--monitor", "127.0.0.1:0", "--out", &dir];
    args.extend_from_slice(extra);
    Process::start_until(&args, MONITOR_MARKER)
}

/// Whether `(lateral, force)` is a cycle of a per-cycle CSV the experiment wrote (to the CSV's
/// decimals).
fn in_csv(path: &std::path::Path, lateral: f64, force: f64) -> bool {
    let text = std::fs::read_to_string(path).expect("the experiment's CSV");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (lat, f) = (col("lateral_mm"), col("force_n"));
    lines.any(|l| {
        let v: Vec<&str> = l.split(',').collect();
        let num = |i: usize| v[i].parse::<f64>().unwrap();
        (num(lat) - lateral).abs() <= 0.6e-5 && (num(f) - force).abs() <= 0.006
    })
}

#[test]
fn experiment_monitor_shows_the_simulators_truth_and_stdout_stays_json() {
    let out = tempfile::tempdir().unwrap();
    let exp = start_experiment(out.path(), &["--speed", "3000", "--json"]);
    let mon = exp.addr;
    let st = wait_until(
        "the simulator's truth on /status",
        Duration::from_secs(30),
        || {
            let s = status(mon);
            (!s["latest"]["deviation_mm"].is_null()).then_some(s)
        },
    );
    assert_eq!(st["simulated"], true);
    assert!(st["title"].as_str().unwrap().contains("experiment"), "{st}");
    let lateral = st["latest"]["deviation_mm"]["lateral_mm"].as_f64().unwrap();
    let force = st["latest"]["true_force_n"].as_f64().unwrap();
    let ended = exp.wait(Duration::from_secs(120));
    assert!(ended.status.success(), "{}", ended.stderr);
    let v: Value =
        serde_json::from_str(ended.stdout.trim()).expect("--json: stdout is one JSON object");
    assert!(v["compensated"]["cycles"].as_u64().unwrap() > 0);
    // The truth shown is one of the simulated cycles.
    assert!(
        in_csv(&out.path().join("run-compensated.csv"), lateral, force)
            || in_csv(&out.path().join("run-uncompensated.csv"), lateral, force),
        "lateral {lateral} mm, force {force} N is no cycle of the runs"
    );
}

#[test]
fn experiment_monitor_page_in_headless_chromium_draws_the_deviation() {
    if !test_support::require_tools(
        "experiment_monitor_page_in_headless_chromium_draws_the_deviation",
        &["chromium"],
        "apt-get install -y chromium",
    ) {
        return;
    }
    let screenshot = std::env::var("FSW_MONITOR_SCREENSHOT").ok();
    let out = tempfile::tempdir().unwrap();
    // Paced in real time so that the page follows the run as an operator would see it
    // (4 ms cycle; the screenshot at the paper's speed on the 12 ms cycle would take minutes).
    let speed = if screenshot.is_some() { "1500" } else { "3000" };
    let exp = start_experiment(
        out.path(),
        &["--pace", "realtime", "--cycle-ms", "4", "--speed", speed],
    );
    let mon = exp.addr;
    let mut page = Chromium::launch(&format!("http://{mon}/"), 1400, 1250);
    page.assert_monitor_values_change();
    page.wait_for(
        "state.sawTruth === true && state.dev.lateral.length > 3",
        "the simulator's deviation",
    );
    if let Some(path) = screenshot {
        // Most of the compensated run, so that the plots show the live points along the plan.
        page.wait_for(
            "Number(document.getElementById('u').textContent) > 0.8",
            "u past 0.8",
        );
        let png = page.screenshot();
        assert!(png.starts_with(b"\x89PNG"));
        std::fs::write(&path, png).expect("write the screenshot");
        eprintln!("screenshot written to {path}");
    }
    drop(page);
    exp.kill();
}
