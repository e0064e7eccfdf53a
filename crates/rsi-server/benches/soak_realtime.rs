//! Real-time soak: the RSI server (`rsi_server::server::Server`, in this process on its own
//! thread, SCHED_FIFO 80 pinned to CPU 0, memory locked, as `fsw-rsi serve` runs) answering
//! the simulated KUKA controller (`sim_robot::Simulation` of the paper's weld through
//! `sim_robot::udp::run_udp`, `Pace::Realtime` at 4 ms, on a thread SCHED_FIFO 80 pinned to
//! the last CPU: the controller is a real-time system too) over loopback UDP, with a
//! normal-priority busy loop pinned to every core. The weld (about 26,000 cycles at 4 ms) is
//! repeated (a new controller socket and session each time, after the session timeout) until
//! the cycle count is reached.
//!
//! First a quiet baseline in the same run (no busy loops, `SOAK_QUIET_CYCLES`, default 5,000),
//! then the soak under load, each with a fresh server. Prints for each: late replies (the
//! controller's count of cycles without a reply within the cycle; target 0), stale replies,
//! missed controller cycles (IPOC gaps the server saw) and replies the controller missed (its
//! Delay count, as the server read it), server turnaround receive → send p50/p99/p99.99/max
//! (from the server's datagram callback), and the telegrams the controller itself sent more
//! than one cycle behind its absolute 4 ms schedule (the host failing the controller, not the
//! server).
//!
//! `cargo bench -p rsi-server --bench soak_realtime`; environment: `SOAK_CYCLES` (default
//! 100,000: 6 min 40 s), `SOAK_QUIET_CYCLES` (default 5,000), `SOAK_FIFO` (priority of the
//! server and the controller, default 80; 0: the normal scheduler), `SOAK_HOGS` (0: no busy
//! loops; default 1). Exits 1 when the server fails or no reply arrives at all; late replies
//! are reported, not judged.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use rsi_server::server::{Direction, Server, ServerError, ServerOptions, ServerSummary};

mod common;
use common::{lock_memory, realtime, spawn_hog};
use sim_robot::sim::{SimConfig, Simulation};
use sim_robot::udp::{Pace, run_udp};

const CYCLE: Duration = Duration::from_millis(4);
/// Session timeout of the server: a new weld's controller socket is taken after it.
const SESSION_TIMEOUT: Duration = Duration::from_millis(100);

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// What one phase measured.
struct Phase {
    cycles: u64,
    welds: u32,
    late: u64,
    stale: u64,
    /// Telegrams the controller sent more than one cycle after their slot.
    behind: u64,
    max_lateness: Duration,
    broke_off: Option<String>,
}

/// Turnaround of the server, receive → send (ns), recorded by its datagram callback.
struct Turnaround {
    hist: Histogram<u64>,
    received_at: Option<Instant>,
}

impl Turnaround {
    fn new() -> Turnaround {
        let mut hist = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
            .expect("valid histogram bounds");
        hist.auto(false);
        Turnaround {
            hist,
            received_at: None,
        }
    }
}

/// Runs welds against `server` until `cycles` telegrams were sent; returns what the controller
/// saw.
fn run_phase(server: SocketAddr, cycles: u64) -> Phase {
    let mut phase = Phase {
        cycles: 0,
        welds: 0,
        late: 0,
        stale: 0,
        behind: 0,
        max_lateness: Duration::ZERO,
        broke_off: None,
    };
    while phase.cycles < cycles {
        // The paper's weld at the 4 ms cycle (as `fsw-rsi sim --cycle-ms 4`).
        let mut config = SimConfig::paper();
        config.cycle_s = CYCLE.as_secs_f64();
        config.controller.ipoc_step = 4;
        let mut sim = match Simulation::new(config) {
            Ok(s) => s,
            Err(e) => {
                phase.broke_off = Some(format!("the simulation cannot start: {e}"));
                return phase;
            }
        };
        let sent = AtomicU64::new(0);
        let done_before = phase.cycles;
        let mut first: Option<Instant> = None;
        let mut k = 0u32;
        let (mut behind, mut max_lateness) = (0u64, Duration::ZERO);
        let result = run_udp(
            &mut sim,
            server,
            Pace::Realtime,
            None,
            |is_telegram, _, _, at| {
                if !is_telegram {
                    return;
                }
                // The controller's schedule: slot k at first + k cycles.
                let start = *first.get_or_insert(at);
                let lateness = at.saturating_duration_since(start + CYCLE * k);
                if lateness > CYCLE {
                    behind += 1;
                }
                max_lateness = max_lateness.max(lateness);
                k += 1;
                sent.fetch_add(1, Ordering::Relaxed);
            },
            |_, _| {},
            || done_before + sent.load(Ordering::Relaxed) >= cycles,
        );
        let summary = sim.summary();
        phase.cycles += sent.load(Ordering::Relaxed);
        phase.welds += 1;
        phase.late += summary.late;
        phase.behind += behind;
        phase.max_lateness = phase.max_lateness.max(max_lateness);
        match result {
            Ok(counters) => phase.stale += counters.stale_replies,
            Err(e) => {
                phase.broke_off = Some(format!("network: {e}"));
                return phase;
            }
        }
        if summary.broke_off {
            phase.broke_off = summary.break_reason.clone();
            return phase;
        }
        // The next weld is a new controller socket: after the session timeout.
        std::thread::sleep(SESSION_TIMEOUT + Duration::from_millis(50));
    }
    phase
}

fn print_phase(
    name: &str,
    phase: &Phase,
    t: &Histogram<u64>,
    server: &ServerSummary,
    elapsed: Duration,
) {
    let us = |q: f64| t.value_at_quantile(q) as f64 / 1000.0;
    println!(
        "{name}: {} cycles ({} welds) in {:.0} s",
        phase.cycles,
        phase.welds,
        elapsed.as_secs_f64()
    );
    println!(
        "  late replies {} (target 0), stale replies {}; missed controller cycles {} (IPOC gaps \
         the server saw), replies the controller missed {} (its Delay count)",
        phase.late, phase.stale, server.engine.missed_cycles, server.engine.replies_missed,
    );
    println!(
        "  server turnaround receive->send: p50 {:.1} µs, p99 {:.1} µs, p99.99 {:.1} µs, \
         max {:.1} µs ({} replies)",
        us(0.5),
        us(0.99),
        us(0.9999),
        t.max() as f64 / 1000.0,
        t.len()
    );
    println!(
        "  controller: {} telegrams sent more than one cycle behind its 4 ms schedule (max \
         lateness {:.0} µs)",
        phase.behind,
        phase.max_lateness.as_secs_f64() * 1e6
    );
    if let Some(why) = &phase.broke_off {
        println!("  the controller broke off: {why}");
    }
}

/// The server of `fsw-rsi serve` (default config, the paper's plan) on its own thread,
/// SCHED_FIFO `fifo` on `cpu`; its turnaround is recorded from its datagram callback.
struct RunningServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<(Result<ServerSummary, ServerError>, Histogram<u64>)>,
}

fn start_server(fifo: i32, cpu: usize) -> RunningServer {
    let core = common::serve_core(SESSION_TIMEOUT);
    let server = Server::bind(
        core,
        ServerOptions {
            listen: "127.0.0.1:0".parse().expect("literal address"),
            summary_interval: Duration::from_secs(3600),
            ..ServerOptions::default()
        },
    )
    .expect("the server binds to loopback");
    let addr = server.local_addr().expect("bound");
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            realtime(cpu, fifo);
            let mut t = Turnaround::new();
            let result = server.run(&stop, |direction, _, _, at| match direction {
                Direction::FromController => t.received_at = Some(at),
                Direction::ToController => {
                    if let Some(r) = t.received_at.take() {
                        let _ = t
                            .hist
                            .record((at.duration_since(r).as_nanos() as u64).max(1));
                    }
                }
                Direction::StopRequested => {}
            });
            (result, t.hist)
        })
    };
    RunningServer { addr, stop, thread }
}

/// One phase: a fresh server, `cycles` cycles of welds, the figures printed. Returns false
/// when the server failed or no reply arrived.
fn phase(name: &str, cycles: u64, fifo: i32, server_cpu: usize) -> bool {
    let server = start_server(fifo, server_cpu);
    let t0 = Instant::now();
    let measured = run_phase(server.addr, cycles);
    let elapsed = t0.elapsed();
    server.stop.store(true, Ordering::Relaxed);
    let Ok((result, hist)) = server.thread.join() else {
        println!("{name}: the server thread panicked");
        return false;
    };
    match result {
        Ok(summary) => {
            print_phase(name, &measured, &hist, &summary, elapsed);
            !hist.is_empty()
        }
        Err(e) => {
            println!("{name}: the server failed: {e}");
            false
        }
    }
}

fn main() {
    // `cargo bench` passes --bench; nothing else is taken from the command line.
    let cycles: u64 = env("SOAK_CYCLES", 100_000);
    let quiet_cycles: u64 = env("SOAK_QUIET_CYCLES", 5_000);
    let fifo: i32 = env("SOAK_FIFO", 80);
    let hogs: u32 = env("SOAK_HOGS", 1);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (server_cpu, controller_cpu) = (0, cpus - 1);

    lock_memory();
    realtime(controller_cpu, fifo);
    println!(
        "soak_realtime: server SCHED_FIFO {fifo} on CPU {server_cpu}, controller SCHED_FIFO {fifo} \
         on CPU {controller_cpu}, 4 ms cycles (Pace::Realtime), {cpus} CPUs"
    );
    let mut ok = phase(
        "baseline, quiet (no busy loops)",
        quiet_cycles,
        fifo,
        server_cpu,
    );

    let hog_stop = Arc::new(AtomicBool::new(false));
    let hog_threads: Vec<_> = if hogs > 0 {
        (0..cpus).map(|c| spawn_hog(c, hog_stop.clone())).collect()
    } else {
        Vec::new()
    };
    std::thread::sleep(Duration::from_millis(100));
    let name = if hogs > 0 {
        format!("under load (a busy loop on each of the {cpus} CPUs)")
    } else {
        "without busy loops (SOAK_HOGS=0)".to_owned()
    };
    ok &= phase(&name, cycles, fifo, server_cpu);
    hog_stop.store(true, Ordering::Relaxed);
    for h in hog_threads {
        let _ = h.join();
    }
    if !ok {
        std::process::exit(1);
    }
}
