//! The simulated controller judges replies like a KUKA controller (issue 4): a misbehaving
//! server on real UDP answers late, with a wrong IPOC or a wrong Sen Type, or not at all.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use rsi_proto::protocol::{EthernetConfig, Root};
use sim_robot::udp::{Pace, run_udp};
use sim_robot::{SimConfig, Simulation};

/// How the test server answers telegram number k.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Answer {
    Good,
    Late,
    WrongIpoc,
    WrongType,
    Silent,
}

/// A server that answers with a constant RKorr.Y of 1 mm, misbehaving as `script` says.
fn spawn_server(
    ethernet: EthernetConfig,
    script: fn(u64) -> Answer,
) -> (SocketAddr, Arc<AtomicBool>, std::thread::JoinHandle<()>) {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    // (the server polls its stop flag between datagrams)
    let addr = sock.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handle = std::thread::spawn(move || {
        let rob = ethernet.send_layout();
        let sen = ethernet.receive_layout();
        let mut rv = rob.new_values();
        let mut sv = sen.new_values();
        sv.fill_missing_with_zero();
        sv.set(sen.slot("RKorr.Y").unwrap(), 1.0).unwrap();
        let mut buf = [0u8; 65536];
        let mut out = Vec::new();
        let mut k = 0u64;
        while !flag.load(Ordering::Relaxed) {
            let Ok((n, from)) = sock.recv_from(&mut buf) else {
                continue;
            };
            let ipoc = rob.parse(&buf[..n], Root::Rob, &mut rv).unwrap().ipoc;
            let answer = script(k);
            k += 1;
            let (ipoc, ty) = match answer {
                Answer::Silent => continue,
                Answer::WrongIpoc => (ipoc + 1, "ImFree"),
                Answer::WrongType => (ipoc, "Other"),
                Answer::Good | Answer::Late => (ipoc, "ImFree"),
            };
            if answer == Answer::Late {
                // Past the controller's 100 ms wait, and answered before the next
                // telegram's wait ends (that reply is then ignored as stale).
                std::thread::sleep(Duration::from_millis(150));
            }
            sen.write(Root::Sen, ty, &sv, ipoc, &mut out, 4).unwrap();
            sock.send_to(&out, from).unwrap();
        }
    });
    (addr, stop, handle)
}

fn run(ethernet: EthernetConfig, script: fn(u64) -> Answer, max_cycles: u64) -> Simulation {
    let mut cfg = SimConfig::paper();
    cfg.truth = sim_robot::TruthModel::linear();
    cfg.ethernet = ethernet.clone();
    let (addr, stop, handle) = spawn_server(ethernet, script);
    let mut sim = Simulation::new(cfg).unwrap();
    let counted = std::cell::Cell::new(0u64);
    run_udp(
        &mut sim,
        addr,
        Pace::Fast,
        Some(Duration::from_millis(100)),
        |sent, _, _, _| {
            if sent {
                counted.set(counted.get() + 1);
            }
        },
        |_, _| {},
        || counted.get() >= max_cycles,
    )
    .unwrap();
    stop.store(true, Ordering::Relaxed);
    handle.join().unwrap();
    sim
}

#[test]
fn wrong_ipoc_wrong_type_and_late_replies_are_rejected_and_counted() {
    let sim = run(
        EthernetConfig::default_imfree(),
        |k| match k {
            100..110 => Answer::WrongIpoc,
            200..205 => Answer::WrongType,
            300 | 350 => Answer::Late,
            _ => Answer::Good,
        },
        400,
    );
    let c = sim.controller().counters();
    assert_eq!(c.wrong_ipoc, 10, "{c:?}");
    assert_eq!(c.wrong_type, 5, "{c:?}");
    assert_eq!(c.late, 2, "{c:?}");
    assert_eq!(c.rejected, 17, "{c:?}");
    assert!(sim.controller().broke_off().is_none());
    assert_eq!(c.accepted, 400 - 17);
}

#[test]
fn past_the_timeout_budget_the_controller_breaks_off() {
    let sim = run(
        EthernetConfig::default_imfree(),
        |k| {
            if k >= 200 {
                Answer::Silent
            } else {
                Answer::Good
            }
        },
        5_000,
    );
    let s = sim.summary();
    assert!(s.broke_off, "{s:?}");
    assert!(
        s.break_reason
            .as_deref()
            .unwrap_or("")
            .contains("Timeout 100")
    );
    // 200 good cycles, then 101 missing replies in a row (a host stall past the 100 ms wait
    // may make one of the good ones late too: the break-off counts the consecutive ones).
    assert!(s.late >= 101, "{s:?}");
    assert_eq!(
        s.cycles,
        200 + 100,
        "the breaking cycle is not executed: {s:?}"
    );
    let r = sim.records();
    assert!(r[200..].iter().all(|c| !c.accepted), "the silent cycles");
    assert!(r[199].accepted, "the last good cycle was answered");
    assert!(!s.completed);
}

#[test]
fn holdon_1_keeps_the_last_correction_and_holdon_0_resets_it() {
    fn script(k: u64) -> Answer {
        if k == 50 {
            Answer::WrongIpoc
        } else {
            Answer::Good
        }
    }
    let hold = run(EthernetConfig::default_imfree(), script, 60);
    let r = hold.records();
    assert_eq!(r[49].corr_y_mm, 1.0);
    assert!(!r[50].accepted);
    assert_eq!(r[50].corr_y_mm, 1.0, "HOLDON=1 keeps the last value");
    assert_eq!(r[51].corr_y_mm, 1.0);

    let xml =
        rsi_proto::protocol::DEFAULT_ETHERNET_CONFIG_XML.replace("HOLDON=\"1\"", "HOLDON=\"0\"");
    let no_hold = run(
        EthernetConfig::from_xml(&xml, "holdon0.xml").unwrap(),
        script,
        60,
    );
    let r = no_hold.records();
    assert_eq!(r[49].corr_y_mm, 1.0);
    assert_eq!(r[50].corr_y_mm, 0.0, "HOLDON=0 resets to zero");
    assert_eq!(r[51].corr_y_mm, 1.0);
}
