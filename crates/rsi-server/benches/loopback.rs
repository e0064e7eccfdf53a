//! Loopback round trip of `fsw-rsi serve`'s loop against a bare UDP echo, measured in one run
//! and interleaved sample by sample. Both servers get the real-time treatment `serve` gives
//! itself (SCHED_FIFO priority 80, pinned to CPU 0, memory locked, through
//! `rsi_server::server::apply_realtime`); the client, in the controller's place, is SCHED_FIFO
//! 80 pinned to CPU 1. Cases: back to back and at 4 ms pacing; without a CPU hog, with one on
//! the servers' core and with one on the client's core (a normal-priority busy loop). Prints
//! the median, p99, p99.9 and max of both and their ratios (serve over echo).
//!
//! Run: `cargo bench -p rsi-server --bench loopback` (prints a table; `-- --samples N` to change
//! the number of samples per case, default 3000 back to back, at most 1500 paced).
//!
//! A second table (issue 16): the live monitor's cost to the loop. Two identical `serve` loops on
//! CPU 0, one publishing into the monitor while a stream client and, when chromium is installed,
//! the status page in headless chromium are attached, interleaved the same way.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use rsi_server::server::{Server, ServerOptions};

mod common;
use common::{lock_memory, normal_scheduler, realtime, spawn_hog};

const TELEGRAM: &[u8] =
    include_bytes!("../../../testdata/rsi-configs/kuka-rsi_MathiasBalling/kr10_monitor_first.xml");

/// SCHED_FIFO priority of the servers and the client (`serve`'s default).
const FIFO: i32 = 80;

fn spawn_echo(stop: Arc<AtomicBool>) -> SocketAddr {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let addr = sock.local_addr().unwrap();
    std::thread::spawn(move || {
        realtime(0, FIFO);
        let mut buf = vec![0u8; 65536];
        while !stop.load(Ordering::Relaxed) {
            if let Ok((n, from)) = sock.recv_from(&mut buf) {
                let _ = sock.send_to(&buf[..n], from);
            }
        }
    });
    addr
}

fn spawn_serve(stop: Arc<AtomicBool>) -> SocketAddr {
    let core = common::serve_core(Duration::from_secs(3600));
    let server = Server::bind(
        core,
        ServerOptions {
            listen: "127.0.0.1:0".parse().unwrap(),
            ..ServerOptions::default()
        },
    )
    .unwrap();
    let addr = server.local_addr().unwrap();
    std::thread::spawn(move || {
        realtime(0, FIFO);
        let _ = server.run(&stop, |_, _, _, _| {});
    });
    addr
}

struct Stats {
    median: f64,
    p99: f64,
    p999: f64,
    max: f64,
    lost: u64,
}

fn stats(h: &Histogram<u64>, lost: u64) -> Stats {
    let us = |v: u64| v as f64 / 1000.0;
    Stats {
        median: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
        lost,
    }
}

fn measure(
    sock: &UdpSocket,
    echo: SocketAddr,
    serve: SocketAddr,
    samples: usize,
    pacing: Option<Duration>,
    ipoc: &mut u64,
) -> (Stats, Stats) {
    let text = std::str::from_utf8(TELEGRAM).unwrap();
    let mut he = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).unwrap();
    let mut hs = he.clone();
    let (mut lost_e, mut lost_s) = (0, 0);
    let mut buf = vec![0u8; 65536];
    let t0 = Instant::now();
    for k in 0..samples {
        *ipoc += 4;
        let telegram = text.replace("3312758", &ipoc.to_string());
        // Alternate which goes first, so that neither always pays the wake-up after a sleep.
        let mut pair = [(echo, &mut he, &mut lost_e), (serve, &mut hs, &mut lost_s)];
        if k % 2 == 1 {
            pair.swap(0, 1);
        }
        for (target, h, lost) in pair {
            let start = Instant::now();
            sock.send_to(telegram.as_bytes(), target).unwrap();
            match sock.recv_from(&mut buf) {
                Ok(_) => {
                    let _ = h.record((start.elapsed().as_nanos() as u64).max(1));
                }
                Err(_) => *lost += 1,
            }
        }
        if let Some(p) = pacing {
            let next = t0 + p * (k as u32 + 1);
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            }
        }
    }
    (stats(&he, lost_e), stats(&hs, lost_s))
}

/// Two identical `serve` loops pinned to CPU 0, the second publishing into a live monitor
/// that serves a stream client (and the page in headless chromium when installed). The
/// monitor's runtime is started by the caller's thread, before it pins itself.
struct MonitorCase {
    plain: SocketAddr,
    monitored: SocketAddr,
    monitor: monitor::Monitor,
    browser: Option<test_support::cdp::Chromium>,
}

fn spawn_monitor_case(stop: Arc<AtomicBool>) -> MonitorCase {
    let settings = rsi_server::settings::ServeSettings {
        session_timeout_ms: 3_600_000,
        ..Default::default()
    };
    let (publisher, feed) = monitor::channel(monitor::DEFAULT_CAPACITY);
    let session = settings.load_session().unwrap();
    let info = monitor::MonitorInfo::new("loopback bench").with_plan("paper", &session.plan);
    let monitor = monitor::Monitor::start(
        feed,
        info,
        monitor::MonitorOptions {
            listen: Some("127.0.0.1:0".parse().unwrap()),
            ..monitor::MonitorOptions::default()
        },
    )
    .unwrap();
    let http = monitor.local_addr().unwrap();
    let mut addrs = Vec::new();
    for mut publisher in [None, Some(publisher)] {
        let server = Server::bind(
            settings.load_session().unwrap().core,
            ServerOptions {
                listen: "127.0.0.1:0".parse().unwrap(),
                ..ServerOptions::default()
            },
        )
        .unwrap();
        addrs.push(server.local_addr().unwrap());
        let stop = stop.clone();
        std::thread::spawn(move || {
            realtime(0, MONITOR_CASE_FIFO);
            let _ = server.run_with_monitor(&stop, publisher.as_mut(), |_, _, _, _| {});
        });
    }
    // A stream client that reads and drops every sample until the monitor stops.
    std::thread::spawn(move || {
        let mut events = test_support::http::EventStream::open(http);
        while !events.ends_within(Duration::from_millis(200)) {}
    });
    let browser = std::process::Command::new("chromium")
        .arg("--version")
        .output()
        .is_ok()
        .then(|| {
            let mut page =
                test_support::cdp::Chromium::launch(&format!("http://{http}/"), 1400, 1250);
            page.wait_for(
                "(() => { const e = document.getElementById('conn'); \
                 return e !== null && e.textContent === 'live'; })()",
                "the page's stream connected",
            );
            page
        });
    MonitorCase {
        plain: addrs[0],
        monitored: addrs[1],
        monitor,
        browser,
    }
}

/// SCHED_FIFO priority of both loops and the client in the monitor table, as `serve` runs:
/// the monitor's runtime threads, on the normal scheduler, then cannot delay the loop, and the
/// machine's other load (this 2-core machine is shared) does not decide the p99.
const MONITOR_CASE_FIFO: i32 = 80;

/// The calling thread on SCHED_FIFO `fifo`, where it runs (not pinned).
fn set_fifo(fifo: i32) {
    for w in rsi_server::server::apply_realtime(&rsi_server::server::RealtimeOptions {
        fifo_priority: fifo,
        lock_memory: false,
        cpu: None,
    }) {
        eprintln!("warning: {w}");
    }
}

/// The monitor table: plain serve against serve with the monitor on, interleaved, the client
/// on SCHED_FIFO for this table only.
fn measure_monitor(case: MonitorCase, sock: &UdpSocket, samples: usize, ipoc: &mut u64) {
    set_fifo(MONITOR_CASE_FIFO);
    measure(sock, case.plain, case.monitored, 200, None, ipoc);
    println!(
        "the live monitor's cost, µs (both loops on CPU 0, client on CPU 1, all three SCHED_FIFO {MONITOR_CASE_FIFO}, {samples} samples each, interleaved; attached: a stream client{})",
        if case.browser.is_some() {
            " and the page in headless chromium"
        } else {
            " (chromium not installed: no browser)"
        }
    );
    println!(
        "{:<28} {:>26} {:>26} {:>16}",
        "case", "monitor off med/p99/p99.9/max", "monitor on med/p99/p99.9/max", "ratio med/p99"
    );
    for (name, pacing) in [
        ("back to back", None),
        ("4 ms pacing", Some(Duration::from_millis(4))),
    ] {
        let n = if pacing.is_some() {
            samples.min(1500)
        } else {
            samples
        };
        let (off, on) = measure(sock, case.plain, case.monitored, n, pacing, ipoc);
        println!(
            "{:<28} {:>6.1}/{:>6.1}/{:>6.1}/{:>7.1} {:>6.1}/{:>6.1}/{:>6.1}/{:>7.1} {:>7.2}/{:>6.2}{}",
            name,
            off.median,
            off.p99,
            off.p999,
            off.max,
            on.median,
            on.p99,
            on.p999,
            on.max,
            on.median / off.median,
            on.p99 / off.p99,
            if off.lost + on.lost > 0 {
                format!("  lost: off {} on {}", off.lost, on.lost)
            } else {
                String::new()
            }
        );
    }
    // Ended before the other table, which they would disturb; the client back on the normal
    // scheduler, as the other table measures it.
    normal_scheduler();
    drop(case.browser);
    case.monitor.stop();
    println!();
}

fn main() {
    let mut samples = 3000usize;
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--samples") {
        samples = args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .unwrap_or(samples);
    }
    if args.iter().any(|a| a == "--list") {
        return;
    }
    // Memory locked for the whole process, as `serve` does.
    lock_memory();
    let stop = Arc::new(AtomicBool::new(false));
    let echo = spawn_echo(stop.clone());
    let serve = spawn_serve(stop.clone());
    // Before this thread pins itself: the monitor's runtime threads are not pinned.
    let monitor_case = spawn_monitor_case(stop.clone());
    realtime(1, FIFO);
    // One client socket for the whole run: the server locks its session to the first address.
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut ipoc = 3_312_758u64;
    measure_monitor(monitor_case, &sock, samples, &mut ipoc);
    // Warm up both paths.
    measure(&sock, echo, serve, 200, None, &mut ipoc);
    println!(
        "loopback round trip, µs (echo and serve SCHED_FIFO {FIFO} on CPU 0, client SCHED_FIFO {FIFO} \
         on CPU 1, memory locked; {samples} samples each back to back, interleaved)"
    );
    println!(
        "{:<30} {:>30} {:>30} {:>24}",
        "case", "bare echo med/p99/p99.9/max", "serve med/p99/p99.9/max", "ratio med/p99/p99.9/max"
    );
    let pace = Some(Duration::from_millis(4));
    for (name, pacing, hog) in [
        ("back to back", None, None),
        ("4 ms pacing", pace, None),
        ("back to back, hog on CPU 0", None, Some(0)),
        ("4 ms pacing, hog on CPU 0", pace, Some(0)),
        ("back to back, hog on CPU 1", None, Some(1)),
        ("4 ms pacing, hog on CPU 1", pace, Some(1)),
    ] {
        let hog_stop = Arc::new(AtomicBool::new(false));
        if let Some(cpu) = hog {
            spawn_hog(cpu, hog_stop.clone());
            std::thread::sleep(Duration::from_millis(50));
        }
        let n = if pacing.is_some() {
            samples.min(1500)
        } else {
            samples
        };
        let (e, s) = measure(&sock, echo, serve, n, pacing, &mut ipoc);
        hog_stop.store(true, Ordering::Relaxed);
        println!(
            "{:<30} {:>6.1}/{:>6.1}/{:>6.1}/{:>8.1} {:>6.1}/{:>6.1}/{:>6.1}/{:>8.1} {:>5.2}/{:>5.2}/{:>5.2}/{:>5.2}{}",
            name,
            e.median,
            e.p99,
            e.p999,
            e.max,
            s.median,
            s.p99,
            s.p999,
            s.max,
            s.median / e.median,
            s.p99 / e.p99,
            s.p999 / e.p999,
            s.max / e.max,
            if e.lost + s.lost > 0 {
                format!("  lost: echo {} serve {}", e.lost, s.lost)
            } else {
                String::new()
            }
        );
    }
    stop.store(true, Ordering::Relaxed);
}
