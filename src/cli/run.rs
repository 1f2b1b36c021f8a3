//! `grasp-testbed run`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use crate::experiment::Scenario;
use crate::experiment::run::{PAPER_RATES, RunOptions, RunSummary, run as run_trials, summarize};
use crate::experiment::trial::PerceptionMode;
use crate::grasp::config::{GraspConfig, OrientationMode};
use crate::grasp::hand::FingerSet;

/// Run a scenario's grasp trials and print success per object beside the paper's and DOPE's.
///
/// Writes one JSON line per trial to `DIR/trials.jsonl` and the summary to `DIR/summary.json`.
///
/// Example: `grasp-testbed run scenarios/paper.toml --perception estimated --out out/paper`
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Trials per object (default: the scenario's).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Where the grasp's object pose comes from.
    #[arg(long, value_enum, default_value = "estimated")]
    pub perception: PerceptionMode,
    /// Seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Hand orientation: from the estimated pose, or fixed (the paper's).
    #[arg(long, value_enum, default_value = "estimated")]
    pub orientation: OrientationArg,
    /// Fingers that close.
    #[arg(long, value_enum, default_value = "two")]
    pub fingers: FingersArg,
    /// Output folder.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Template cache folder.
    #[arg(long, default_value = ".cache/templates")]
    pub cache: PathBuf,
}

/// Hand orientation mode.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum OrientationArg {
    /// From the estimated pose.
    Estimated,
    /// Fixed, palm parallel to the table (the paper).
    Fixed,
}

/// Fingers that close.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum FingersArg {
    /// Fingers 1 and 2 pinch (the paper).
    Two,
    /// All three.
    Three,
}

/// Runs the subcommand.
pub fn run(args: RunArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario)?;
    let grasp = GraspConfig {
        orientation: match args.orientation {
            OrientationArg::Estimated => OrientationMode::Estimated,
            OrientationArg::Fixed => OrientationMode::Fixed,
        },
        fingers: match args.fingers {
            FingersArg::Two => FingerSet::Two,
            FingersArg::Three => FingerSet::Three,
        },
        ..Default::default()
    };
    let opts = RunOptions {
        trials_per_object: args.trials,
        perception: args.perception,
        seed: args.seed,
        grasp,
        cache_dir: Some(args.cache.clone()),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    let records = match args.threads {
        Some(n) => crate::cli::bench::on_threads(n.max(1), || run_trials(&scenario, models, &opts))?,
        None => run_trials(&scenario, models, &opts)?,
    };
    let path = args.out.join("trials.jsonl");
    let mut file = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("{}: cannot write", path.display()))?,
    );
    for r in &records {
        writeln!(file, "{}", serde_json::to_string(r)?)?;
    }
    file.flush()?;
    let summary = summarize(&records);
    std::fs::write(args.out.join("summary.json"), serde_json::to_string_pretty(&summary)?)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary, &args, &scenario);
        eprintln!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(s: &RunSummary, args: &RunArgs, scenario: &Scenario) {
    println!(
        "scenario {}, perception {:?}, orientation {:?}, fingers {:?}",
        scenario.name, args.perception, args.orientation, args.fingers
    );
    println!(
        "{:<8} {:>7} {:>9} {:>17} {:>7} {:>7} {:>10}  failures",
        "object", "trials", "success", "95 % CI", "paper", "DOPE", "ADD-S/D"
    );
    for (name, o) in &s.objects {
        let (paper, dope) = PAPER_RATES
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, p, d)| (format!("{:.0}%", p * 100.0), format!("{:.1}%", d * 100.0)))
            .unwrap_or(("-".into(), "-".into()));
        let reasons = o.reasons.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
        let adds = o.mean_adds_over_diameter.map(|a| format!("{:.1}%", a * 100.0)).unwrap_or_else(|| "-".into());
        println!(
            "{:<8} {:>7} {:>8.1}% {:>7.1}–{:>5.1}% {:>7} {:>7} {:>10}  {}",
            name,
            o.trials,
            o.rate * 100.0,
            o.ci95[0] * 100.0,
            o.ci95[1] * 100.0,
            paper,
            dope,
            adds,
            reasons
        );
    }
    println!("mean success {:.1}%", s.mean_rate * 100.0);
}
