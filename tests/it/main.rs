//! The integration tests, one binary (as ripgrep's `tests/tests.rs`), grouped by area.

mod common;
mod foundation;
mod scenario_errors;
