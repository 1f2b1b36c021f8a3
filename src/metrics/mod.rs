//! Pose-error metrics, as in the BOP toolkit (`bop_toolkit_lib/pose_error.py`), and summaries
//! of their per-object results.
//!
//! Poses map the model frame to the camera (or world) frame; units are SI (metres, radians),
//! except MSPD in pixels.
//!
//! - [`pose_error`]: [`add`] (ADD), [`adds`] (ADD-S over a [`NearestNeighbours`] tree built once
//!   per model; [`adds_brute`] is the O(n²) reference), [`mssd`], [`mspd`], [`vsd`] (on
//!   [`DepthWindow`]s),
//!   [`translation_error`] and [`rotation_error`].
//! - [`summary`]: [`Stats`] (n, mean, population std, median), [`success_rate`] at a
//!   threshold, and [`wilson_interval`] for that rate.
//! - [`logistic`]: [`fit_logistic`], success against pose error (Firth's logistic regression).
//! - [`tolerance`]: [`tolerance::fit_tolerance`], success against an injected error's
//!   magnitude and the magnitude tolerated at 90 % and 50 % success, with bootstrap intervals.

pub mod logistic;
pub mod pose_error;
pub mod summary;
pub mod tolerance;

pub use logistic::{LogisticFit, fit_logistic};
pub use pose_error::{
    BOP_VSD_DELTA_M, BOP_VSD_TAUS, DepthWindow, NearestNeighbours, add, adds, adds_brute, mspd, mssd, rotation_error,
    translation_error, vsd,
};
pub use summary::{Stats, Z_95, success_rate, wilson_interval};
