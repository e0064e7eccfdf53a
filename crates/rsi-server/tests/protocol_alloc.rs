//! Zero heap allocation per cycle in steady state: parse the real 540-byte telegram and write
//! the RKorr reply 10,000 times under a counting global allocator (in its own test binary, so
//! that the allocator applies only here).

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::cell::Cell;
use std::path::Path;

use rsi_proto::protocol::{EthernetConfig, Root};

/// Counts allocations (alloc, alloc_zeroed, realloc) made by the thread that armed it.
struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the thread-locals may be gone while a thread exits.
    let armed = ARMED.try_with(Cell::get).unwrap_or(false);
    if armed {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: AllocLayout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: AllocLayout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> u64 {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    COUNT.with(Cell::get)
}

const REAL: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../testdata/rsi-configs/kuka-rsi_MathiasBalling/kr10_monitor_first.xml"
));

#[test]
fn parse_and_write_allocate_nothing_after_warm_up() {
    let config = EthernetConfig::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../testdata/rsi-configs/fsw-rsi/kr10_monitor_ethernet.xml"),
    )
    .unwrap();
    let (rob, sen) = (config.send_layout(), config.receive_layout());
    let mut received = rob.new_values();
    let mut reply = sen.new_values();
    let x = rob.slot("RIst.X").unwrap();
    let z = rob.slot("RIst.Z").unwrap();
    let corrections: Vec<_> = [
        "RKorr.X", "RKorr.Y", "RKorr.Z", "RKorr.A", "RKorr.B", "RKorr.C",
    ]
    .iter()
    .map(|t| sen.slot(t).unwrap())
    .collect();
    let mut out = Vec::new();
    let mut checksum = 0.0;
    let mut ipocs = 0u64;
    let mut cycle = |k: u64| {
        let t = rob.parse(REAL, Root::Rob, &mut received).unwrap();
        let (px, pz) = (received.get(x).unwrap(), received.get(z).unwrap());
        for (i, slot) in corrections.iter().enumerate() {
            // A value that changes every cycle, including negative ones and zeros.
            let v = (px - pz) * 1e-3 * (i as f64 - 2.5) + (k % 7) as f64 * 0.1 - 0.3;
            reply.set(*slot, v).unwrap();
        }
        sen.write(Root::Sen, config.sentype(), &reply, t.ipoc + k, &mut out, 4)
            .unwrap();
        checksum += out.len() as f64 + received.get(x).unwrap();
        ipocs += t.ipoc;
    };

    // Warm-up: the output buffer reaches its size.
    let warm_up = allocations(|| cycle(0));
    let steady = allocations(|| {
        for k in 1..=10_000 {
            cycle(k);
        }
    });
    assert_eq!(
        steady, 0,
        "allocations in 10,000 parse + write cycles after warm-up"
    );
    assert!(
        warm_up > 0,
        "the counter sees the first write's buffer allocation"
    );
    assert_eq!(ipocs, 3_312_758 * 10_001);
    assert!(checksum > 0.0);
    assert!(
        std::str::from_utf8(&out)
            .unwrap()
            .ends_with("<IPOC>3322758</IPOC></Sen>")
    );
}
