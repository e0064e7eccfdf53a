//! The capture crate's tests, one binary: formats and byte orders, fuzzing of the reader,
//! the recorder (and that it does not allocate), write-read round trips, truncated files, and
//! interoperability with Wireshark's tools.

#[global_allocator]
static ALLOC: test_support::CountingAllocator = test_support::CountingAllocator;

mod common;
mod formats;
mod fuzz;
mod recorder;
mod recorder_alloc;
mod roundtrip;
mod truncation;
mod tshark_interop;
