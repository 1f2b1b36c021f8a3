//! The integration tests, one binary (as ripgrep's `tests/tests.rs`), grouped by area.

mod bop_eval;
mod cameras;
mod common;
mod contacts;
mod estimation;
mod experiments;
mod foundation;
#[cfg(feature = "mujoco-gl")]
mod gl;
mod grasping;
mod hardening;
mod motion;
mod physics_bugs;
mod protocol;
mod rapier;
mod records;
mod scenario_errors;
mod scenario_fuzz;
mod seams;
mod segmentation;
mod synthesis;
mod tolerance;
mod trials;
