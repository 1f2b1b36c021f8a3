//! `run()`, `write_records()`, `summarize()`: grasp trials, with the records of `trials.jsonl`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use grasp_testbed::experiment::results::{self, Existing};
use grasp_testbed::experiment::run::{RunOptions, run_selected, summarize as rs_summarize};
use grasp_testbed::experiment::scenario::Scenario;
use grasp_testbed::experiment::trial::{self, PerceptionMode, TrialRecord};
use grasp_testbed::grasp::config::{GraspConfig, OrientationMode};
use grasp_testbed::grasp::hand::FingerChoice;
use grasp_testbed::names::Named;

use crate::convert::{json_loads, py_to_json};
use crate::errors::{RunError, SetupError, err, msg};
use crate::estimate::cache_dir;
use crate::scenario::PyScenario;

/// The default template cache: `.cache/templates` beside the models folder (the repository's,
/// where the CLI run from the repository keeps it).
pub fn default_cache() -> PathBuf {
    let models = grasp_testbed::sim::spec::default_models_dir();
    models.parent().map(|p| p.to_path_buf()).unwrap_or(models).join(".cache").join("templates")
}

/// default_models_dir() -> str
///
/// The robot and scene model folder the CLI uses by default (this build's `models/`).
#[pyfunction]
pub fn default_models_dir() -> PathBuf {
    grasp_testbed::sim::spec::default_models_dir()
}

/// default_cache_dir() -> str
///
/// The template cache folder used when `cache=None`.
#[pyfunction]
pub fn default_cache_dir() -> PathBuf {
    default_cache()
}

/// trial_seed(seed, trial) -> int
///
/// The seed of trial `trial` of a run seeded with `seed` (its random streams).
#[pyfunction]
pub fn trial_seed(seed: u64, trial: usize) -> u64 {
    trial::trial_seed(seed, trial)
}

/// A library choice enum from its name, with the library's own mapping and message.
pub fn named<T: Named>(name: &str) -> PyResult<T> {
    T::from_name(name).map_err(|e| PyValueError::new_err(e.to_string()))
}

fn perception_mode(p: Option<&str>) -> PyResult<Option<PerceptionMode>> {
    p.map(named).transpose()
}

/// Run options exactly as the CLI's `run` builds them from its flags.
#[allow(clippy::too_many_arguments)]
fn options(
    scenario: &Scenario,
    trials: Option<usize>,
    perception: Option<&str>,
    seed: Option<u64>,
    threads: Option<usize>,
    orientation: &str,
    fingers: &str,
    cache_dir: Option<PathBuf>,
) -> PyResult<RunOptions> {
    let orientation: OrientationMode = named(orientation)?;
    let fingers: FingerChoice = named(fingers)?;
    if threads == Some(0) {
        return Err(PyValueError::new_err("threads: at least 1 (None = all cores)"));
    }
    let opts = RunOptions {
        trials_per_object: trials,
        perception: perception_mode(perception)?,
        seed,
        grasp: GraspConfig { orientation, fingers, ..Default::default() },
        cache_dir,
        threads,
        ..Default::default()
    };
    Ok(opts.with_scenario_grasp(scenario))
}

fn records_to_py<'py>(py: Python<'py>, records: &[TrialRecord]) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let mut text = String::from("[");
    for (i, r) in records.iter().enumerate() {
        if i > 0 {
            text.push(',');
        }
        text.push_str(&serde_json::to_string(r).map_err(|e| msg::<RunError>(e.to_string()))?);
    }
    text.push(']');
    json_loads(py, &text)?.extract()
}

fn records_from_py(records: &Bound<'_, PyAny>) -> PyResult<Vec<TrialRecord>> {
    records
        .try_iter()
        .map_err(|_| PyTypeError::new_err("records: a list of record dicts (as run() returns)"))?
        .enumerate()
        .map(|(i, r)| {
            let r = r?;
            let value = py_to_json(&r)?;
            serde_json::from_value::<TrialRecord>(value)
                .map_err(|e| PyValueError::new_err(format!("records[{i}] is not a trial record: {e}")))
        })
        .collect()
}

enum Outcome {
    Records(Vec<TrialRecord>),
    Failed(PyErr),
}

/// run(scenario, trials=None, perception=None, seed=None, out=None, threads=None,
///     progress=None, indices=None, resume=False, overwrite=False, orientation="estimated",
///     fingers="auto", models=None, cache=None) -> list[dict]
///
/// Runs a scenario's grasp trials (the CLI's `run`), GIL released, and returns one dict per
/// trial, in trial order, equal to the lines of `trials.jsonl`.
///
/// trials: trials per object (default: the scenario's); perception: "estimated", "oracle" or
/// "perturbed" (default: the scenario's `perception.mode`);
/// seed: run seed (default: the scenario's, as the CLI); out: a results folder to write
/// (run.json, trials.jsonl, summary.json; refuses one with results unless resume or
/// overwrite); threads: worker threads (default: all cores; records do not depend on it);
/// progress: a callable called with each record dict as its trial finishes (on this thread);
/// indices: run only these global trial indices (object-major: object * trials + t), the
/// records being those of the full run. Ctrl-C stops starting new trials and raises
/// KeyboardInterrupt once running ones finish (with `out`, finished trials are saved).
#[pyfunction]
#[pyo3(signature = (
    scenario, trials = None, perception = None, seed = None, out = None, threads = None,
    progress = None, indices = None, resume = false, overwrite = false, orientation = "estimated",
    fingers = "auto", models = None, cache = None
))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    trials: Option<usize>,
    perception: Option<&str>,
    seed: Option<u64>,
    out: Option<PathBuf>,
    threads: Option<usize>,
    progress: Option<Bound<'py, PyAny>>,
    indices: Option<Vec<usize>>,
    resume: bool,
    overwrite: bool,
    orientation: &str,
    fingers: &str,
    models: Option<PathBuf>,
    cache: Option<&Bound<'py, PyAny>>,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let mut opts =
        options(&scenario.inner, trials, perception, seed, threads, orientation, fingers, cache_dir(cache)?)?;
    let stop = Arc::new(AtomicBool::new(false));
    opts.stop = Some(stop.clone());
    let progress = progress.filter(|p| !p.is_none());
    if let Some(p) = &progress {
        if !p.is_callable() {
            return Err(PyTypeError::new_err("progress: a callable taking a record dict (or use grasp_testbed.run)"));
        }
    }
    if out.is_some() && indices.is_some() {
        return Err(PyValueError::new_err(
            "out and indices cannot be combined: a results folder holds a whole run (use write_records)",
        ));
    }
    if resume && overwrite {
        return Err(PyValueError::new_err("resume and overwrite exclude each other"));
    }
    let scenario = &scenario.inner;
    let models = models.unwrap_or_else(grasp_testbed::sim::spec::default_models_dir);
    let existing = if resume {
        Existing::Resume
    } else if overwrite {
        Existing::Overwrite
    } else {
        Existing::Refuse
    };
    let selected: Vec<usize> = match indices {
        Some(i) => i,
        None => (0..scenario.objects.len() * opts.trials_for(scenario)).collect(),
    };
    let want_json = progress.is_some();
    let (tx, rx) = mpsc::channel::<String>();
    // A Mutex makes the receiver Sync, so the GIL-free wait below may borrow it.
    let rx = std::sync::Mutex::new(rx);
    let opts = &opts;
    let models = &models;
    let selected = &selected;
    let mut interrupt: Option<PyErr> = None;
    let outcome = std::thread::scope(|s| {
        let worker = s.spawn(move || {
            let on_record = |r: &TrialRecord| {
                let line = if want_json { serde_json::to_string(r).unwrap_or_default() } else { String::new() };
                let _ = tx.send(line);
            };
            match &out {
                Some(dir) => results::run_to_dir(scenario, models, opts, dir, existing, &on_record)
                    .map(|(records, _)| records)
                    .map_err(|e| match e {
                        results::RunError::Setup(s) => err::<SetupError>(&s),
                        e => err::<RunError>(&e),
                    }),
                None => run_selected(scenario, models, opts, selected, &on_record).map_err(|e| err::<SetupError>(&e)),
            }
        });
        loop {
            match py.detach(|| rx.lock().expect("receiver").recv_timeout(Duration::from_millis(100))) {
                Ok(line) => {
                    if let (Some(cb), None) = (&progress, &interrupt) {
                        let result = json_loads(py, &line).and_then(|d| cb.call1((d,)));
                        if let Err(e) = result {
                            stop.store(true, Ordering::Relaxed);
                            interrupt = Some(e);
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if interrupt.is_none() {
                        if let Err(e) = py.check_signals() {
                            stop.store(true, Ordering::Relaxed);
                            interrupt = Some(e);
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        match py.detach(|| worker.join()) {
            Ok(Ok(records)) => Outcome::Records(records),
            Ok(Err(e)) => Outcome::Failed(e),
            Err(_) => Outcome::Failed(msg::<RunError>("the run panicked (a bug: please report it)")),
        }
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    match outcome {
        Outcome::Records(records) => records_to_py(py, &records),
        Outcome::Failed(e) => Err(e),
    }
}

/// write_records(out, scenario, records, trials=None, perception=None, seed=None,
///               orientation="estimated", fingers="auto") -> dict
///
/// Writes a complete results folder (run.json, trials.jsonl sorted by trial, summary.json)
/// from records gathered elsewhere (e.g. Ray tasks), for the run these options describe (the
/// same options as `run`). Refuses records that do not belong to that run. Returns the summary.
#[pyfunction]
#[pyo3(signature = (
    out, scenario, records, trials = None, perception = None, seed = None,
    orientation = "estimated", fingers = "auto"
))]
#[allow(clippy::too_many_arguments)]
pub fn write_records<'py>(
    py: Python<'py>,
    out: PathBuf,
    scenario: &PyScenario,
    records: &Bound<'py, PyAny>,
    trials: Option<usize>,
    perception: Option<&str>,
    seed: Option<u64>,
    orientation: &str,
    fingers: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let opts = options(&scenario.inner, trials, perception, seed, None, orientation, fingers, None)?;
    let records = records_from_py(records)?;
    let summary = py
        .detach(|| results::write_records(&out, &scenario.inner, &opts, &records))
        .map_err(|e| err::<RunError>(&e))?;
    json_loads(py, &serde_json::to_string(&summary).map_err(|e| msg::<RunError>(e.to_string()))?)
}

/// summarize(records) -> dict
///
/// Success per object with 95 % Wilson intervals and failure reasons, as summary.json.
#[pyfunction]
pub fn summarize<'py>(py: Python<'py>, records: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let records = records_from_py(records)?;
    let summary = rs_summarize(&records);
    json_loads(py, &serde_json::to_string(&summary).map_err(|e| msg::<RunError>(e.to_string()))?)
}
