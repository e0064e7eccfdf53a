//! rsi-proto: the KUKA RSI (RobotSensorInterface) protocol core of fsw-rsi, sans-IO.
//!
//! No sockets, no clocks, no threads: byte strings in and out, the time and the sender passed
//! in by the caller (in the manner of quinn-proto). The UDP loop, the settings file, recording
//! and replay are in `rsi-server`; the simulated controller (`sim-robot`) uses this crate's
//! codec directly.
//!
//! - [`protocol`]: `RSI_EthernetConfig.xml` and the `<Rob>`/`<Sen>` telegrams, parsed and
//!   written without heap allocation;
//! - [`ipoc`]: the controller's clock: how a telegram's IPOC relates to the session;
//! - [`engine`]: the correction engine and its safety envelope, counted in controller cycles;
//! - [`session`]: one controller session, `handle(now, from, datagram, out)`: the peer lock,
//!   the session timeout, plan swaps, a `<Rob>` datagram in and a `<Sen>` datagram out;
//! - [`state`]: the state a restarted server resumes from, and its record;
//! - [`time`]: the caller's monotonic time.
//!
//! Units at every edge are the controller's: x, y, z in mm and A, B, C in degrees (KUKA ABC),
//! base frame unless the RSI context says otherwise.
//!
//! ```
//! use rsi_proto::{EngineConfig, EthernetConfig, Handled, RsiCore, Timestamp};
//!
//! let plan = plan::paper_plan();
//! let mut core = RsiCore::new(
//!     EthernetConfig::default_imfree(),
//!     plan::PlanEvaluator::new(&plan),
//!     EngineConfig::from_plan(&plan),
//!     Default::default(),
//! )?;
//! let controller = "192.168.1.10:60000".parse().unwrap();
//! let telegram = br#"<Rob Type="KUKA"><RIst X="1500.0" Y="2005.0" Z="880.0" A="0" B="0" C="0"/><IPOC>1000</IPOC></Rob>"#;
//! let mut reply = Vec::new();
//! let handled = core.handle(Timestamp::ZERO, controller, telegram, &mut reply);
//! assert!(matches!(handled, Handled::Reply { ipoc: 1000, .. }));
//! assert!(reply.starts_with(b"<Sen Type=\"ImFree\">"));
//! # Ok::<(), rsi_proto::CoreError>(())
//! ```

#![warn(missing_docs)]

pub mod engine;
pub mod ipoc;
pub mod joint;
pub mod online;
pub mod protocol;
pub mod session;
pub mod state;
pub mod time;

pub use engine::{
    AxisLimit, CorrectionMode, CorrectionSpace, CycleFlags, CycleInput, CycleOutput, Engine,
    EngineConfig, EngineCounters, Envelope,
};
pub use ipoc::{Continuity, Ignored, IpocTracker, IpocVerdict};
pub use protocol::{EthernetConfig, Root};
pub use session::{
    ControllerFilter, CoreConfig, CoreCounters, CoreError, CoreEvent, Handled, PeerPolicy,
    PlanSwap, RsiCore, correction_space, has_correction_element, joint_correction_element,
};
pub use state::SessionSnapshot;
pub use time::Timestamp;
