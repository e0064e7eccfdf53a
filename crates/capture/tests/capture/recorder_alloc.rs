//! `RecorderHandle::record` allocates nothing in steady state, whether it queues or drops
//! (the binary's counting allocator counts only the calling thread, so the writer thread's work
//! is not counted).

use std::io;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::common::{addr, bytes};
use capture::{Datagram, Recorder, RecorderOptions};

fn allocations_in(f: impl FnOnce()) -> u64 {
    test_support::allocations_in(f).1
}

#[test]
fn record_does_not_allocate_in_steady_state() {
    // the counter counts
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(vec![0u8; 16]))),
        1
    );
    let capacity = 64;
    let options = RecorderOptions {
        queue_capacity: capacity,
        ..RecorderOptions::default()
    };
    let (handle, recorder) =
        Recorder::spawn_with(options, |_| Ok((io::sink(), PathBuf::from("null")))).unwrap();
    let ds: Vec<Datagram> = (0..capacity as u64)
        .map(|i| Datagram {
            timestamp_ns: i,
            src: addr("10.0.0.1:50000"),
            dst: addr("10.0.0.2:49152"),
            payload: bytes(i, 300 + i as usize * 20),
        })
        .collect();
    let drain = || {
        let deadline = Instant::now() + Duration::from_secs(10);
        while handle.stats().written < handle.stats().queued {
            assert!(Instant::now() < deadline, "writer stuck");
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    // Warm-up: every slot used once (the channels' and waker's lazy state set up).
    for _ in 0..3 {
        for d in &ds {
            assert!(handle.record(d.as_ref()));
        }
        drain();
    }
    let mut queued = 0;
    let n = allocations_in(|| {
        for d in &ds {
            queued += u64::from(handle.record(d.as_ref()));
        }
    });
    assert_eq!(queued, capacity as u64, "all slots were free");
    assert_eq!(n, 0, "allocations in {capacity} queued record() calls");

    // With every slot in flight (no drain in between), records are dropped: no allocation
    // there either.
    drain();
    for d in &ds {
        assert!(handle.record(d.as_ref()));
    }
    let before = handle.stats().dropped;
    let n = allocations_in(|| {
        for d in &ds {
            handle.record(d.as_ref());
        }
    });
    assert_eq!(n, 0, "allocations in record() calls that may drop");
    // ... and it sees allocations on this path: a payload longer than any slot has held
    // grows that slot.
    drain();
    let long = Datagram {
        payload: vec![7; 4096],
        ..ds[0].clone()
    };
    assert!(allocations_in(|| assert!(handle.record(long.as_ref()))) >= 1);
    let summary = recorder.finish().unwrap();
    assert_eq!(summary.dropped, handle.stats().dropped);
    assert!(summary.dropped >= before);
}
