//! `fsw-rsi sim` (the simulated controller and robot beside any RSI server) and
//! `fsw-rsi experiment` (the paper's experiment on embedded defaults).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Args, ValueEnum};
use experiment::{ExperimentOptions, run_experiment_planned};
use rsi_proto::engine::CorrectionMode;
use rsi_proto::protocol::EthernetConfig;
use rsi_server::record::WireRecorder;
use sim_robot::udp::{Pace, run_udp};
use sim_robot::{SimConfig, Simulation};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum PaceArg {
    /// One cycle per cycle time, on absolute deadlines.
    Realtime,
    /// As fast as replies come (simulated time advances one cycle a telegram).
    Fast,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum TruthArg {
    /// The loaded arm in equilibrium, gravity, taught end points, spindle compliance,
    /// backlash, force ripple, a varying plate.
    Full,
    /// The planner's linear law at the commanded joints, a plate at CAD, constant forces.
    Linear,
}

/// The experiment's robot program.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ProgramArg {
    /// The paper's straight line.
    Lin,
    /// A spline through the CAD poses.
    Spline,
}

/// The experiment plans' parameter.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ParamArg {
    /// The paper's x.
    X,
    /// The arc length along the program path.
    ArcLength,
}

impl ProgramArg {
    fn name(self) -> &'static str {
        match self {
            ProgramArg::Lin => "lin",
            ProgramArg::Spline => "spline",
        }
    }
}

impl ParamArg {
    fn name(self) -> &'static str {
        match self {
            ParamArg::X => "x",
            ParamArg::ArcLength => "arc-length",
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeArg {
    /// Corrections are totals.
    Absolute,
    /// Corrections are increments.
    Relative,
}

fn parse_cycle(s: &str) -> Result<u32, String> {
    match s {
        "12" => Ok(12),
        "4" => Ok(4),
        _ => Err(format!(
            "`{s}`: the RSI cycle is 12 (IPO) or 4 (IPO_FAST) ms"
        )),
    }
}

/// The cell's settings shared by `sim` and `experiment`.
#[derive(Args, Debug, Clone)]
pub struct CellArgs {
    /// The controller's RSI_EthernetConfig.xml; default: the embedded one.
    #[arg(long, value_name = "FILE.xml")]
    pub ethernet_config: Option<PathBuf>,
    /// Controller cycle: 12 (IPO) or 4 (IPO_FAST) ms.
    #[arg(long, default_value_t = 12, value_parser = parse_cycle)]
    pub cycle_ms: u32,
    /// Pacing.
    #[arg(long, value_enum, default_value_t = PaceArg::Fast)]
    pub pace: PaceArg,
    /// Correction mode of the controller (and of our server in `experiment`).
    #[arg(long, value_enum, default_value_t = ModeArg::Absolute)]
    pub mode: ModeArg,
    /// The true robot is this much softer than the planner's model (0.1 = 10 %), every joint.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub stiffness_error: f64,
    /// The simulated robot and plate (the ground truth).
    #[arg(long, value_enum, default_value_t = TruthArg::Full)]
    pub truth: TruthArg,
    /// Effects of the full truth to switch off, comma-separated: equilibrium, gravity, teach,
    /// spindle, backlash, ripple, plate.
    #[arg(long, value_name = "EFFECT,...", value_delimiter = ',')]
    pub truth_without: Vec<sim_robot::Effect>,
    /// Effects to switch on (e.g. on top of `--truth linear`), same names.
    #[arg(long, value_name = "EFFECT,...", value_delimiter = ',')]
    pub truth_with: Vec<sim_robot::Effect>,
    /// Rejected replies in a row before the controller breaks off (ETHERNET Timeout).
    #[arg(long, default_value_t = 100)]
    pub timeout: u32,
    /// IPOC of the first telegram.
    #[arg(long, default_value_t = 1_000_000)]
    pub ipoc_start: u64,
    /// IPOC step per cycle; default: the cycle in ms.
    #[arg(long)]
    pub ipoc_step: Option<u64>,
    /// Travel speed, mm/min.
    #[arg(long, default_value_t = 300.0)]
    pub speed: f64,
    /// How long the controller waits for each reply, ms (default: one cycle, as a real
    /// controller judges; a longer wait in fast pace keeps host stalls from counting as late).
    #[arg(long, value_name = "MS")]
    pub reply_timeout_ms: Option<u64>,
    /// The CAD seam: poses CSV x,y,z (mm), A,B,C (degrees), base frame, as for `fsw-rsi plan`
    /// (the plate is drawn under it); default: the paper's path.
    #[arg(long, value_name = "FILE.csv")]
    pub poses: Option<PathBuf>,
}

impl CellArgs {
    fn config(&self) -> anyhow::Result<SimConfig> {
        let mut cfg = SimConfig::paper();
        if let Some(p) = &self.poses {
            cfg.seam = plan::PosePath::load(p)?.poses;
        }
        if let Some(p) = &self.ethernet_config {
            cfg.ethernet = EthernetConfig::load(p)?;
            for w in cfg.ethernet.warnings() {
                tracing::warn!("{w}");
            }
        }
        anyhow::ensure!(
            self.stiffness_error.is_finite() && self.stiffness_error > -1.0,
            "--stiffness-error must be a finite number > -1, got {}",
            self.stiffness_error
        );
        anyhow::ensure!(
            self.speed.is_finite() && self.speed > 0.0,
            "--speed must be a positive number of mm/min, got {}",
            self.speed
        );
        cfg.compliance_error = [self.stiffness_error; 6];
        cfg.truth = self.truth();
        cfg.cycle_s = f64::from(self.cycle_ms) / 1000.0;
        cfg.controller.timeout_budget = self.timeout;
        cfg.controller.ipoc_start = self.ipoc_start;
        cfg.controller.ipoc_step = self.ipoc_step.unwrap_or(u64::from(self.cycle_ms));
        cfg.controller.mode = self.mode();
        cfg.program.speed_mm_per_min = self.speed;
        Ok(cfg)
    }

    fn truth(&self) -> sim_robot::TruthModel {
        let mut t = match self.truth {
            TruthArg::Full => sim_robot::TruthModel::full(),
            TruthArg::Linear => sim_robot::TruthModel::linear(),
        };
        for e in &self.truth_with {
            t.effects.set(*e, true);
        }
        for e in &self.truth_without {
            t = t.without(*e);
        }
        t
    }

    fn mode(&self) -> CorrectionMode {
        match self.mode {
            ModeArg::Absolute => CorrectionMode::Absolute,
            ModeArg::Relative => CorrectionMode::Relative,
        }
    }

    fn reply_timeout(&self) -> Option<std::time::Duration> {
        self.reply_timeout_ms.map(std::time::Duration::from_millis)
    }

    fn pace(&self) -> Pace {
        match self.pace {
            PaceArg::Realtime => Pace::Realtime,
            PaceArg::Fast => Pace::Fast,
        }
    }
}

/// The simulated KUKA controller and compliant robot, beside any RSI server.
#[derive(Args, Debug)]
pub struct SimArgs {
    /// The RSI server to talk to, e.g. 127.0.0.1:49152.
    #[arg(long, value_name = "ADDR")]
    pub server: std::net::SocketAddr,
    #[command(flatten)]
    pub cell: CellArgs,
    /// The plan the server runs: the robot runs its program path (LIN or SPLINE); default: a
    /// SPLINE through `--poses` when given (what `fsw-rsi plan --poses` plans), else the
    /// paper's LIN.
    #[arg(long, value_name = "PLAN.json")]
    pub plan: Option<PathBuf>,
    /// Per-cycle CSV to write.
    #[arg(long, value_name = "RUN.csv")]
    pub out: Option<PathBuf>,
    /// Record every telegram sent and reply received as pcapng.
    #[arg(long, value_name = "FILE.pcapng")]
    pub record: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn progress_printer(label: &'static str) -> impl FnMut(u64, u64) {
    let interactive = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut last = 0u64;
    move |k, n| {
        let pct = (100 * k / n.max(1)).min(100);
        if interactive {
            eprint!("\r{label}: cycle {k}/{n} ({pct} %)   ");
        } else if pct >= last + 25 {
            last = pct;
            eprintln!("{label}: cycle {k}/{n} ({pct} %)");
        }
    }
}

pub fn sim(args: SimArgs) -> anyhow::Result<()> {
    let mut cfg = args.cell.config()?;
    cfg.robot_program = match (&args.plan, &args.cell.poses) {
        (Some(p), _) => Some(plan::Plan::load(p)?.program),
        (None, Some(_)) => Some(plan::Program::Spline {
            closed: plan::build::is_closed(&plan::PosePath {
                source: String::new(),
                lines: Vec::new(),
                poses: cfg.seam.clone(),
                sha256: String::new(),
            }),
            points: cfg
                .seam
                .iter()
                .map(deflection::KukaPose::to_array)
                .collect(),
        }),
        (None, None) => None,
    };
    let simulation_truth = cfg.truth.label();
    let mut simulation = Simulation::new(cfg)?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let flag = stop.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
            .context("cannot install the Ctrl-C handler")?;
    }
    let mut recorder: Option<WireRecorder> = None;
    let mut record_error: Option<anyhow::Error> = None;
    let server = args.server;
    let result = run_udp(
        &mut simulation,
        args.server,
        args.cell.pace(),
        args.cell.reply_timeout(),
        |sent, local, bytes, t| {
            if recorder.is_none()
                && record_error.is_none()
                && let Some(path) = &args.record
            {
                match WireRecorder::start(
                    path,
                    local,
                    None,
                    "fsw-rsi sim: the simulated controller's side".into(),
                    None,
                    concat!("fsw-rsi sim ", env!("CARGO_PKG_VERSION")),
                ) {
                    Ok(r) => recorder = Some(r),
                    Err(e) => {
                        record_error =
                            Some(anyhow::anyhow!("cannot record to {}: {e}", path.display()))
                    }
                }
            }
            if let Some(r) = recorder.as_mut() {
                // The recorder sees the controller's side: it is the "local" end.
                if sent {
                    r.sent(server, bytes, t);
                } else {
                    r.received(server, bytes, t);
                }
            }
        },
        progress_printer("sim"),
        || stop.load(Ordering::Relaxed),
    );
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!();
    }
    if let Some(e) = record_error {
        return Err(e);
    }
    let net = result?;
    let recorded = match recorder {
        Some(r) => Some(r.finish()?),
        None => None,
    };
    let summary = simulation.summary();
    if let Some(out) = &args.out {
        plan::file::write_atomically(out, |w| {
            sim_robot::report::write_records_csv(w, simulation.records())
        })?;
    }
    if args.json {
        let mut v = serde_json::to_value(&summary)?;
        v["truth"] = simulation_truth.into();
        v["stale_replies"] = net.stale_replies.into();
        if let Some(r) = &recorded {
            v["recorded"] =
                serde_json::json!({"datagrams": r.datagrams_written, "dropped": r.dropped});
        }
        println!("{v}");
    } else {
        println!(
            "cycles {} (weld {}), rejected {} (late {}, wrong IPOC {}, wrong type {}, unparseable {}), broke off: {}",
            summary.cycles,
            summary.weld_cycles,
            summary.rejected,
            summary.late,
            summary.wrong_ipoc,
            summary.wrong_type,
            summary.unparseable,
            summary.break_reason.as_deref().unwrap_or("no")
        );
        println!(
            "truth: {simulation_truth}; lateral deviation RMS {:.3} mm, max {:.3} mm; normal RMS {:.3} mm; along-track lag RMS {:.3} mm; axial force mean {:.1} N, RMS error {:.1} N, max error {:.1} N",
            summary.rms_lateral_mm,
            summary.max_lateral_mm,
            summary.rms_normal_mm,
            summary.rms_along_track_mm,
            summary.mean_force_n,
            summary.force_rms_error_n,
            summary.force_max_error_n
        );
        if let Some(r) = &recorded {
            println!("recorded: {r}");
        }
    }
    Ok(())
}

/// The paper's experiment: server and simulated cell over loopback, with and without
/// compensation; a table beside the paper's figures, CSVs and SVG plots.
#[derive(Args, Debug)]
pub struct ExperimentArgs {
    /// Directory for the per-cycle CSVs and the plots.
    #[arg(long, value_name = "DIR", default_value = "out/experiment")]
    pub out: PathBuf,
    #[command(flatten)]
    pub cell: CellArgs,
    /// The robot program the plans are made for: `lin` (the paper's straight line, by x;
    /// axes y, z, B) or `spline` through the CAD poses (by arc length, all six axes, the wrench
    /// in the seam frame); default: lin on the paper's path, spline on any other.
    #[arg(long, value_enum)]
    pub program: Option<ProgramArg>,
    /// The plans' parameter: `x` with `--program lin`, `arc-length` with `spline`.
    #[arg(long, value_enum)]
    pub param: Option<ParamArg>,
    /// Print the summary as one JSON object (and nothing else on stdout).
    #[arg(long)]
    pub json: bool,
    /// The live monitor of both runs, with the simulator's true deviation and force.
    #[command(flatten)]
    pub monitor: super::common::MonitorArgs,
}

pub fn experiment(args: ExperimentArgs) -> anyhow::Result<()> {
    let sim = args.cell.config()?;
    let style = match (args.program, args.param) {
        (None, None) => experiment::PlanStyle::for_seam(&sim.seam),
        (Some(ProgramArg::Lin), None | Some(ParamArg::X)) | (None, Some(ParamArg::X)) => {
            experiment::PlanStyle::Paper
        }
        (Some(ProgramArg::Spline), None | Some(ParamArg::ArcLength))
        | (None, Some(ParamArg::ArcLength)) => experiment::PlanStyle::Seam,
        (Some(p), Some(q)) => anyhow::bail!(
            "--program {} --param {}: the experiment plans lin by x or spline by arc length",
            p.name(),
            q.name()
        ),
    };
    let opts = ExperimentOptions {
        sim,
        pace: args.cell.pace(),
        mode: args.cell.mode(),
        reply_timeout: args.cell.reply_timeout(),
        plan_style: Some(style),
    };
    let t0 = std::time::Instant::now();
    let plans = experiment::experiment_plans(&opts)?;
    let mut monitor_settings = rsi_server::settings::MonitorSettings::default();
    args.monitor.apply(&mut monitor_settings)?;
    let (mut taps, monitor) = match monitor_settings.options() {
        Some(options) => {
            let (taps, feed, truth) = experiment::MonitorTaps::new();
            let mut info =
                monitor::MonitorInfo::new("fsw-rsi experiment: compensated, then uncompensated")
                    .with_plan("<the experiment's compensated plan>", &plans.0.plan)
                    .simulated(true);
            info = info.with_config(match &args.cell.ethernet_config {
                Some(p) => monitor::Fingerprint::of_file("ethernet config", p)
                    .with_context(|| format!("cannot read {}", p.display()))?,
                None => monitor::Fingerprint::of_bytes(
                    "ethernet config",
                    "<embedded default>",
                    rsi_proto::protocol::DEFAULT_ETHERNET_CONFIG_XML.as_bytes(),
                ),
            });
            if let Some(p) = &args.cell.poses {
                info = info.with_config(
                    monitor::Fingerprint::of_file("seam poses", p)
                        .with_context(|| format!("cannot read {}", p.display()))?,
                );
            }
            let m = monitor::Monitor::start_with_truth(feed, truth, info, options)
                .context("cannot start the monitor")?;
            // On stderr: with --json, stdout is the summary alone.
            eprintln!("fsw-rsi experiment: {}", m.startup_line());
            (Some(taps), Some(m))
        }
        None => (None, None),
    };
    let mut comp = progress_printer("compensated");
    let mut uncomp = progress_printer("uncompensated");
    let report = run_experiment_planned(&opts, plans, taps.as_mut(), |label, k, n| {
        if label == "compensated" {
            comp(k, n)
        } else {
            uncomp(k, n)
        }
    });
    if let Some(m) = monitor {
        m.stop();
    }
    let report = report?;
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!();
    }
    let files = report.write_outputs(&args.out)?;
    if args.json {
        let mut v = report.summary_json();
        v["wall_s"] = t0.elapsed().as_secs_f64().into();
        v["files"] = files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .into();
        println!("{v}");
        return Ok(());
    }
    println!(
        "The paper's experiment (KR500-2MT, 8000 N, {} mm/min, {} ms cycle, truth: {}, true joints {:+.0} % compliance), {:.1} s",
        args.cell.speed,
        args.cell.cycle_ms,
        report.truth.label(),
        args.cell.stiffness_error * 100.0,
        t0.elapsed().as_secs_f64()
    );
    print!("{}", report.table());
    println!("wrote {} files to {}", files.len(), args.out.display());
    Ok(())
}
