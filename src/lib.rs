//! grasp-testbed: simulated grasp experiments with 6D pose from 2D silhouettes.
//!
//! The pipeline, in data-flow order (see `ARCHITECTURE.md`): [`sim`] holds the physics seam
//! ([`sim::Physics`]) and its MuJoCo engine, and renders a world's state into camera images
//! with the engine-free [`render`] core; [`segmentation`] turns images into masks;
//! [`estimator`] turns masks into poses; [`grasp`] plans and executes grasps through the
//! seam; [`experiment`] runs scenarios and reports on them. The command line and the rerun
//! recording of runs are the binary's (`cli/`), not the library's. [`geometry`], [`models`], [`metrics`], [`bop`] and [`names`] are shared by all
//! stages and know nothing of MuJoCo.
#![warn(missing_docs)]

pub mod bop;
pub mod estimator;
pub mod experiment;
pub mod geometry;
pub mod grasp;
pub mod metrics;
pub mod models;
pub mod names;
pub mod render;
pub mod segmentation;
pub mod sim;
