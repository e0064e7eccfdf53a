//! The sans-IO RSI session: a `<Rob>` datagram in, a `<Sen>` datagram out, with the time and
//! the sender passed in (`handle(now, from, datagram, out)`, in the manner of quinn-proto). It
//! joins the protocol codec (driven by the controller's `RSI_EthernetConfig.xml`), the IPOC
//! tracker and the correction [`Engine`], and makes every decision the I/O shell used to:
//!
//! - **which sender is the controller**: [`PeerPolicy::controller`]. With `controller = IP`
//!   the controller is that host, on any port; with `any` a session is locked to the address
//!   that started it, and a new port of the same host takes it over once its second telegram
//!   confirms it (a restarted controller or simulator sends from a new port). Other senders
//!   are [`Handled::Foreign`] and leave the session untouched;
//! - **when a session has ended**: no telegram for [`PeerPolicy::session_timeout`] (checked on
//!   every datagram and by [`RsiCore::handle_timeout`]); the ended session can be resumed by
//!   the next telegram that continues its IPOC and Delay count;
//! - **when a new plan takes effect**: a plan offered with [`RsiCore::offer_plan`] waits until
//!   no session is active, then takes effect at the next session start;
//! - **which telegrams are answered**: the [`IpocTracker`] says whether a telegram continues the
//!   session, repeats it, is stale (not answered) or jumps (a restart once confirmed);
//! - **what the correction is**: the RECEIVE element [`CoreConfig::correction`] names carries
//!   X, Y, Z, A, B, C (Cartesian, POSCORR: `RKorr`) or A1..A6 (joints, AXISCORR: `AK`, as the
//!   public ROS drivers' contexts have it): [`correction_space`]. Joint corrections need the
//!   robot's kinematics ([`RsiCore::new_with_robot`]) and the joints in the telegram (AIPos).
//!
//! No sockets and no clocks: the server loop, the replay tool (with the recording's
//! timestamps), the in-process simulation and the tests drive it alike. No heap allocation per
//! datagram in steady state.

use core::net::{IpAddr, SocketAddr};
use core::time::Duration;

use plan::{Axis, PerAxis, PlanEvaluator};

use crate::engine::{
    CorrectionSpace, CycleInput, CycleOutput, Engine, EngineConfig, EngineSnapshot,
};
pub use crate::ipoc::Ignored;
use crate::ipoc::{Continuity, IpocTracker, IpocVerdict};
use crate::protocol::{EthernetConfig, Root, SlotId, TelegramError, Values, WriteError};
use crate::state::SessionSnapshot;
use crate::time::Timestamp;

/// Which telegram elements the session reads and writes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoreConfig {
    /// The SEND slot of the reported TCP position's x (mm, base frame): `RIst.X`; the `.Y`
    /// and `.Z` of the same element are read with it (a plan by arc length needs them; one by
    /// x uses x only).
    pub source: String,
    /// The RECEIVE element that carries the correction: with X, Y, Z, A, B, C attributes a
    /// Cartesian one (POSCORR, `RKorr`), with A1..A6 a joint one (AXISCORR, `AK` in the
    /// public ROS drivers' contexts; [`correction_space`]).
    pub correction: String,
    /// In relative mode, a SEND element whose X..C attributes (A1..A6 for joint corrections)
    /// report the correction the controller has applied (none by default: the sum already
    /// sent is used).
    pub applied: Option<String>,
    /// Decimals written for DOUBLE values.
    pub decimals: u8,
    /// The SEND slot with the controller's count of late or missing replies (`DEF_Delay`
    /// gives `Delay.D`); when the telegram carries it, the per-cycle limit holds against the
    /// value the controller actually holds and an interrupted session can be resumed. Empty:
    /// not used.
    pub delay: String,
}

impl Default for CoreConfig {
    fn default() -> Self {
        Self {
            source: "RIst.X".into(),
            correction: "RKorr".into(),
            applied: None,
            decimals: crate::protocol::DEFAULT_DECIMALS,
            delay: "Delay.D".into(),
        }
    }
}

/// Which controller addresses are answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControllerFilter {
    /// Any address; a session is locked to the address that started it until it ends.
    #[default]
    Any,
    /// Only this address.
    Only(IpAddr),
}

/// Who the controller is and how long it may stay silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerPolicy {
    /// Which controllers are answered.
    pub controller: ControllerFilter,
    /// With no datagram for this long, the session ends (the next telegram starts a new one
    /// or resumes it).
    pub session_timeout: Duration,
}

/// The default session timeout, 500 ms (about 40 cycles at 12 ms).
pub const DEFAULT_SESSION_TIMEOUT: Duration = Duration::from_millis(500);

impl Default for PeerPolicy {
    fn default() -> Self {
        Self {
            controller: ControllerFilter::Any,
            session_timeout: DEFAULT_SESSION_TIMEOUT,
        }
    }
}

/// Why a session cannot be set up with this controller config and plan.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The SEND list lacks the source element (or, for a plan by arc length, its Y or Z).
    #[error(
        "{config}: the SEND list has no `{tag}`, which the plan's position is read from (set `source`; a plan by arc length needs X, Y and Z)"
    )]
    MissingSource {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
    },
    /// On-line compensation is on but the SEND list lacks the sensor's values or the joints.
    #[error(
        "{config}: the SEND list has no `{tag}`, which on-line compensation reads ({needed}; see config/kuka/RSI_EthernetConfig_fts.xml)"
    )]
    MissingOnlineInput {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
        /// What it is.
        needed: &'static str,
    },
    /// The RECEIVE list lacks a correction element the plan needs.
    #[error("{config}: the RECEIVE list has no `{tag}`, needed for the plan's axis {axis}{hint}")]
    MissingCorrection {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
        /// The plan's axis.
        axis: Axis,
        /// What to do about it, if something is known (empty or starting with "; ").
        hint: String,
    },
    /// The correction element carries some of A1..A6 but not all.
    #[error(
        "{config}: the RECEIVE list has no `{tag}`: a joint correction (AXISCORR) carries A1..A6"
    )]
    MissingJointCorrection {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
    },
    /// Joint corrections, but the SEND list lacks the joints.
    #[error(
        "{config}: the SEND list has no `{tag}`, which joint corrections (`{correction}` A1..A6) are computed from: add DEF_AIPos to SEND"
    )]
    MissingJoints {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
        /// The correction element.
        correction: String,
    },
    /// Joint corrections without the robot's kinematics.
    #[error(
        "{config}: `{correction}` carries joint corrections (A1..A6), which need the robot model's kinematics (RsiCore::new_with_robot)"
    )]
    NeedsRobot {
        /// The Ethernet config's name.
        config: String,
        /// The correction element.
        correction: String,
    },
    /// The envelope was made for the other space.
    #[error(
        "envelope: its limits are for {limits:?} corrections, but `{correction}` in {config} carries {space:?} ones"
    )]
    SpaceMismatch {
        /// The Ethernet config's name.
        config: String,
        /// The correction element.
        correction: String,
        /// What the limits are for.
        limits: CorrectionSpace,
        /// What the element carries.
        space: CorrectionSpace,
    },
    /// The engine settings are invalid.
    #[error("envelope: {0}")]
    Envelope(String),
    /// The on-line compensation's settings are invalid.
    #[error("{0}")]
    Online(String),
}

/// What happened to one datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Handled {
    /// A reply was written; the engine's output is attached.
    Reply {
        /// The telegram's IPOC (echoed).
        ipoc: u64,
        /// The engine's answer.
        output: CycleOutput,
        /// Whether the telegram was unusable in part (a bad value) and the last target held.
        degraded: bool,
    },
    /// The config says ONLYSEND: the controller expects no reply.
    NoReplyExpected {
        /// The telegram's IPOC.
        ipoc: u64,
    },
    /// The datagram was not a usable `<Rob>` telegram: no reply.
    Rejected(TelegramError),
    /// A readable telegram deliberately not answered; the session is unchanged.
    Ignored {
        /// The telegram's IPOC.
        ipoc: u64,
        /// Why.
        reason: Ignored,
    },
    /// From an address that is not the controller (or not the session's): dropped, the
    /// session untouched.
    Foreign,
    /// The reply could not be written (cannot happen with the engine's finite, bounded
    /// output): no reply rather than a half-written one.
    WriteFailed(WriteError),
}

/// Something the shell may want to log, drained with [`RsiCore::poll_event`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoreEvent {
    /// The session ended: no telegram for the session timeout.
    SessionTimedOut,
    /// A plan offered with [`RsiCore::offer_plan`] was taken (no session active); it takes
    /// effect at the next session start.
    PlanTaken,
    /// A controller restarted on a new port of the session's host (confirmed by its second
    /// telegram) took the session over.
    TakenOver,
}

/// Counts of what the session has seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct CoreCounters {
    /// Datagrams handled.
    pub datagrams: u64,
    /// Replies written.
    pub replies: u64,
    /// Datagrams rejected (no reply).
    pub rejected: u64,
    /// Telegrams answered with the last target held because a value was bad.
    pub degraded: u64,
    /// Replies that could not be written (none sent).
    pub write_failures: u64,
    /// Telegrams not answered because their IPOC was older than the session's.
    pub ignored_stale: u64,
    /// Telegrams not answered because their IPOC jump was not (yet) confirmed.
    pub ignored_unconfirmed: u64,
    /// Datagrams from an address that is not the controller: dropped.
    pub foreign: u64,
    /// Sessions that ended by a timeout.
    pub sessions_timed_out: u64,
    /// Sessions taken over by a restarted controller from a new port of the same host.
    pub takeovers: u64,
}

/// A plan checked against the controller's config, ready to take effect at the next session
/// start ([`RsiCore::offer_plan`]). Made off the per-cycle path (a helper thread).
#[derive(Debug, Clone)]
pub struct PlanSwap {
    evaluator: PlanEvaluator,
    engine: EngineConfig,
    sha256: String,
}

impl PlanSwap {
    /// Checks that the RECEIVE list carries every axis of the plan and that the envelope is
    /// valid.
    pub fn prepare(
        ethernet: &EthernetConfig,
        config: &CoreConfig,
        plan: &plan::Plan,
        engine: EngineConfig,
    ) -> Result<Self, CoreError> {
        engine.validate().map_err(CoreError::Envelope)?;
        let evaluator = PlanEvaluator::new(plan);
        let space = correction_space(ethernet, &config.correction)?;
        check_space(ethernet, config, &engine, space)?;
        check_axes(ethernet, config, space, evaluator.axes())?;
        position_slots(ethernet, config, space, evaluator.by_arc_length())?;
        Ok(Self {
            evaluator,
            engine,
            sha256: plan.sha256(),
        })
    }

    /// The plan's fingerprint (SHA-256 of its JSON).
    pub fn sha256(&self) -> &str {
        &self.sha256
    }

    /// The envelope it comes with.
    pub fn engine_config(&self) -> &EngineConfig {
        &self.engine
    }
}

/// Whether the RECEIVE element `element` ([`CoreConfig::correction`]) carries a Cartesian correction
/// (X, Y, Z, A, B, C: POSCORR) or a joint one (A1..A6: AXISCORR, `AK`): joints when it has any
/// of A1..A6, then all six are required.
pub fn correction_space(
    ethernet: &EthernetConfig,
    element: &str,
) -> Result<CorrectionSpace, CoreError> {
    let receive = ethernet.receive_layout();
    let tag = |axis: Axis| format!("{element}.{}", CorrectionSpace::Joint.attribute(axis));
    if !Axis::ALL.iter().any(|a| receive.slot(&tag(*a)).is_some()) {
        return Ok(CorrectionSpace::Cartesian);
    }
    match Axis::ALL.iter().find(|a| receive.slot(&tag(**a)).is_none()) {
        Some(a) => Err(CoreError::MissingJointCorrection {
            config: ethernet.source_name().to_string(),
            tag: tag(*a),
        }),
        None => Ok(CorrectionSpace::Joint),
    }
}

/// The RECEIVE slots of the correction's six values in `space`.
fn correction_slots(
    ethernet: &EthernetConfig,
    config: &CoreConfig,
    space: CorrectionSpace,
) -> PerAxis<Option<SlotId>> {
    let receive = ethernet.receive_layout();
    PerAxis::from_fn(|axis| {
        receive.slot(&format!("{}.{}", config.correction, space.attribute(axis)))
    })
}

/// The limits must be for the space the controller's element carries.
fn check_space(
    ethernet: &EthernetConfig,
    config: &CoreConfig,
    engine: &EngineConfig,
    space: CorrectionSpace,
) -> Result<(), CoreError> {
    if engine.space == space {
        return Ok(());
    }
    Err(CoreError::SpaceMismatch {
        config: ethernet.source_name().to_string(),
        correction: config.correction.clone(),
        limits: engine.space,
        space,
    })
}

/// The reported position's x, y and z slots: `source` (`RIst.X`) and the `.Y` and `.Z` of the
/// same element; y and z are required for a plan by arc length (the projection onto the
/// program path needs the whole position). In joint space the position comes from the
/// joints: the slots are read when there, required never.
fn position_slots(
    ethernet: &EthernetConfig,
    config: &CoreConfig,
    space: CorrectionSpace,
    by_arc_length: bool,
) -> Result<[Option<SlotId>; 3], CoreError> {
    let send = ethernet.send_layout();
    let missing = |tag: &str| CoreError::MissingSource {
        config: ethernet.source_name().to_string(),
        tag: tag.to_string(),
    };
    let Some(x) = send.slot(&config.source) else {
        return match space {
            CorrectionSpace::Joint => Ok([None; 3]),
            CorrectionSpace::Cartesian => Err(missing(&config.source)),
        };
    };
    let sibling = |attr: &str| {
        config
            .source
            .strip_suffix(".X")
            .or_else(|| config.source.strip_suffix(".x"))
            .map(|element| format!("{element}.{attr}"))
    };
    let (y_tag, z_tag) = (sibling("Y"), sibling("Z"));
    let y = y_tag.as_deref().and_then(|t| send.slot(t));
    let z = z_tag.as_deref().and_then(|t| send.slot(t));
    if by_arc_length && space == CorrectionSpace::Cartesian {
        y.ok_or_else(|| missing(y_tag.as_deref().unwrap_or("<source>.Y")))?;
        z.ok_or_else(|| missing(z_tag.as_deref().unwrap_or("<source>.Z")))?;
    }
    Ok([Some(x), y, z])
}

/// The reported joints' slots (AIPos A1..A6), when the SEND list has them all.
fn joint_slots(ethernet: &EthernetConfig) -> Option<[SlotId; 6]> {
    let send = ethernet.send_layout();
    let slots: [Option<SlotId>; 6] =
        std::array::from_fn(|i| send.slot(&format!("AIPos.A{}", i + 1)));
    slots
        .iter()
        .all(Option::is_some)
        .then(|| slots.map(|s| s.expect("checked")))
}

fn check_axes(
    ethernet: &EthernetConfig,
    config: &CoreConfig,
    space: CorrectionSpace,
    axes: impl Iterator<Item = Axis>,
) -> Result<(), CoreError> {
    if space == CorrectionSpace::Joint {
        // correction_space has checked A1..A6: a joint correction moves every joint.
        return Ok(());
    }
    let correction = correction_slots(ethernet, config, space);
    for axis in axes {
        if correction[axis].is_none() {
            return Err(CoreError::MissingCorrection {
                config: ethernet.source_name().to_string(),
                tag: format!("{}.{}", config.correction, axis.attribute()),
                axis,
                hint: joint_element_hint(ethernet),
            });
        }
    }
    Ok(())
}

/// The RECEIVE element that carries a joint correction (all of `A1` .. `A6`, as the public
/// ROS drivers' `AK`), when the context has one: the first in config order.
pub fn joint_correction_element(ethernet: &EthernetConfig) -> Option<&str> {
    let receive = ethernet.receive_layout();
    ethernet
        .receive_elements()
        .iter()
        .filter_map(|e| e.tag.strip_suffix(".A1"))
        .find(|element| (2..=6).all(|i| receive.slot(&format!("{element}.A{i}")).is_some()))
}

/// Whether the RECEIVE list has any value of `element` (`element.X` .. `element.C` or
/// `element.A1` .. `element.A6`).
pub fn has_correction_element(ethernet: &EthernetConfig, element: &str) -> bool {
    let receive = ethernet.receive_layout();
    [CorrectionSpace::Cartesian, CorrectionSpace::Joint]
        .iter()
        .any(|space| {
            Axis::ALL.iter().any(|a| {
                receive
                    .slot(&format!("{element}.{}", space.attribute(*a)))
                    .is_some()
            })
        })
}

/// A hint for a context whose RECEIVE list carries a joint correction (an element with
/// A1..A6, as the ROS drivers' `AK`): how to use it.
fn joint_element_hint(ethernet: &EthernetConfig) -> String {
    joint_correction_element(ethernet)
        .map(|element| {
            format!(
                "; it has `{element}` A1..A6, a joint correction (AXISCORR): set `correction = \"{element}\"` in [protocol]"
            )
        })
        .unwrap_or_default()
}

/// Small fixed queue of events (no allocation).
#[derive(Debug, Clone, Default)]
struct Events {
    queue: [Option<CoreEvent>; 4],
    len: usize,
}

impl Events {
    fn push(&mut self, e: CoreEvent) {
        if self.len < self.queue.len() {
            self.queue[self.len] = Some(e);
            self.len += 1;
        }
    }

    fn pop(&mut self) -> Option<CoreEvent> {
        if self.len == 0 {
            return None;
        }
        let e = self.queue[0].take();
        self.queue.rotate_left(1);
        self.len -= 1;
        e
    }
}

/// One RSI session: codec, IPOC tracker, engine, peer policy and reusable buffers. Cloning
/// copies the session's state (for replaying or fuzzing from a given state).
#[derive(Debug, Clone)]
pub struct RsiCore {
    ethernet: EthernetConfig,
    config: CoreConfig,
    engine: Engine,
    ipoc: IpocTracker,
    policy: PeerPolicy,
    rob: Values,
    sen: Values,
    /// The reported position's x, y and z slots (y and z may be missing for a plan by x).
    source: [Option<SlotId>; 3],
    /// The reported joints A1..A6 (AIPos), when the SEND list has them all.
    joint_slots: Option<[SlotId; 6]>,
    /// The force/torque sensor's Fx..Mz, when on-line compensation is on.
    wrench_slots: Option<[SlotId; 6]>,
    correction: PerAxis<Option<SlotId>>,
    applied: Option<PerAxis<Option<SlotId>>>,
    delay: Option<SlotId>,
    /// The controller the running session is locked to.
    peer: Option<SocketAddr>,
    /// The controller of the session that ended last (a resumed session must come from it).
    ended_peer: Option<SocketAddr>,
    /// `controller = any`: a telegram from a new port of the session's host, waiting for the
    /// next one from there to confirm a restart (address, IPOC).
    takeover: Option<(SocketAddr, u64)>,
    /// When a stop was requested.
    stop_at: Option<Timestamp>,
    /// When the session's last telegram came.
    last_rx: Timestamp,
    /// A plan offered during a session, taken when it ends.
    queued: Option<PlanSwap>,
    /// The fingerprint of the plan taken last, if any.
    plan_sha256: Option<String>,
    events: Events,
    counters: CoreCounters,
    last_input: CycleInput,
}

impl RsiCore {
    /// Sets up a session for a controller config and a plan, with the default
    /// [`PeerPolicy`] (any controller, 500 ms timeout).
    ///
    /// A controller config whose correction element carries joint corrections (A1..A6) is
    /// refused here ([`CoreError::NeedsRobot`]): use [`RsiCore::new_with_robot`].
    pub fn new(
        ethernet: EthernetConfig,
        plan: PlanEvaluator,
        engine: EngineConfig,
        config: CoreConfig,
    ) -> Result<Self, CoreError> {
        Self::build(ethernet, plan, engine, config, None)
    }

    /// [`RsiCore::new`] for a controller config with Cartesian or joint corrections: `robot`
    /// gives the controller's kinematics (its DH parameters and tool), which joint
    /// corrections (AXISCORR, `<AK A1..A6>`) are mapped with ([`crate::joint`]); the envelope
    /// must be made for the correction's space ([`crate::Envelope::joint_engine_config`] for
    /// joints). The joints must be in the SEND list (AIPos).
    pub fn new_with_robot(
        ethernet: EthernetConfig,
        plan: PlanEvaluator,
        engine: EngineConfig,
        config: CoreConfig,
        robot: deflection::RobotModel,
    ) -> Result<Self, CoreError> {
        Self::build(ethernet, plan, engine, config, Some(robot))
    }

    fn build(
        ethernet: EthernetConfig,
        plan: PlanEvaluator,
        engine: EngineConfig,
        config: CoreConfig,
        robot: Option<deflection::RobotModel>,
    ) -> Result<Self, CoreError> {
        engine.validate().map_err(CoreError::Envelope)?;
        let send = ethernet.send_layout();
        let receive = ethernet.receive_layout();
        let space = correction_space(&ethernet, &config.correction)?;
        check_space(&ethernet, &config, &engine, space)?;
        let source = position_slots(&ethernet, &config, space, plan.by_arc_length())?;
        let joint_slots = joint_slots(&ethernet);
        let correction = correction_slots(&ethernet, &config, space);
        check_axes(&ethernet, &config, space, plan.axes())?;
        let mapper = match (space, robot) {
            (CorrectionSpace::Cartesian, _) => None,
            (CorrectionSpace::Joint, None) => {
                return Err(CoreError::NeedsRobot {
                    config: ethernet.source_name().to_string(),
                    correction: config.correction.clone(),
                });
            }
            (CorrectionSpace::Joint, Some(robot)) => {
                if joint_slots.is_none() {
                    let tag = (1..=6)
                        .map(|i| format!("AIPos.A{i}"))
                        .find(|t| send.slot(t).is_none())
                        .unwrap_or_else(|| "AIPos.A1".into());
                    return Err(CoreError::MissingJoints {
                        config: ethernet.source_name().to_string(),
                        tag,
                        correction: config.correction.clone(),
                    });
                }
                Some(crate::joint::JointMapper::new(robot))
            }
        };
        let holds = correction.map(|slot| {
            slot.and_then(|s| receive.slot_def(s))
                .is_none_or(|def| def.hold_on)
        });
        let delay = if config.delay.is_empty() {
            None
        } else {
            send.slot(&config.delay)
        };
        let applied = config.applied.as_ref().map(|tag| {
            PerAxis::from_fn(|axis| send.slot(&format!("{tag}.{}", space.attribute(axis))))
        });
        let rob = send.new_values();
        let mut sen = receive.new_values();
        // Elements the engine does not drive (digital outputs, Tech values, EStr) are sent as
        // zero / empty.
        sen.fill_missing_with_zero();
        let ipoc = IpocTracker::new(engine.restart_gap_cycles);
        let mut engine = Engine::new(plan, engine);
        engine.set_controller_holds(holds);
        engine.set_wire_decimals(config.decimals);
        if let Some(m) = mapper {
            engine.set_joint_mapper(m);
        }
        Ok(Self {
            engine,
            ipoc,
            policy: PeerPolicy::default(),
            ethernet,
            config,
            rob,
            sen,
            source,
            joint_slots,
            wrench_slots: None,
            correction,
            applied,
            delay,
            peer: None,
            ended_peer: None,
            takeover: None,
            stop_at: None,
            last_rx: Timestamp::ZERO,
            queued: None,
            plan_sha256: None,
            events: Events::default(),
            counters: CoreCounters::default(),
            last_input: CycleInput::default(),
        })
    }

    /// The same session with on-line compensation from a force/torque sensor
    /// ([`crate::online`]): the sensor's SEND element must carry Fx, Fy, Fz, Mx, My, Mz and the
    /// SEND list the joints (AIPos A1..A6). `robot` is the planner's model (its stiffness and
    /// kinematics), `nominal` the wrench the plan's compensation was made for. With the mode
    /// `off` nothing changes.
    pub fn with_online(
        mut self,
        settings: crate::online::OnlineSettings,
        robot: deflection::RobotModel,
        nominal: deflection::ProcessWrench,
    ) -> Result<Self, CoreError> {
        if settings.mode == crate::online::OnlineMode::Off {
            return Ok(self);
        }
        settings.validate().map_err(CoreError::Online)?;
        let send = self.ethernet.send_layout();
        let name = self.ethernet.source_name().to_string();
        let mut slots = Vec::with_capacity(6);
        for attr in ["Fx", "Fy", "Fz", "Mx", "My", "Mz"] {
            let tag = format!("{}.{attr}", settings.sensor);
            slots.push(send.slot(&tag).ok_or(CoreError::MissingOnlineInput {
                config: name.clone(),
                tag,
                needed: "the force/torque sensor's Fx Fy Fz Mx My Mz, `online.sensor`",
            })?);
        }
        if self.joint_slots.is_none() {
            return Err(CoreError::MissingOnlineInput {
                config: name,
                tag: "AIPos.A1".into(),
                needed: "the joints A1..A6, DEF_AIPos",
            });
        }
        self.wrench_slots = <[SlotId; 6]>::try_from(slots).ok();
        self.engine
            .set_online(crate::online::OnlineCompensator::new(
                settings, robot, nominal,
            ));
        Ok(self)
    }

    /// The same session with another peer policy.
    pub fn with_policy(mut self, policy: PeerPolicy) -> Self {
        self.policy = policy;
        self
    }

    /// The peer policy in force.
    pub fn policy(&self) -> &PeerPolicy {
        &self.policy
    }

    /// Offers a plan: taken at once when no session is active, else when the session ends;
    /// it takes effect at the next session start (never in a resumed session). A later offer
    /// replaces one not yet taken.
    pub fn offer_plan(&mut self, swap: PlanSwap) {
        self.queued = Some(swap);
        if self.peer.is_none() {
            self.take_queued_plan();
        }
    }

    fn take_queued_plan(&mut self) {
        if let Some(swap) = self.queued.take() {
            self.plan_sha256 = Some(swap.sha256);
            self.engine.set_pending_plan(swap.evaluator, swap.engine);
            self.events.push(CoreEvent::PlanTaken);
        }
    }

    /// The fingerprint of the last plan taken with [`RsiCore::offer_plan`].
    pub fn taken_plan_sha256(&self) -> Option<&str> {
        self.plan_sha256.as_deref()
    }

    /// The state to resume the running session from, after a server restart.
    pub fn snapshot(&self) -> Option<SessionSnapshot> {
        let e = self.engine.snapshot()?;
        Some(SessionSnapshot {
            last_ipoc: self.ipoc.last()?,
            ipoc_step: self.ipoc.step().unwrap_or(0),
            last_delay: e.last_delay,
            last_sent: e.last_sent,
            held_lo: e.held_lo,
            held_hi: e.held_hi,
            sent_sum: e.sent_sum,
            space: self.engine.config().space,
        })
    }

    /// Offers a saved session to the next telegram: resumed if it continues the saved IPOC
    /// clock and Delay count (see [`Engine::offer_resume`]). Refused (`false`) during a
    /// session, or when the snapshot holds the other kind of correction than this core sends
    /// (Cartesian against joint: the values the controller holds would be misread).
    pub fn offer_resume(&mut self, snapshot: SessionSnapshot) -> bool {
        if self.engine.in_session() || snapshot.space != self.engine.config().space {
            return false;
        }
        self.ipoc
            .offer_ended(snapshot.last_ipoc, snapshot.ipoc_step);
        self.engine.offer_resume(EngineSnapshot {
            last_delay: snapshot.last_delay,
            last_sent: snapshot.last_sent,
            held_lo: snapshot.held_lo,
            held_hi: snapshot.held_hi,
            sent_sum: snapshot.sent_sum,
        });
        true
    }

    /// The controller's config.
    pub fn ethernet(&self) -> &EthernetConfig {
        &self.ethernet
    }

    /// The engine (counters, state).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The IPOC tracker (the session's clock).
    pub fn ipoc(&self) -> &IpocTracker {
        &self.ipoc
    }

    /// Asks for a ramp-out at `now`: the correction goes to zero over the engine's
    /// `ramp_out_cycles`; see [`RsiCore::finished`].
    pub fn request_stop(&mut self, now: Timestamp) {
        self.engine.request_stop();
        self.stop_at.get_or_insert(now);
    }

    /// Whether a stop was requested and the correction is back at zero.
    pub fn stopped(&self) -> bool {
        self.engine.stopped()
    }

    /// How long a stop may wait for the controller to take the ramp-out: the ramp-out at the
    /// longest real cycle (12 ms) plus one second.
    pub fn stop_grace(&self) -> Duration {
        Duration::from_millis(12) * self.engine.config().ramp_out_cycles + Duration::from_secs(1)
    }

    /// After a stop request: whether the shell may end. True once the correction is back at
    /// zero, when no session is active (no controller to ramp out for), or when the stop has
    /// waited [`RsiCore::stop_grace`] (a controller that stopped answering: the last value
    /// sent may then be non-zero, see [`RsiCore::last_sent`]).
    pub fn finished(&self, now: Timestamp) -> bool {
        let Some(at) = self.stop_at else {
            return false;
        };
        self.stopped() || self.peer.is_none() || now.saturating_since(at) >= self.stop_grace()
    }

    /// The total correction of the last reply written (zero before any), mm / degrees.
    pub fn last_sent(&self) -> PerAxis<f64> {
        self.engine.last_total()
    }

    /// The controller the running session is locked to; `None` when no session is active.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Whether a session is active (a controller has sent within the session timeout).
    pub fn session_active(&self) -> bool {
        self.peer.is_some()
    }

    /// Ends the session (the controller has gone): the next telegram starts a new one, or
    /// resumes this one if it continues its IPOC and Delay count.
    pub fn end_session(&mut self) {
        self.engine.end_session();
        self.ipoc.end();
        if self.peer.is_some() {
            self.ended_peer = self.peer;
        }
        self.peer = None;
        self.takeover = None;
        self.take_queued_plan();
    }

    /// Whether `from` is the controller of `other` (the same address, or with
    /// `controller = IP` the same host).
    fn same_controller(&self, other: SocketAddr, from: SocketAddr) -> bool {
        match self.policy.controller {
            ControllerFilter::Only(_) => other.ip() == from.ip(),
            ControllerFilter::Any => other == from,
        }
    }

    /// Ends the session if the controller has been silent for the session timeout at `now`;
    /// returns whether it did. Call it when no datagram came for a while ([`RsiCore::handle`]
    /// checks it on every datagram).
    pub fn handle_timeout(&mut self, now: Timestamp) -> bool {
        if self.peer.is_some() && now.saturating_since(self.last_rx) >= self.policy.session_timeout
        {
            self.counters.sessions_timed_out += 1;
            self.events.push(CoreEvent::SessionTimedOut);
            self.end_session();
            return true;
        }
        false
    }

    /// When [`RsiCore::handle_timeout`] should next be called, if a session is active.
    pub fn timeout_at(&self) -> Option<Timestamp> {
        self.peer
            .map(|_| self.last_rx.saturating_add(self.policy.session_timeout))
    }

    /// The next event for the shell to log, if any.
    pub fn poll_event(&mut self) -> Option<CoreEvent> {
        self.events.pop()
    }

    /// The counters.
    pub fn counters(&self) -> &CoreCounters {
        &self.counters
    }

    /// What the engine read of the last telegram it answered (position, Delay count, ...),
    /// for the shell's monitoring.
    pub fn last_input(&self) -> &CycleInput {
        &self.last_input
    }

    /// Handles one datagram that arrived at `now` from `from`; on [`Handled::Reply`] the reply
    /// is in `out` (cleared first; reuse it across calls so that no allocation happens per
    /// cycle), to be sent to `from`.
    pub fn handle(
        &mut self,
        now: Timestamp,
        from: SocketAddr,
        datagram: &[u8],
        out: &mut Vec<u8>,
    ) -> Handled {
        self.counters.datagrams += 1;
        out.clear();
        self.handle_timeout(now);
        let allowed = match self.policy.controller {
            ControllerFilter::Only(ip) => from.ip() == ip,
            ControllerFilter::Any => true,
        };
        // With `controller = any`, a new port of the session's host is the controller
        // restarted (a simulator comes back on a new port): it takes over once confirmed.
        let new_port = self
            .peer
            .is_some_and(|p| !self.same_controller(p, from) && p.ip() == from.ip());
        if !allowed || (self.peer.is_some_and(|p| !self.same_controller(p, from)) && !new_port) {
            self.counters.foreign += 1;
            return Handled::Foreign;
        }
        let layout = self.ethernet.send_layout();
        let (ipoc, input, degraded) = match layout.parse(datagram, Root::Rob, &mut self.rob) {
            Ok(t) => {
                let rob = &self.rob;
                let applied = self.applied.and_then(|slots| {
                    let mut a = PerAxis::splat(0.0);
                    for (axis, slot) in slots.iter() {
                        a[axis] = match slot {
                            Some(s) => rob.get(*s)?,
                            None => 0.0,
                        };
                    }
                    Some(a)
                });
                let delay = self
                    .delay
                    .and_then(|s| rob.get(s))
                    .filter(|d| d.is_finite() && *d >= 0.0 && *d <= 1e15 && d.fract() == 0.0)
                    .map(|d| d as u64);
                let coordinate = |slot: Option<SlotId>| match slot {
                    Some(s) => rob.get(s),
                    None => Some(0.0),
                };
                let position = match self.source {
                    [Some(x), y, z] => rob
                        .get(x)
                        .and_then(|x| Some([x, coordinate(y)?, coordinate(z)?])),
                    _ => None,
                };
                let six = |slots: Option<[SlotId; 6]>| {
                    let slots = slots?;
                    let mut v = [0.0; 6];
                    for (v, s) in v.iter_mut().zip(slots) {
                        *v = rob.get(s)?;
                    }
                    Some(v)
                };
                (
                    t.ipoc,
                    CycleInput {
                        position,
                        applied,
                        delay,
                        joints: six(self.joint_slots),
                        wrench: six(self.wrench_slots),
                    },
                    false,
                )
            }
            Err(e) => {
                // A bad value (NaN, text) in an otherwise sound telegram: answer with the last
                // good target held, if the IPOC can be read.
                let value_error = matches!(
                    e,
                    TelegramError::NotANumber { .. } | TelegramError::NonFinite { .. }
                );
                match (value_error, find_ipoc(datagram)) {
                    (true, Some(ipoc)) => (ipoc, CycleInput::default(), true),
                    _ => {
                        self.counters.rejected += 1;
                        return Handled::Rejected(e);
                    }
                }
            }
        };
        if new_port {
            let window = self.ipoc.gap().saturating_mul(crate::ipoc::MAX_IPOC_STEP);
            match self.takeover {
                Some((addr, c)) if addr == from && ipoc > c && ipoc - c <= window => {
                    // Confirmed: the old session ends; this telegram starts the new one (or
                    // resumes the old one if its IPOC and Delay count continue it).
                    self.takeover = None;
                    self.counters.takeovers += 1;
                    self.events.push(CoreEvent::TakenOver);
                    self.end_session();
                    self.ended_peer = Some(from);
                }
                _ => {
                    self.takeover = Some((from, ipoc));
                    self.counters.ignored_unconfirmed += 1;
                    return Handled::Ignored {
                        ipoc,
                        reason: Ignored::Unconfirmed,
                    };
                }
            }
        }
        let continuity = match self.ipoc.observe(ipoc) {
            IpocVerdict::Answer(c) => c,
            IpocVerdict::Ignore(reason) => {
                self.peer = Some(from);
                self.last_rx = now;
                match reason {
                    Ignored::Stale => self.counters.ignored_stale += 1,
                    Ignored::Unconfirmed => self.counters.ignored_unconfirmed += 1,
                }
                return Handled::Ignored { ipoc, reason };
            }
        };
        // A session resumes only with its own controller.
        let continuity = match continuity {
            Continuity::Start {
                continues_ended: Some(_),
            } if self
                .ended_peer
                .is_some_and(|p| !self.same_controller(p, from)) =>
            {
                Continuity::Start {
                    continues_ended: None,
                }
            }
            c => c,
        };
        self.peer = Some(from);
        self.takeover = None;
        self.last_rx = now;
        let output = self.engine.step(&input, continuity);
        self.last_input = input;
        if output.flags.plan_swapped {
            self.ipoc.set_gap(self.engine.config().restart_gap_cycles);
        }
        if self.ethernet.only_send() {
            return Handled::NoReplyExpected { ipoc };
        }
        for (axis, slot) in self.correction.iter() {
            if let Some(slot) = slot {
                // Engine values are finite and within limits; set() cannot fail on them.
                let _ = self.sen.set(*slot, output.values[axis]);
            }
        }
        let receive = self.ethernet.receive_layout();
        let sentype = self.ethernet.sentype();
        if let Err(e) = receive.write(
            Root::Sen,
            sentype,
            &self.sen,
            ipoc,
            out,
            self.config.decimals,
        ) {
            self.counters.write_failures += 1;
            out.clear();
            return Handled::WriteFailed(e);
        }
        if degraded {
            self.counters.degraded += 1;
        }
        self.counters.replies += 1;
        Handled::Reply {
            ipoc,
            output,
            degraded,
        }
    }
}

/// The IPOC of a datagram found by a plain byte search (`<IPOC>digits</IPOC>`), for answering a
/// telegram whose other values are unusable.
pub fn find_ipoc(datagram: &[u8]) -> Option<u64> {
    const OPEN: &[u8] = b"<IPOC>";
    let start = datagram.windows(OPEN.len()).position(|w| w == OPEN)? + OPEN.len();
    let rest = &datagram[start..];
    let end = rest.iter().position(|&b| b == b'<')?;
    let text = core::str::from_utf8(&rest[..end]).ok()?.trim();
    if text.is_empty() || text.len() > 20 || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    text.parse().ok()
}
