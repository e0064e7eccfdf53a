//! A command whose work failed says why and exits non-zero (issue 11, items 8-11), over real
//! UDP: `sim` with no server, with a server killed mid-weld and with one that answers
//! wrongly; `sim --record` behind a slow recording (a FIFO read late) in fast pace and in real
//! time; `replay --to` with no server and against a server with another plan; outputs that
//! cannot be written refused before the work starts.

use std::io::{BufRead, BufReader, Read};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::support::{BIN, ServeProcess};

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run fsw-rsi")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A UDP socket that receives and never answers: a host where no server runs.
fn silent_server() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").unwrap()
}

fn no_replies_message(addr: &str) -> String {
    format!("no replies from {addr}: is `fsw-rsi serve` running?")
}

#[test]
fn sim_without_a_server_exits_non_zero_and_names_it() {
    let silent = silent_server();
    let addr = silent.local_addr().unwrap().to_string();
    let o = run(&["sim", "--server", &addr, "--timeout", "20"]);
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    assert!(!o.status.success(), "exit 0 without a server: {out} {err}");
    assert!(err.contains(&no_replies_message(&addr)), "{err}");
    // No statistics of a weld that did not happen.
    assert!(!out.contains("RMS"), "{out}");
    assert!(!out.contains("-0.000"), "{out}");

    let o = run(&["sim", "--server", &addr, "--timeout", "20", "--json"]);
    assert!(!o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {}", text(&o.stdout)));
    assert_eq!(v["completed"], false, "{v}");
    assert_eq!(v["weld_cycles"], 0, "{v}");
    assert_eq!(v["replies_received"], 0, "{v}");
    assert!(v["rms_lateral_mm"].is_null(), "{v}");
    assert!(v["mean_force_n"].is_null(), "{v}");
}

#[test]
fn sim_exits_non_zero_when_the_server_is_killed_mid_weld() {
    let server = ServeProcess::start(&[]);
    let addr = server.addr.to_string();
    let mut sim = Command::new(BIN)
        .args([
            "sim",
            "--server",
            &addr,
            "--reply-timeout-ms",
            "100",
            "--timeout",
            "10",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The first progress line (at a quarter of the weld, stderr not a terminal): mid-weld.
    let mut lines = BufReader::new(sim.stderr.take().unwrap()).lines();
    let mut log = String::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        log.push_str(&line);
        log.push('\n');
        if line.starts_with("sim: cycle") {
            break;
        }
    }
    assert!(log.contains("sim: cycle"), "no progress: {log}");
    server.0.kill();
    for line in lines {
        log.push_str(&line.unwrap());
        log.push('\n');
    }
    let mut out = String::new();
    sim.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    let status = sim.wait().unwrap();
    assert!(
        !status.success(),
        "exit 0 after the server died: {out} {log}"
    );
    assert!(log.contains(&no_replies_message(&addr)), "{log}");
    assert!(log.contains("it answered until cycle"), "{log}");
    // What was welded is reported as such.
    assert!(out.contains("over the"), "{out}");
}

#[test]
fn sim_names_the_reason_when_the_server_answers_wrongly() {
    // Answers every telegram with a reply of another IPOC: the controller rejects them all.
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap().to_string();
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let answering = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        let mut idle = 0;
        while idle < 20 {
            match sock.recv_from(&mut buf) {
                Ok((_, from)) => {
                    idle = 0;
                    let reply = "<Sen Type=\"ImFree\"><RKorr X=\"0.0\" Y=\"0.0\" Z=\"0.0\" A=\"0.0\" B=\"0.0\" C=\"0.0\" /><IPOC>1</IPOC></Sen>";
                    let _ = sock.send_to(reply.as_bytes(), from);
                }
                Err(_) => idle += 1,
            }
        }
    });
    let o = run(&["sim", "--server", &addr, "--timeout", "20"]);
    answering.join().unwrap();
    let err = text(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("the weld broke off at cycle"), "{err}");
    assert!(err.contains("wrong IPOC"), "{err}");
    assert!(!err.contains("is `fsw-rsi serve` running"), "{err}");
}

/// A FIFO at `path` whose reader starts reading `delay` after the writer opens it and keeps
/// everything it reads: a recording sink that falls behind, then catches up.
fn late_reader(path: &Path, delay: Duration) -> std::thread::JoinHandle<Vec<u8>> {
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo only creates the file.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0, "mkfifo");
    let path = path.to_path_buf();
    std::thread::spawn(move || {
        // Opening blocks until the writer opens its end.
        let mut f = std::fs::File::open(&path).unwrap();
        std::thread::sleep(delay);
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).unwrap();
        bytes
    })
}

/// Opens and closes the writing end of `fifo`, so that a reader still waiting in `open`
/// (the command failed before it opened the recording) gets an end of file instead of waiting
/// forever. Fails harmlessly (no reader) when the reader is done.
fn release(fifo: &Path) {
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::OpenOptions::new()
        .write(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(fifo);
}

#[test]
fn sim_record_in_fast_pace_waits_for_a_slow_recording_and_drops_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("rec.pcapng");
    // The pipe holds 64 KiB and the recorder's queue 1024 datagrams; the cell sends ~3,300 in
    // well under the 1.5 s the reader waits.
    let reader = late_reader(&fifo, Duration::from_millis(1500));
    let server = ServeProcess::start(&[]);
    let o = run(&[
        "sim",
        "--server",
        &server.addr.to_string(),
        "--speed",
        "3000",
        "--reply-timeout-ms",
        "1000",
        "--record",
        fifo.to_str().unwrap(),
        "--json",
    ]);
    server.interrupt();
    release(&fifo);
    let bytes = reader.join().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["recorded"]["dropped"], 0, "{v}");
    assert_eq!(v["completed"], true, "{v}");
    let cycles = v["cycles"].as_u64().unwrap();
    let cap = capture::read_capture(&bytes).unwrap();
    assert_eq!(cap.datagrams.len() as u64, 2 * cycles, "{v}");
    assert_eq!(v["recorded"]["datagrams"], 2 * cycles, "{v}");
}

/// `sim --pace realtime --record FIFO` with the FIFO read only after the recorder's queue has
/// overflowed: the run's output.
fn realtime_run_behind_a_late_recording(dir: &Path, name: &str, extra: &[&str]) -> Output {
    let fifo: PathBuf = dir.join(name);
    // 1,230 datagrams fill the queue and the pipe: 615 cycles, 2.5 s at 4 ms; the run is
    // 1,625 cycles (6.5 s, most of it the plunge) at 100 times the paper's travel speed.
    let reader = late_reader(&fifo, Duration::from_millis(3500));
    let server = ServeProcess::start(&[]);
    let addr = server.addr.to_string();
    let mut args = vec![
        "sim",
        "--server",
        &addr,
        "--pace",
        "realtime",
        "--cycle-ms",
        "4",
        "--speed",
        "30000",
        "--reply-timeout-ms",
        "1000",
        "--record",
        fifo.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    server.interrupt();
    release(&fifo);
    reader.join().unwrap();
    o
}

#[test]
fn sim_record_in_real_time_fails_when_the_recording_dropped_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_path_buf();
    // The two runs in parallel: each is a few seconds of real time, mostly asleep.
    let allowed = {
        let d = d.clone();
        std::thread::spawn(move || {
            realtime_run_behind_a_late_recording(&d, "allowed.pcapng", &["--allow-record-drops"])
        })
    };
    let refused = realtime_run_behind_a_late_recording(&d, "refused.pcapng", &[]);
    let allowed = allowed.join().unwrap();

    let err = text(&refused.stderr);
    assert!(!refused.status.success(), "{err}");
    assert!(
        err.contains("is incomplete") && err.contains("--allow-record-drops"),
        "{err}"
    );
    let v: serde_json::Value = serde_json::from_slice(&refused.stdout).unwrap();
    assert!(v["recorded"]["dropped"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(v["completed"], true, "the weld itself went well: {v}");

    assert!(allowed.status.success(), "{}", text(&allowed.stderr));
    let v: serde_json::Value = serde_json::from_slice(&allowed.stdout).unwrap();
    assert!(v["recorded"]["dropped"].as_u64().unwrap() > 0, "{v}");
}

/// Records a short session from the controller's side (`sim --record`) against a server with
/// the paper's plan.
fn recorded_session(dir: &Path) -> PathBuf {
    let rec = dir.join("session.pcapng");
    let server = ServeProcess::start(&[]);
    let o = run(&[
        "sim",
        "--server",
        &server.addr.to_string(),
        "--speed",
        "6000",
        "--reply-timeout-ms",
        "1000",
        "--record",
        rec.to_str().unwrap(),
    ]);
    server.interrupt();
    assert!(o.status.success(), "{}", text(&o.stderr));
    rec
}

/// `replay REC --to` a freshly started `serve SERVE_ARGS`, back to back, with its JSON report.
fn replay_to_fresh_server(rec: &str, serve_args: &[&str]) -> (Output, serde_json::Value) {
    let server = ServeProcess::start(serve_args);
    let addr = server.addr.to_string();
    let o = run(&["replay", rec, "--to", &addr, "--pace", "fast", "--json"]);
    server.interrupt();
    let v = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", text(&o.stdout)));
    (o, v)
}

#[test]
fn replay_to_times_out_shows_progress_and_compares_contents() {
    let dir = tempfile::tempdir().unwrap();
    let rec = recorded_session(dir.path());
    let rec = rec.to_str().unwrap();

    // Nobody answers: each reply has a timeout, the replay gives up, says so and fails.
    let silent = silent_server();
    let addr = silent.local_addr().unwrap().to_string();
    let t0 = Instant::now();
    let o = run(&[
        "replay",
        rec,
        "--to",
        &addr,
        "--pace",
        "fast",
        "--reply-timeout-ms",
        "20",
        "--timeout",
        "15",
    ]);
    let err = text(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains(&no_replies_message(&addr)), "{err}");
    assert!(err.contains("replay: no reply from"), "no progress: {err}");
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());

    // A fresh server with the recording's plan: every reply as recorded.
    let (o, v) = replay_to_fresh_server(rec, &[]);
    assert!(o.status.success(), "{v} {}", text(&o.stderr));
    assert_eq!(v["mismatches"], 0, "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    assert_eq!(v["compared"], v["sent"], "{v}");
    assert_eq!(v["sent"], v["telegrams"], "{v}");

    // A server with another plan (no B correction): the same number of replies, other
    // contents: a failure, with the differences shown.
    let plan = dir.path().join("yz.json");
    let o = run(&["plan", "--axes", "y,z", "-o", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let (o, v) = replay_to_fresh_server(rec, &["--plan", plan.to_str().unwrap()]);
    assert!(!o.status.success(), "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    assert!(v["mismatches"].as_u64().unwrap() > 0, "{v}");
    let first = v["first_mismatches"][0]["what"].as_str().unwrap();
    assert!(first.contains("RKorr.B"), "{v}");
    assert!(text(&o.stderr).contains("differ from the recording"));
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("existing.txt");
    std::fs::write(&file, "keep me").unwrap();
    let o = run(&[
        "experiment",
        "--out",
        file.to_str().unwrap(),
        "--truth",
        "linear",
    ]);
    let err = text(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("is not a directory"), "{err}");
    // Refused before the welds: no progress of either run.
    assert!(!err.contains("compensated: cycle"), "{err}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");

    // `sim --out` into a directory that does not exist: refused before the first cycle.
    let silent = silent_server();
    let addr = silent.local_addr().unwrap().to_string();
    let missing = dir.path().join("no-such-dir").join("run.csv");
    let o = run(&["sim", "--server", &addr, "--out", missing.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("does not exist"), "{err}");
    assert!(!err.contains("no replies"), "the run started: {err}");
}
