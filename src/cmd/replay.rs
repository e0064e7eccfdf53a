//! `fsw-rsi replay`: a recorded RSI session against the current code (in process), or its
//! robot telegrams sent to a running server over UDP with the turnaround measured.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use rsi_server::replay::{Percentiles, extract_session, replay_in_process};

use super::serve::load_settings;

/// Replay a pcap/pcapng recording of an RSI session.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The recording (pcap or pcapng: our own, tcpdump's or Wireshark's).
    pub file: PathBuf,
    /// The server's UDP port in the recording; default: where most `<Rob>` telegrams go.
    #[arg(long)]
    pub port: Option<u16>,
    /// The plan to replay against; default: the server settings' plan, else the paper's plan.
    #[arg(long, value_name = "PLAN.json")]
    pub plan: Option<PathBuf>,
    /// Server settings (TOML) for the envelope and protocol options.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// The controller's RSI_EthernetConfig.xml; default: the settings' one, else the embedded.
    #[arg(long, value_name = "FILE.xml")]
    pub ethernet_config: Option<PathBuf>,
    /// Largest accepted difference of a value (mm or degrees).
    #[arg(long, default_value_t = 1e-4)]
    pub tolerance: f64,
    /// Send the telegrams to this running server instead of replaying in process.
    #[arg(long, value_name = "ADDR")]
    pub to: Option<SocketAddr>,
    /// With --to: `recorded` (the recording's timing), `fast` (back to back) or a cycle in ms.
    #[arg(long, default_value = "recorded")]
    pub pace: String,
    /// With --to: give the telegrams fresh, consistent IPOCs (the recorded step, from 1).
    #[arg(long)]
    pub rewrite_ipoc: bool,
    /// With --to: a reply later than this (ms) is late; default: the recording's cycle.
    #[arg(long, value_name = "MS")]
    pub cycle_ms: Option<f64>,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    // A rotated recording (FILE, FILE.1, ...) is read as one session from its first file.
    let (capture, files) = capture::read_capture_series(&args.file)?;
    if files.len() > 1 {
        eprintln!(
            "{}: a rotated recording of {} files, replayed as one session",
            args.file.display(),
            files.len()
        );
    }
    let session =
        extract_session(&capture, args.port).with_context(|| format!("{}", args.file.display()))?;
    if let Some(to) = args.to {
        return replay_to(&args, &session, to);
    }
    let mut settings = load_settings(args.config.as_deref())?;
    if let Some(p) = &args.plan {
        settings.plan = Some(p.clone());
    }
    if let Some(p) = &args.ethernet_config {
        settings.ethernet_config = Some(p.clone());
    }
    let built = settings.load_session()?;
    for w in built.ethernet.warnings() {
        tracing::warn!("{w}");
    }
    let mut core = built.core;
    let t0 = Instant::now();
    let report = replay_in_process(&session, &mut core, args.tolerance);
    let elapsed = t0.elapsed();
    if args.json {
        let mut v = serde_json::to_value(&report)?;
        v["elapsed_s"] = elapsed.as_secs_f64().into();
        println!("{v}");
    } else {
        println!(
            "{}: server {}, {} other datagrams, replayed in {:.3} s",
            args.file.display(),
            session.server,
            session.other_datagrams,
            elapsed.as_secs_f64()
        );
        println!("{report}");
    }
    if report.mismatches > 0 || report.recorded_without_produced > 0 {
        bail!(
            "{} mismatches and {} recorded replies not produced against the current plan and code",
            report.mismatches,
            report.recorded_without_produced
        );
    }
    Ok(())
}

fn replace_ipoc(payload: &[u8], ipoc: u64) -> Vec<u8> {
    let text = String::from_utf8_lossy(payload);
    match (text.find("<IPOC>"), text.find("</IPOC>")) {
        (Some(a), Some(b)) if a < b => {
            format!("{}<IPOC>{ipoc}{}", &text[..a], &text[b..]).into_bytes()
        }
        _ => payload.to_vec(),
    }
}

#[derive(serde::Serialize)]
struct TimingReport {
    sent: u64,
    replies: u64,
    lost: u64,
    late: u64,
    cycle_ms: f64,
    turnaround: Percentiles,
}

fn replay_to(
    args: &ReplayArgs,
    session: &rsi_server::replay::Session<'_>,
    to: SocketAddr,
) -> anyhow::Result<()> {
    let step = session.ipoc_step.unwrap_or(1).max(1);
    let recorded_cycle_ms = {
        let ts: Vec<u64> = session
            .exchanges
            .iter()
            .map(|e| e.telegram.timestamp_ns)
            .collect();
        let mut d: Vec<u64> = ts.windows(2).map(|w| w[1].saturating_sub(w[0])).collect();
        d.sort_unstable();
        d.get(d.len() / 2).map_or(12.0, |m| *m as f64 / 1e6)
    };
    let pace: Option<Duration> = match args.pace.as_str() {
        "recorded" => None,
        "fast" => Some(Duration::ZERO),
        ms => Some(Duration::from_secs_f64(
            ms.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .with_context(|| {
                    format!("--pace {ms}: expected recorded, fast or a cycle in ms")
                })?
                / 1000.0,
        )),
    };
    let cycle_ms = args.cycle_ms.unwrap_or(match pace {
        Some(p) if !p.is_zero() => p.as_secs_f64() * 1000.0,
        _ => recorded_cycle_ms.max(1.0),
    });
    let sock = UdpSocket::bind(if to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" })?;
    let wait = Duration::from_secs_f64((cycle_ms / 1000.0).max(0.1));
    let mut buf = vec![0u8; 65536];
    let (mut sent, mut replies, mut lost, mut late) = (0u64, 0u64, 0u64, 0u64);
    let mut samples = Vec::with_capacity(session.exchanges.len());
    let start = Instant::now();
    let first_ts = session
        .exchanges
        .first()
        .map_or(0, |e| e.telegram.timestamp_ns);
    for (k, ex) in session.exchanges.iter().enumerate() {
        let due = match pace {
            None => start + Duration::from_nanos(ex.telegram.timestamp_ns.saturating_sub(first_ts)),
            Some(p) => start + p * (k as u32),
        };
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let payload = if args.rewrite_ipoc {
            replace_ipoc(&ex.telegram.payload, 1 + step * k as u64)
        } else {
            ex.telegram.payload.clone()
        };
        let t = Instant::now();
        sock.send_to(&payload, to)?;
        sent += 1;
        sock.set_read_timeout(Some(wait))?;
        match sock.recv_from(&mut buf) {
            Ok(_) => {
                let dt = t.elapsed();
                replies += 1;
                if dt.as_secs_f64() * 1000.0 > cycle_ms {
                    late += 1;
                }
                samples.push(dt.as_nanos() as u64);
            }
            Err(_) => lost += 1,
        }
    }
    let report = TimingReport {
        sent,
        replies,
        lost,
        late,
        cycle_ms,
        turnaround: Percentiles::from_ns(samples),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let t = &report.turnaround;
        println!(
            "sent {} telegrams to {to}: {} replies, {} lost, {} later than {:.1} ms",
            report.sent, report.replies, report.lost, report.late, report.cycle_ms
        );
        println!(
            "turnaround: min {:.1} µs, median {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
            t.min_us, t.median_us, t.p99_us, t.p999_us, t.max_us
        );
    }
    Ok(())
}
