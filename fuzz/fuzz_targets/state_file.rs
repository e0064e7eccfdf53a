//! Fuzz target: the state file a restarted server reads (crates/rsi-proto/src/state.rs).
//! The property is `faults::props::state_file` (crates/faults/src/props.rs); a broken property
//! panics, which libFuzzer reports as a crash.

#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = faults::props::state_file(data) {
        panic!("state_file: {e}");
    }
});
