//! The faults crate's tests, one binary: the hostile-input properties (proptest), the UDP
//! proxy against an echo server, and the fault model in process between the simulated cell
//! and the session core.

#[global_allocator]
static ALLOC: test_support::CountingAllocator = test_support::CountingAllocator;

mod in_process;
mod props;
mod proxy;
