//! The two ends: the [`Publisher`] the real-time loop owns, and the [`Feed`] the readers share.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::record::{Counts, CycleRecord};
use crate::ring::{ReadError, Ring};
use crate::stats::{Gauges, Histogram, HistogramSnapshot};

/// The ring's default capacity: 4096 records, 16 s of 4 ms cycles.
pub const DEFAULT_CAPACITY: usize = 4096;

pub(crate) struct Shared {
    pub(crate) ring: Ring,
    pub(crate) gauges: Gauges,
    pub(crate) turnaround: Histogram,
    /// Records that readers of this feed lost (fell a ring behind), summed over readers.
    pub(crate) missed: AtomicU64,
}

/// Makes the ring (preallocated here, off the real-time thread) and its two ends. `capacity`
/// is rounded up to a power of two ([`DEFAULT_CAPACITY`] is a good choice).
pub fn channel(capacity: usize) -> (Publisher, Feed) {
    let shared = Arc::new(Shared {
        ring: Ring::new(capacity),
        gauges: Gauges::new(),
        turnaround: Histogram::new(),
        missed: AtomicU64::new(0),
    });
    (
        Publisher {
            shared: shared.clone(),
            next: 0,
        },
        Feed { shared },
    )
}

/// The real-time loop's end: the only writer. Every call is a fixed number of atomic stores:
/// no allocation, no lock, no system call, never waits for a reader.
pub struct Publisher {
    shared: Arc<Shared>,
    next: u64,
}

impl std::fmt::Debug for Publisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("published", &self.next)
            .finish()
    }
}

impl Publisher {
    /// One call per answered cycle: the cycle's record into the ring, its turnaround into the
    /// histogram, and the loop's counters and state.
    #[inline]
    pub fn publish(&mut self, record: &CycleRecord, counts: &Counts) {
        self.shared.ring.write(self.next, record);
        self.next += 1;
        self.shared.turnaround.record(record.turnaround_ns);
        self.shared.gauges.store(counts);
    }

    /// The counters and state alone, for a datagram that got no reply (rejected, foreign,
    /// ignored) or a session that timed out.
    #[inline]
    pub fn set_counts(&self, counts: &Counts) {
        self.shared.gauges.store(counts);
    }

    /// Records published so far.
    pub fn published(&self) -> u64 {
        self.next
    }
}

/// The readers' end: cheap to clone, `Send + Sync`; reading never disturbs the writer.
#[derive(Clone)]
pub struct Feed {
    pub(crate) shared: Arc<Shared>,
}

impl std::fmt::Debug for Feed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Feed")
            .field("published", &self.published())
            .field("capacity", &self.capacity())
            .finish()
    }
}

impl Feed {
    /// A reader that starts at the next record published.
    pub fn reader(&self) -> Reader {
        Reader {
            shared: self.shared.clone(),
            next: self.shared.ring.published(),
            missed: 0,
        }
    }

    /// A reader that starts at the oldest record still in the ring.
    pub fn reader_from_oldest(&self) -> Reader {
        let head = self.shared.ring.published();
        Reader {
            shared: self.shared.clone(),
            next: head.saturating_sub(self.shared.ring.capacity()),
            missed: 0,
        }
    }

    /// The latest record, if one was published.
    pub fn latest(&self) -> Option<CycleRecord> {
        self.shared.ring.latest()
    }

    /// The loop's counters and state as last stored.
    pub fn counts(&self) -> Counts {
        self.shared.gauges.load()
    }

    /// The turnaround histogram.
    pub fn turnaround(&self) -> HistogramSnapshot {
        self.shared.turnaround.snapshot()
    }

    /// Records published so far.
    pub fn published(&self) -> u64 {
        self.shared.ring.published()
    }

    /// The ring's capacity (records).
    pub fn capacity(&self) -> u64 {
        self.shared.ring.capacity()
    }

    /// Records the readers of this feed lost by falling a ring behind, summed over readers.
    pub fn missed(&self) -> u64 {
        self.shared.missed.load(Ordering::Relaxed)
    }
}

/// One reader's position in the ring. It reads every record in order while it keeps up; when
/// it falls more than the ring's capacity behind, it skips to the oldest records still there
/// and counts what it lost ([`Reader::missed`], also summed in [`Feed::missed`]).
pub struct Reader {
    shared: Arc<Shared>,
    next: u64,
    missed: u64,
}

impl std::fmt::Debug for Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader")
            .field("next", &self.next)
            .field("missed", &self.missed)
            .finish()
    }
}

impl Reader {
    /// The next record, or `None` when the reader has caught up with the writer.
    pub fn next_record(&mut self) -> Option<CycleRecord> {
        let Reader {
            shared,
            next,
            missed,
        } = self;
        let ring = &shared.ring;
        let cap = ring.capacity();
        let mut skip_to = |next: &mut u64, to: u64| {
            if to > *next {
                let lost = to - *next;
                *missed += lost;
                shared.missed.fetch_add(lost, Ordering::Relaxed);
                *next = to;
            }
        };
        loop {
            let head = ring.published();
            if *next >= head {
                return None;
            }
            if head - *next > cap {
                // Lapped: resume a quarter ring ahead of the oldest slot, which the writer
                // may be overwriting right now.
                skip_to(next, head - cap + cap / 4);
            }
            match ring.read(*next) {
                Ok(r) => {
                    *next += 1;
                    return Some(r);
                }
                Err(ReadError::Overwritten) => {
                    let head = ring.published();
                    let oldest_safe = (head.saturating_sub(cap) + cap / 4).min(head);
                    skip_to(next, (*next + 1).max(oldest_safe));
                }
                // `head` is stored after the record is complete, so this does not happen
                // for a record below it; treat it as caught up.
                Err(ReadError::NotYet) => return None,
            }
        }
    }

    /// Records this reader lost.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// The number of the next record it will read (records before it were read or missed).
    pub fn position(&self) -> u64 {
        self.next
    }
}
