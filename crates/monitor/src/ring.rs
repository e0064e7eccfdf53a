//! A single-producer, many-reader ring of [`CycleRecord`]s, sequence-numbered per slot (a
//! seqlock per slot): the writer never waits for a reader and never allocates; a reader that
//! falls more than the ring's capacity behind loses the oldest records and counts them.
//!
//! Why written here: the crates of this shape either make the writer wait for slow readers
//! (`bus`), are single-consumer (`ringbuf`, `rtrb`), or take a lock on send
//! (`tokio::sync::broadcast`); `crossbeam`'s `AtomicCell` of a large value falls back to a
//! global lock that a reader may hold. The record is stored as 64-bit atomic words written and
//! read with relaxed ordering between the slot's sequence stores and fences (the seqlock
//! pattern of Boehm, "Can seqlocks get along with programming language memory models?",
//! MSPC 2012, as `crossbeam`'s `SeqLock` does it), so there is no `unsafe` and no data race:
//! a torn read is detected by the sequence and discarded.
//!
//! Slot `n % capacity` holds record `n`: its sequence is `2n + 1` while record `n` is being
//! written and `2n + 2` once it is complete.

use std::sync::atomic::{AtomicU64, Ordering, fence};

use crate::record::{CycleRecord, WORDS};

struct Slot {
    seq: AtomicU64,
    words: [AtomicU64; WORDS],
}

impl Slot {
    fn new() -> Self {
        Self {
            seq: AtomicU64::new(0),
            words: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

/// Why record `n` could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ReadError {
    /// Not written yet.
    NotYet,
    /// Overwritten by a later record (or being overwritten while it was read).
    Overwritten,
}

/// The ring itself: preallocated slots and the count of records published.
pub(crate) struct Ring {
    slots: Box<[Slot]>,
    mask: u64,
    /// Records published so far (the next record's number); stored after the record.
    head: AtomicU64,
}

impl Ring {
    /// A ring of `capacity` slots, rounded up to a power of two (at least 2).
    pub(crate) fn new(capacity: usize) -> Self {
        let cap = capacity.max(2).next_power_of_two();
        Self {
            slots: (0..cap).map(|_| Slot::new()).collect(),
            mask: cap as u64 - 1,
            head: AtomicU64::new(0),
        }
    }

    pub(crate) fn capacity(&self) -> u64 {
        self.mask + 1
    }

    /// Records published so far.
    pub(crate) fn published(&self) -> u64 {
        self.head.load(Ordering::Acquire)
    }

    fn slot(&self, n: u64) -> &Slot {
        // The mask keeps the index below the slice's length (a power of two).
        &self.slots[(n & self.mask) as usize]
    }

    /// Writes record number `n` (the caller is the only writer and passes 0, 1, 2, ... in turn).
    #[inline]
    pub(crate) fn write(&self, n: u64, record: &CycleRecord) {
        let words = record.to_words();
        let slot = self.slot(n);
        slot.seq.store(2 * n + 1, Ordering::Relaxed);
        // Orders the odd sequence before the words: a reader that sees any new word sees the
        // odd (or a later) sequence on its second look.
        fence(Ordering::Release);
        for (w, v) in slot.words.iter().zip(words) {
            w.store(v, Ordering::Relaxed);
        }
        slot.seq.store(2 * n + 2, Ordering::Release);
        self.head.store(n + 1, Ordering::Release);
    }

    /// Reads record number `n`, if it is still there and was not torn.
    #[inline]
    pub(crate) fn read(&self, n: u64) -> Result<CycleRecord, ReadError> {
        let slot = self.slot(n);
        let want = 2 * n + 2;
        let s1 = slot.seq.load(Ordering::Acquire);
        if s1 < want {
            return Err(ReadError::NotYet);
        }
        if s1 > want {
            return Err(ReadError::Overwritten);
        }
        let mut words = [0u64; WORDS];
        for (v, w) in words.iter_mut().zip(&slot.words) {
            *v = w.load(Ordering::Relaxed);
        }
        // Orders the words before the second look at the sequence.
        fence(Ordering::Acquire);
        if slot.seq.load(Ordering::Relaxed) != s1 {
            return Err(ReadError::Overwritten);
        }
        Ok(CycleRecord::from_words(&words))
    }

    /// The latest complete record, if any (retried if the writer laps it while it is read,
    /// which takes a full ring of records meanwhile).
    pub(crate) fn latest(&self) -> Option<CycleRecord> {
        for _ in 0..4 {
            let head = self.published();
            if head == 0 {
                return None;
            }
            if let Ok(r) = self.read(head - 1) {
                return Some(r);
            }
        }
        None
    }
}
