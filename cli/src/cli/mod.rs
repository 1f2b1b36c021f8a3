//! The command line: one file per subcommand, each a clap struct whose doc comment is its help.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod bench;
pub mod compare;
pub mod dataset;
pub mod eval;
pub mod render;
pub mod report;
pub mod run;
pub mod scene;
pub mod train_seg;

/// Simulated grasp experiments: a Kuka LWR 4+ with an SDH hand, two cameras, 6D pose from 2D silhouettes.
#[derive(Parser, Debug)]
#[command(name = "grasp-testbed", version, about)]
pub struct Cli {
    /// Folder with the robot and scene models (default: this repository's `models/`).
    #[arg(long, global = true)]
    pub models: Option<PathBuf>,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Summarise a scenario's scene (arm, hand, taxels, cameras, objects); export MJCF or URDF.
    Scene(scene::SceneArgs),
    /// Render RGB, depth, segmentation and masks from both cameras.
    Render(render::RenderArgs),
    /// Write a BOP-format dataset.
    Dataset(dataset::DatasetArgs),
    /// Run a scenario's grasp trials (success per object, trials.jsonl).
    Run(run::RunArgs),
    /// Pose accuracy vs grasp outcome for a results folder (JSON and PNG).
    Report(report::ReportArgs),
    /// Regression gate between two results folders (exit 1 on a significant regression).
    Compare(compare::CompareArgs),
    /// Evaluate the pose estimator (BOP datasets or the paper's synthetic protocol).
    Eval(eval::EvalArgs),
    /// Benchmarks (simulation, rendering).
    Bench(bench::BenchArgs),
    /// Train the learned segmenter on domain-randomised renders of a scenario's objects.
    TrainSeg(train_seg::TrainSegArgs),
}

/// A clap parser for a library choice enum: its names as the possible values (shown in
/// `--help`), parsed with the library's own mapping.
pub fn named<T: grasp_testbed::names::Named + Send + Sync>() -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(T::names())
        .map(|s| T::from_name(&s).expect("clap accepted only the listed names"))
}

/// Arguments that make no sense together or with the data: exit code 2, like clap's own.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// A whole number in `lo..=hi`, for counts on the command line (zero trials, scenes or views
/// are refused instead of printing a figure for nothing).
pub fn count_in(lo: usize, hi: usize) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let n: usize = s.trim().parse().map_err(|_| format!("'{s}' is not a whole number (allowed: {lo}..={hi})"))?;
        if (lo..=hi).contains(&n) { Ok(n) } else { Err(format!("{n} is outside {lo}..={hi}")) }
    }
}

/// A finite number in `lo..=hi`.
pub fn number_in(lo: f64, hi: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number (allowed: {lo}..={hi})"))?;
        if v.is_finite() && (lo..=hi).contains(&v) { Ok(v) } else { Err(format!("{v} is outside {lo}..={hi}")) }
    }
}

/// Most trials per object a run takes, as in scenario files.
pub const MAX_TRIALS: usize = grasp_testbed::experiment::scenario::MAX_TRIALS_PER_OBJECT;

/// The repository's paper scenario, wherever the command runs from (as `--models` defaults
/// to the repository's `models/`).
pub fn default_scenario() -> PathBuf {
    grasp_testbed::sim::spec::default_models_dir().with_file_name("scenarios").join("paper.toml")
}

/// Sets `stop` at the first Ctrl-C (saying `what` happens now); a second one exits at once.
pub fn on_interrupt(stop: std::sync::Arc<std::sync::atomic::AtomicBool>, what: &'static str) {
    use std::sync::atomic::Ordering;
    let _ = ctrlc::set_handler(move || {
        if stop.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: {what} (Ctrl-C again to quit now)");
    });
}

/// Width of a table's name column: the longest name, at least `min` (YCB's
/// `021_bleach_cleanser` keeps the columns aligned).
pub fn name_width<'a>(names: impl Iterator<Item = &'a String>, min: usize) -> usize {
    names.map(|n| n.chars().count()).max().unwrap_or(0).max(min)
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let models = cli.models.unwrap_or_else(grasp_testbed::sim::spec::default_models_dir);
    match cli.command {
        Command::Scene(a) => scene::run(a, &models),
        Command::Render(a) => render::run(a, &models),
        Command::Dataset(a) => dataset::run(a, &models),
        Command::Run(a) => run::run(a, &models),
        Command::Eval(a) => eval::run(a, &models),
        Command::Report(a) => report::run(a, &models),
        Command::Compare(a) => compare::run(a, &models),
        Command::Bench(a) => bench::run(a, &models),
        Command::TrainSeg(a) => train_seg::run(a, &models),
    }
}
