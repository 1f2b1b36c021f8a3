//! A binary built without the `rerun` feature: `--rrd` and `--connect` are errors that say so.
//! The recording type has no value, so nothing can log by mistake.

use std::path::Path;

use grasp_testbed::experiment::trial::{TrialObserver, TrialRecord};

/// A rerun sink could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("rerun: {0}")]
pub struct LogError(pub String);

/// A recording that cannot exist in this build.
#[derive(Clone)]
pub struct RerunLog(std::convert::Infallible);

fn disabled() -> LogError {
    LogError("this grasp-testbed was built without the `rerun` feature (cargo build --features rerun)".into())
}

impl RerunLog {
    /// Always an error in this build.
    pub fn save(_: &Path, _: &[String]) -> Result<RerunLog, LogError> {
        Err(disabled())
    }

    /// Always an error in this build.
    pub fn connect(_: Option<&str>, _: &[String]) -> Result<RerunLog, LogError> {
        Err(disabled())
    }

    /// Unreachable: no recording exists.
    pub fn for_sweep_point(&self, _: usize, _: &str) -> RerunLog {
        match self.0 {}
    }

    /// Unreachable: no recording exists.
    pub fn observer(&self, _: usize) -> Box<dyn TrialObserver> {
        match self.0 {}
    }

    /// Unreachable: no recording exists.
    pub fn finished(&self, _: &TrialRecord) {
        match self.0 {}
    }

    /// Unreachable: no recording exists.
    pub fn flush(&self) -> Result<Vec<String>, LogError> {
        match self.0 {}
    }
}
