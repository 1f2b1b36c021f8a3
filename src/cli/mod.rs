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
}

/// A clap parser for a library choice enum: its names as the possible values (shown in
/// `--help`), parsed with the library's own mapping.
pub fn named<T: grasp_testbed::names::Named + Send + Sync>() -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(T::names())
        .map(|s| T::from_name(&s).expect("clap accepted only the listed names"))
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
    }
}
