//! A run: every trial of a scenario (object-major), in parallel, in deterministic order, and
//! its paper-style summary.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::scenario::{Engine, MAX_TRIALS_PER_OBJECT, Scenario};
use super::setup::{self, SetupError};
use crate::names::Named;

use super::trial::{
    NoObserver, PerceptionMode, TrialContext, TrialObserver, TrialRecord, TrialWorker, rapier_world, run_trial,
    trial_seed,
};
use crate::estimator::Estimator;
use crate::grasp::config::GraspConfig;
use crate::metrics::summary::{Z_95, wilson_interval};
use crate::segmentation::Segmenter;
use crate::sim::Scene;

/// The paper's robot success rates (10 grasps each) and DOPE's on comparable YCB objects.
pub const PAPER_RATES: [(&str, f64, f64); 5] = [
    ("box", 0.60, 0.833),
    ("spoon", 0.40, 0.833),
    ("bottle", 0.90, 0.912),
    ("cup", 0.80, 0.912),
    ("plate", 1.00, 0.583),
];

/// What to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Trials per object (default: the scenario's).
    pub trials_per_object: Option<usize>,
    /// Perception mode (default: the scenario's `perception.mode`).
    pub perception: Option<PerceptionMode>,
    /// Seed (default: the scenario's).
    pub seed: Option<u64>,
    /// Grasp settings.
    pub grasp: GraspConfig,
    /// Template cache folder.
    pub cache_dir: Option<std::path::PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    pub threads: Option<usize>,
    /// Set to stop early: running trials finish, no new ones start.
    pub stop: Option<Arc<AtomicBool>>,
}

impl RunOptions {
    /// These options with `scenario`'s `[grasp]` settings, keeping the run's orientation,
    /// finger set and trace setting.
    pub fn with_scenario_grasp(&self, scenario: &Scenario) -> RunOptions {
        let g = &self.grasp;
        let grasp =
            GraspConfig { orientation: g.orientation, fingers: g.fingers, record: g.record, ..scenario.grasp.clone() };
        RunOptions { grasp, ..self.clone() }
    }

    /// Trials per object for `scenario`.
    pub fn trials_for(&self, scenario: &Scenario) -> usize {
        self.trials_per_object.unwrap_or(scenario.trials_per_object)
    }

    /// The run's perception mode for `scenario`.
    pub fn perception_for(&self, scenario: &Scenario) -> PerceptionMode {
        self.perception.unwrap_or(scenario.perception.mode)
    }

    /// The run's seed for `scenario`.
    pub fn seed_for(&self, scenario: &Scenario) -> u64 {
        self.seed.unwrap_or(scenario.seed)
    }

    /// [`RunOptions::trials_for`], refused outside 1..=[`MAX_TRIALS_PER_OBJECT`] before
    /// anything is allocated for them.
    pub fn checked_trials(&self, scenario: &Scenario) -> Result<usize, SetupError> {
        let n = self.trials_for(scenario);
        if (1..=MAX_TRIALS_PER_OBJECT).contains(&n) {
            Ok(n)
        } else {
            Err(SetupError::Input(format!("{n} trials per object is outside 1..={MAX_TRIALS_PER_OBJECT}")))
        }
    }

    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed))
    }
}

/// Per-object summary.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ObjectRate {
    /// Trials.
    pub trials: usize,
    /// Successes.
    pub successes: usize,
    /// Success rate.
    pub rate: f64,
    /// 95 % Wilson interval.
    pub ci95: [f64; 2],
    /// Failure reasons and their counts.
    pub reasons: BTreeMap<String, usize>,
    /// Mean ADD-S over the diameter (trials with a pose).
    pub mean_adds_over_diameter: Option<f64>,
}

/// The run summary.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSummary {
    /// Per object.
    pub objects: BTreeMap<String, ObjectRate>,
    /// Mean of the per-object rates.
    pub mean_rate: f64,
}

/// Runs every trial (see [`run_selected`]).
pub fn run(scenario: &Scenario, models: &Path, opts: &RunOptions) -> Result<Vec<TrialRecord>, SetupError> {
    let all: Vec<usize> = (0..scenario.objects.len() * opts.checked_trials(scenario)?).collect();
    run_selected(scenario, models, opts, &all, &|_| {})
}

/// Runs the trials with the given global indices (object-major: trial `o · n + t` is trial `t`
/// of object `o`, with `n` trials per object) and returns their records in that order.
/// `on_record` sees each record as soon as its trial finishes (in completion order).
///
/// One scene per object is compiled once; each worker thread keeps its own simulation per
/// object; every trial draws from its own random streams, so a record depends only on the
/// seed and the trial index: not on the thread count, nor on which other trials run. When
/// [`RunOptions::stop`] is set, trials not yet started are skipped and only finished ones
/// are returned.
pub fn run_selected(
    scenario: &Scenario,
    models: &Path,
    opts: &RunOptions,
    trials: &[usize],
    on_record: &(dyn Fn(&TrialRecord) + Sync),
) -> Result<Vec<TrialRecord>, SetupError> {
    on_threads(opts.threads, || run_on_current_pool(scenario, models, opts, trials, None, on_record))
}

/// A factory of per-trial observers, called with the trial index.
pub type ObserverFactory<'a> = &'a (dyn Fn(usize) -> Box<dyn TrialObserver> + Sync);

/// [`run_selected`] with a per-trial observer made by `observer_for(trial)` (rerun logging).
pub fn run_observed(
    scenario: &Scenario,
    models: &Path,
    opts: &RunOptions,
    trials: &[usize],
    observer_for: ObserverFactory,
    on_record: &(dyn Fn(&TrialRecord) + Sync),
) -> Result<Vec<TrialRecord>, SetupError> {
    on_threads(opts.threads, || run_on_current_pool(scenario, models, opts, trials, Some(observer_for), on_record))
}

/// Runs `f` on a pool of `threads` workers (at least one), or on the current pool for `None`.
pub fn on_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> T {
    match threads.map(|n| rayon::ThreadPoolBuilder::new().num_threads(capped_threads(n).0).build()) {
        Some(Ok(pool)) => pool.install(f),
        _ => f(),
    }
}

/// Worker threads beyond this many per core only cost memory and start-up.
pub const MAX_THREADS_PER_CORE: usize = 8;

/// `requested` threads (at least 1), capped at [`MAX_THREADS_PER_CORE`] per core; the
/// second value says whether the cap applied.
pub fn capped_threads(requested: usize) -> (usize, bool) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cap = MAX_THREADS_PER_CORE * cores;
    (requested.clamp(1, cap), requested > cap)
}

fn run_on_current_pool(
    scenario: &Scenario,
    models: &Path,
    opts: &RunOptions,
    trials: &[usize],
    observer_for: Option<ObserverFactory>,
    on_record: &(dyn Fn(&TrialRecord) + Sync),
) -> Result<Vec<TrialRecord>, SetupError> {
    let n_trials = opts.checked_trials(scenario)?;
    let seed = opts.seed_for(scenario);
    let total = scenario.objects.len() * n_trials;
    if let Some(&bad) = trials.iter().find(|&&t| t >= total) {
        return Err(SetupError::Input(format!(
            "trial {bad} does not exist: the run has {total} trials ({} objects × {n_trials})",
            scenario.objects.len()
        )));
    }
    let needed: Vec<bool> = (0..scenario.objects.len()).map(|o| trials.iter().any(|&t| t / n_trials == o)).collect();
    let objects = setup::build_objects(scenario)?;
    let scenes: Vec<Option<Arc<Scene>>> = objects
        .into_iter()
        .zip(&needed)
        .map(|(o, &need)| need.then(|| setup::build_scene(scenario, vec![o], models).map(Arc::new)).transpose())
        .collect::<Result<_, _>>()?;
    let engine = scenario.physics.engine;
    if engine == Engine::Rapier {
        // Built once here so a scene rapier cannot build is a clear error before any trial,
        // and every worker below builds the same world without failing.
        for scene in scenes.iter().flatten() {
            rapier_world(scene).map_err(|cause| SetupError::Engine {
                object: scene.spec.objects[0].0.name.clone(),
                engine: engine.name(),
                cause,
            })?;
        }
    }
    // Template sets load (or render) independently: in parallel, off the serial start-up.
    let estimators: Vec<Option<Estimator>> = scenes
        .par_iter()
        .map(|scene| {
            let Some(scene) = scene.as_ref() else { return Ok(None) };
            if opts.perception_for(scenario) != PerceptionMode::Estimated {
                return Ok(None);
            }
            setup::build_estimator(scenario, scene, opts.cache_dir.as_deref()).map(Some)
        })
        .collect::<Result<_, _>>()?;
    let model = if opts.perception_for(scenario) == PerceptionMode::Estimated {
        setup::load_segmentation_model(scenario)?
    } else {
        None
    };
    let segmenters: Vec<Box<dyn Segmenter>> = scenario
        .objects
        .iter()
        .map(|o| setup::segmenter_for(scenario, model.as_ref(), &[o.name.as_str()]))
        .collect::<Result<_, _>>()?;
    let records: Vec<Option<TrialRecord>> = trials
        .par_iter()
        .map_init(Vec::<Option<TrialWorker>>::new, |workers, &index| {
            if opts.stopped() {
                return None;
            }
            let object = index / n_trials;
            let scene = scenes[object].as_ref().expect("scenes are built for every selected trial");
            if workers.len() < scenes.len() {
                workers.resize_with(scenes.len(), || None);
            }
            let worker = workers[object].get_or_insert_with(|| {
                let worker = match engine {
                    Engine::Mujoco => TrialWorker::mujoco(scene),
                    Engine::Rapier => TrialWorker::rapier(scene).expect("the scene was built in rapier above"),
                };
                worker.with_protocol(&scenario.protocol)
            });
            let mut observer: Box<dyn TrialObserver> = match observer_for {
                Some(f) => f(index),
                None => Box::new(NoObserver),
            };
            let record = run_trial(TrialContext {
                scenario,
                worker,
                segmenter: segmenters[object].as_ref(),
                estimator: estimators[object].as_ref(),
                perception: opts.perception_for(scenario),
                grasp: &opts.grasp,
                observer: observer.as_mut(),
                trial: index,
                seed: trial_seed(seed, index),
            });
            on_record(&record);
            Some(record)
        })
        .collect();
    Ok(records.into_iter().flatten().collect())
}

/// Success per object with Wilson intervals and failure reasons.
pub fn summarize(records: &[TrialRecord]) -> RunSummary {
    let mut objects: BTreeMap<String, ObjectRate> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for r in records {
        if !order.contains(&r.object) {
            order.push(r.object.clone());
        }
        let e = objects.entry(r.object.clone()).or_insert(ObjectRate {
            trials: 0,
            successes: 0,
            rate: 0.0,
            ci95: [0.0, 1.0],
            reasons: BTreeMap::new(),
            mean_adds_over_diameter: None,
        });
        e.trials += 1;
        if r.success {
            e.successes += 1;
        } else {
            *e.reasons.entry(r.reason.clone().unwrap_or_else(|| "unknown".into())).or_insert(0) += 1;
        }
    }
    for (name, e) in objects.iter_mut() {
        e.rate = e.successes as f64 / e.trials.max(1) as f64;
        let (lo, hi) = wilson_interval(e.successes, e.trials, Z_95);
        e.ci95 = [lo, hi];
        let adds: Vec<f64> =
            records.iter().filter(|r| &r.object == name).filter_map(|r| r.adds_over_diameter).collect();
        e.mean_adds_over_diameter = (!adds.is_empty()).then(|| adds.iter().sum::<f64>() / adds.len() as f64);
    }
    let mean_rate = objects.values().map(|e| e.rate).sum::<f64>() / objects.len().max(1) as f64;
    RunSummary { objects, mean_rate }
}
