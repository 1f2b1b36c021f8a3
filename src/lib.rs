//! grasp-testbed: simulated grasp experiments with 6D pose from 2D silhouettes.
//!
//! The pipeline, in data-flow order (see `ARCHITECTURE.md`):
//! [`sim`] composes and steps the MuJoCo scene, [`render`] turns its state into camera
//! images, and [`experiment`] holds the scenarios that drive everything. [`geometry`] and
//! [`models`] are shared by all stages and know nothing of MuJoCo.
#![warn(missing_docs)]

pub mod bop;
pub mod estimator;
pub mod experiment;
pub mod geometry;
pub mod grasp;
#[cfg(feature = "rerun")]
pub mod logging;
pub mod metrics;
pub mod models;
pub mod names;
pub mod render;
pub mod segmentation;
pub mod sim;
