//! The bezier crate's tests, one test binary (one link on CI); what each module checks is in
//! `crates/bezier/tests/README.md`.

mod accuracy_sweep;
mod no_alloc;
mod parametrisation;
mod properties;
mod recovery;
mod serde_format;
