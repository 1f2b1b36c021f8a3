//! Logging runs to rerun: each trial under `trials/NNNN/` on the `sim_time` timeline (and the
//! `trial` sequence), the run's running totals under `summary/`; a sweep's grid points each
//! under `sweep/NN/`. See the README's "Watching runs in rerun" for the views.

pub mod rerun_log;

pub use rerun_log::RerunLog;
