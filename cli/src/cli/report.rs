//! `grasp-testbed report`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;

use grasp_testbed::experiment::report::{REPORT_JSON, REPORT_PNG, format_report, write_report};
use grasp_testbed::experiment::results::{self, RunError};
use grasp_testbed::experiment::sweep::result_dirs;
use grasp_testbed::experiment::tolerance::{
    self, AGAINST_JSON, TOLERANCE_PNG, format_against, format_tolerance, tolerance_of,
};
use grasp_testbed::experiment::trial::PerceptionMode;

/// Pose accuracy against grasp outcome for a results folder: success per object and by
/// ADD-S / diameter, a logistic fit with the error at which success drops to 50 %, and the
/// failure reasons. Writes `DIR/report.json` and `DIR/report.png`; for a sweep folder, one
/// report per grid point. A sweep over `perturbed` error magnitudes also gets tolerance curves
/// (the error tolerated at 90 % and 50 % success, per object, kind and axis) in the sweep
/// folder's `report.json` (under `tolerance`) and `tolerance.png`.
///
/// Examples: `grasp-testbed report out/paper`, `grasp-testbed report out/tolerance`,
/// `grasp-testbed report out/paper --against out/tolerance`
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Results folder (from `run`), or a sweep folder.
    pub dir: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Place this run's pose errors on the tolerance curves of SWEEP_DIR: the success rate
    /// they predict beside the measured one (writes `DIR/against.json`).
    #[arg(long, value_name = "SWEEP_DIR")]
    pub against: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(args: ReportArgs, _models: &Path) -> anyhow::Result<ExitCode> {
    if let Some(sweep) = &args.against {
        let report = tolerance::against_dirs(sweep, &args.dir)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            print!("{}", format_against(&report));
            eprintln!("wrote {}", args.dir.join(AGAINST_JSON).display());
        }
        return Ok(ExitCode::SUCCESS);
    }
    let dirs = result_dirs(&args.dir)?;
    let mut reported = 0;
    let mut perturbed = Vec::new();
    let mut all = Vec::new();
    for dir in &dirs {
        if dirs.len() > 1 && !dir.join(results::MANIFEST).exists() {
            eprintln!("{}: not run yet, skipped", dir.display());
            continue;
        }
        let (manifest, records, dropped) = results::load_dir(dir)?;
        if records.is_empty() {
            let e = RunError::NothingToReport { dir: dir.clone() };
            if dirs.len() > 1 {
                eprintln!("{e}; skipped");
                continue;
            }
            return Err(e.into());
        }
        let report = write_report(dir, &manifest, &records)?;
        reported += 1;
        perturbed.extend(records.iter().filter(|r| r.perception == PerceptionMode::Perturbed).cloned());
        all.extend(records);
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
    // Success against the friction the trials drew, over all points, when it varied.
    let friction = grasp_testbed::experiment::friction::friction_curves(&all);
    if !friction.is_empty() && !args.json {
        println!("\n{}", grasp_testbed::experiment::friction::format_friction(&friction));
        if dirs.len() > 1 {
            let png = args.dir.join(grasp_testbed::experiment::friction::FRICTION_PNG);
            grasp_testbed::experiment::friction::plot_friction(&friction, &png)?;
            eprintln!("wrote {}", png.display());
        }
    }
    if !perturbed.is_empty() && dirs.len() == 1 {
        // One results folder holds one error setting: say what a curve needs, write nothing.
        if !args.json {
            print!("\n{}", format_tolerance(&tolerance_of(&perturbed)));
        }
    } else if !perturbed.is_empty() {
        let curves = tolerance_of(&perturbed);
        let sweep_report = tolerance::write_sweep_report(&args.dir, &curves)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&sweep_report)?);
        } else {
            println!("== {} (all points)", args.dir.display());
            print!("{}", format_tolerance(&curves));
            eprintln!("wrote {} and {}", args.dir.join(REPORT_JSON).display(), args.dir.join(TOLERANCE_PNG).display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
