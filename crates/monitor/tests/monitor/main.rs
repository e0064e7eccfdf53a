//! The monitor crate's tests, one binary: the ring (torn records, misses, allocations), the
//! HTTP side fed by a fake 250 Hz producer (metrics, status, stream, many clients, a client
//! that leaves mid-stream, read-only), and the page in a real headless browser.

#[global_allocator]
static ALLOC: test_support::CountingAllocator = test_support::CountingAllocator;

mod browser;
mod fake;
mod record;
mod ring;
mod server;
