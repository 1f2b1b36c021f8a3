//! Experiments: scenarios, the trials they run, and what is made of the results.
//!
//! Entry points:
//! - [`Scenario::load`] ([`scenario`]): a strict TOML experiment, `--set` overrides
//!   ([`scenario::Override`]) and its `[sweep]` grid ([`sweep::plan`], [`sweep::SweepIndex`]).
//! - [`setup::build_objects`] and [`setup::build_scene`]: the object models and the compiled
//!   MuJoCo scene of a scenario.
//! - [`trial::run_trial`] with a [`trial::TrialContext`]: one trial (place, settle, look,
//!   segment, estimate, grasp, judge) on a [`trial::TrialWorker`]'s engine, with any
//!   [`crate::segmentation::Segmenter`], [`crate::grasp::GraspPlanner`] and
//!   [`trial::TrialObserver`]; a [`trial::TrialRecord`] comes out.
//! - [`run::run`], [`run::run_selected`], [`run::run_observed`]: every trial of a scenario on
//!   all cores, deterministic whatever the thread count; [`run::summarize`].
//! - [`results::run_to_dir`]: a results folder (manifest, appended `trials.jsonl`, resume).
//! - [`report::report_dir`] (pose accuracy against grasp outcome), [`compare`] (the regression
//!   gate), [`evaluate`] (pose-estimation evaluation on BOP data or the synthetic protocol),
//!   [`dataset::write_dataset`] (BOP datasets).
//! - [`placement`]: table and free poses, several objects kept apart; [`streams`]: one random
//!   stream per (seed, item, purpose).

pub mod compare;
pub mod dataset;
pub mod evaluate;
pub mod friction;
pub mod perturb;
pub mod placement;
pub mod report;
pub mod results;
pub mod run;
pub mod scenario;
pub mod seg_data;
pub mod setup;
pub mod streams;
pub mod sweep;
pub mod tolerance;
pub mod train_seg;
pub mod trial;

pub use scenario::{Scenario, ScenarioError};
