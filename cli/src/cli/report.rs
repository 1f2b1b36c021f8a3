//! `grasp-testbed report`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;

use grasp_testbed::experiment::report::{REPORT_JSON, REPORT_PNG, format_report, report_dir};
use grasp_testbed::experiment::results::{self, RunError};
use grasp_testbed::experiment::sweep::SweepIndex;

/// Pose accuracy against grasp outcome for a results folder: success per object and by
/// ADD-S / diameter, a logistic fit with the error at which success drops to 50 %, and the
/// failure reasons. Writes `DIR/report.json` and `DIR/report.png`; for a sweep folder, one
/// report per grid point.
///
/// Example: `grasp-testbed report out/paper`
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Results folder (from `run`), or a sweep folder.
    pub dir: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: ReportArgs, _models: &Path) -> anyhow::Result<ExitCode> {
    let dirs = result_dirs(&args.dir)?;
    let mut reported = 0;
    for dir in &dirs {
        if dirs.len() > 1 && !dir.join(results::MANIFEST).exists() {
            eprintln!("{}: not run yet, skipped", dir.display());
            continue;
        }
        let (report, dropped) = match report_dir(dir) {
            Err(e @ RunError::NothingToReport { .. }) if dirs.len() > 1 => {
                eprintln!("{e}; skipped");
                continue;
            }
            r => r?,
        };
        reported += 1;
        if let Some(d) = dropped {
            eprintln!("warning: {d}");
        }
        if args.json {
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            if dirs.len() > 1 {
                println!("== {}", dir.display());
            }
            print!("{}", format_report(&report));
            eprintln!("wrote {} and {}", dir.join(REPORT_JSON).display(), dir.join(REPORT_PNG).display());
        }
    }
    if reported == 0 {
        anyhow::bail!("{}: nothing to report: no grid point has a finished trial", args.dir.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `dir` itself, or the grid points of a sweep folder.
pub fn result_dirs(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    if dir.join(results::MANIFEST).exists() {
        return Ok(vec![dir.to_path_buf()]);
    }
    Ok(match SweepIndex::read(dir)? {
        Some(index) => index.point_dirs(dir),
        None => vec![dir.to_path_buf()],
    })
}
