//! Hostile input against the `fsw-rsi serve` process (issue 6): the log lines that rejected,
//! foreign and ignored datagrams leave (at most one per summary interval each, the first at
//! once), and `fsw-rsi proxy` on the command line between `fsw-rsi sim` and the server.

use std::net::UdpSocket;
use std::process::Command;
use std::time::Duration;

use crate::support::{BIN, Process};

fn start(args: &[&str]) -> Process {
    Process::start(args)
}

/// SIGINT; returns (stdout, stderr).
fn interrupt(p: Process) -> (String, String) {
    let e = p.interrupt();
    (e.stdout, e.stderr)
}

fn telegram(ipoc: u64, x: f64) -> Vec<u8> {
    faults::props::good_telegram(ipoc, x, 0)
}

#[test]
fn rejected_foreign_and_ignored_datagrams_are_logged_once_per_interval() {
    let server = start(&[
        "serve",
        "--listen",
        "127.0.0.1:0",
        "--no-realtime",
        "--json",
    ]);
    let controller = UdpSocket::bind("127.0.0.1:0").unwrap();
    // Another host (all of 127/8 is loopback): a new port of the controller's own host would
    // be taken for the controller restarted.
    let intruder = UdpSocket::bind("127.0.0.2:0").unwrap();
    controller
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let mut buf = [0u8; 65_536];
    let mut ipoc = 1_000_000u64;
    for k in 0..20 {
        controller
            .send_to(&telegram(ipoc, 1500.0 - k as f64), server.addr)
            .unwrap();
        controller.recv_from(&mut buf).unwrap();
        ipoc += 12;
        // Three of each in between, once the IPOC step is learned: rejected, foreign, stale.
        if k % 5 == 4 && k < 15 {
            controller
                .send_to(b"<Rob><oops/></Rob>", server.addr)
                .unwrap();
            intruder
                .send_to(&telegram(ipoc, 900.0), server.addr)
                .unwrap();
            controller
                .send_to(&telegram(ipoc - 36, 1500.0), server.addr)
                .unwrap();
        }
    }
    // Everything sent has been handled before the stop (a good telegram answered last).
    let (out, err) = interrupt(server);
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["rejected"], 3, "{v}");
    assert_eq!(v["foreign"], 3, "{v}");
    assert_eq!(v["ignored"], 3, "{v}");
    assert_eq!(v["replied"], 20, "{v}");
    // One line each (the interval is 10 s), naming what happened.
    let count = |s: &str| err.lines().filter(|l| l.contains(s)).count();
    assert_eq!(
        count("datagram rejected (no reply, session untouched)"),
        1,
        "{err}"
    );
    assert_eq!(count("datagram from a foreign address dropped"), 1, "{err}");
    assert_eq!(count("older than the session's last one"), 1, "{err}");
    assert!(
        err.contains(&intruder.local_addr().unwrap().to_string()),
        "{err}"
    );
    assert!(err.contains("session started"), "{err}");
}

#[test]
fn proxy_command_between_sim_and_serve() {
    let server = start(&[
        "serve",
        "--listen",
        "127.0.0.1:0",
        "--no-realtime",
        "--json",
    ]);
    let proxy = start(&[
        "proxy",
        "--listen",
        "127.0.0.1:0",
        "--to",
        &server.addr.to_string(),
        "--loss-to-server",
        "3",
        "--loss-to-client",
        "3",
        "--dup",
        "2",
        "--seed",
        "7",
        "--json",
    ]);
    let sim = Command::new(BIN)
        .args([
            "sim",
            "--server",
            &proxy.addr.to_string(),
            "--speed",
            "6000",
            "--reply-timeout-ms",
            "30",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let (p, _) = interrupt(proxy);
    let p: serde_json::Value = serde_json::from_str(p.trim()).unwrap();
    let (v, _) = interrupt(server);
    let v: serde_json::Value = serde_json::from_str(v.trim()).unwrap();
    let n = |x: &serde_json::Value| x.as_u64().unwrap();
    assert_eq!(s["broke_off"], false, "{s}");
    assert_eq!(n(&p["to_server"]["received"]), n(&s["cycles"]), "{p} {s}");
    assert_eq!(
        n(&p["to_server"]["forwarded"]),
        n(&v["received"]),
        "{p} {v}"
    );
    assert_eq!(n(&p["to_client"]["received"]), n(&v["replied"]), "{p} {v}");
    let dropped = n(&p["to_server"]["dropped"]) + n(&p["to_client"]["dropped"]);
    assert!(dropped > 0, "{p}");
    // A lost telegram is a late reply for sure (a lost reply may have a duplicate that
    // arrives); a late reply is a lost datagram or one that arrived later, as a stale reply.
    let late = n(&s["late"]);
    assert!(late >= n(&p["to_server"]["dropped"]), "late {late}: {p}");
    assert!(
        late <= dropped + n(&s["stale_replies"]) + 1,
        "late {late}: {p} {s}"
    );
    assert_eq!(
        n(&v["engine"]["duplicates"]),
        n(&p["to_server"]["duplicated"]),
        "{v} {p}"
    );
}
