//! `grasp-testbed run`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::logging::RerunLog;
use grasp_testbed::experiment::Scenario;
use grasp_testbed::experiment::results::{self, Existing, RunError};
use grasp_testbed::experiment::run::{
    MAX_THREADS_PER_CORE, PAPER_RATES, RunOptions, RunSummary, capped_threads, run_observed, run_selected, summarize,
};
use grasp_testbed::experiment::scenario::{Engine, Override};
use grasp_testbed::experiment::sweep::{self, SweepIndex};
use grasp_testbed::experiment::trial::{PerceptionMode, TrialRecord};
use grasp_testbed::grasp::config::{GraspConfig, OrientationMode};
use grasp_testbed::grasp::hand::FingerChoice;
use grasp_testbed::names::Named;

/// Run a scenario's grasp trials and print success per object beside the paper's and DOPE's.
///
/// Trials run on all cores; each record is appended to `DIR/trials.jsonl` as its trial
/// finishes, so an interrupted run loses no finished trial and `--resume DIR` continues it.
/// With a `[sweep]` in the scenario, every grid point runs into its own sub-folder.
///
/// Example: `grasp-testbed run scenarios/paper.toml --set perception.noise=realistic --out out/noisy`
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Override a scenario key, e.g. `--set perception.cameras=1` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Physics engine (default: the scenario's `physics.engine`, itself `mujoco`); the same as
    /// `--set physics.engine=NAME`, after any `--set`.
    #[arg(long, value_parser = super::named::<Engine>())]
    pub engine: Option<Engine>,
    /// Trials per object, 1 to 100000 (default: the scenario's).
    #[arg(long, value_parser = super::count_in(1, super::MAX_TRIALS))]
    pub trials: Option<usize>,
    /// Where the grasp's object pose comes from (default: the scenario's `perception.mode`,
    /// itself `estimated` unless set); `perturbed` takes the truth with `[perception.error]`.
    #[arg(long, value_parser = super::named::<PerceptionMode>())]
    pub perception: Option<PerceptionMode>,
    /// Seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Hand orientation: from the estimated pose, or fixed (the paper's).
    #[arg(long, default_value = "estimated", value_parser = super::named::<OrientationMode>())]
    pub orientation: OrientationMode,
    /// Fingers that may close: auto (the planner chooses: synthesis its best mode, annotations
    /// their pinch), or only two, three or cylindrical.
    #[arg(long, default_value = "auto", value_parser = super::named::<FingerChoice>())]
    pub fingers: FingerChoice,
    /// Output folder.
    #[arg(long, default_value = "out/run", conflicts_with = "resume")]
    pub out: PathBuf,
    /// Continue the interrupted run in DIR (same scenario, overrides and options).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Replace results already in the output folder.
    #[arg(long)]
    pub overwrite: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Worker threads, at least 1 (default: all cores; more than 8 per core are capped).
    /// Results do not depend on it.
    #[arg(long, value_parser = super::count_in(1, usize::MAX))]
    pub threads: Option<usize>,
    /// Template cache folder.
    #[arg(long, default_value = ".cache/templates")]
    pub cache: PathBuf,
    /// Save a rerun recording of every trial to FILE (open it with `rerun FILE`).
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Stream to a running rerun viewer (optionally at URL, e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "")]
    pub connect: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the subcommand.
pub fn run(args: RunArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let engine = args.engine.map(|e| format!("physics.engine={}", e.name()));
    let overrides: Vec<Override> = args
        .set
        .iter()
        .chain(engine.iter())
        .map(|s| Override::parse(s))
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--set {e}"))?;
    let scenario = Scenario::load_with(&args.scenario, &overrides)?;
    let grasp = GraspConfig { orientation: args.orientation, fingers: args.fingers, ..Default::default() };
    let stop = Arc::new(AtomicBool::new(false));
    install_interrupt_handler(stop.clone());
    let opts = RunOptions {
        trials_per_object: args.trials,
        perception: args.perception,
        seed: args.seed,
        grasp,
        cache_dir: Some(args.cache.clone()),
        threads: args.threads.map(|n| {
            let (used, capped) = capped_threads(n);
            if capped {
                eprintln!("warning: --threads {n} is more than {MAX_THREADS_PER_CORE} per core; using {used}");
            }
            used
        }),
        stop: Some(stop),
    };
    let (dir, existing) = match (&args.resume, args.overwrite) {
        (Some(d), _) => (d.clone(), Existing::Resume),
        (None, true) => (args.out.clone(), Existing::Overwrite),
        (None, false) => (args.out.clone(), Existing::Refuse),
    };
    let objects: Vec<String> = scenario.objects.iter().map(|o| o.name.clone()).collect();
    let log = match (&args.rrd, &args.connect) {
        (Some(path), _) => Some(RerunLog::save(path, &objects)?),
        (None, Some(url)) => Some(RerunLog::connect((!url.is_empty()).then_some(url.as_str()), &objects)?),
        (None, None) => None,
    };
    let points = sweep::plan(&scenario);
    let mut interrupted = false;
    if points.is_empty() {
        interrupted |= !run_point(&scenario, models, &opts, &dir, existing, log.as_ref(), &args)?;
    } else {
        // The index comes first, so `report DIR` finds the points of an interrupted sweep.
        SweepIndex::new(&scenario, &points).write(&dir)?;
        for (k, point) in points.iter().enumerate() {
            let label = &point.label;
            let sub = dir.join(&point.dir);
            let all: Vec<Override> = overrides.iter().cloned().chain(point.overrides.iter().cloned()).collect();
            let point_scenario = Scenario::load_with(&args.scenario, &all)?;
            eprintln!("sweep point {label} -> {}", sub.display());
            let mode = match existing {
                Existing::Resume if !sub.join(results::MANIFEST).exists() => Existing::Refuse,
                m => m,
            };
            let point_log = log.as_ref().map(|l| l.for_sweep_point(k, label));
            interrupted |= !run_point(&point_scenario, models, &opts, &sub, mode, point_log.as_ref(), &args)?;
            if opts.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
                break;
            }
        }
    }
    if let Some(log) = &log {
        for warning in log.flush()? {
            eprintln!("warning: {warning}");
        }
        if let Some(path) = &args.rrd {
            eprintln!("wrote {} (open it with `rerun {}`)", path.display(), path.display());
        }
    }
    Ok(if interrupted { ExitCode::from(130) } else { ExitCode::SUCCESS })
}

/// Runs one scenario into `dir`; false when it was interrupted.
fn run_point(
    scenario: &Scenario,
    models: &Path,
    opts: &RunOptions,
    dir: &Path,
    existing: Existing,
    log: Option<&RerunLog>,
    args: &RunArgs,
) -> anyhow::Result<bool> {
    let opts = &opts.with_scenario_grasp(scenario);
    let total = scenario.objects.len() * opts.trials_for(scenario);
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(total as u64) };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} trials  {msg}  {elapsed} elapsed, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let done = AtomicUsize::new(0);
    let successes = AtomicUsize::new(0);
    let on_record = |r: &TrialRecord| {
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        let s = successes.fetch_add(r.success as usize, Ordering::Relaxed) + r.success as usize;
        bar.inc(1);
        bar.set_message(format!("success {:.0}% ({s}/{d})", 100.0 * s as f64 / d as f64));
        if let Some(log) = log {
            log.finished(r);
        }
    };
    let runner = |trials: &[usize], sink: &(dyn Fn(&TrialRecord) + Sync)| {
        bar.set_position((total - trials.len()) as u64);
        match log {
            Some(log) => run_observed(scenario, models, opts, trials, &|t| log.observer(t), sink),
            None => run_selected(scenario, models, opts, trials, sink),
        }
        .map_err(RunError::from)
    };
    let result = results::run_to_dir_with(scenario, opts, dir, existing, &on_record, &runner);
    bar.finish_and_clear();
    let records = match result {
        Ok((records, dropped)) => {
            if let Some(d) = dropped {
                eprintln!("warning: {d}");
            }
            records
        }
        Err(e @ RunError::Interrupted { .. }) => {
            eprintln!("{e}");
            return Ok(false);
        }
        Err(e) => return Err(e.into()),
    };
    let summary = summarize(&records);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary, args, scenario);
        eprintln!("wrote {} (trials.jsonl, summary.json, report.json, report.png)", dir.display());
    }
    Ok(true)
}

/// First Ctrl-C: finish running trials, start no new ones. Second: exit at once (finished
/// trials are already on disk).
fn install_interrupt_handler(stop: Arc<AtomicBool>) {
    super::on_interrupt(stop, "finishing the running trials");
}

fn print_table(s: &RunSummary, args: &RunArgs, scenario: &Scenario) {
    println!(
        "scenario {}, perception {}, orientation {:?}, fingers {:?}",
        scenario.name,
        args.perception.unwrap_or(scenario.perception.mode),
        args.orientation,
        args.fingers
    );
    let width = super::name_width(s.objects.keys(), 8);
    println!(
        "{:<width$} {:>7} {:>9} {:>17} {:>7} {:>7} {:>10}  failures",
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
            "{:<width$} {:>7} {:>8.1}% {:>7.1}–{:>5.1}% {:>7} {:>7} {:>10}  {}",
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
