//! The protocol core's tests, one binary (one link on CI): the Ethernet config reader, the
//! telegram codec and its properties, allocation counts, the engine, the IPOC tracker, the
//! session core (faults, resumes, plan swaps, time on an injected clock) and the hostile-input
//! catalogue.

#[global_allocator]
static ALLOC: test_support::CountingAllocator = test_support::CountingAllocator;

mod alloc;
mod clock;
mod configs;
mod differential;
mod engine;
mod hostile;
mod joint;
mod online;
mod props;
mod session;
mod support;
mod telegram;
