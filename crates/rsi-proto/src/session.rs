//! The sans-IO RSI session: a `<Rob>` datagram in, a `<Sen>` datagram out. It joins the
//! protocol codec (driven by the controller's `RSI_EthernetConfig.xml`) and the correction
//! [`Engine`]. No sockets and no clocks: the server loop, the replay tool and the tests drive it
//! with byte strings. No heap allocation per datagram in steady state.
//!
//! Before the engine sees a telegram, the session checks its IPOC against the running session
//! ([`Engine::check_ipoc`]): a telegram a little older than the last one (a reordered or late
//! datagram) is not answered ([`Ignored::Stale`]); a jump (backwards or far forward) is taken
//! as a controller restart only when the next telegram continues from it, so that one stray
//! datagram cannot reset the correction ([`Ignored::Unconfirmed`]). A real restart costs the
//! controller one missing reply.

use plan::{Axis, PlanEvaluator};

use crate::engine::{CycleInput, CycleOutput, Engine, EngineConfig, IpocCheck, SessionSnapshot};
use crate::protocol::{EthernetConfig, Root, SlotId, TelegramError, Values, WriteError};

/// Which telegram elements the session reads and writes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoreConfig {
    /// The SEND slot that carries the position mapped to the plan's parameter (mm, base frame).
    pub source: String,
    /// The RECEIVE element whose X, Y, Z, A, B, C attributes carry the correction.
    pub correction: String,
    /// In relative mode, a SEND element whose X..C attributes report the correction the
    /// controller has applied (none by default: the sum already sent is used).
    pub applied: Option<String>,
    /// Decimals written for DOUBLE values.
    pub decimals: u8,
    /// The SEND slot with the controller's count of late or missing replies (`DEF_Delay`
    /// gives `Delay.D`); when the telegram carries it, the per-cycle limit holds against the
    /// value the controller actually holds (see [`Engine::step_with_delay`]) and an
    /// interrupted session can be resumed. Empty: not used.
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

/// Why a session cannot be set up with this controller config and plan.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The SEND list lacks the source element.
    #[error(
        "{config}: the SEND list has no `{tag}`, which the plan's position is read from (set `source`)"
    )]
    MissingSource {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
    },
    /// The RECEIVE list lacks a correction element the plan needs.
    #[error("{config}: the RECEIVE list has no `{tag}`, needed for the plan's axis {axis}")]
    MissingCorrection {
        /// The Ethernet config's name.
        config: String,
        /// The tag looked for.
        tag: String,
        /// The plan's axis.
        axis: Axis,
    },
    /// The engine settings are invalid.
    #[error("envelope: {0}")]
    Envelope(String),
}

/// The largest IPOC step of a real controller (IPOC in ms, 12 ms cycle).
const MAX_IPOC_STEP: u64 = 12;

/// Why a readable telegram was not answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ignored {
    /// Its IPOC is older than the session's last one, by at most the restart gap: a reordered
    /// or late datagram (the controller has moved on; an answer would only confuse it).
    Stale,
    /// Its IPOC jumps away from the session's (backwards, or forward by more than the restart
    /// gap): a restart is taken only when the next telegram continues from this one.
    Unconfirmed,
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
    /// The reply could not be written (cannot happen with the engine's finite, bounded
    /// output): no reply rather than a half-written one.
    WriteFailed(WriteError),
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
}

/// A plan checked against the controller's config, ready to take effect at the next session
/// start ([`RsiCore::set_pending_plan`]). Made off the per-cycle path (a helper thread).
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
        check_axes(ethernet, config, evaluator.axes())?;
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

fn correction_slots(ethernet: &EthernetConfig, config: &CoreConfig) -> [Option<SlotId>; 6] {
    let receive = ethernet.receive_layout();
    let mut correction = [None; 6];
    for axis in Axis::ALL {
        let tag = format!("{}.{}", config.correction, axis.attribute());
        correction[axis.index()] = receive.slot(&tag);
    }
    correction
}

fn check_axes(
    ethernet: &EthernetConfig,
    config: &CoreConfig,
    axes: impl Iterator<Item = Axis>,
) -> Result<(), CoreError> {
    let correction = correction_slots(ethernet, config);
    for axis in axes {
        if correction[axis.index()].is_none() {
            return Err(CoreError::MissingCorrection {
                config: ethernet.source_name().to_string(),
                tag: format!("{}.{}", config.correction, axis.attribute()),
                axis,
            });
        }
    }
    Ok(())
}

/// One RSI session: codec, engine and reusable buffers. Cloning copies the session's state
/// (for replaying or fuzzing from a given state).
#[derive(Debug, Clone)]
pub struct RsiCore {
    ethernet: EthernetConfig,
    config: CoreConfig,
    engine: Engine,
    rob: Values,
    sen: Values,
    source: SlotId,
    correction: [Option<SlotId>; 6],
    applied: Option<[Option<SlotId>; 6]>,
    delay: Option<SlotId>,
    /// An IPOC jump waiting for the next telegram to confirm it.
    candidate: Option<u64>,
    counters: CoreCounters,
}

impl RsiCore {
    /// Sets up a session for a controller config and a plan.
    pub fn new(
        ethernet: EthernetConfig,
        plan: PlanEvaluator,
        engine: EngineConfig,
        config: CoreConfig,
    ) -> Result<Self, CoreError> {
        engine.validate().map_err(CoreError::Envelope)?;
        let send = ethernet.send_layout();
        let receive = ethernet.receive_layout();
        let source = send
            .slot(&config.source)
            .ok_or_else(|| CoreError::MissingSource {
                config: ethernet.source_name().to_string(),
                tag: config.source.clone(),
            })?;
        let correction = correction_slots(&ethernet, &config);
        check_axes(&ethernet, &config, plan.axes())?;
        let mut holds = [true; 6];
        for i in 0..6 {
            if let Some(def) = correction[i].and_then(|s| receive.slot_def(s)) {
                holds[i] = def.hold_on;
            }
        }
        let delay = if config.delay.is_empty() {
            None
        } else {
            send.slot(&config.delay)
        };
        let applied = config.applied.as_ref().map(|tag| {
            let mut a = [None; 6];
            for axis in Axis::ALL {
                a[axis.index()] = send.slot(&format!("{tag}.{}", axis.attribute()));
            }
            a
        });
        let rob = send.new_values();
        let mut sen = receive.new_values();
        // Elements the engine does not drive (digital outputs, Tech values, EStr) are sent as
        // zero / empty.
        sen.fill_missing_with_zero();
        let mut engine = Engine::new(plan, engine);
        engine.set_controller_holds(holds);
        Ok(Self {
            engine,
            ethernet,
            config,
            rob,
            sen,
            source,
            correction,
            applied,
            delay,
            candidate: None,
            counters: CoreCounters::default(),
        })
    }

    /// A plan for the next session start (see [`Engine::set_pending_plan`]).
    pub fn set_pending_plan(&mut self, swap: PlanSwap) {
        self.engine.set_pending_plan(swap.evaluator, swap.engine);
    }

    /// The state to resume the running session from, after a server restart.
    pub fn snapshot(&self) -> Option<SessionSnapshot> {
        self.engine.snapshot()
    }

    /// Offers a saved session to the next telegram (see [`Engine::offer_resume`]).
    pub fn offer_resume(&mut self, snapshot: SessionSnapshot) {
        self.engine.offer_resume(snapshot);
    }

    /// The controller's config.
    pub fn ethernet(&self) -> &EthernetConfig {
        &self.ethernet
    }

    /// The engine (counters, state).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Asks the engine to ramp out.
    pub fn request_stop(&mut self) {
        self.engine.request_stop();
    }

    /// Ends the session (the controller has gone): the next telegram starts from zero.
    pub fn end_session(&mut self) {
        self.engine.end_session();
    }

    /// The counters.
    pub fn counters(&self) -> &CoreCounters {
        &self.counters
    }

    /// Handles one datagram from the controller; on [`Handled::Reply`] the reply is in `out`
    /// (cleared first; reuse it across calls so that no allocation happens per cycle).
    pub fn handle(&mut self, datagram: &[u8], out: &mut Vec<u8>) -> Handled {
        self.counters.datagrams += 1;
        out.clear();
        let layout = self.ethernet.send_layout();
        let (ipoc, input, degraded, delay) = match layout.parse(datagram, Root::Rob, &mut self.rob)
        {
            Ok(t) => {
                let applied = self.applied.and_then(|slots| {
                    let mut a = [0.0; 6];
                    for i in 0..6 {
                        a[i] = match slots[i] {
                            Some(s) => self.rob.get(s)?,
                            None => 0.0,
                        };
                    }
                    Some(a)
                });
                let delay = self
                    .delay
                    .and_then(|s| self.rob.get(s))
                    .filter(|d| d.is_finite() && *d >= 0.0 && *d <= 1e15 && d.fract() == 0.0)
                    .map(|d| d as u64);
                (
                    t.ipoc,
                    CycleInput {
                        ipoc: t.ipoc,
                        position: self.rob.get(self.source),
                        applied,
                    },
                    false,
                    delay,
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
                    (true, Some(ipoc)) => (
                        ipoc,
                        CycleInput {
                            ipoc,
                            position: None,
                            applied: None,
                        },
                        true,
                        None,
                    ),
                    _ => {
                        self.counters.rejected += 1;
                        return Handled::Rejected(e);
                    }
                }
            }
        };
        match self.engine.check_ipoc(ipoc) {
            IpocCheck::Stale => {
                self.counters.ignored_stale += 1;
                return Handled::Ignored {
                    ipoc,
                    reason: Ignored::Stale,
                };
            }
            IpocCheck::Discontinuity => {
                // Before the step is learned, the largest real one (12 ms IPO cycles) is assumed.
                let window = self.engine.ipoc_window().unwrap_or(
                    self.engine
                        .config()
                        .restart_gap_cycles
                        .saturating_mul(MAX_IPOC_STEP),
                );
                let confirmed = self
                    .candidate
                    .is_some_and(|c| ipoc > c && ipoc - c <= window);
                if !confirmed {
                    self.candidate = Some(ipoc);
                    self.counters.ignored_unconfirmed += 1;
                    return Handled::Ignored {
                        ipoc,
                        reason: Ignored::Unconfirmed,
                    };
                }
                self.candidate = None;
            }
            IpocCheck::NoSession | IpocCheck::Duplicate | IpocCheck::Continues => {
                self.candidate = None;
            }
        }
        if self.ethernet.only_send() {
            self.engine.step_with_delay(&input, delay);
            return Handled::NoReplyExpected { ipoc };
        }
        let output = self.engine.step_with_delay(&input, delay);
        for i in 0..6 {
            if let Some(slot) = self.correction[i] {
                // Engine values are finite and within limits; set() cannot fail on them.
                let _ = self.sen.set(slot, output.values[i]);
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
    let text = std::str::from_utf8(&rest[..end]).ok()?.trim();
    if text.is_empty() || text.len() > 20 || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    text.parse().ok()
}
