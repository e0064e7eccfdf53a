//! Loopback round trip of `fsw-rsi serve`'s loop against a bare UDP echo, measured in one run
//! and interleaved sample by sample: both servers pinned to CPU 0, the client pinned to CPU 1;
//! back to back and at 4 ms pacing; without and with a CPU hog on the servers' core.
//!
//! Run: `cargo bench -p rsi-server --bench loopback` (prints a table; `-- --samples N` to change
//! the number of samples per case, default 3000).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use rsi_proto::engine::EngineConfig;
use rsi_proto::protocol::EthernetConfig;
use rsi_proto::session::{CoreConfig, RsiCore};
use rsi_server::server::{RealtimeOptions, Server, ServerOptions, apply_realtime};

const TELEGRAM: &[u8] =
    include_bytes!("../../../testdata/rsi-configs/kuka-rsi_MathiasBalling/kr10_monitor_first.xml");

fn pin(cpu: usize) {
    let w = apply_realtime(&RealtimeOptions {
        fifo_priority: 0,
        lock_memory: false,
        cpu: Some(cpu),
    });
    for w in w {
        eprintln!("warning: {w}");
    }
}

fn spawn_echo(stop: Arc<AtomicBool>) -> SocketAddr {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let addr = sock.local_addr().unwrap();
    std::thread::spawn(move || {
        pin(0);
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
    let plan = plan::paper_plan();
    let core = RsiCore::new(
        EthernetConfig::default_imfree(),
        plan::PlanEvaluator::new(&plan),
        EngineConfig::from_plan(&plan),
        CoreConfig::default(),
    )
    .unwrap()
    .with_policy(rsi_proto::PeerPolicy {
        session_timeout: Duration::from_secs(3600),
        ..Default::default()
    });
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
        pin(0);
        let _ = server.run(&stop, |_, _, _, _| {});
    });
    addr
}

fn spawn_hog(cpu: usize, stop: Arc<AtomicBool>) {
    std::thread::spawn(move || {
        pin(cpu);
        let mut x = 0u64;
        while !stop.load(Ordering::Relaxed) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    });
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
    let stop = Arc::new(AtomicBool::new(false));
    let echo = spawn_echo(stop.clone());
    let serve = spawn_serve(stop.clone());
    pin(1);
    // One client socket for the whole run: the server locks its session to the first address.
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut ipoc = 3_312_758u64;
    // Warm up both paths.
    measure(&sock, echo, serve, 200, None, &mut ipoc);
    println!(
        "loopback round trip, µs (servers on CPU 0, client on CPU 1, {samples} samples each, interleaved)"
    );
    println!(
        "{:<28} {:>26} {:>26} {:>16}",
        "case", "bare echo med/p99/p99.9/max", "serve med/p99/p99.9/max", "ratio med/p99"
    );
    for (name, pacing, hog) in [
        ("back to back", None, false),
        ("4 ms pacing", Some(Duration::from_millis(4)), false),
        ("back to back, hog on CPU 0", None, true),
        (
            "4 ms pacing, hog on CPU 0",
            Some(Duration::from_millis(4)),
            true,
        ),
    ] {
        let hog_stop = Arc::new(AtomicBool::new(false));
        if hog {
            spawn_hog(0, hog_stop.clone());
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
            "{:<28} {:>6.1}/{:>6.1}/{:>6.1}/{:>7.1} {:>6.1}/{:>6.1}/{:>6.1}/{:>7.1} {:>7.2}/{:>6.2}{}",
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
            if e.lost + s.lost > 0 {
                format!("  lost: echo {} serve {}", e.lost, s.lost)
            } else {
                String::new()
            }
        );
    }
    stop.store(true, Ordering::Relaxed);
}
