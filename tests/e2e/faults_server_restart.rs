//! The server process restarting mid-weld (issue 6): `fsw-rsi serve` is killed with SIGKILL
//! while the simulated controller welds, and started again on the same port. With a
//! `state_file` the new process resumes the controller's session: the correction goes on from
//! the value the controller held (HOLDON=1), ramped, with no step above the per-cycle limit.
//! Without one it starts from zero, and the controller's correction jumps: the negative
//! control that shows the check can fail.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::faults_support::*;

use crate::support::Process;

fn start(config: &std::path::Path, listen: &str) -> Process {
    let config = config.to_str().expect("a UTF-8 temporary path");
    Process::start(&[
        "serve",
        "--no-realtime",
        "--json",
        "--listen",
        listen,
        "--config",
        config,
    ])
}

/// SIGINT, then the JSON summary and the log.
fn interrupt(s: Process) -> (serde_json::Value, String) {
    let e = s.interrupt();
    let v =
        serde_json::from_str(e.stdout.trim()).unwrap_or_else(|err| panic!("{err}: {:?}", e.stdout));
    (v, e.stderr)
}

/// Welds with a kill -9 of the server at cycle `kill_at` and a restart on the same port;
/// returns the cell's outcome and the second server's summary and log.
fn weld_with_a_server_crash(state: bool, kill_at: u64) -> (Outcome, serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let plan_path = dir.path().join("plan.json");
    paper_plan().save(&plan_path).unwrap();
    let config = dir.path().join("rsi-server.toml");
    let mut toml = "plan = \"plan.json\"\n".to_string();
    if state {
        toml.push_str("state_file = \"session.state\"\n");
    }
    std::fs::write(&config, toml).unwrap();

    let first = start(&config, "127.0.0.1:0");
    let addr = first.addr;
    let sent = Arc::new(AtomicU64::new(0));
    let second: Arc<Mutex<Option<Process>>> = Arc::new(Mutex::new(None));
    let killer = {
        let sent = sent.clone();
        let second = second.clone();
        let config = config.clone();
        std::thread::spawn(move || {
            while sent.load(Ordering::Relaxed) < kill_at {
                std::thread::sleep(Duration::from_millis(1));
            }
            first.kill();
            let s = start(&config, &addr.to_string());
            assert_eq!(s.addr, addr);
            *second.lock().unwrap() = Some(s);
        })
    };
    let mut sim = sim_robot::Simulation::new(short_cell()).unwrap();
    let net = sim_robot::udp::run_udp(
        &mut sim,
        addr,
        sim_robot::udp::Pace::Fast,
        Some(Duration::from_millis(100)),
        |to_server, _, _, _| {
            if to_server {
                sent.fetch_add(1, Ordering::Relaxed);
            }
        },
        |_, _| {},
        || false,
    )
    .unwrap();
    killer.join().unwrap();
    let second = second.lock().unwrap().take().unwrap();
    let (summary, log) = interrupt(second);
    let outcome = Outcome {
        summary: sim.summary(),
        records: sim.records().to_vec(),
        controller: *sim.controller().counters(),
        net,
    };
    let steps = largest_applied_steps(&outcome.records);
    eprintln!(
        "state file {state}: controller {:?}; largest applied steps y {:.4} mm, z {:.4} mm, B {:.4} deg; second server: {summary}",
        outcome.controller, steps[0], steps[1], steps[2]
    );
    (outcome, summary, log)
}

#[test]
fn killed_server_resumes_from_its_state_file_without_a_jump() {
    let (out, summary, log) = weld_with_a_server_crash(true, 350);
    let s = &out.summary;
    assert!(s.completed && !s.broke_off, "{s:?}");
    // Some replies went missing while no server was there.
    assert!(out.controller.late >= 1, "{:?}", out.controller);
    assert_eq!(summary["state_loaded"], true, "{summary}");
    assert_eq!(summary["engine"]["resumes"], 1, "{summary}");
    assert_eq!(summary["engine"]["restarts"], 0, "{summary}");
    assert!(log.contains("session resumed"), "{log}");
    assert_applied_steps_within_limits(&out.records, "server restart with a state file");
}

#[test]
fn without_a_state_file_the_restarted_server_starts_from_zero() {
    let (out, summary, log) = weld_with_a_server_crash(false, 350);
    assert!(out.summary.completed);
    assert_eq!(summary["state_loaded"], false);
    assert_eq!(summary["engine"]["resumes"], 0, "{summary}");
    assert!(log.contains("session started"), "{log}");
    // The new server ramps in from zero while the controller held the old correction: its
    // first accepted reply pulls the z correction back by millimetres in one cycle.
    let steps = largest_applied_steps(&out.records);
    assert!(steps[1] > 1.0, "z stepped at most {} mm", steps[1]);
}
