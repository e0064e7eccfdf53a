//! The whole per-cycle path (parse, engine with its envelope and Delay feedback, write) makes
//! no heap allocation in steady state: a counting global allocator over 10,000 cycles.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use rsi_proto::engine::EngineConfig;
use rsi_proto::protocol::EthernetConfig;
use rsi_proto::session::{CoreConfig, Handled, RsiCore};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const TELEGRAM: &str =
    include_str!("../../../testdata/rsi-configs/kuka-rsi_MathiasBalling/kr10_monitor_first.xml");

#[test]
fn ten_thousand_cycles_without_allocation() {
    let plan = plan::paper_plan();
    let mut core = RsiCore::new(
        EthernetConfig::default_imfree(),
        plan::PlanEvaluator::new(&plan),
        EngineConfig::from_plan(&plan),
        CoreConfig::default(),
    )
    .unwrap();
    // Telegrams prepared up front: IPOC +4 a cycle, x moving along the seam.
    let telegrams: Vec<Vec<u8>> = (0..10_100u64)
        .map(|k| {
            TELEGRAM
                .replace(
                    "<IPOC>3312758</IPOC>",
                    &format!("<IPOC>{}</IPOC>", 3_312_758 + 4 * k),
                )
                .replace(
                    "X=\"392.5202\"",
                    &format!("X=\"{:.4}\"", 1500.0 - 0.05 * k as f64),
                )
                .into_bytes()
        })
        .collect();
    let mut out = Vec::with_capacity(4096);
    for t in &telegrams[..100] {
        assert!(matches!(core.handle(t, &mut out), Handled::Reply { .. }));
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut replies = 0;
    for t in &telegrams[100..] {
        if let Handled::Reply { .. } = core.handle(t, &mut out) {
            replies += 1;
        }
    }
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(replies, 10_000);
    assert_eq!(allocations, 0, "{allocations} allocations in 10,000 cycles");
    // The counter is live.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(
        ALLOCATIONS.load(Ordering::Relaxed) > before + allocations,
        "{v:?}"
    );
}
