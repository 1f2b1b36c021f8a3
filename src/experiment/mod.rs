//! Experiments: scenarios and the scenes they describe.

pub mod compare;
pub mod dataset;
pub mod evaluate;
pub mod placement;
pub mod report;
pub mod results;
pub mod run;
pub mod scenario;
pub mod setup;
pub mod streams;
pub mod sweep;
pub mod trial;

pub use scenario::{Scenario, ScenarioError};
