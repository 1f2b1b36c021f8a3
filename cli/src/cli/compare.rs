//! `grasp-testbed compare`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;

use grasp_testbed::experiment::compare::{CompareOptions, compare_dirs, format_comparison};

/// The regression gate: per-object success and ADD-S changes between two results folders,
/// with 95 % intervals. Exits 0 when nothing is significantly worse, 1 on a regression (a
/// success drop whose interval excludes zero, or mean ADD-S / diameter worse by more than the
/// margin), 2 when the folders cannot be compared.
///
/// Example: `grasp-testbed compare out/baseline out/new`
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Baseline results folder.
    pub baseline: PathBuf,
    /// New results folder.
    pub new: PathBuf,
    /// Largest allowed growth of mean ADD-S / diameter, in percent of the diameter.
    #[arg(long, default_value_t = 1.0, value_parser = super::number_in(0.0, 100.0))]
    pub adds_margin_pct: f64,
    /// Print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: CompareArgs, _models: &Path) -> anyhow::Result<ExitCode> {
    let opts = CompareOptions { adds_margin: args.adds_margin_pct / 100.0 };
    let c = match compare_dirs(&args.baseline, &args.new, &opts) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        print!("{}", format_comparison(&c));
    }
    Ok(if c.regressed { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
