//! A run: every trial of a scenario (object-major), in parallel, in deterministic order, and
//! its paper-style summary.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;
use serde::Serialize;

use super::scenario::Scenario;
use super::setup::{self, SetupError};
use super::trial::{PerceptionMode, TrialRecord, TrialWorker, run_trial, trial_seed};
use crate::estimator::{Estimator, EstimatorConfig, EstimatorModel, TemplateParams};
use crate::grasp::config::GraspConfig;
use crate::metrics::summary::{Z_95, wilson_interval};
use crate::sim::{Scene, Sim};

/// The paper's robot success rates (10 grasps each) and DOPE's on comparable YCB objects.
pub const PAPER_RATES: [(&str, f64, f64); 5] = [
    ("box", 0.60, 0.833),
    ("spoon", 0.40, 0.833),
    ("bottle", 0.90, 0.912),
    ("cup", 0.80, 0.912),
    ("plate", 1.00, 0.583),
];

/// What to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Trials per object (default: the scenario's).
    pub trials_per_object: Option<usize>,
    /// Perception mode.
    pub perception: PerceptionMode,
    /// Seed (default: the scenario's).
    pub seed: Option<u64>,
    /// Grasp settings.
    pub grasp: GraspConfig,
    /// Template cache folder.
    pub cache_dir: Option<std::path::PathBuf>,
}

/// Per-object summary.
#[derive(Clone, Debug, Serialize, PartialEq)]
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
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// Per object.
    pub objects: BTreeMap<String, ObjectRate>,
    /// Mean of the per-object rates.
    pub mean_rate: f64,
}

/// Runs every trial. One scene per object is compiled once; each worker thread keeps its own
/// simulation per object; every trial draws from its own random stream, so the records (in
/// trial order) do not depend on the number of threads.
pub fn run(scenario: &Scenario, models: &Path, opts: &RunOptions) -> Result<Vec<TrialRecord>, SetupError> {
    let objects = setup::build_objects(scenario)?;
    let n_trials = opts.trials_per_object.unwrap_or(scenario.trials_per_object);
    let seed = opts.seed.unwrap_or(scenario.seed);
    let scenes: Vec<Arc<Scene>> = objects
        .into_iter()
        .map(|o| setup::build_scene(scenario, vec![o], models).map(Arc::new))
        .collect::<Result<_, _>>()?;
    let estimators: Vec<Option<Estimator>> = scenes
        .iter()
        .map(|scene| {
            (opts.perception == PerceptionMode::Estimated).then(|| {
                let config = EstimatorConfig {
                    method: scenario.perception.method,
                    templates: TemplateParams { views: scenario.perception.views, ..Default::default() },
                    ..Default::default()
                };
                let cam1 = Sim::new(scene.clone()).camera(0);
                Estimator::new(
                    EstimatorModel::from_object(&scene.spec.objects[0].0),
                    &cam1,
                    config,
                    opts.cache_dir.as_deref(),
                )
                .ok()
            })?
        })
        .collect();
    let jobs: Vec<(usize, usize)> = (0..scenes.len()).flat_map(|o| (0..n_trials).map(move |t| (o, t))).collect();
    let records = jobs
        .par_iter()
        .enumerate()
        .map_init(Vec::<Option<TrialWorker>>::new, |workers, (index, &(object, _))| {
            if workers.len() < scenes.len() {
                workers.resize_with(scenes.len(), || None);
            }
            let worker = workers[object].get_or_insert_with(|| TrialWorker::new(scenes[object].clone()));
            run_trial(
                scenario,
                worker,
                estimators[object].as_ref(),
                opts.perception,
                &opts.grasp,
                index,
                trial_seed(seed, index),
            )
        })
        .collect();
    Ok(records)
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
