//! The catalogue of hostile inputs (issue 6), each with its expected outcome: a reply or no
//! reply, which counter goes up, and that a datagram without a reply leaves the session
//! exactly as it was (the next good telegram gets byte for byte the reply of a session that
//! never saw it). Replies stay in the envelope: finite, within the total limit and within the
//! per-cycle limit of the previous reply.
//!
//! The contents are fed to the session core in process; what needs a socket (oversized
//! datagrams, a foreign address, a burst of 10,000 datagrams) goes over UDP on loopback to the
//! server loop. The log lines are checked on the `fsw-rsi serve` process in
//! tests/hostile_serve.rs at the workspace root.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use plan::PlanEvaluator;
use rsi_proto::engine::EngineConfig;
use rsi_proto::protocol::{EthernetConfig, Malformed, Root, TelegramError};
use rsi_proto::session::{CoreConfig, Handled, Ignored, RsiCore};
use rsi_server::server::{ControllerFilter, RealtimeOptions, Server, ServerOptions, ServerSummary};

fn paper_plan() -> &'static plan::Plan {
    static P: OnceLock<plan::Plan> = OnceLock::new();
    P.get_or_init(|| {
        let path = plan::PosePath::paper();
        let (robot, info) = plan::load_robot(None).unwrap();
        plan::build_plan(&plan::PlanRequest::paper(&path, &robot, info))
            .unwrap()
            .plan
    })
}

fn engine_config() -> EngineConfig {
    EngineConfig::from_plan(paper_plan())
}

fn new_core() -> RsiCore {
    RsiCore::new(
        EthernetConfig::default_imfree(),
        PlanEvaluator::new(paper_plan()),
        engine_config(),
        CoreConfig::default(),
    )
    .unwrap()
}

const IPOC0: u64 = 1_000_000;
const STEP: u64 = 12;
const WARM: u64 = 300;

/// A `<Rob>` telegram of the default config with RIst X = `x`, the other values zero.
fn telegram(ipoc: u64, x: f64) -> Vec<u8> {
    let config = EthernetConfig::default_imfree();
    let layout = config.send_layout();
    let mut v = layout.new_values();
    v.fill_missing_with_zero();
    v.set(layout.slot("RIst.X").unwrap(), x).unwrap();
    let mut out = Vec::new();
    layout
        .write(Root::Rob, "KUKA", &v, ipoc, &mut out, 4)
        .unwrap();
    out
}

fn x_at(k: u64) -> f64 {
    1500.0 - 0.5 * k as f64
}

/// A session after `WARM` good telegrams, ramped in; the last reply's totals.
fn warm() -> (RsiCore, [f64; 6]) {
    static W: OnceLock<(RsiCore, [f64; 6])> = OnceLock::new();
    W.get_or_init(|| {
        let mut core = new_core();
        let mut out = Vec::new();
        let mut last = [0.0; 6];
        for k in 0..WARM {
            match core.handle(&telegram(IPOC0 + STEP * k, x_at(k)), &mut out) {
                Handled::Reply { output, .. } => last = output.total,
                other => panic!("warm-up telegram {k}: {other:?}"),
            }
        }
        (core, last)
    })
    .clone()
}

/// The next good telegram after the warm-up.
fn next_good() -> Vec<u8> {
    telegram(IPOC0 + STEP * WARM, x_at(WARM))
}

fn check_envelope(total: &[f64; 6], prev: &[f64; 6], what: &str) {
    let cfg = engine_config();
    for i in 0..6 {
        let l = cfg.limits[i];
        assert!(total[i].is_finite(), "{what}: axis {i} not finite");
        assert!(
            total[i].abs() <= l.total + 1e-9,
            "{what}: axis {i} {} beyond the total limit {}",
            total[i],
            l.total
        );
        assert!(
            (total[i] - prev[i]).abs() <= l.per_cycle + 1e-9,
            "{what}: axis {i} stepped {} -> {} (limit {})",
            prev[i],
            total[i],
            l.per_cycle
        );
    }
}

/// What a hostile datagram must cause.
#[derive(Debug)]
enum Expect {
    /// Rejected (no reply), with this error; the `rejected` counter goes up.
    Rejected(fn(&TelegramError) -> bool),
    /// Not answered for this reason; the matching `ignored_*` counter goes up.
    Ignored(Ignored),
    /// Answered within the envelope; `degraded` as given, `check` on the flags.
    Reply {
        degraded: bool,
        check: fn(&rsi_proto::engine::CycleFlags) -> bool,
    },
}

/// Feeds `datagram` to a warm session and checks the outcome; for no reply, that the session
/// is unchanged.
fn case(name: &str, datagram: &[u8], expect: Expect) {
    let (mut core, prev) = warm();
    let (mut reference, _) = warm();
    let before = *core.counters();
    let mut out = Vec::new();
    let handled = core.handle(datagram, &mut out);
    let after = *core.counters();
    let answered = match (&expect, &handled) {
        (Expect::Rejected(is), Handled::Rejected(e)) => {
            assert!(is(e), "{name}: rejected with an unexpected error: {e}");
            assert_eq!(
                after.rejected,
                before.rejected + 1,
                "{name}: rejected counter"
            );
            assert!(out.is_empty(), "{name}: nothing is written");
            false
        }
        (Expect::Ignored(want), Handled::Ignored { reason, .. }) => {
            assert_eq!(reason, want, "{name}");
            let (b, a) = match want {
                Ignored::Stale => (before.ignored_stale, after.ignored_stale),
                Ignored::Unconfirmed => (before.ignored_unconfirmed, after.ignored_unconfirmed),
            };
            assert_eq!(a, b + 1, "{name}: ignored counter");
            false
        }
        (
            Expect::Reply { degraded, check },
            Handled::Reply {
                output,
                degraded: d,
                ..
            },
        ) => {
            assert_eq!(d, degraded, "{name}: degraded");
            assert!(check(&output.flags), "{name}: flags {:?}", output.flags);
            assert_eq!(after.replies, before.replies + 1, "{name}: replies counter");
            assert!(!out.is_empty());
            check_envelope(&output.total, &prev, name);
            if *d {
                assert_eq!(
                    after.degraded,
                    before.degraded + 1,
                    "{name}: degraded counter"
                );
            }
            true
        }
        _ => panic!("{name}: expected {expect:?}, got {handled:?}"),
    };
    // The next good telegram.
    let mut got = Vec::new();
    let mut want = Vec::new();
    let h = core.handle(&next_good(), &mut got);
    let w = reference.handle(&next_good(), &mut want);
    if answered {
        if let Handled::Reply { output, .. } = h {
            let Handled::Reply { output: o, .. } = w else {
                panic!("{name}: the reference did not answer")
            };
            let _ = o;
            assert!(output.total.iter().all(|v| v.is_finite()), "{name}");
        }
    } else {
        assert_eq!(h, w, "{name}: the session changed");
        assert_eq!(
            got, want,
            "{name}: the next reply differs from an undisturbed session's"
        );
    }
}

fn malformed(e: &TelegramError) -> bool {
    matches!(e, TelegramError::Malformed { .. })
}

#[test]
fn truncated_datagrams_are_rejected_and_change_nothing() {
    let full = next_good();
    for len in 0..full.len() {
        let (mut core, _) = warm();
        let (mut reference, _) = warm();
        let mut out = Vec::new();
        let h = core.handle(&full[..len], &mut out);
        assert!(
            matches!(h, Handled::Rejected(_)),
            "prefix of {len} bytes: {h:?}"
        );
        let mut a = Vec::new();
        let mut b = Vec::new();
        core.handle(&full, &mut a);
        reference.handle(&full, &mut b);
        assert_eq!(a, b, "prefix of {len} bytes changed the session");
    }
}

#[test]
fn encoding_and_structure() {
    let good = String::from_utf8(next_good()).unwrap();
    let ipoc = IPOC0 + STEP * WARM;
    // Non-UTF-8 in a value, in the root, in an element name.
    let mut bad = good.clone().into_bytes();
    let at = good.find("X=\"").unwrap() + 3;
    bad[at] = 0xFF;
    case(
        "non-UTF-8 in RIst X",
        &bad,
        Expect::Rejected(|e| {
            matches!(
                e,
                TelegramError::NotUtf8 { .. } | TelegramError::NotANumber { .. }
            )
        }),
    );
    case(
        "non-UTF-8 root",
        b"<Rob\xC3\x28 Type=\"KUKA\"><IPOC>1003600</IPOC></Rob>",
        Expect::Rejected(|_| true),
    );
    // Entities: a DOCTYPE (billion laughs, external entities) is refused outright; an unknown
    // entity reference is malformed; a character reference is just a character.
    case(
        "DOCTYPE with entities (billion laughs)",
        format!("<!DOCTYPE Rob [<!ENTITY a \"aaaaaaaaaa\"><!ENTITY b \"&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;\"><!ENTITY c \"&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;\">]>{}", good.replace("KUKA", "&c;")).as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::Malformed { reason: Malformed::Declaration, .. })),
    );
    case(
        "external entity reference",
        good.replace("KUKA", "&xxe;").as_bytes(),
        Expect::Rejected(|e| {
            matches!(
                e,
                TelegramError::Malformed {
                    reason: Malformed::BadReference,
                    ..
                }
            )
        }),
    );
    case(
        "CDATA section",
        good.replace("<IPOC>", "<IPOC><![CDATA[1]]>").as_bytes(),
        Expect::Rejected(malformed),
    );
    // Numbers are read as written: a character reference in one is not a number (the
    // telegram is answered with the last good target held).
    let with_char_ref = good.replacen("X=\"1", "X=\"&#49;", 1);
    assert_ne!(with_char_ref, good);
    case(
        "character reference in a number",
        with_char_ref.as_bytes(),
        Expect::Reply {
            degraded: true,
            check: |f| f.held && !f.new_session,
        },
    );
    // Deep nesting: refused at the second level, no recursion.
    let deep = format!(
        "<Rob>{}{}<IPOC>{ipoc}</IPOC></Rob>",
        "<a>".repeat(100_000),
        "</a>".repeat(100_000)
    );
    case(
        "100,000 levels of nesting",
        deep.as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::TooDeep { .. })),
    );
    case(
        "wrong root element",
        good.replace("<Rob", "<Sen")
            .replace("</Rob>", "</Sen>")
            .as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::WrongRoot { .. })),
    );
    case(
        "not XML at all",
        b"GET / HTTP/1.1\r\n\r\n",
        Expect::Rejected(|_| true),
    );
    case("empty datagram", b"", Expect::Rejected(malformed));
}

#[test]
fn duplicated_and_missing_elements() {
    let good = String::from_utf8(next_good()).unwrap();
    let rist = &good[good.find("<RIst").unwrap()..];
    let rist = &rist[..rist.find("/>").unwrap() + 2];
    case(
        "RIst twice",
        good.replacen(rist, &format!("{rist}{rist}"), 1).as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::DuplicateElement { .. })),
    );
    case(
        "IPOC twice",
        good.replace("</Rob>", "<IPOC>5</IPOC></Rob>").as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::DuplicateElement { .. })),
    );
    case(
        "attribute X twice",
        good.replacen("<RIst X=", "<RIst X=\"1.0\" X=", 1)
            .as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::DuplicateAttribute { .. })),
    );
    case(
        "no IPOC",
        good[..good.find("<IPOC>").unwrap()]
            .to_string()
            .add("</Rob>")
            .as_bytes(),
        Expect::Rejected(|e| matches!(e, TelegramError::MissingIpoc { .. })),
    );
    // Without the position the last good target is held (answered, flagged).
    case(
        "no RIst",
        good.replacen(rist, "", 1).as_bytes(),
        Expect::Reply {
            degraded: false,
            check: |f| f.held,
        },
    );
    case(
        "unknown elements only, besides IPOC",
        format!(
            "<Rob Type=\"KUKA\"><GearTorque A1=\"1\"/><IPOC>{}</IPOC></Rob>",
            IPOC0 + STEP * WARM
        )
        .as_bytes(),
        Expect::Reply {
            degraded: false,
            check: |f| f.held,
        },
    );
}

trait Add {
    fn add(self, s: &str) -> String;
}
impl Add for String {
    fn add(mut self, s: &str) -> String {
        self.push_str(s);
        self
    }
}

#[test]
fn bad_ipoc() {
    let good = String::from_utf8(next_good()).unwrap();
    let ipoc = (IPOC0 + STEP * WARM).to_string();
    for bad in [
        "",
        "abc",
        "-1",
        "1.5",
        "0x10",
        "18446744073709551616",
        "1e6",
    ] {
        case(
            &format!("IPOC {bad:?}"),
            good.replace(&ipoc, bad).as_bytes(),
            Expect::Rejected(|e| {
                matches!(
                    e,
                    TelegramError::BadIpoc { .. } | TelegramError::MissingIpoc { .. }
                )
            }),
        );
    }
    // A readable IPOC that does not fit the session: not answered, session unchanged.
    let back = IPOC0 + STEP * (WARM - 3);
    case(
        "IPOC 3 steps back (reordered)",
        &telegram(back, x_at(WARM)),
        Expect::Ignored(Ignored::Stale),
    );
    case(
        "IPOC u64::MAX (a stray datagram)",
        &telegram(u64::MAX, x_at(WARM)),
        Expect::Ignored(Ignored::Unconfirmed),
    );
    case(
        "IPOC far back (a restart, not yet confirmed)",
        &telegram(5, x_at(WARM)),
        Expect::Ignored(Ignored::Unconfirmed),
    );
}

#[test]
fn bad_numbers_and_positions() {
    let good = String::from_utf8(next_good()).unwrap();
    let x = format!("X=\"{:.4}\"", x_at(WARM));
    assert!(good.contains(&x), "{good}");
    // Not a finite number in the telegram: answered, the last good target held.
    for v in ["NaN", "inf", "-inf", "1e400", &"9".repeat(400)] {
        case(
            &format!("RIst X = {v}"),
            good.replacen(&x, &format!("X=\"{v}\""), 1).as_bytes(),
            Expect::Reply {
                degraded: true,
                check: |f| f.held,
            },
        );
    }
    case(
        "RIst X not a number",
        good.replacen(&x, "X=\"12a\"", 1).as_bytes(),
        Expect::Reply {
            degraded: true,
            check: |f| f.held,
        },
    );
    case(
        "RIst Y NaN (not the source, still unusable)",
        good.replacen("Y=\"0.0000\"", "Y=\"NaN\"", 1).as_bytes(),
        Expect::Reply {
            degraded: true,
            check: |f| f.held,
        },
    );
    // Far outside the plan: clamped to the plan's end, and the step stays within the limit.
    for v in ["1e308", "-1e6", "100000", "-0"] {
        case(
            &format!("RIst X = {v}"),
            good.replacen(&x, &format!("X=\"{v}\""), 1).as_bytes(),
            Expect::Reply {
                degraded: false,
                check: |f| f.out_of_range,
            },
        );
    }
    // A Delay count that is not a count: answered, the count not used.
    for d in ["-5", "1.5", "NaN", "1e300"] {
        let t = good.replace("<Delay D=\"0\"/>", &format!("<Delay D=\"{d}\"/>"));
        assert_ne!(t, good);
        let degraded = d == "NaN";
        case(
            &format!("Delay D = {d}"),
            t.as_bytes(),
            if degraded {
                Expect::Reply {
                    degraded: true,
                    check: |f| f.held,
                }
            } else {
                Expect::Reply {
                    degraded: false,
                    check: |f| !f.held,
                }
            },
        );
    }
}

#[test]
fn the_same_telegram_twice_gets_the_same_reply() {
    let (mut core, _) = warm();
    let mut a = Vec::new();
    let mut b = Vec::new();
    core.handle(&next_good(), &mut a);
    let h = core.handle(&next_good(), &mut b);
    assert_eq!(a, b);
    assert!(matches!(h, Handled::Reply { output, .. } if output.flags.duplicate));
    assert_eq!(core.engine().counters().duplicates, 1);
}

/// A controller restart is taken on the second telegram of the new IPOC sequence, from zero.
#[test]
fn a_restart_is_confirmed_by_the_next_telegram() {
    let (mut core, _) = warm();
    let mut out = Vec::new();
    let h = core.handle(&telegram(500, 1500.0), &mut out);
    assert!(
        matches!(
            h,
            Handled::Ignored {
                reason: Ignored::Unconfirmed,
                ..
            }
        ),
        "{h:?}"
    );
    let h = core.handle(&telegram(512, 1500.0), &mut out);
    let Handled::Reply { output, .. } = h else {
        panic!("{h:?}")
    };
    assert!(output.flags.restart && output.flags.new_session);
    check_envelope(&output.total, &[0.0; 6], "first reply after a restart");
    assert_eq!(core.engine().counters().restarts, 1);
}

// ---- Over UDP --------------------------------------------------------------------------

struct Running {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<ServerSummary>,
}

fn serve(controller: ControllerFilter) -> Running {
    let server = Server::bind(
        new_core(),
        ServerOptions {
            listen: "127.0.0.1:0".parse().unwrap(),
            controller,
            session_timeout: Duration::from_millis(500),
            realtime: RealtimeOptions {
                fifo_priority: 0,
                lock_memory: false,
                cpu: None,
            },
            ..ServerOptions::default()
        },
    )
    .unwrap();
    let addr = server.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::spawn(move || server.run(&flag, |_, _, _, _| {}).unwrap());
    Running { addr, stop, thread }
}

impl Running {
    fn finish(self) -> ServerSummary {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

fn socket() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    s
}

#[test]
fn oversized_datagrams_up_to_64_kib() {
    let server = serve(ControllerFilter::Any);
    let s = socket();
    let mut buf = vec![0u8; 65_536];
    // The largest UDP payload over IPv4, valid: a telegram padded with unknown elements.
    let good = String::from_utf8(telegram(IPOC0, 1500.0)).unwrap();
    let pad_len = 65_507 - good.len();
    let pad = format!("<Pad V=\"{}\"/>", "p".repeat(pad_len - 11));
    let big = good.replacen("<IPOC>", &format!("{pad}<IPOC>"), 1);
    assert_eq!(big.len(), 65_507);
    s.send_to(big.as_bytes(), server.addr).unwrap();
    let (n, _) = s
        .recv_from(&mut buf)
        .expect("a 64 KiB telegram is answered");
    assert!(buf[..n].ends_with(format!("<IPOC>{IPOC0}</IPOC></Sen>").as_bytes()));
    // 64 KiB of junk: no reply.
    s.send_to(&vec![b'<'; 65_507], server.addr).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    assert!(s.recv_from(&mut buf).is_err(), "junk is not answered");
    // The session goes on.
    s.send_to(&telegram(IPOC0 + STEP, 1499.5), server.addr)
        .unwrap();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    s.recv_from(&mut buf)
        .expect("the next telegram is answered");
    let summary = server.finish();
    assert_eq!(summary.received, 3);
    assert_eq!(summary.replied, 2);
    assert_eq!(summary.rejected, 1);
}

#[test]
fn a_foreign_address_is_dropped_and_the_session_is_untouched() {
    let server = serve(ControllerFilter::Any);
    let controller = socket();
    let intruder = socket();
    intruder
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut reference = new_core();
    let mut buf = vec![0u8; 65_536];
    let mut want = Vec::new();
    for k in 0..50u64 {
        let t = telegram(IPOC0 + STEP * k, x_at(k));
        controller.send_to(&t, server.addr).unwrap();
        let (n, _) = controller.recv_from(&mut buf).unwrap();
        reference.handle(&t, &mut want);
        assert_eq!(&buf[..n], &want[..], "cycle {k}");
        // The intruder sends a telegram of its own (a far IPOC, another position).
        intruder
            .send_to(&telegram(7 + k, 900.0), server.addr)
            .unwrap();
        assert!(
            intruder.recv_from(&mut buf).is_err(),
            "no reply to the intruder"
        );
    }
    let summary = server.finish();
    assert_eq!(summary.foreign, 50);
    assert_eq!(summary.replied, 50);
    assert_eq!(summary.engine.sessions, 1);
}

/// 10,000 datagrams in about a second: the controller's telegrams at 10 kHz with junk,
/// duplicates, reordered ones and an intruder's in between. Every reply is within the
/// envelope, nothing reaches the intruder, and the counters add up.
#[test]
fn a_burst_of_ten_thousand_datagrams_in_a_second() {
    let server = serve(ControllerFilter::Any);
    let controller = socket();
    let intruder = socket();
    controller
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let receiver = controller.try_clone().unwrap();
    let collect = std::thread::spawn(move || {
        let mut replies = Vec::new();
        let mut buf = vec![0u8; 65_536];
        while let Ok((n, _)) = receiver.recv_from(&mut buf) {
            replies.push(buf[..n].to_vec());
        }
        replies
    });
    let start = std::time::Instant::now();
    let mut sent_valid = 0u64;
    let mut k = 0u64;
    for i in 0..10_000u64 {
        let (sock, bytes): (&UdpSocket, Vec<u8>) = match i % 5 {
            0 | 1 => {
                k += 1;
                sent_valid += 1;
                (&controller, telegram(IPOC0 + STEP * k, x_at(k)))
            }
            2 => (&controller, b"<Rob><RIst X=\"1\"/></Rob>".to_vec()),
            3 => (
                &controller,
                telegram(IPOC0 + STEP * k.saturating_sub(2), x_at(k)),
            ),
            _ => (&intruder, telegram(IPOC0 + STEP * k, 800.0)),
        };
        sock.send_to(&bytes, server.addr).unwrap();
        // 10 datagrams a millisecond.
        if i % 10 == 9 {
            let due = start + Duration::from_micros(100 * (i + 1));
            if let Some(wait) = due.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    }
    let replies = collect.join().unwrap();
    let summary = server.finish();
    // Every reply parses, echoes one of the controller's IPOCs, and the totals step within
    // the per-cycle limit in the order they were sent.
    let config = EthernetConfig::default_imfree();
    let sen = config.receive_layout();
    let mut v = sen.new_values();
    let slots: Vec<_> = ["X", "Y", "Z", "A", "B", "C"]
        .iter()
        .map(|a| sen.slot(&format!("RKorr.{a}")).unwrap())
        .collect();
    let mut prev = [0.0f64; 6];
    for r in &replies {
        let t = sen.parse(r, Root::Sen, &mut v).unwrap();
        assert!(t.ipoc > IPOC0 && t.ipoc <= IPOC0 + STEP * k);
        let mut total = [0.0; 6];
        for (i, s) in slots.iter().enumerate() {
            total[i] = v.get(*s).unwrap();
        }
        // The wire has 4 decimals.
        let cfg = engine_config();
        for i in 0..6 {
            assert!((total[i] - prev[i]).abs() <= cfg.limits[i].per_cycle + 1e-4);
            assert!(total[i].abs() <= cfg.limits[i].total + 1e-4);
        }
        prev = total;
    }
    assert_eq!(summary.replied, replies.len() as u64);
    assert!(summary.replied <= sent_valid + summary.engine.duplicates);
    assert_eq!(
        summary.received,
        summary.replied + summary.rejected + summary.foreign + summary.ignored
    );
    assert!(summary.received <= 10_000);
    // Loopback keeps most of them: the server saw and answered at least a part of the burst.
    assert!(summary.replied > 1_000, "{summary}");
    assert!(summary.foreign > 0 && summary.rejected > 0, "{summary}");
    assert_eq!(summary.engine.sessions, 1, "{summary}");
}
