//! Loopback round trip of `fsw-rsi serve`'s loop against a bare UDP echo, measured in one run
//! and interleaved sample by sample, for each of the loop's drivers (`serve --runtime`):
//! `blocking`, `tokio` (current-thread runtime) and `tokio-multi` (multi-thread runtime, its
//! workers on the same SCHED_FIFO priority, any CPU). Every server thread gets the real-time
//! treatment `serve` gives itself (SCHED_FIFO priority 80, pinned to CPU 0, memory locked,
//! through `rsi_server::server::apply_realtime`); the client, in the controller's place, is
//! SCHED_FIFO 80 pinned to CPU 1. Cases: back to back and at 4 ms pacing; without a CPU hog,
//! with one on the servers' core and with one on the client's core (a normal-priority busy
//! loop). Prints the median, p99, p99.9 and max of each and their ratios to the echo's.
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
use rsi_server::server::{Runtime, Server, ServerOptions};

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
    std::thread::Builder::new()
        .name("echo".into())
        .spawn(move || {
            realtime(0, FIFO);
            let mut buf = vec![0u8; 65536];
            while !stop.load(Ordering::Relaxed) {
                if let Ok((n, from)) = sock.recv_from(&mut buf) {
                    let _ = sock.send_to(&buf[..n], from);
                }
            }
        })
        .unwrap();
    addr
}

fn spawn_serve(stop: Arc<AtomicBool>, runtime: Runtime) -> SocketAddr {
    let core = common::serve_core(Duration::from_secs(3600));
    let server = Server::bind(
        core,
        ServerOptions {
            listen: "127.0.0.1:0".parse().unwrap(),
            runtime,
            ..ServerOptions::default()
        },
    )
    .unwrap();
    let addr = server.local_addr().unwrap();
    std::thread::Builder::new()
        .name(format!("serve-{runtime}"))
        .spawn(move || {
            realtime(0, FIFO);
            let _ = server.run(&stop, |_, _, _, _| {});
        })
        .unwrap();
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
    let mut v = measure_all(sock, &[echo, serve], samples, pacing, ipoc);
    let s = v.pop().expect("two targets");
    (v.pop().expect("two targets"), s)
}

/// Round trips to each of `targets` in turn, sample by sample; the order rotates every sample
/// so that none always pays the wake-up after a sleep.
fn measure_all(
    sock: &UdpSocket,
    targets: &[SocketAddr],
    samples: usize,
    pacing: Option<Duration>,
    ipoc: &mut u64,
) -> Vec<Stats> {
    let text = std::str::from_utf8(TELEGRAM).unwrap();
    let mut hists =
        vec![Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).unwrap(); targets.len()];
    let mut lost = vec![0u64; targets.len()];
    let mut buf = vec![0u8; 65536];
    let t0 = Instant::now();
    for k in 0..samples {
        *ipoc += 4;
        let telegram = text.replace("3312758", &ipoc.to_string());
        for j in 0..targets.len() {
            let i = (j + k) % targets.len();
            let start = Instant::now();
            sock.send_to(telegram.as_bytes(), targets[i]).unwrap();
            match sock.recv_from(&mut buf) {
                Ok(_) => {
                    let _ = hists[i].record((start.elapsed().as_nanos() as u64).max(1));
                }
                Err(_) => lost[i] += 1,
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
    hists.iter().zip(lost).map(|(h, l)| stats(h, l)).collect()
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
    let started = Instant::now();
    let echo = spawn_echo(stop.clone());
    let servers: Vec<(Runtime, SocketAddr)> = Runtime::ALL
        .into_iter()
        .map(|r| (r, spawn_serve(stop.clone(), r)))
        .collect();
    // Before this thread pins itself: the monitor's runtime threads are not pinned.
    let monitor_case = spawn_monitor_case(stop.clone());
    realtime(1, FIFO);
    // One client socket for the whole run: the server locks its session to the first address.
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut ipoc = 3_312_758u64;
    measure_monitor(monitor_case, &sock, samples, &mut ipoc);
    let mut targets = vec![echo];
    targets.extend(servers.iter().map(|(_, a)| *a));
    // Warm up every path.
    measure_all(&sock, &targets, 200, None, &mut ipoc);
    println!(
        "loopback round trip, µs (echo and each serve loop SCHED_FIFO {FIFO} on CPU 0, client SCHED_FIFO {FIFO} \
         on CPU 1, memory locked; {samples} samples each back to back, interleaved; tokio-multi's \
         workers SCHED_FIFO {FIFO} on any CPU)"
    );
    println!(
        "{:<30} {:<12} {:>30} {:>24}",
        "case", "server", "med/p99/p99.9/max", "ratio to echo"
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
        let all = measure_all(&sock, &targets, n, pacing, &mut ipoc);
        hog_stop.store(true, Ordering::Relaxed);
        let e = &all[0];
        let names = std::iter::once("bare echo").chain(servers.iter().map(|(r, _)| r.name()));
        for (i, (server, s)) in names.zip(&all).enumerate() {
            let ratios = if i == 0 {
                String::new()
            } else {
                format!(
                    "{:>5.2}/{:>5.2}/{:>5.2}/{:>5.2}",
                    s.median / e.median,
                    s.p99 / e.p99,
                    s.p999 / e.p999,
                    s.max / e.max
                )
            };
            println!(
                "{:<30} {:<12} {:>6.1}/{:>6.1}/{:>6.1}/{:>8.1} {:>24}{}",
                if i == 0 { name } else { "" },
                server,
                s.median,
                s.p99,
                s.p999,
                s.max,
                ratios,
                if s.lost > 0 {
                    format!("  lost {}", s.lost)
                } else {
                    String::new()
                }
            );
        }
    }
    print_cpu_times(started);
    stop.store(true, Ordering::Relaxed);
}

/// CPU time (user + system) of the echo's and the loops' threads and of tokio-multi's workers
/// (`rsi-tokio`) over the run, from /proc/self/task/*/stat: what each driver spends to answer.
fn print_cpu_times(started: Instant) {
    let tick = 100.0; // USER_HZ on Linux
    let mut rows: Vec<(String, f64)> = Vec::new();
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        println!("(no /proc/self/task: CPU times not shown)");
        return;
    };
    for t in tasks.flatten() {
        let (Ok(comm), Ok(stat)) = (
            std::fs::read_to_string(t.path().join("comm")),
            std::fs::read_to_string(t.path().join("stat")),
        ) else {
            continue;
        };
        let comm = comm.trim().to_string();
        if !(comm == "echo" || comm.starts_with("serve-") || comm == "rsi-tokio") {
            continue;
        }
        // After the `(comm)` field: state is field 3; utime and stime are fields 14 and 15.
        let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        let cpu = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        let secs = (cpu(11) + cpu(12)) / tick;
        match rows.iter_mut().find(|(n, _)| *n == comm) {
            Some((_, s)) => *s += secs,
            None => rows.push((comm, secs)),
        }
    }
    rows.sort_by(|a, b| a.0.cmp(&b.0));
    let wall = started.elapsed().as_secs_f64();
    println!(
        "CPU time of the threads over the run ({wall:.0} s): {}",
        rows.iter()
            .map(|(n, s)| format!("{n} {s:.2} s"))
            .collect::<Vec<_>>()
            .join(", ")
    );
}
