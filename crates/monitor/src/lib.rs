//! Watching a session live, off the real-time path.
//!
//! The real-time loop owns a [`Publisher`] and makes one call per answered cycle,
//! [`Publisher::publish`], with a small `Copy` [`CycleRecord`] and the loop's [`Counts`]: a
//! fixed number of atomic stores into a preallocated ring, no allocation, no lock, never
//! waiting for a reader. Readers ([`Feed`], [`Reader`]) that fall more than a ring behind lose
//! the oldest records and count them.
//!
//! [`Monitor::start`] runs a tokio runtime on its own threads that reads the [`Feed`] and
//! serves, bound to loopback unless asked otherwise, read-only:
//!
//! - `/`: the status page (HTML and script embedded in the binary, no CDN): live plots of the
//!   correction per axis against the path parameter with the plan's curve behind, the
//!   simulator's deviation, the turnaround histogram, the counters, the session state, the
//!   plan and configuration with their SHA-256;
//! - `/events`: a server-sent-events stream of samples at `stream_hz` (25 Hz by default);
//! - `/metrics`: Prometheus text format; `/status`: JSON; `/plan`: the plan's correction
//!   curve; `/history`: the samples kept for a page opened mid-run;
//! - optionally one JSON datagram per record over UDP (PlotJuggler's UDP server).
//!
//! ```
//! use monitor::{Counts, CycleRecord, Monitor, MonitorInfo, MonitorOptions};
//!
//! let (mut publisher, feed) = monitor::channel(monitor::DEFAULT_CAPACITY);
//! let options = MonitorOptions {
//!     listen: Some("127.0.0.1:0".parse().unwrap()),
//!     ..MonitorOptions::default()
//! };
//! let mon = Monitor::start(feed, MonitorInfo::new("example"), options)?;
//! println!("{}", mon.startup_line());
//! // On the real-time thread, once per answered cycle:
//! let record = CycleRecord { ipoc: 1000, turnaround_ns: 25_000, ..CycleRecord::default() };
//! publisher.publish(&record, &Counts { cycles: 1, ..Counts::default() });
//! mon.stop();
//! # Ok::<(), monitor::MonitorError>(())
//! ```

#![warn(missing_docs)]

mod feed;
mod info;
mod metrics;
mod record;
mod ring;
mod server;
mod stats;

pub use feed::{DEFAULT_CAPACITY, Feed, Publisher, Reader, channel};
pub use info::{Fingerprint, MonitorInfo, PlanCurve};
pub use record::{Counts, CycleRecord, Deviation, SessionState};
/// The engine's flags of a cycle, as carried in [`CycleRecord::flags`].
pub use rsi_proto::CycleFlags;
pub use server::{DEFAULT_LISTEN, Monitor, MonitorError, MonitorOptions};
pub use stats::{HistogramSnapshot, TURNAROUND_BOUNDS_NS};
