//! Recording and replay of RSI sessions (issue 5): `serve --record` while `sim` drives it,
//! checked with tshark, then replayed against the same and a changed plan, cut short, and
//! converted by editcap. Without tshark and editcap the tool checks say loudly that they did
//! not run; .ci/run installs them and sets FSW_REQUIRE_TOOLS=1, which makes them required.

use std::path::Path;
use std::process::Command;

use crate::support::{BIN, ServeProcess};

/// Whether tshark and editcap are there (without them the tool checks print loudly that they
/// did not run; `FSW_REQUIRE_TOOLS=1`, set by `.ci/run`, makes that a failure).
fn tools_available() -> bool {
    test_support::require_tools(
        "recording checked by tshark and editcap",
        &["tshark", "editcap"],
        "apt-get install -y tshark",
    )
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().expect("run fsw-rsi")
}

/// Plans the paper's path into `dir/plan.json`, serves it with recording while the simulated
/// controller welds at 20x the paper's speed, and returns the server's JSON summary.
fn record_session(dir: &Path) -> serde_json::Value {
    let plan = dir.join("plan.json");
    let o = run(&["plan", "-o", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = dir.join("session.pcapng");
    let server = ServeProcess::start(&[
        "--json",
        "--plan",
        plan.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
    ]);
    let addr = server.addr.to_string();
    let o = run(&[
        "sim",
        "--server",
        &addr,
        "--speed",
        "6000",
        "--reply-timeout-ms",
        "1000",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rest = server.interrupt();
    serde_json::from_str(rest.trim()).unwrap()
}

#[test]
fn a_recorded_session_opens_in_tshark_and_replays() {
    let dir = tempfile::tempdir().unwrap();
    let summary = record_session(dir.path());
    let rec = dir.path().join("session.pcapng");
    let recorded = summary["recorded"]["datagrams"].as_u64().unwrap();
    let expected = summary["received"].as_u64().unwrap() - summary["foreign"].as_u64().unwrap()
        + summary["replied"].as_u64().unwrap();
    assert_eq!(recorded, expected, "{summary}");
    assert_eq!(summary["recorded"]["dropped"], 0);
    assert!(summary["replied"].as_u64().unwrap() > 500);

    if tools_available() {
        let o = Command::new("tshark")
            .args([
                "-r",
                rec.to_str().unwrap(),
                "-T",
                "fields",
                "-e",
                "udp.length",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let frames = String::from_utf8_lossy(&o.stdout).lines().count() as u64;
        assert_eq!(frames, recorded, "tshark counts every datagram as UDP");
    }

    // The same plan: zero mismatches.
    let plan = dir.path().join("plan.json");
    let o = run(&[
        "replay",
        rec.to_str().unwrap(),
        "--plan",
        plan.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["mismatches"], 0);
    assert_eq!(r["compared"], summary["replied"]);
    // Every recorded telegram is one the server received, every reply goes to the controller.
    assert_eq!(r["telegrams"], summary["received"]);
    assert_eq!(r["produced_without_recorded"], 0);
    assert_eq!(r["truncated"], false);

    // A plan changed by 0.01 mm in one control point of y: mismatches, non-zero exit.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let p0 = v["axes"]["y"]["control_points"][0].as_f64().unwrap();
    v["axes"]["y"]["control_points"][0] = (p0 + 0.01).into();
    let changed = dir.path().join("changed.json");
    std::fs::write(&changed, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let o = run(&[
        "replay",
        rec.to_str().unwrap(),
        "--plan",
        changed.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("mismatch at telegram") && out.contains("RKorr.Y"),
        "{out}"
    );

    // Cut in the middle of a block: replayed up to the cut, and said so.
    let bytes = std::fs::read(&rec).unwrap();
    let cut = dir.path().join("cut.pcapng");
    std::fs::write(&cut, &bytes[..bytes.len() / 2 + 7]).unwrap();
    let o = run(&[
        "replay",
        cut.to_str().unwrap(),
        "--plan",
        plan.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(c["truncated"], true);
    assert_eq!(c["mismatches"], 0);
    let n = c["telegrams"].as_u64().unwrap();
    assert!(n > 0 && n < r["telegrams"].as_u64().unwrap(), "{c}");
    let o = run(&[
        "replay",
        cut.to_str().unwrap(),
        "--plan",
        plan.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("warning: the capture is cut"));

    // Files written by another tool: classic pcap in microseconds, and editcap's pcapng.
    if tools_available() {
        for (format, name) in [("pcap", "us.pcap"), ("pcapng", "editcap.pcapng")] {
            let out = dir.path().join(name);
            let o = Command::new("editcap")
                .args(["-F", format, rec.to_str().unwrap(), out.to_str().unwrap()])
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let o = run(&[
                "replay",
                out.to_str().unwrap(),
                "--plan",
                plan.to_str().unwrap(),
                "--json",
            ]);
            assert!(
                o.status.success(),
                "{name}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            assert_eq!(e["compared"], r["compared"], "{name}");
            assert_eq!(e["mismatches"], 0, "{name}");
        }
    }
}

#[test]
fn replay_to_a_running_server_measures_every_reply() {
    let dir = tempfile::tempdir().unwrap();
    record_session(dir.path());
    let rec = dir.path().join("session.pcapng");
    let server = ServeProcess::start(&[]);
    let addr = server.addr.to_string();
    let o = run(&[
        "replay",
        rec.to_str().unwrap(),
        "--to",
        &addr,
        "--pace",
        "fast",
        "--rewrite-ipoc",
        "--cycle-ms",
        "1000",
        "--json",
    ]);
    server.interrupt();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["lost"], 0, "{v}");
    assert_eq!(v["sent"], v["replies"]);
    assert_eq!(v["turnaround"]["count"], v["replies"]);
    assert!(v["turnaround"]["median_us"].as_f64().unwrap() > 0.0);
}

/// A session stopped with Ctrl-C mid-weld replays without a mismatch: the stop request is in
/// the recording (the comment of the first telegram after it) and the replay applies it there
/// (issue 11, item 7; before, the ramp-out gave hundreds of mismatches).
#[test]
fn a_session_stopped_mid_weld_replays_with_its_stop_request() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("stopped.pcapng");
    let server = ServeProcess::start(&["--json", "--record", rec.to_str().unwrap()]);
    let addr = server.addr.to_string();
    let sim = std::process::Command::new(BIN)
        .args([
            "sim",
            "--server",
            &addr,
            "--reply-timeout-ms",
            "1000",
            "--json",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Mid-weld: at the paper's speed the weld is 12,840 cycles, several seconds in fast pace.
    std::thread::sleep(std::time::Duration::from_secs(1));
    let ended = server.0.interrupt();
    let mut sim = sim;
    let _ = sim.kill();
    let _ = sim.wait();
    let v: serde_json::Value = serde_json::from_str(ended.stdout.trim()).unwrap();
    assert_eq!(v["stop"]["ramped_out"], true, "{v}");
    assert_eq!(v["recorded"]["events"], 1, "{v}");
    let o = run(&["replay", rec.to_str().unwrap(), "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stderr)));
    assert!(o.status.success(), "{r}");
    assert_eq!(r["mismatches"], 0, "{r}");
    assert_eq!(r["stop_requests"], 1, "{r}");
    assert!(
        r["compared"].as_u64().unwrap() > 250,
        "the ramp-out was compared: {r}"
    );
}

/// A rotated recording replays as one session from its first file; a later file alone is an
/// error naming the first (issue 11, item 7).
#[test]
fn a_rotated_recording_replays_as_one_session() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rotated.pcapng");
    let server = ServeProcess::start(&[
        "--json",
        "--record",
        rec.to_str().unwrap(),
        "--record-rotate-mb",
        "1",
    ]);
    let addr = server.addr.to_string();
    let o = run(&[
        "sim",
        "--server",
        &addr,
        "--speed",
        "1500",
        "--reply-timeout-ms",
        "1000",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(server.interrupt().trim()).unwrap();
    let files = v["recorded"]["files"].as_array().unwrap().len();
    assert!(files >= 2, "rotated into {files} files: {v}");
    let o = run(&["replay", rec.to_str().unwrap(), "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(o.status.success(), "{r}");
    assert_eq!(r["mismatches"], 0, "{r}");
    assert_eq!(r["recorded_without_produced"], 0, "{r}");
    assert_eq!(r["telegrams"], v["received"], "{r} {v}");
    let second = dir.path().join("rotated.1.pcapng");
    let o = run(&["replay", second.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("segment 1") && err.contains("rotated.pcapng"),
        "{err}"
    );
}
