//! The correction engine: from the robot's reported position to the correction sent back, one
//! controller cycle at a time, inside a safety envelope. Sans-IO: no sockets, no clocks;
//! durations are counted in controller cycles. How a telegram's IPOC relates to the session
//! (continues, duplicate, restart) is decided by [`crate::ipoc::IpocTracker`] and handed in.
//!
//! Values are Cartesian corrections in the robot **base** frame, x, y, z (mm), A, B, C
//! (degrees), as [`PerAxis`]; or, in joint space ([`CorrectionSpace::Joint`], AXISCORR), the
//! joint corrections A1..A6 (degrees), the six values in the same order (the value at
//! `Axis::ALL[i]` is joint A(i+1)): the envelope, the ramps, the `Delay` feedback and the
//! resume treat the six values alike; only where the target comes from differs
//! ([`crate::joint`]).
//!
//! The envelope, checked on every cycle whatever the input:
//! - every axis's total correction stays within `±limits[axis].total`;
//! - it changes by at most `limits[axis].per_cycle` from one answered cycle to the next;
//! - a session starts at zero and ramps in over `ramp_in_cycles`; a stop ramps out to zero over
//!   `ramp_out_cycles`;
//! - a position outside the plan's range is clamped to the plan's end (flagged); a missing or
//!   non-finite position holds the last good target (flagged);
//! - a controller restart ([`Continuity::Restart`]) is a new session, from zero (the
//!   controller's own correction restarts at zero with RSI_ON);
//! - with reply feedback (the controller's `Delay` count of late replies, absolute mode) the
//!   per-cycle limit holds against the value the controller is actually holding, also when
//!   some of our replies were lost: the engine keeps the range of values the controller may
//!   hold and answers within `per_cycle` of all of them;
//! - a session that ended (timeout) or a saved [`EngineSnapshot`] (server restart) is resumed
//!   when the next telegram continues its IPOC and its `Delay` count: the correction ramps from
//!   the value the controller holds to the plan's, instead of jumping to zero.

use plan::{Axis, PathTracker, PerAxis, PlanEvaluator, TrackerConfig};

use crate::ipoc::Continuity;
use crate::joint::{JointMapper, ProgramPoint};
use crate::online::OnlineCompensator;

/// How the controller applies the values we send (the RSI POSCORR object's mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CorrectionMode {
    /// Each value is the total offset from the pose at RSI_ON.
    #[default]
    Absolute,
    /// Each value is an increment added to the total every cycle. With HOLDON=1 a late reply
    /// makes the controller repeat the last increment: see the README.
    Relative,
}

/// What the six values of the correction are: which RSI object the controller feeds with
/// them. Found from the controller's RECEIVE list ([`crate::session::correction_space`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CorrectionSpace {
    /// POSCORR (`RKorr`): X, Y, Z (mm), A, B, C (degrees), base frame, indexed by [`Axis`].
    #[default]
    Cartesian,
    /// AXISCORR (`AK`, `AKorr`): A1..A6 (degrees); the value at `Axis::ALL[i]` is joint
    /// A(i+1).
    Joint,
}

const JOINT_ATTRIBUTES: [&str; 6] = ["A1", "A2", "A3", "A4", "A5", "A6"];
const JOINT_LABELS: [&str; 6] = ["a1", "a2", "a3", "a4", "a5", "a6"];

impl CorrectionSpace {
    /// In words, for logs: `Cartesian` or `joint`.
    pub fn name(self) -> &'static str {
        match self {
            CorrectionSpace::Cartesian => "Cartesian",
            CorrectionSpace::Joint => "joint",
        }
    }

    /// The telegram attribute of the value at `axis`'s place: `X` .. `C`, or `A1` .. `A6`.
    pub fn attribute(self, axis: Axis) -> &'static str {
        match self {
            CorrectionSpace::Cartesian => axis.attribute(),
            CorrectionSpace::Joint => JOINT_ATTRIBUTES[axis.index()],
        }
    }

    /// Its name in settings and messages: `x` .. `c`, or `a1` .. `a6`.
    pub fn label(self, axis: Axis) -> &'static str {
        match self {
            CorrectionSpace::Cartesian => ["x", "y", "z", "a", "b", "c"][axis.index()],
            CorrectionSpace::Joint => JOINT_LABELS[axis.index()],
        }
    }

    /// Its unit: `mm` or `deg`.
    pub fn unit(self, axis: Axis) -> &'static str {
        match self {
            CorrectionSpace::Cartesian => axis.unit(),
            CorrectionSpace::Joint => "deg",
        }
    }
}

/// A key of `[envelope.limits.KEY]`: a Cartesian axis (`x` .. `c`) or a joint (`a1` .. `a6`).
/// Each applies in its own space only.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum LimitKey {
    /// x, mm.
    X,
    /// y, mm.
    Y,
    /// z, mm.
    Z,
    /// A, degrees.
    A,
    /// B, degrees.
    B,
    /// C, degrees.
    C,
    /// Joint A1, degrees.
    A1,
    /// Joint A2, degrees.
    A2,
    /// Joint A3, degrees.
    A3,
    /// Joint A4, degrees.
    A4,
    /// Joint A5, degrees.
    A5,
    /// Joint A6, degrees.
    A6,
}

impl LimitKey {
    /// The space it applies in and the place of its value.
    pub fn place(self) -> (CorrectionSpace, Axis) {
        use LimitKey::*;
        let (space, i) = match self {
            X => (CorrectionSpace::Cartesian, 0),
            Y => (CorrectionSpace::Cartesian, 1),
            Z => (CorrectionSpace::Cartesian, 2),
            A => (CorrectionSpace::Cartesian, 3),
            B => (CorrectionSpace::Cartesian, 4),
            C => (CorrectionSpace::Cartesian, 5),
            A1 => (CorrectionSpace::Joint, 0),
            A2 => (CorrectionSpace::Joint, 1),
            A3 => (CorrectionSpace::Joint, 2),
            A4 => (CorrectionSpace::Joint, 3),
            A5 => (CorrectionSpace::Joint, 4),
            A6 => (CorrectionSpace::Joint, 5),
        };
        (space, Axis::ALL[i])
    }
}

/// Limits of one axis (mm or degrees).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct AxisLimit {
    /// Largest |total correction|, mm or degrees (0 = the axis is never corrected).
    pub total: f64,
    /// Largest change of the total correction from one cycle to the next, mm or degrees.
    pub per_cycle: f64,
}

/// The engine's settings. Durations are in controller cycles.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EngineConfig {
    /// Absolute or relative corrections.
    pub mode: CorrectionMode,
    /// Cartesian (RKorr) or joint (AK) corrections: what the six values and limits are.
    #[serde(default)]
    pub space: CorrectionSpace,
    /// Limits per axis (per joint in joint space).
    pub limits: PerAxis<AxisLimit>,
    /// Cycles over which a new session's correction rises from zero to the plan's.
    pub ramp_in_cycles: u32,
    /// Cycles over which a stop brings the correction back to zero.
    pub ramp_out_cycles: u32,
    /// A forward IPOC jump of more than this many learned steps is a controller restart.
    pub restart_gap_cycles: u64,
}

/// Default margin added to the plan's largest correction for the total limit, mm.
pub const DEFAULT_MARGIN_MM: f64 = 1.0;
/// Default margin added to the plan's largest correction for the total limit, degrees.
pub const DEFAULT_MARGIN_DEG: f64 = 0.1;
/// Default per-cycle limit of a length axis, mm per cycle.
pub const DEFAULT_PER_CYCLE_MM: f64 = 0.1;
/// Default per-cycle limit of an angle axis, degrees per cycle.
pub const DEFAULT_PER_CYCLE_DEG: f64 = 0.02;
/// Default ramp-in, cycles (3 s at 12 ms, 1 s at 4 ms).
pub const DEFAULT_RAMP_IN_CYCLES: u32 = 250;
/// Default ramp-out, cycles.
pub const DEFAULT_RAMP_OUT_CYCLES: u32 = 250;
/// Default restart gap, learned IPOC steps.
pub const DEFAULT_RESTART_GAP_CYCLES: u64 = 100;
/// Default margin added to the plan's largest joint correction for a joint's total limit,
/// degrees (joint space).
pub const DEFAULT_JOINT_MARGIN_DEG: f64 = 0.1;
/// Default per-cycle limit of a joint correction, degrees per cycle (joint space): the
/// Cartesian angle axes' default. 0.02° of A1 moves the TCP of a KR500 at 2.5 m reach by
/// 0.87 mm; a tighter limit keeps the wrist (A5 needs the largest joint correction of the
/// paper's plan, about 2°) from following the plan at 20 times the paper's speed.
pub const DEFAULT_JOINT_PER_CYCLE_DEG: f64 = 0.02;
/// How finely [`Envelope::joint_engine_config`] samples the plan, samples along it.
const JOINT_LIMIT_SAMPLES: u32 = 1000;

/// Per-axis override of the envelope (mm or degrees).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisOverride {
    /// Largest |total correction|.
    pub total: Option<f64>,
    /// Largest change per cycle.
    pub per_cycle: Option<f64>,
}

/// The envelope's policy, independent of a plan (the `[envelope]` table of the server's
/// settings): turned into an [`EngineConfig`] for a plan by [`Envelope::engine_config`], the
/// one place where limits are derived from a plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Envelope {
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
    /// Joint space: added to the plan's largest joint correction for a joint's total limit,
    /// degrees.
    pub joint_margin_deg: f64,
    /// Joint space: per-cycle limit of a joint correction, degrees.
    pub joint_per_cycle_deg: f64,
    /// Overrides per axis: `[envelope.limits.z]`, or per joint in joint space
    /// `[envelope.limits.a1]`.
    pub limits: std::collections::BTreeMap<LimitKey, AxisOverride>,
}

impl Default for Envelope {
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
            joint_margin_deg: DEFAULT_JOINT_MARGIN_DEG,
            joint_per_cycle_deg: DEFAULT_JOINT_PER_CYCLE_DEG,
            limits: Default::default(),
        }
    }
}

impl Envelope {
    /// The engine settings for a plan: each planned axis may reach its largest correction
    /// plus the margin, at the per-cycle rate of its unit; unplanned axes are held at zero;
    /// then the per-axis overrides. Checked with [`EngineConfig::validate`].
    pub fn engine_config(&self, plan: &plan::Plan) -> Result<EngineConfig, String> {
        let mut limits = PerAxis::splat(AxisLimit::default());
        for (&axis, a) in &plan.axes {
            let (margin, per_cycle) = if axis.is_angle() {
                (self.margin_deg, self.per_cycle_deg)
            } else {
                (self.margin_mm, self.per_cycle_mm)
            };
            limits[axis] = AxisLimit {
                total: a.correction.max_abs() + margin,
                per_cycle,
            };
        }
        self.finish(CorrectionSpace::Cartesian, limits)
    }

    /// The engine settings for a plan in joint space (AXISCORR): each joint may reach the
    /// largest joint correction the plan needs plus `joint_margin_deg`, at
    /// `joint_per_cycle_deg`; then the overrides `[envelope.limits.a1]` ... The plan's
    /// correction is mapped to joints as the engine maps it every cycle
    /// ([`crate::joint::joint_correction`]) at 1000 points along its program path, in the
    /// plan's configuration, with `robot` (the controller's kinematics). Off the per-cycle
    /// path (a few milliseconds). Fails when the program path is unreachable.
    pub fn joint_engine_config(
        &self,
        plan: &plan::Plan,
        robot: &deflection::RobotModel,
    ) -> Result<EngineConfig, String> {
        let largest = crate::joint::plan_joint_range(plan, robot, JOINT_LIMIT_SAMPLES)?;
        let limits = PerAxis::from(largest).map(|m| AxisLimit {
            total: m + self.joint_margin_deg,
            per_cycle: self.joint_per_cycle_deg,
        });
        self.finish(CorrectionSpace::Joint, limits)
    }

    /// The overrides of `space`, then the config, validated.
    fn finish(
        &self,
        space: CorrectionSpace,
        mut limits: PerAxis<AxisLimit>,
    ) -> Result<EngineConfig, String> {
        for (&key, o) in &self.limits {
            let (key_space, axis) = key.place();
            if key_space != space {
                continue;
            }
            if let Some(t) = o.total {
                limits[axis].total = t;
            }
            if let Some(p) = o.per_cycle {
                limits[axis].per_cycle = p;
            }
        }
        let cfg = EngineConfig {
            mode: self.mode,
            space,
            limits,
            ramp_in_cycles: self.ramp_in_cycles,
            ramp_out_cycles: self.ramp_out_cycles,
            restart_gap_cycles: self.restart_gap_cycles,
        };
        cfg.validate().map(|()| cfg)
    }
}

impl EngineConfig {
    /// Limits derived from a plan with the default [`Envelope`]: each planned axis may reach
    /// its largest correction plus [`DEFAULT_MARGIN_MM`] or [`DEFAULT_MARGIN_DEG`]; unplanned
    /// axes are held at zero.
    pub fn from_plan(plan: &plan::Plan) -> Self {
        let e = Envelope::default();
        e.engine_config(plan).unwrap_or_else(|_| Self {
            // A plan whose correction range is not finite: nothing is corrected.
            mode: e.mode,
            space: CorrectionSpace::Cartesian,
            limits: PerAxis::splat(AxisLimit::default()),
            ramp_in_cycles: e.ramp_in_cycles,
            ramp_out_cycles: e.ramp_out_cycles,
            restart_gap_cycles: e.restart_gap_cycles,
        })
    }

    /// Checks the settings: limits finite and non-negative.
    pub fn validate(&self) -> Result<(), String> {
        for (axis, l) in self.limits.iter() {
            let axis = self.space.label(axis);
            if !(l.total.is_finite() && l.total >= 0.0) {
                return Err(format!(
                    "limits.{axis}.total must be a finite number >= 0, got {}",
                    l.total
                ));
            }
            if !(l.per_cycle.is_finite() && l.per_cycle >= 0.0) {
                return Err(format!(
                    "limits.{axis}.per_cycle must be a finite number >= 0, got {}",
                    l.per_cycle
                ));
            }
        }
        if self.restart_gap_cycles == 0 {
            return Err("restart_gap_cycles must be at least 1".into());
        }
        Ok(())
    }
}

/// What the engine sees of one telegram.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleInput {
    /// The reported TCP position (RIst X, Y, Z by default), mm, base frame; `None` when the
    /// telegram did not carry it (or a value was not a number). For a plan by x only X is
    /// used.
    pub position: Option<[f64; 3]>,
    /// In relative mode, the total correction the controller reports as applied, if the
    /// telegram carries it (mm, degrees).
    pub applied: Option<PerAxis<f64>>,
    /// The controller's count of late or missing replies (`Delay` D), if the telegram
    /// carries it.
    pub delay: Option<u64>,
    /// The reported joint values A1..A6 (AIPos), degrees, if the telegram carries them.
    pub joints: Option<[f64; 6]>,
    /// The force/torque sensor's reading (Fx, Fy, Fz in N, Mx, My, Mz in N·m, in its own
    /// frame), if on-line compensation is on and the telegram carries it.
    pub wrench: Option<[f64; 6]>,
}

/// What happened in a cycle (several may hold at once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleFlags {
    /// This telegram started a session (first one, or after a restart).
    pub new_session: bool,
    /// The IPOC went backwards or jumped: the session was restarted.
    pub restart: bool,
    /// The same IPOC as the previous telegram: the previous answer was repeated (no other flag
    /// is set then).
    pub duplicate: bool,
    /// Still ramping in.
    pub ramping_in: bool,
    /// Ramping out after a stop request (or finished: the output is zero).
    pub stopping: bool,
    /// The position was outside the plan's range; clamped to its end.
    pub out_of_range: bool,
    /// The position was missing or not finite; the last good target was held.
    pub held: bool,
    /// The total limit cut the target on some axis.
    pub limited_total: bool,
    /// The per-cycle limit cut the change on some axis.
    pub limited_rate: bool,
    /// This session resumed an earlier one (same controller session: IPOC and Delay count
    /// continue it); the correction ramps from the value the controller holds.
    pub resumed: bool,
    /// A plan handed over with [`Engine::set_pending_plan`] took effect at this session start.
    pub plan_swapped: bool,
    /// The projection onto the program path needed its fallback search (Newton did not
    /// converge, or left a large residual).
    pub projection_fallback: bool,
    /// On-line compensation is on but the sensor reading was not used (missing, not finite,
    /// implausible or frozen): the plan alone.
    pub online_fallback: bool,
    /// Joint space: the planned pose had no inverse kinematics near the program's joints
    /// (unreachable, singular, or the solution jumped to another branch): the last good
    /// target was held.
    pub ik_failed: bool,
}

/// The answer to one telegram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// The values to write: totals in absolute mode, increments in relative mode (mm, degrees).
    pub values: PerAxis<f64>,
    /// The total correction after this cycle (equal to `values` in absolute mode).
    pub total: PerAxis<f64>,
    /// What happened.
    pub flags: CycleFlags,
    /// Where on the plan the reported position was found.
    pub path: PathPoint,
    /// On-line compensation: the filtered measured wrench at the TCP, base frame (N, N·m).
    pub measured_wrench: Option<[f64; 6]>,
}

/// Where on the plan a cycle's position was found (the projection onto the program path).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathPoint {
    /// The plan parameter, in [0, 1].
    pub u: f64,
    /// Arc length along the program path, mm.
    pub s_mm: f64,
    /// Distance of the position (minus the applied correction) from the program path, mm.
    pub residual_mm: f64,
}

/// Running counts, for the periodic summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct EngineCounters {
    /// Telegrams answered.
    pub cycles: u64,
    /// Sessions started.
    pub sessions: u64,
    /// Restarts detected (IPOC backwards or jumping).
    pub restarts: u64,
    /// Telegrams with the same IPOC as the one before.
    pub duplicates: u64,
    /// Controller cycles skipped between two telegrams (IPOC gaps, in learned steps).
    pub missed_cycles: u64,
    /// Cycles with the position outside the plan's range.
    pub out_of_range: u64,
    /// Cycles that held the last target because the position was missing or not finite.
    pub held: u64,
    /// Cycles cut by a total limit.
    pub limited_total: u64,
    /// Cycles cut by a per-cycle limit.
    pub limited_rate: u64,
    /// Sessions that resumed an earlier one (see [`CycleFlags::resumed`]).
    pub resumes: u64,
    /// Plans swapped in at a session start.
    pub plan_swaps: u64,
    /// Replies the controller reported missing (from its `Delay` count), ours or of cycles
    /// whose telegram never reached us.
    pub replies_missed: u64,
    /// Cycles where the `Delay` count did not tell whether our last reply was applied (the
    /// answer then stayed within the per-cycle limit of both possibilities).
    pub feedback_unknown: u64,
    /// Cycles whose projection onto the program path needed the fallback search.
    pub projection_fallbacks: u64,
    /// The largest projection residual seen, µm (the reported position's distance from the
    /// program path, minus the applied correction).
    pub max_residual_um: u64,
    /// Cycles with on-line compensation on whose sensor reading was not used.
    pub online_fallbacks: u64,
    /// Joint space: cycles whose planned pose had no inverse kinematics near the program's
    /// joints (the last target held).
    pub ik_failures: u64,
}

/// The correction state a session can be resumed from (with the IPOC clock, what a server
/// must remember across a restart: see [`crate::state`]). mm / degrees, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineSnapshot {
    /// The controller's `Delay` count in the last telegram answered, if it carried one.
    pub last_delay: Option<u64>,
    /// The total correction of the last reply (absolute mode: the values sent).
    pub last_sent: PerAxis<f64>,
    /// Lowest value the controller may have been holding before that reply.
    pub held_lo: PerAxis<f64>,
    /// Highest value the controller may have been holding before that reply.
    pub held_hi: PerAxis<f64>,
    /// Relative mode: the sum of the increments sent in the session.
    pub sent_sum: PerAxis<f64>,
}

impl EngineSnapshot {
    fn is_finite(&self) -> bool {
        [self.last_sent, self.held_lo, self.held_hi, self.sent_sum]
            .iter()
            .all(PerAxis::is_finite)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// No telegram yet (or the session was ended).
    Idle,
    /// Answering; `cycle` counts from 0 at session start; the ramp-in goes from `from` (zero
    /// for a new session, the held correction for a resumed one) to the plan.
    Running { cycle: u64, from: PerAxis<f64> },
    /// Ramping out from `from`, `cycle` cycles done.
    Stopping { cycle: u64, from: PerAxis<f64> },
}

const ZERO: PerAxis<f64> = PerAxis::splat(0.0);

/// How the engine projects the reported position onto the program path: the tracker's
/// defaults, except that a residual up to 10 mm is expected (the controller's own force loop
/// moves the tool along its axis by millimetres, which RSI does not see), so only a larger
/// one makes the projection search its whole window.
fn tracker_config() -> TrackerConfig {
    TrackerConfig {
        fallback_residual_mm: 10.0,
        ..TrackerConfig::default()
    }
}

/// `d` rounded to a multiple of 1/`scale` (to nearest), or towards zero when the nearest one
/// is not `allowed` (a limit); the result prints exactly at that many decimals.
fn quantize(d: f64, scale: f64, allowed: impl Fn(f64) -> bool) -> f64 {
    let nearest = (d * scale).round() / scale;
    if allowed(nearest) {
        return nearest;
    }
    let toward_zero = (d * scale).trunc() / scale;
    if allowed(toward_zero) {
        toward_zero
    } else {
        0.0
    }
}

/// The correction engine. See the module documentation for the envelope.
#[derive(Debug, Clone)]
pub struct Engine {
    config: EngineConfig,
    tracker: PathTracker,
    phase: Phase,
    stop_requested: bool,
    /// Last good target (before ramp and limits), mm/degrees.
    target: PerAxis<f64>,
    /// Total correction after the last answered cycle.
    total: PerAxis<f64>,
    /// Sum of the increments sent in relative mode this session.
    sent_sum: PerAxis<f64>,
    last_output: Option<CycleOutput>,
    counters: EngineCounters,
    /// Whether the controller keeps the last value of each axis on a missing reply (HOLDON=1).
    holds: PerAxis<bool>,
    /// Reply feedback: the range of values the controller may hold before our last reply.
    held_lo: PerAxis<f64>,
    held_hi: PerAxis<f64>,
    /// The `Delay` count of the last telegram answered (feedback on only when known).
    last_delay: Option<u64>,
    /// Whether a reply has been sent in this session (the feedback concerns it).
    replied: bool,
    /// What the next session may resume.
    resume: Option<EngineSnapshot>,
    /// The next position is projected onto the whole path (a session start: where on the path
    /// the robot is is not known yet).
    relocate: bool,
    /// The last cycle's place on the path.
    path: PathPoint,
    /// A plan to use from the next session start.
    pending: Option<(PlanEvaluator, EngineConfig)>,
    /// 10^decimals of the values on the wire (relative mode sends increments the controller
    /// adds as printed): `None` sends them unrounded.
    wire_scale: Option<f64>,
    /// On-line compensation from the measured wrench, when on.
    online: Option<OnlineCompensator>,
    /// The last cycle's filtered measured wrench.
    measured: Option<[f64; 6]>,
    /// Joint space: the mapping of the plan's correction to joints.
    joints: Option<JointMapper>,
}

fn sanitize(config: &mut EngineConfig) {
    for (_, l) in config.limits.iter_mut() {
        if !(l.total.is_finite() && l.total >= 0.0) {
            l.total = 0.0;
        }
        if !(l.per_cycle.is_finite() && l.per_cycle >= 0.0) {
            l.per_cycle = 0.0;
        }
    }
    config.restart_gap_cycles = config.restart_gap_cycles.max(1);
}

impl Engine {
    /// An engine for a plan. The config must pass [`EngineConfig::validate`]; invalid limits
    /// are treated as zero (nothing is corrected).
    pub fn new(plan: PlanEvaluator, mut config: EngineConfig) -> Self {
        sanitize(&mut config);
        Self {
            config,
            tracker: PathTracker::new(plan, tracker_config()),
            phase: Phase::Idle,
            stop_requested: false,
            target: ZERO,
            total: ZERO,
            sent_sum: ZERO,
            last_output: None,
            counters: EngineCounters::default(),
            holds: PerAxis::splat(true),
            held_lo: ZERO,
            held_hi: ZERO,
            last_delay: None,
            replied: false,
            resume: None,
            relocate: true,
            path: PathPoint::default(),
            pending: None,
            wire_scale: None,
            online: None,
            measured: None,
            joints: None,
        }
    }

    /// Gives the engine the mapping to joints it needs in joint space
    /// ([`CorrectionSpace::Joint`]): without it, a joint-space engine holds zero.
    pub fn set_joint_mapper(&mut self, mapper: JointMapper) {
        self.joints = Some(mapper);
    }

    /// The target a session starts from before its first usable telegram: the plan's
    /// correction at its start (Cartesian), zero in joint space (where the robot is is not
    /// known yet).
    fn start_target(&self) -> PerAxis<f64> {
        match self.config.space {
            CorrectionSpace::Cartesian => {
                PerAxis::from(self.tracker.evaluator().correction_at_u(0.0).values)
            }
            CorrectionSpace::Joint => ZERO,
        }
    }

    /// Turns on-line compensation on ([`crate::online`]): from the next cycle the plan's
    /// correction gets the compensation of the measured wrench's difference from the nominal.
    pub fn set_online(&mut self, online: OnlineCompensator) {
        self.online = Some(online);
    }

    /// Whether on-line compensation is on.
    pub fn online(&self) -> bool {
        self.online.is_some()
    }

    /// The decimals the values are written with (the session core's `decimals`). In
    /// relative mode each increment is rounded to them and the rounded value is what the
    /// engine adds up, as the controller adds the printed values: the rounding is carried to
    /// the next cycle instead of being lost (an increment below half the last digit would
    /// otherwise print as 0 forever).
    pub fn set_wire_decimals(&mut self, decimals: u8) {
        self.wire_scale = (decimals <= 15).then(|| 10f64.powi(i32::from(decimals)));
    }

    /// Tells the engine which axes the controller holds on a missing reply (`HOLDON=1` of the
    /// correction's RECEIVE element; the default) and which it sets to zero (`HOLDON=0`).
    pub fn set_controller_holds(&mut self, holds: PerAxis<bool>) {
        self.holds = holds;
    }

    /// A plan (and its settings) to use from the next session start: a new session or a
    /// controller restart, never a resumed session. The running session keeps its plan.
    pub fn set_pending_plan(&mut self, plan: PlanEvaluator, mut config: EngineConfig) {
        sanitize(&mut config);
        self.pending = Some((plan, config));
    }

    /// Whether a plan waits for the next session start.
    pub fn has_pending_plan(&self) -> bool {
        self.pending.is_some()
    }

    /// The correction state to resume the running session from (`None` when no session runs
    /// or it has not answered yet).
    pub fn snapshot(&self) -> Option<EngineSnapshot> {
        if matches!(self.phase, Phase::Idle) || !self.replied {
            return None;
        }
        Some(EngineSnapshot {
            last_delay: self.last_delay,
            last_sent: self.total,
            held_lo: self.held_lo,
            held_hi: self.held_hi,
            sent_sum: self.sent_sum,
        })
    }

    /// Offers a saved session to the next session start (after a server restart). It is
    /// resumed only if no session runs and that telegram continues it: an IPOC that continues
    /// its clock ([`Continuity::Start`]) and a `Delay` count that accounts for the cycles in
    /// between. Non-finite values in the snapshot make it ignored.
    pub fn offer_resume(&mut self, snapshot: EngineSnapshot) {
        if matches!(self.phase, Phase::Idle) && snapshot.is_finite() {
            self.resume = Some(snapshot);
        }
    }

    /// The settings in force.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// The counters so far.
    pub fn counters(&self) -> &EngineCounters {
        &self.counters
    }

    /// Whether a session is running (or ramping out).
    pub fn in_session(&self) -> bool {
        !matches!(self.phase, Phase::Idle)
    }

    /// The total correction after the last answered cycle (zero before any), mm / degrees.
    pub fn last_total(&self) -> PerAxis<f64> {
        self.total
    }

    /// Whether a stop was requested and the correction is back at zero: the ramp-out's
    /// cycles are done and the total is zero on every axis (a ramp-out faster than the
    /// per-cycle limit allows takes longer than `ramp_out_cycles`).
    pub fn stopped(&self) -> bool {
        match self.phase {
            Phase::Idle => self.stop_requested,
            Phase::Stopping { cycle, .. } => {
                cycle >= u64::from(self.config.ramp_out_cycles) && self.total.all(|v| *v == 0.0)
            }
            Phase::Running { .. } => false,
        }
    }

    /// Asks for a ramp-out: from the next cycle the correction goes to zero over
    /// `ramp_out_cycles` cycles and stays there.
    pub fn request_stop(&mut self) {
        self.stop_requested = true;
        if let Phase::Running { .. } = self.phase {
            self.phase = Phase::Stopping {
                cycle: 0,
                from: self.total,
            };
        }
    }

    /// Ends the session without a ramp (the controller has gone away). The session is
    /// remembered: if the next session continues it (see [`Engine::offer_resume`]) it resumes
    /// from the value the controller holds.
    pub fn end_session(&mut self) {
        self.resume = self.snapshot();
        self.phase = Phase::Idle;
    }

    fn start_session(&mut self, restart: bool, flags: &mut CycleFlags) {
        flags.new_session = true;
        flags.restart = restart;
        self.counters.sessions += 1;
        if restart {
            self.counters.restarts += 1;
        }
        if let Some((plan, config)) = self.pending.take() {
            self.tracker = PathTracker::new(plan, tracker_config());
            self.config = config;
            flags.plan_swapped = true;
            self.counters.plan_swaps += 1;
        }
        self.resume = None;
        self.total = ZERO;
        self.sent_sum = ZERO;
        self.held_lo = ZERO;
        self.held_hi = ZERO;
        self.last_delay = None;
        self.replied = false;
        self.target = self.start_target();
        self.relocate = true;
        if let Some(online) = &mut self.online {
            online.reset();
        }
        self.phase = if self.stop_requested {
            Phase::Stopping {
                cycle: u64::from(self.config.ramp_out_cycles),
                from: ZERO,
            }
        } else {
            Phase::Running {
                cycle: 0,
                from: ZERO,
            }
        };
    }

    /// Whether a telegram `steps` learned IPOC steps after the saved session's last one, with
    /// `Delay` count `delay`, continues it: its `Delay` count grew by the cycles in between
    /// (or one more, if our last reply was missed too). Without a `Delay` count nothing is
    /// resumed: a controller that switched RSI off and on again would look the same.
    ///
    /// `steps` 0 is a repeat of the saved session's last telegram (the controller resends it
    /// when our reply was missed): its count grew by one, or not at all if it resends anyway.
    fn continues(snap: &EngineSnapshot, steps: u64, delay: Option<u64>) -> bool {
        let (Some(d), Some(d0)) = (delay, snap.last_delay) else {
            return false;
        };
        let missed = steps.saturating_sub(1);
        matches!(d.checked_sub(d0), Some(dd) if dd == missed || dd == missed + 1)
    }

    fn resume_session(&mut self, snap: EngineSnapshot, flags: &mut CycleFlags) {
        flags.new_session = true;
        flags.resumed = true;
        self.counters.sessions += 1;
        self.counters.resumes += 1;
        self.resume = None;
        self.total = snap.last_sent;
        self.sent_sum = snap.sent_sum;
        self.held_lo = snap.held_lo;
        self.held_hi = snap.held_hi;
        self.last_delay = snap.last_delay;
        self.replied = true;
        self.target = self.start_target();
        self.relocate = true;
        if let Some(online) = &mut self.online {
            online.reset();
        }
        // HOLDON=0 axes were reset to zero by the controller while we were away.
        let from = snap
            .last_sent
            .zip_map(self.holds, |v, hold| if hold { v } else { 0.0 });
        self.phase = if self.stop_requested {
            Phase::Stopping { cycle: 0, from }
        } else {
            Phase::Running { cycle: 0, from }
        };
    }

    /// From the `Delay` count, the range of values the controller holds now (before our
    /// answer to this telegram). `missed`: cycles between the last telegram and this one.
    fn resolve_feedback(&mut self, delay: Option<u64>, missed: u64) {
        let feedback = self.config.mode == CorrectionMode::Absolute && self.replied;
        match (feedback, delay, self.last_delay) {
            (true, Some(d), Some(d0)) => {
                enum Fate {
                    Applied,
                    Missed,
                    Unknown,
                }
                let fate = match d.checked_sub(d0) {
                    Some(dd) if dd == missed => Fate::Applied,
                    Some(dd) if dd == missed + 1 => Fate::Missed,
                    _ => Fate::Unknown,
                };
                let missed_here = match fate {
                    Fate::Applied => missed,
                    Fate::Missed => missed + 1,
                    Fate::Unknown => missed,
                };
                self.counters.replies_missed += missed_here;
                if matches!(fate, Fate::Unknown) {
                    self.counters.feedback_unknown += 1;
                }
                for axis in Axis::ALL {
                    let sent = self.total[axis];
                    let hold = self.holds[axis];
                    let (lo, hi) = if !hold && (missed > 0 || matches!(fate, Fate::Missed)) {
                        // HOLDON=0: a missing reply sets the value to zero.
                        (0.0, 0.0)
                    } else {
                        match fate {
                            Fate::Applied => (sent, sent),
                            Fate::Missed => (self.held_lo[axis], self.held_hi[axis]),
                            Fate::Unknown => {
                                let (mut lo, mut hi) =
                                    (self.held_lo[axis].min(sent), self.held_hi[axis].max(sent));
                                if !hold {
                                    lo = lo.min(0.0);
                                    hi = hi.max(0.0);
                                }
                                (lo, hi)
                            }
                        }
                    };
                    self.held_lo[axis] = lo;
                    self.held_hi[axis] = hi;
                }
            }
            _ => {
                // No feedback: the controller is taken to hold our last answer.
                self.held_lo = self.total;
                self.held_hi = self.total;
            }
        }
        self.last_delay = delay;
    }

    /// The total the controller applies now, as far as the engine knows: our last answer
    /// (absolute), or the reported or summed increments (relative).
    fn applied_total(&self, input: &CycleInput) -> PerAxis<f64> {
        match self.config.mode {
            CorrectionMode::Absolute => self.total,
            CorrectionMode::Relative => input
                .applied
                .filter(PerAxis::is_finite)
                .unwrap_or(self.sent_sum),
        }
    }

    /// Projects the program's position onto the program path (the whole path at a session
    /// start) and notes where it was found.
    fn locate(&mut self, program: [f64; 3], flags: &mut CycleFlags) -> plan::Tracked {
        let t = if std::mem::take(&mut self.relocate) {
            if let Some(j) = &mut self.joints {
                j.reset();
            }
            self.tracker.relocate(program)
        } else {
            self.tracker.track(program)
        };
        if !t.in_range() {
            flags.out_of_range = true;
            self.counters.out_of_range += 1;
        }
        if t.flags.fallback {
            flags.projection_fallback = true;
            self.counters.projection_fallbacks += 1;
        }
        self.path = PathPoint {
            u: t.u,
            s_mm: t.s_mm,
            residual_mm: t.residual_mm,
        };
        let um = (t.residual_mm * 1000.0).min(1e15) as u64;
        self.counters.max_residual_um = self.counters.max_residual_um.max(um);
        t
    }

    /// On-line compensation's part of the target (zero when off), in the engine's space.
    fn online_part(
        &mut self,
        input: &CycleInput,
        s_mm: f64,
        flags: &mut CycleFlags,
    ) -> PerAxis<f64> {
        let Some(online) = &mut self.online else {
            return ZERO;
        };
        let travel = self.tracker.evaluator().program().tangent_at_s(s_mm);
        let step = online.step_in(self.config.space, input.joints, input.wrench, &travel);
        self.measured = step.measured;
        if step.fault.is_some() {
            flags.online_fallback = true;
            self.counters.online_fallbacks += 1;
        }
        step.residual
    }

    /// Takes `values` as the target when usable, else holds the last one.
    fn set_target(&mut self, values: Option<PerAxis<f64>>, flags: &mut CycleFlags) {
        match values {
            Some(v) if v.is_finite() => self.target = v,
            _ => {
                flags.held = true;
                self.counters.held += 1;
            }
        }
    }

    /// The plan's target where the robot is (Cartesian): the reported position minus the
    /// correction the controller applies (our last answer), projected onto the program path.
    fn cartesian_target(&mut self, input: &CycleInput, flags: &mut CycleFlags) {
        let values = match input.position {
            Some(p) if p.iter().all(|v| v.is_finite()) => {
                let applied = self.applied_total(input);
                let program = [
                    p[0] - applied[Axis::X],
                    p[1] - applied[Axis::Y],
                    p[2] - applied[Axis::Z],
                ];
                let t = self.locate(program, flags);
                let online = self.online_part(input, t.s_mm, flags);
                let values = PerAxis::from(t.correction).zip_map(online, |v, r| v + r);
                (!t.flags.held).then_some(values)
            }
            _ => None,
        };
        self.set_target(values, flags);
    }

    /// The plan's target where the robot is (joint space): the program's joints are the
    /// reported ones minus the joint correction the controller applies; their pose is
    /// projected onto the program path, and the plan's Cartesian correction there is mapped
    /// to joints exactly ([`JointMapper::correction`]), plus the on-line part in joints.
    fn joint_target(&mut self, input: &CycleInput, flags: &mut CycleFlags) {
        let applied = self.applied_total(input).into_array();
        let point: Option<ProgramPoint> = match (&self.joints, input.joints) {
            (Some(j), Some(q)) => j.program(&q, &applied),
            _ => None,
        };
        let Some(point) = point else {
            self.set_target(None, flags);
            return;
        };
        let t = self.locate(point.position_mm(), flags);
        if t.flags.held {
            self.set_target(None, flags);
            return;
        }
        let Some(mapper) = &mut self.joints else {
            self.set_target(None, flags);
            return;
        };
        let values = match mapper.correction(&point, &t.correction) {
            Ok(ak) => {
                let online = self.online_part(input, t.s_mm, flags);
                Some(PerAxis::from(ak).zip_map(online, |v, r| v + r))
            }
            Err(_) => {
                flags.ik_failed = true;
                self.counters.ik_failures += 1;
                None
            }
        };
        self.set_target(values, flags);
    }

    /// One cycle: the answer to a telegram whose IPOC the tracker judged `continuity`. Never
    /// fails, never returns a value outside the envelope or a non-finite one. In absolute mode
    /// the telegram's `Delay` count tells whether our last reply was applied; the answer then
    /// stays within the per-cycle limit of every value the controller may hold, so that the
    /// limit holds on the robot also when replies are lost.
    pub fn step(&mut self, input: &CycleInput, continuity: Continuity) -> CycleOutput {
        let mut flags = CycleFlags::default();
        let mut missed = 0u64;
        let delay = input.delay;
        match continuity {
            Continuity::Duplicate if self.in_session() && self.last_output.is_some() => {
                self.counters.duplicates += 1;
                let mut last = self.last_output.expect("checked above");
                // Only the repetition is news: the events of the repeated cycle were reported
                // with it.
                last.flags = CycleFlags {
                    duplicate: true,
                    ..CycleFlags::default()
                };
                return last;
            }
            Continuity::Continues { missed: m } if self.in_session() => {
                missed = m;
                self.counters.missed_cycles += m;
            }
            Continuity::Restart if self.in_session() => self.start_session(true, &mut flags),
            Continuity::Start { continues_ended } => match (self.resume.take(), continues_ended) {
                (Some(snap), Some(steps)) if Self::continues(&snap, steps, delay) => {
                    self.resume_session(snap, &mut flags);
                    missed = steps.saturating_sub(1);
                    self.counters.missed_cycles += missed;
                }
                _ => self.start_session(false, &mut flags),
            },
            // The tracker and the engine disagree on whether a session runs (cannot happen
            // through the session core): start afresh, from zero.
            _ => self.start_session(false, &mut flags),
        }

        match self.config.space {
            CorrectionSpace::Cartesian => self.cartesian_target(input, &mut flags),
            CorrectionSpace::Joint => self.joint_target(input, &mut flags),
        }

        // Ramp factor and the desired total.
        let mut desired = ZERO;
        match &mut self.phase {
            Phase::Running { cycle, from } => {
                let ramp = u64::from(self.config.ramp_in_cycles);
                let k = if ramp == 0 {
                    1.0
                } else {
                    ((*cycle + 1) as f64 / ramp as f64).min(1.0)
                };
                flags.ramping_in = *cycle + 1 < ramp;
                desired = from.zip_map(self.target, |f, t| f + k * (t - f));
                *cycle += 1;
            }
            Phase::Stopping { cycle, from } => {
                flags.stopping = true;
                let ramp = u64::from(self.config.ramp_out_cycles);
                *cycle += 1;
                let k = if ramp == 0 {
                    0.0
                } else {
                    1.0 - (*cycle as f64 / ramp as f64).min(1.0)
                };
                desired = from.map(|f| k * f);
            }
            Phase::Idle => {}
        }

        // What the controller holds now: our last answer, or a range when the feedback says
        // it may not have been applied.
        if flags.new_session && !flags.resumed {
            self.held_lo = ZERO;
            self.held_hi = ZERO;
            self.last_delay = delay;
        } else {
            self.resolve_feedback(delay, missed);
        }

        // The envelope: rate (within `per_cycle` of every value the controller may hold),
        // then total (clamping the total moves towards those values, which are within the
        // limit, so the rate bound still holds).
        let mut total = ZERO;
        for axis in Axis::ALL {
            let lim = self.config.limits[axis];
            let d = if desired[axis].is_finite() {
                desired[axis]
            } else {
                self.total[axis]
            };
            let mut lo = self.held_hi[axis] - lim.per_cycle;
            let mut hi = self.held_lo[axis] + lim.per_cycle;
            if lo > hi {
                // Only with HOLDON=0 and an unknown fate: no value is within the limit of all.
                let mid = 0.5 * (lo + hi);
                lo = mid;
                hi = mid;
            }
            let mut v = d;
            if v < lo {
                v = lo;
                flags.limited_rate = true;
            } else if v > hi {
                v = hi;
                flags.limited_rate = true;
            }
            if v > lim.total {
                v = lim.total;
                flags.limited_total = true;
            } else if v < -lim.total {
                v = -lim.total;
                flags.limited_total = true;
            }
            total[axis] = v;
        }
        if flags.limited_rate {
            self.counters.limited_rate += 1;
        }
        if flags.limited_total {
            self.counters.limited_total += 1;
        }

        let values = match self.config.mode {
            CorrectionMode::Absolute => total,
            CorrectionMode::Relative => {
                let applied = self.applied_total(input);
                let mut inc = ZERO;
                for axis in Axis::ALL {
                    let lim = self.config.limits[axis];
                    // The increment that brings the applied total to ours, itself limited.
                    let mut d = (total[axis] - applied[axis]).clamp(-lim.per_cycle, lim.per_cycle);
                    // Never push the applied total past the total limit.
                    d = (applied[axis] + d).clamp(-lim.total, lim.total) - applied[axis];
                    if !d.is_finite() {
                        d = 0.0;
                    }
                    if let Some(scale) = self.wire_scale {
                        d = quantize(d, scale, |q| {
                            q.abs() <= lim.per_cycle && (applied[axis] + q).abs() <= lim.total
                        });
                    }
                    inc[axis] = d;
                    self.sent_sum[axis] += d;
                }
                inc
            }
        };
        self.total = total;
        self.replied = true;
        self.counters.cycles += 1;
        let out = CycleOutput {
            values,
            total,
            flags,
            path: self.path,
            measured_wrench: self.measured,
        };
        self.last_output = Some(out);
        out
    }
}
