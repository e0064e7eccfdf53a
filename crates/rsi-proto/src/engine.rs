//! The correction engine: from the robot's reported position to the correction sent back, one
//! controller cycle at a time, inside a safety envelope. Sans-IO: no sockets, no clocks; the
//! controller's IPOC is the only time base (durations are counted in controller cycles).
//!
//! Values are Cartesian corrections in the robot **base** frame, indexed x, y, z (mm), A, B, C
//! (degrees), as [`plan::Axis::index`].
//!
//! The envelope, checked on every cycle whatever the input:
//! - every axis's total correction stays within `±limits[axis].total`;
//! - it changes by at most `limits[axis].per_cycle` from one answered cycle to the next;
//! - a session starts at zero and ramps in over `ramp_in_cycles`; a stop ramps out to zero over
//!   `ramp_out_cycles`;
//! - a position outside the plan's range is clamped to the plan's end (flagged); a missing or
//!   non-finite position holds the last good target (flagged);
//! - an IPOC that goes backwards or jumps forward by more than `restart_gap_cycles` steps is a
//!   controller restart: a new session, from zero (the controller's own correction restarts at
//!   zero with RSI_ON). [`crate::session::RsiCore`] asks for a second telegram to confirm it and
//!   does not answer an IPOC a little older than the session's (a reordered datagram): see
//!   [`Engine::check_ipoc`];
//! - with reply feedback ([`Engine::step_with_delay`]: the controller's `Delay` count of late
//!   replies, absolute mode) the per-cycle limit holds against the value the controller is
//!   actually holding, also when some of our replies were lost: the engine keeps the range of
//!   values the controller may hold and answers within `per_cycle` of all of them;
//! - a session that ended (timeout) or a saved [`SessionSnapshot`] (server restart) is resumed
//!   when the next telegram continues its IPOC and its `Delay` count: the correction ramps from
//!   the value the controller holds to the plan's, instead of jumping to zero.

use plan::PlanEvaluator;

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

/// Limits of one axis (mm or degrees).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Limits per axis, indexed x, y, z, A, B, C.
    pub limits: [AxisLimit; 6],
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

impl EngineConfig {
    /// Limits derived from a plan: each planned axis may reach its largest correction plus
    /// [`DEFAULT_MARGIN_MM`] or [`DEFAULT_MARGIN_DEG`]; unplanned axes are held at zero.
    pub fn from_plan(plan: &plan::Plan) -> Self {
        let mut limits = [AxisLimit {
            total: 0.0,
            per_cycle: 0.0,
        }; 6];
        for (axis, a) in &plan.axes {
            let (margin, per_cycle) = if axis.is_angle() {
                (DEFAULT_MARGIN_DEG, DEFAULT_PER_CYCLE_DEG)
            } else {
                (DEFAULT_MARGIN_MM, DEFAULT_PER_CYCLE_MM)
            };
            limits[axis.index()] = AxisLimit {
                total: a.correction.max_abs() + margin,
                per_cycle,
            };
        }
        Self {
            mode: CorrectionMode::Absolute,
            limits,
            ramp_in_cycles: DEFAULT_RAMP_IN_CYCLES,
            ramp_out_cycles: DEFAULT_RAMP_OUT_CYCLES,
            restart_gap_cycles: DEFAULT_RESTART_GAP_CYCLES,
        }
    }

    /// Checks the settings: limits finite and non-negative.
    pub fn validate(&self) -> Result<(), String> {
        for (i, l) in self.limits.iter().enumerate() {
            let axis = plan::Axis::ALL[i];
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
    /// The telegram's IPOC.
    pub ipoc: u64,
    /// The reported position on the plan's parameter axis (RIst.X by default), mm, base frame;
    /// `None` when the telegram did not carry it.
    pub position: Option<f64>,
    /// In relative mode, the total correction the controller reports as applied, if the
    /// telegram carries it (mm, degrees).
    pub applied: Option<[f64; 6]>,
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
}

/// The answer to one telegram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// The values to write: totals in absolute mode, increments in relative mode (mm, degrees).
    pub values: [f64; 6],
    /// The total correction after this cycle (equal to `values` in absolute mode).
    pub total: [f64; 6],
    /// What happened.
    pub flags: CycleFlags,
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
}

/// How a telegram's IPOC relates to the running session (see [`Engine::check_ipoc`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpocCheck {
    /// No session is running: the telegram starts (or resumes) one.
    NoSession,
    /// The same IPOC as the last telegram.
    Duplicate,
    /// Ahead of the last telegram by at most `restart_gap_cycles` steps.
    Continues,
    /// Behind the last telegram by at most `restart_gap_cycles` steps: a reordered or late
    /// datagram of this session.
    Stale,
    /// Further behind or ahead: a controller restart, or a stray datagram.
    Discontinuity,
}

/// The state a session can be resumed from: what the server must remember across a restart
/// (see `ServerOptions::state_file`). Totals in mm / degrees, base frame, x, y, z, A, B, C.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionSnapshot {
    /// IPOC of the last telegram answered.
    pub last_ipoc: u64,
    /// The learned IPOC step (0: not learned yet).
    pub ipoc_step: u64,
    /// The controller's `Delay` count in that telegram, if it carried one.
    pub last_delay: Option<u64>,
    /// The total correction of the last reply (absolute mode: the values sent).
    pub last_sent: [f64; 6],
    /// Lowest value the controller may have been holding before that reply.
    pub held_lo: [f64; 6],
    /// Highest value the controller may have been holding before that reply.
    pub held_hi: [f64; 6],
    /// Relative mode: the sum of the increments sent in the session.
    pub sent_sum: [f64; 6],
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// No telegram yet (or the session was ended).
    Idle,
    /// Answering; `cycle` counts from 0 at session start; the ramp-in goes from `from` (zero
    /// for a new session, the held correction for a resumed one) to the plan.
    Running { cycle: u64, from: [f64; 6] },
    /// Ramping out from `from`, `cycle` cycles done.
    Stopping { cycle: u64, from: [f64; 6] },
}

/// The correction engine. See the module documentation for the envelope.
#[derive(Debug, Clone)]
pub struct Engine {
    config: EngineConfig,
    plan: PlanEvaluator,
    phase: Phase,
    stop_requested: bool,
    last_ipoc: u64,
    ipoc_step: Option<u64>,
    /// Last good target (before ramp and limits), mm/degrees.
    target: [f64; 6],
    /// Total correction after the last answered cycle.
    total: [f64; 6],
    /// Sum of the increments sent in relative mode this session.
    sent_sum: [f64; 6],
    last_output: Option<CycleOutput>,
    counters: EngineCounters,
    /// Whether the controller keeps the last value of each axis on a missing reply (HOLDON=1).
    holds: [bool; 6],
    /// Reply feedback: the range of values the controller may hold before our last reply.
    held_lo: [f64; 6],
    held_hi: [f64; 6],
    /// The `Delay` count of the last telegram answered (feedback on only when known).
    last_delay: Option<u64>,
    /// Whether a reply has been sent in this session (the feedback concerns it).
    replied: bool,
    /// What the next telegram may resume.
    resume: Option<SessionSnapshot>,
    /// A plan to use from the next session start.
    pending: Option<(PlanEvaluator, EngineConfig)>,
}

fn sanitize(config: &mut EngineConfig) {
    for l in &mut config.limits {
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
            plan,
            phase: Phase::Idle,
            stop_requested: false,
            last_ipoc: 0,
            ipoc_step: None,
            target: [0.0; 6],
            total: [0.0; 6],
            sent_sum: [0.0; 6],
            last_output: None,
            counters: EngineCounters::default(),
            holds: [true; 6],
            held_lo: [0.0; 6],
            held_hi: [0.0; 6],
            last_delay: None,
            replied: false,
            resume: None,
            pending: None,
        }
    }

    /// Tells the engine which axes the controller holds on a missing reply (`HOLDON=1` of the
    /// correction's RECEIVE element; the default) and which it sets to zero (`HOLDON=0`).
    pub fn set_controller_holds(&mut self, holds: [bool; 6]) {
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

    /// The state to resume the running session from (`None` when no session runs or it has
    /// not answered yet).
    pub fn snapshot(&self) -> Option<SessionSnapshot> {
        if matches!(self.phase, Phase::Idle) || !self.replied {
            return None;
        }
        Some(SessionSnapshot {
            last_ipoc: self.last_ipoc,
            ipoc_step: self.ipoc_step.unwrap_or(0),
            last_delay: self.last_delay,
            last_sent: self.total,
            held_lo: self.held_lo,
            held_hi: self.held_hi,
            sent_sum: self.sent_sum,
        })
    }

    /// Offers a saved session to the next telegram (after a server restart). It is resumed
    /// only if no session runs and that telegram continues it: an IPOC ahead by at most
    /// `restart_gap_cycles` steps and a `Delay` count that accounts for the cycles in between.
    /// Non-finite values in the snapshot make it ignored.
    pub fn offer_resume(&mut self, snapshot: SessionSnapshot) {
        let finite = [
            snapshot.last_sent,
            snapshot.held_lo,
            snapshot.held_hi,
            snapshot.sent_sum,
        ]
        .iter()
        .all(|a| a.iter().all(|v| v.is_finite()));
        if matches!(self.phase, Phase::Idle) && finite {
            self.resume = Some(snapshot);
        }
    }

    /// How `ipoc` relates to the running session; the engine's state is not changed.
    pub fn check_ipoc(&self, ipoc: u64) -> IpocCheck {
        if matches!(self.phase, Phase::Idle) {
            return IpocCheck::NoSession;
        }
        if ipoc == self.last_ipoc {
            return IpocCheck::Duplicate;
        }
        let Some(step) = self.ipoc_step else {
            // One telegram seen: forward is the normal case, backwards cannot be judged.
            return if ipoc > self.last_ipoc {
                IpocCheck::Continues
            } else {
                IpocCheck::Discontinuity
            };
        };
        let window = self.config.restart_gap_cycles.saturating_mul(step.max(1));
        if ipoc > self.last_ipoc {
            if ipoc - self.last_ipoc <= window {
                IpocCheck::Continues
            } else {
                IpocCheck::Discontinuity
            }
        } else if self.last_ipoc - ipoc <= window {
            IpocCheck::Stale
        } else {
            IpocCheck::Discontinuity
        }
    }

    /// The largest IPOC distance still within a session (`restart_gap_cycles` learned steps),
    /// `None` before the step is learned.
    pub fn ipoc_window(&self) -> Option<u64> {
        self.ipoc_step
            .map(|s| self.config.restart_gap_cycles.saturating_mul(s.max(1)))
    }

    /// The settings in force.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// The counters so far.
    pub fn counters(&self) -> &EngineCounters {
        &self.counters
    }

    /// The IPOC step learned in this session, if two telegrams have been seen.
    pub fn ipoc_step(&self) -> Option<u64> {
        self.ipoc_step
    }

    /// Whether a session is running (or ramping out).
    pub fn in_session(&self) -> bool {
        !matches!(self.phase, Phase::Idle)
    }

    /// Whether a stop was requested and the correction is back at zero.
    pub fn stopped(&self) -> bool {
        match self.phase {
            Phase::Idle => self.stop_requested,
            Phase::Stopping { cycle, .. } => cycle >= u64::from(self.config.ramp_out_cycles),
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

    /// Ends the session without a ramp (the controller has gone away): the next telegram starts
    /// a new session from zero.
    /// The session is remembered: if the next telegram continues it (see
    /// [`Engine::offer_resume`]) it resumes from the value the controller holds.
    pub fn end_session(&mut self) {
        self.resume = self.snapshot();
        self.phase = Phase::Idle;
        self.ipoc_step = None;
    }

    fn start_session(&mut self, ipoc: u64, restart: bool, flags: &mut CycleFlags) {
        flags.new_session = true;
        flags.restart = restart;
        self.counters.sessions += 1;
        if restart {
            self.counters.restarts += 1;
        }
        if let Some((plan, config)) = self.pending.take() {
            self.plan = plan;
            self.config = config;
            flags.plan_swapped = true;
            self.counters.plan_swaps += 1;
        }
        self.resume = None;
        self.ipoc_step = None;
        self.last_ipoc = ipoc;
        self.total = [0.0; 6];
        self.sent_sum = [0.0; 6];
        self.held_lo = [0.0; 6];
        self.held_hi = [0.0; 6];
        self.last_delay = None;
        self.replied = false;
        self.target = self.plan.correction_at_u(0.0).values;
        self.phase = if self.stop_requested {
            Phase::Stopping {
                cycle: u64::from(self.config.ramp_out_cycles),
                from: [0.0; 6],
            }
        } else {
            Phase::Running {
                cycle: 0,
                from: [0.0; 6],
            }
        };
    }

    /// Whether telegram (`ipoc`, `delay`) continues a saved session: IPOC ahead by at most
    /// the restart gap, and a `Delay` count grown by the cycles in between (or one more, if
    /// our last reply was missed too). Without a `Delay` count nothing is resumed: a
    /// controller that switched RSI off and on again would look the same.
    fn continues(&self, snap: &SessionSnapshot, ipoc: u64, delay: Option<u64>) -> bool {
        if snap.ipoc_step == 0 || ipoc <= snap.last_ipoc {
            return false;
        }
        let steps = (ipoc - snap.last_ipoc) / snap.ipoc_step;
        if steps == 0 || steps > self.config.restart_gap_cycles {
            return false;
        }
        let (Some(d), Some(d0)) = (delay, snap.last_delay) else {
            return false;
        };
        let missed = steps - 1;
        matches!(d.checked_sub(d0), Some(dd) if dd == missed || dd == missed + 1)
    }

    fn resume_session(&mut self, snap: SessionSnapshot, flags: &mut CycleFlags) {
        flags.new_session = true;
        flags.resumed = true;
        self.counters.sessions += 1;
        self.counters.resumes += 1;
        self.resume = None;
        self.ipoc_step = Some(snap.ipoc_step);
        self.last_ipoc = snap.last_ipoc;
        self.total = snap.last_sent;
        self.sent_sum = snap.sent_sum;
        self.held_lo = snap.held_lo;
        self.held_hi = snap.held_hi;
        self.last_delay = snap.last_delay;
        self.replied = true;
        self.target = self.plan.correction_at_u(0.0).values;
        let mut from = snap.last_sent;
        for (f, hold) in from.iter_mut().zip(self.holds) {
            if !hold {
                *f = 0.0;
            }
        }
        self.phase = if self.stop_requested {
            Phase::Stopping { cycle: 0, from }
        } else {
            Phase::Running { cycle: 0, from }
        };
    }

    /// From the `Delay` count, the range of values the controller holds now (before our
    /// answer to this telegram). `missed`: cycles between the last telegram and this one.
    #[allow(clippy::needless_range_loop)]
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
                for i in 0..6 {
                    let sent = self.total[i];
                    let (lo, hi) = if !self.holds[i] && (missed > 0 || matches!(fate, Fate::Missed))
                    {
                        // HOLDON=0: a missing reply sets the value to zero.
                        (0.0, 0.0)
                    } else {
                        match fate {
                            Fate::Applied => (sent, sent),
                            Fate::Missed => (self.held_lo[i], self.held_hi[i]),
                            Fate::Unknown => {
                                let (mut lo, mut hi) =
                                    (self.held_lo[i].min(sent), self.held_hi[i].max(sent));
                                if !self.holds[i] {
                                    lo = lo.min(0.0);
                                    hi = hi.max(0.0);
                                }
                                (lo, hi)
                            }
                        }
                    };
                    self.held_lo[i] = lo;
                    self.held_hi[i] = hi;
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

    /// One cycle: the answer to a telegram. Never fails, never returns a value outside the
    /// envelope or a non-finite one. Without reply feedback: see [`Engine::step_with_delay`].
    pub fn step(&mut self, input: &CycleInput) -> CycleOutput {
        self.step_with_delay(input, None)
    }

    /// One cycle, with the controller's count of late or missing replies (`Delay` D) from the
    /// telegram. In absolute mode the count tells whether our last reply was applied; the
    /// answer then stays within the per-cycle limit of every value the controller may hold,
    /// so that the limit holds on the robot also when replies are lost.
    #[allow(clippy::needless_range_loop)] // six axes indexed alike in several arrays
    pub fn step_with_delay(&mut self, input: &CycleInput, delay: Option<u64>) -> CycleOutput {
        let mut flags = CycleFlags::default();
        let mut missed = 0u64;
        match self.phase {
            Phase::Idle => match self.resume.take() {
                Some(snap) if self.continues(&snap, input.ipoc, delay) => {
                    self.resume_session(snap, &mut flags);
                    let step = snap.ipoc_step.max(1);
                    let steps = (input.ipoc - snap.last_ipoc) / step;
                    missed = steps.saturating_sub(1);
                    self.counters.missed_cycles += missed;
                    self.last_ipoc = input.ipoc;
                }
                _ => self.start_session(input.ipoc, false, &mut flags),
            },
            _ => {
                if input.ipoc == self.last_ipoc
                    && let Some(mut last) = self.last_output
                {
                    self.counters.duplicates += 1;
                    // Only the repetition is news: the events of the repeated cycle were
                    // reported with it.
                    last.flags = CycleFlags {
                        duplicate: true,
                        ..CycleFlags::default()
                    };
                    return last;
                }
                if input.ipoc < self.last_ipoc {
                    self.start_session(input.ipoc, true, &mut flags);
                } else {
                    let delta = input.ipoc - self.last_ipoc;
                    match self.ipoc_step {
                        // The session's first step is the controller's (1 in simulators, 4 or
                        // 12 on hardware), unless a telegram was lost in between: a smaller
                        // step seen later replaces it.
                        None => self.ipoc_step = Some(delta),
                        Some(step) => {
                            let step = if delta < step {
                                self.ipoc_step = Some(delta);
                                delta
                            } else {
                                step
                            };
                            let steps = delta / step.max(1);
                            if steps > self.config.restart_gap_cycles {
                                self.start_session(input.ipoc, true, &mut flags);
                            } else if steps > 1 {
                                missed = steps - 1;
                                self.counters.missed_cycles += missed;
                            }
                        }
                    }
                    self.last_ipoc = input.ipoc;
                }
            }
        }

        // The plan's target at the reported position.
        match input.position {
            Some(x) if x.is_finite() => {
                let c = self.plan.correction_at_x(x);
                if !c.in_range {
                    flags.out_of_range = true;
                    self.counters.out_of_range += 1;
                }
                if c.values.iter().all(|v| v.is_finite()) {
                    self.target = c.values;
                } else {
                    flags.held = true;
                    self.counters.held += 1;
                }
            }
            _ => {
                flags.held = true;
                self.counters.held += 1;
            }
        }

        // Ramp factor and the desired total.
        let mut desired = [0.0; 6];
        match &mut self.phase {
            Phase::Running { cycle, from } => {
                let ramp = u64::from(self.config.ramp_in_cycles);
                let k = if ramp == 0 {
                    1.0
                } else {
                    ((*cycle + 1) as f64 / ramp as f64).min(1.0)
                };
                flags.ramping_in = *cycle + 1 < ramp;
                for i in 0..6 {
                    desired[i] = from[i] + k * (self.target[i] - from[i]);
                }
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
                for i in 0..6 {
                    desired[i] = k * from[i];
                }
            }
            Phase::Idle => {}
        }

        // What the controller holds now: our last answer, or a range when the feedback says
        // it may not have been applied.
        if flags.new_session && !flags.resumed {
            self.held_lo = [0.0; 6];
            self.held_hi = [0.0; 6];
            self.last_delay = delay;
        } else {
            self.resolve_feedback(delay, missed);
        }

        // The envelope: rate (within `per_cycle` of every value the controller may hold),
        // then total (clamping the total moves towards those values, which are within the
        // limit, so the rate bound still holds).
        let mut total = [0.0; 6];
        for i in 0..6 {
            let lim = self.config.limits[i];
            let d = if desired[i].is_finite() {
                desired[i]
            } else {
                self.total[i]
            };
            let mut lo = self.held_hi[i] - lim.per_cycle;
            let mut hi = self.held_lo[i] + lim.per_cycle;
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
            total[i] = v;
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
                let applied = input
                    .applied
                    .filter(|a| a.iter().all(|v| v.is_finite()))
                    .unwrap_or(self.sent_sum);
                let mut inc = [0.0; 6];
                for i in 0..6 {
                    let lim = self.config.limits[i];
                    // The increment that brings the applied total to ours, itself limited.
                    let mut d = (total[i] - applied[i]).clamp(-lim.per_cycle, lim.per_cycle);
                    // Never push the applied total past the total limit.
                    d = (applied[i] + d).clamp(-lim.total, lim.total) - applied[i];
                    if !d.is_finite() {
                        d = 0.0;
                    }
                    inc[i] = d;
                    self.sent_sum[i] += d;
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
        };
        self.last_output = Some(out);
        out
    }
}
