//! rsi-proto: the KUKA RSI (RobotSensorInterface) protocol core of fsw-rsi, sans-IO.
//!
//! No sockets, no clocks, no threads: byte strings in and out, time passed in by the caller
//! (in the manner of quinn-proto). The UDP loop, the settings file, recording and replay are
//! in `rsi-server`; the simulated controller (`sim-robot`) uses this crate's codec directly.
//!
//! - [`protocol`]: `RSI_EthernetConfig.xml` and the `<Rob>`/`<Sen>` telegrams, parsed and
//!   written without heap allocation;
//! - [`engine`]: the correction engine and its safety envelope, counted in controller cycles;
//! - [`session`]: one controller session, a `<Rob>` datagram in and a `<Sen>` datagram out.
//!
//! Units at every edge are the controller's: x, y, z in mm and A, B, C in degrees (KUKA ABC),
//! base frame unless the RSI context says otherwise.

#![warn(missing_docs)]

pub mod engine;
pub mod protocol;
pub mod session;

pub use engine::{AxisLimit, CorrectionMode, CycleFlags, CycleOutput, Engine, EngineConfig};
pub use protocol::{EthernetConfig, Root};
pub use session::{CoreConfig, CoreError, Handled, Ignored, PlanSwap, RsiCore};
