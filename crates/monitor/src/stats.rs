//! The loop's counters and the turnaround histogram as atomics: the single writer stores,
//! readers load, nobody locks.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;

use crate::record::{Counts, SessionState};

/// Upper bounds (inclusive) of the turnaround histogram's buckets, ns: 1, 2, 3, 5, 7 per
/// decade from 1 µs to 100 ms; turnarounds above the last bound fall in the `+Inf` bucket.
pub const TURNAROUND_BOUNDS_NS: [u64; 26] = [
    1_000,
    2_000,
    3_000,
    5_000,
    7_000,
    10_000,
    20_000,
    30_000,
    50_000,
    70_000,
    100_000,
    200_000,
    300_000,
    500_000,
    700_000,
    1_000_000,
    2_000_000,
    3_000_000,
    5_000_000,
    7_000_000,
    10_000_000,
    20_000_000,
    30_000_000,
    50_000_000,
    70_000_000,
    100_000_000,
];

const BUCKETS: usize = TURNAROUND_BOUNDS_NS.len() + 1;

/// Adds one to a counter only this thread writes: a load and a store, no locked instruction.
#[inline]
fn bump(c: &AtomicU64, by: u64) {
    c.store(
        c.load(Ordering::Relaxed).wrapping_add(by),
        Ordering::Relaxed,
    );
}

/// The turnaround histogram: per-bucket counts (not cumulative) and the sum.
pub(crate) struct Histogram {
    buckets: [AtomicU64; BUCKETS],
    sum_ns: AtomicU64,
}

impl Histogram {
    pub(crate) fn new() -> Self {
        Self {
            buckets: std::array::from_fn(|_| AtomicU64::new(0)),
            sum_ns: AtomicU64::new(0),
        }
    }

    /// Counts one turnaround (single writer).
    #[inline]
    pub(crate) fn record(&self, ns: u64) {
        let i = TURNAROUND_BOUNDS_NS.partition_point(|&b| b < ns);
        bump(&self.buckets[i], 1);
        bump(&self.sum_ns, ns);
    }

    pub(crate) fn snapshot(&self) -> HistogramSnapshot {
        let counts: Vec<u64> = self
            .buckets
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .collect();
        HistogramSnapshot {
            bounds_ns: TURNAROUND_BOUNDS_NS.to_vec(),
            count: counts.iter().sum(),
            counts,
            sum_ns: self.sum_ns.load(Ordering::Relaxed),
        }
    }
}

/// The turnaround histogram at one moment.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct HistogramSnapshot {
    /// Upper bounds of the buckets, ns ([`TURNAROUND_BOUNDS_NS`]).
    pub bounds_ns: Vec<u64>,
    /// Turnarounds per bucket (not cumulative): one more entry than `bounds_ns`, the last for
    /// turnarounds above the last bound.
    pub counts: Vec<u64>,
    /// Turnarounds counted (the sum of `counts`).
    pub count: u64,
    /// Sum of the turnarounds, ns.
    pub sum_ns: u64,
}

impl HistogramSnapshot {
    /// The upper bound of the bucket holding quantile `q` (0..=1), ns; `None` when empty or in
    /// the `+Inf` bucket.
    pub fn quantile_bound_ns(&self, q: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let rank = (q.clamp(0.0, 1.0) * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return self.bounds_ns.get(i).copied();
            }
        }
        None
    }
}

/// The counters the loop stores and the monitor's own counts.
pub(crate) struct Gauges {
    cycles: AtomicU64,
    late: AtomicU64,
    rejected: AtomicU64,
    foreign: AtomicU64,
    limited: AtomicU64,
    held: AtomicU64,
    sessions: AtomicU64,
    state: AtomicU64,
}

impl Gauges {
    pub(crate) fn new() -> Self {
        let z = || AtomicU64::new(0);
        Self {
            cycles: z(),
            late: z(),
            rejected: z(),
            foreign: z(),
            limited: z(),
            held: z(),
            sessions: z(),
            state: z(),
        }
    }

    #[inline]
    pub(crate) fn store(&self, c: &Counts) {
        let r = Ordering::Relaxed;
        self.cycles.store(c.cycles, r);
        self.late.store(c.late, r);
        self.rejected.store(c.rejected, r);
        self.foreign.store(c.foreign, r);
        self.limited.store(c.limited, r);
        self.held.store(c.held, r);
        self.sessions.store(c.sessions, r);
        self.state.store(c.state.code(), r);
    }

    pub(crate) fn load(&self) -> Counts {
        let r = Ordering::Relaxed;
        Counts {
            cycles: self.cycles.load(r),
            late: self.late.load(r),
            rejected: self.rejected.load(r),
            foreign: self.foreign.load(r),
            limited: self.limited.load(r),
            held: self.held.load(r),
            sessions: self.sessions.load(r),
            state: SessionState::from_code(self.state.load(r)),
        }
    }
}
