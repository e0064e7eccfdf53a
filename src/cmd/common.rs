//! Options shared by several commands.

use std::path::PathBuf;

use anyhow::bail;
use clap::{Args, ValueEnum};
use deflection::{
    Configuration, Elbow, ProcessWrench, RobotModel, Shoulder, Wrench, WrenchFrame, Wrist,
};
use plan::format::RobotInfo;

/// Parses `a,b,c` into three finite numbers.
pub fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers like -420,-150,8000, got `{s}`"
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{p}` is not a finite number (in `{s}`)"))?;
    }
    Ok(v)
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FrameArg {
    /// Tool (TCP) frame: z into the workpiece (on the paper's seam x points against travel).
    Tool,
    /// Robot base frame.
    Base,
    /// Seam frame: t along travel (the seam's tangent), l = n × t across, n along the tool axis
    /// into the workpiece.
    Seam,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ShoulderArg {
    Front,
    Back,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ElbowArg {
    Up,
    Down,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum WristArg {
    /// A5 > 0.
    Positive,
    /// A5 < 0.
    Negative,
}

/// The robot model, the process wrench and the IK configuration.
#[derive(Args, Debug, Clone)]
pub struct RobotArgs {
    /// Robot model file (TOML); default: the embedded KUKA KR500-2MT (config/kr500-2mt.toml).
    #[arg(long, value_name = "FILE.toml")]
    pub robot: Option<PathBuf>,
    /// Force the robot exerts on the workpiece at the TCP, N (default: the paper's, -420,-150,8000
    /// in the tool frame, 420,150,8000 in the seam frame).
    #[arg(long, value_name = "FX,FY,FZ", allow_hyphen_values = true, value_parser = parse_vec3)]
    pub force: Option<[f64; 3]>,
    /// Torque the robot exerts on the workpiece about the TCP, N·m (default: 0,0,-75).
    #[arg(long, value_name = "MX,MY,MZ", allow_hyphen_values = true, value_parser = parse_vec3)]
    pub torque: Option<[f64; 3]>,
    /// Frame of the force and torque components (seam: t along travel, l = n × t, n the tool
    /// axis; follows the seam while the tool keeps its orientation about its axis).
    #[arg(long, value_enum, default_value_t = FrameArg::Tool)]
    pub frame: FrameArg,
    /// Inverse-kinematics shoulder configuration.
    #[arg(long, value_enum, default_value_t = ShoulderArg::Front)]
    pub shoulder: ShoulderArg,
    /// Inverse-kinematics elbow configuration.
    #[arg(long, value_enum, default_value_t = ElbowArg::Up)]
    pub elbow: ElbowArg,
    /// Sign of A5.
    #[arg(long, value_enum, default_value_t = WristArg::Positive)]
    pub wrist: WristArg,
}

impl RobotArgs {
    pub fn load_robot(&self) -> anyhow::Result<(RobotModel, RobotInfo)> {
        Ok(plan::load_robot(self.robot.as_deref())?)
    }

    pub fn wrench(&self) -> ProcessWrench {
        let paper = match self.frame {
            FrameArg::Seam => ProcessWrench::paper_seam().wrench,
            FrameArg::Tool | FrameArg::Base => ProcessWrench::paper().wrench,
        };
        let force = self
            .force
            .unwrap_or([paper.force.x, paper.force.y, paper.force.z]);
        let torque = self
            .torque
            .unwrap_or([paper.torque.x, paper.torque.y, paper.torque.z]);
        ProcessWrench {
            wrench: Wrench::new(force, torque),
            frame: match self.frame {
                FrameArg::Tool => WrenchFrame::Tool,
                FrameArg::Base => WrenchFrame::Base,
                FrameArg::Seam => WrenchFrame::Seam,
            },
        }
    }

    pub fn configuration(&self) -> Configuration {
        Configuration {
            shoulder: match self.shoulder {
                ShoulderArg::Front => Shoulder::Front,
                ShoulderArg::Back => Shoulder::Back,
            },
            elbow: match self.elbow {
                ElbowArg::Up => Elbow::Up,
                ElbowArg::Down => Elbow::Down,
            },
            wrist: match self.wrist {
                WristArg::Positive => Wrist::Positive,
                WristArg::Negative => Wrist::Negative,
            },
        }
    }
}

/// Loads a pose CSV, or the embedded paper path for `None`.
pub fn load_poses(path: Option<&std::path::Path>) -> anyhow::Result<plan::PosePath> {
    Ok(match path {
        None => plan::PosePath::paper(),
        Some(p) => plan::PosePath::load(p)?,
    })
}

/// Refuses to write an output over an input.
pub fn check_distinct(
    output: &std::path::Path,
    inputs: &[Option<&std::path::Path>],
) -> anyhow::Result<()> {
    for i in inputs.iter().flatten() {
        if let (Ok(a), Ok(b)) = (output.canonicalize(), i.canonicalize())
            && a == b
        {
            bail!("output {} is also an input", output.display());
        }
    }
    Ok(())
}

/// The live monitor's options (docs/monitor.md), shared by `serve` and `experiment`.
#[derive(Args, Debug, Clone, Default)]
pub struct MonitorArgs {
    /// Serve the live monitor (status page, /metrics, /status; read-only) on this address;
    /// without a value 127.0.0.1:8080 (port 0 picks a free port). Loopback only unless
    /// --monitor-remote.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = "127.0.0.1:8080"
    )]
    pub monitor: Option<std::net::SocketAddr>,
    /// Allow the monitor to listen on an address other than loopback.
    #[arg(long)]
    pub monitor_remote: bool,
    /// Send one JSON datagram per cycle to this address (PlotJuggler's UDP server, JSON).
    #[arg(long, value_name = "ADDR")]
    pub telemetry_udp: Option<std::net::SocketAddr>,
}

impl MonitorArgs {
    /// Puts the options given over `base` (the settings file's `[monitor]`) and checks the
    /// result (a non-loopback address needs --monitor-remote).
    pub fn apply(&self, base: &mut rsi_server::settings::MonitorSettings) -> anyhow::Result<()> {
        if let Some(m) = self.monitor {
            base.listen = Some(m);
        }
        if self.monitor_remote {
            base.allow_remote = true;
        }
        if let Some(t) = self.telemetry_udp {
            base.telemetry_udp = Some(t);
        }
        base.check()
            .map_err(|(field, problem)| anyhow::anyhow!("{field}: {problem}"))
    }
}
