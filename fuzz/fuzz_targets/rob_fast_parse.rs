//! Fuzz target: a `<Rob>` (or `<Sen>`) datagram through the single-pass scanner and the general
//! tokenizer it falls back to: the same telegram or error, the same values.
//! The property is `faults::props::rob_fast_parse` (crates/faults/src/props.rs); a broken
//! property panics, which libFuzzer reports as a crash.

#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = faults::props::rob_fast_parse(data) {
        panic!("rob_fast_parse: {e}");
    }
});
