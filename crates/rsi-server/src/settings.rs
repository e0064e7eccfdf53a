//! The server's configuration file (`config/rsi-server.toml`). Every key has a safe default;
//! the file only needs what differs.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use plan::Axis;
use serde::Deserialize;

use crate::server::{ControllerFilter, RealtimeOptions, ServerOptions};
use rsi_proto::engine::{
    AxisLimit, CorrectionMode, DEFAULT_MARGIN_DEG, DEFAULT_MARGIN_MM, DEFAULT_PER_CYCLE_DEG,
    DEFAULT_PER_CYCLE_MM, DEFAULT_RAMP_IN_CYCLES, DEFAULT_RAMP_OUT_CYCLES,
    DEFAULT_RESTART_GAP_CYCLES, EngineConfig,
};
use rsi_proto::session::CoreConfig;

/// Why the configuration file is unusable.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// The file could not be read.
    #[error("{source_name}: cannot read: {error}")]
    Io {
        /// File name.
        source_name: String,
        /// The error.
        error: std::io::Error,
    },
    /// TOML syntax, an unknown key or a mistyped value (the message has line and column).
    #[error("{source_name}: {message}")]
    Syntax {
        /// File name.
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A value that parsed but is not acceptable.
    #[error("{source_name}: `{field}`: {problem}")]
    Invalid {
        /// File name.
        source_name: String,
        /// The key.
        field: String,
        /// What was expected.
        problem: String,
    },
}

/// Per-axis override of the envelope (mm or degrees).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisOverride {
    /// Largest |total correction|.
    pub total: Option<f64>,
    /// Largest change per cycle.
    pub per_cycle: Option<f64>,
}

/// `[envelope]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvelopeSettings {
    /// `absolute` or `relative`.
    pub mode: CorrectionMode,
    /// Cycles of ramp-in at session start.
    pub ramp_in_cycles: u32,
    /// Cycles of ramp-out on stop.
    pub ramp_out_cycles: u32,
    /// A forward IPOC jump of more than this many steps is a controller restart.
    pub restart_gap_cycles: u64,
    /// Added to the plan's largest correction of a length axis for its total limit, mm.
    pub margin_mm: f64,
    /// Added to the plan's largest correction of an angle axis for its total limit, degrees.
    pub margin_deg: f64,
    /// Per-cycle limit of a length axis, mm.
    pub per_cycle_mm: f64,
    /// Per-cycle limit of an angle axis, degrees.
    pub per_cycle_deg: f64,
    /// Overrides per axis: `[envelope.limits.z]`.
    pub limits: std::collections::BTreeMap<Axis, AxisOverride>,
}

impl Default for EnvelopeSettings {
    fn default() -> Self {
        Self {
            mode: CorrectionMode::Absolute,
            ramp_in_cycles: DEFAULT_RAMP_IN_CYCLES,
            ramp_out_cycles: DEFAULT_RAMP_OUT_CYCLES,
            restart_gap_cycles: DEFAULT_RESTART_GAP_CYCLES,
            margin_mm: DEFAULT_MARGIN_MM,
            margin_deg: DEFAULT_MARGIN_DEG,
            per_cycle_mm: DEFAULT_PER_CYCLE_MM,
            per_cycle_deg: DEFAULT_PER_CYCLE_DEG,
            limits: Default::default(),
        }
    }
}

/// `[realtime]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeSettings {
    /// SCHED_FIFO priority, 0 = leave the scheduler alone.
    pub fifo_priority: i32,
    /// mlockall.
    pub lock_memory: bool,
    /// CPU to pin the server thread to.
    pub cpu: Option<usize>,
}

impl Default for RealtimeSettings {
    fn default() -> Self {
        let d = RealtimeOptions::default();
        Self {
            fifo_priority: d.fifo_priority,
            lock_memory: d.lock_memory,
            cpu: d.cpu,
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeSettings {
    /// Listen address.
    pub listen: SocketAddr,
    /// `any`, or the controller's IP address.
    pub controller: String,
    /// Plan file (relative paths are relative to the config file); none = the paper's plan.
    pub plan: Option<PathBuf>,
    /// The controller's RSI_EthernetConfig.xml; none = the embedded default.
    pub ethernet_config: Option<PathBuf>,
    /// Session end after this long without a datagram, ms.
    pub session_timeout_ms: u64,
    /// Summary log interval, s.
    pub summary_interval_s: u64,
    /// `[protocol]`: which elements are read and written.
    pub protocol: CoreConfig,
    /// `[envelope]`.
    pub envelope: EnvelopeSettings,
    /// `[realtime]`.
    pub realtime: RealtimeSettings,
    /// pcapng file to record every datagram into (see the README).
    pub record: Option<PathBuf>,
    /// File the session state is kept in, so that a restarted server resumes the
    /// controller's session without a jump (docs/hardening.md); none: not kept.
    pub state_file: Option<PathBuf>,
    /// Check the plan file for changes this often, ms, off the per-cycle path; a changed
    /// plan is checked and takes effect at the next session start. None: the plan is read
    /// once at start.
    pub plan_watch_ms: Option<u64>,
}

impl Default for ServeSettings {
    fn default() -> Self {
        let d = ServerOptions::default();
        Self {
            listen: d.listen,
            controller: "any".into(),
            plan: None,
            ethernet_config: None,
            session_timeout_ms: d.session_timeout.as_millis() as u64,
            summary_interval_s: d.summary_interval.as_secs(),
            protocol: CoreConfig::default(),
            envelope: EnvelopeSettings::default(),
            realtime: RealtimeSettings::default(),
            record: None,
            state_file: None,
            plan_watch_ms: None,
        }
    }
}

impl ServeSettings {
    /// Reads a settings file; relative paths in it are resolved against its directory.
    pub fn load(path: &Path) -> Result<Self, SettingsError> {
        let source_name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| SettingsError::Io {
            source_name: source_name.clone(),
            error,
        })?;
        let mut s = Self::from_toml_str(&text, &source_name)?;
        let base = path.parent().unwrap_or(Path::new("."));
        for p in [
            &mut s.plan,
            &mut s.ethernet_config,
            &mut s.record,
            &mut s.state_file,
        ]
        .into_iter()
        .flatten()
        {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        Ok(s)
    }

    /// Parses settings TOML.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, SettingsError> {
        let s: Self = toml::from_str(text).map_err(|e| SettingsError::Syntax {
            source_name: source_name.into(),
            message: e.to_string().trim_end().to_string(),
        })?;
        s.controller_filter()
            .map_err(|problem| SettingsError::Invalid {
                source_name: source_name.into(),
                field: "controller".into(),
                problem,
            })?;
        Ok(s)
    }

    /// The controller filter.
    pub fn controller_filter(&self) -> Result<ControllerFilter, String> {
        if self.controller.eq_ignore_ascii_case("any") {
            Ok(ControllerFilter::Any)
        } else {
            self.controller
                .parse()
                .map(ControllerFilter::Only)
                .map_err(|_| format!("expected `any` or an IP address, got `{}`", self.controller))
        }
    }

    /// The server loop's options.
    pub fn server_options(&self) -> Result<ServerOptions, String> {
        Ok(ServerOptions {
            listen: self.listen,
            controller: self.controller_filter()?,
            session_timeout: Duration::from_millis(self.session_timeout_ms.max(1)),
            summary_interval: Duration::from_secs(self.summary_interval_s.max(1)),
            realtime: RealtimeOptions {
                fifo_priority: self.realtime.fifo_priority,
                lock_memory: self.realtime.lock_memory,
                cpu: self.realtime.cpu,
            },
            state_file: self.state_file.clone(),
        })
    }

    /// A plan checked for a swap while serving: the envelope from these settings, the axes
    /// against the controller's RECEIVE list (see [`rsi_proto::session::PlanSwap::prepare`]).
    pub fn plan_swap(
        &self,
        ethernet: &rsi_proto::protocol::EthernetConfig,
        plan: &plan::Plan,
    ) -> Result<rsi_proto::session::PlanSwap, String> {
        let engine = self.engine_config(plan)?;
        rsi_proto::session::PlanSwap::prepare(ethernet, &self.protocol, plan, engine)
            .map_err(|e| e.to_string())
    }

    /// The engine settings for a plan: limits derived from it, then the file's values.
    pub fn engine_config(&self, plan: &plan::Plan) -> Result<EngineConfig, String> {
        let e = &self.envelope;
        let mut cfg = EngineConfig::from_plan(plan);
        cfg.mode = e.mode;
        cfg.ramp_in_cycles = e.ramp_in_cycles;
        cfg.ramp_out_cycles = e.ramp_out_cycles;
        cfg.restart_gap_cycles = e.restart_gap_cycles;
        for (axis, a) in &plan.axes {
            let (margin, per_cycle) = if axis.is_angle() {
                (e.margin_deg, e.per_cycle_deg)
            } else {
                (e.margin_mm, e.per_cycle_mm)
            };
            cfg.limits[axis.index()] = AxisLimit {
                total: a.correction.max_abs() + margin,
                per_cycle,
            };
        }
        for (axis, o) in &e.limits {
            let l = &mut cfg.limits[axis.index()];
            if let Some(t) = o.total {
                l.total = t;
            }
            if let Some(p) = o.per_cycle {
                l.per_cycle = p;
            }
        }
        cfg.validate().map(|()| cfg)
    }
}
