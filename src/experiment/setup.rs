//! From a checked scenario to a compiled scene.

use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;

use super::scenario::{Scenario, SegmenterKind};
use crate::models::ObjectModel;
use crate::models::object::ObjectError;
use crate::names::Named;
use crate::segmentation::learned::{ClassMapModel, ClassMapSegmenter, LearnedModel, ModelError};
use crate::segmentation::onnx::OnnxModel;
use crate::segmentation::{GroundTruthSegmenter, NoiseModel, Segmenter};
use crate::sim::Scene;
use crate::sim::SceneSpec;
use crate::sim::compose::ComposeError;

/// Errors preparing a scenario's scene.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The request itself is wrong (a trial index out of range, ...).
    #[error("{0}")]
    Input(String),
    /// An object could not be built.
    #[error("scenario {scenario}: object '{object}': {cause}")]
    Object {
        /// Scenario file.
        scenario: String,
        /// Object name.
        object: String,
        /// Cause.
        cause: ObjectError,
    },
    /// The model did not compile.
    #[error(transparent)]
    Compose(#[from] ComposeError),
    /// The chosen engine cannot build an object's scene.
    #[error("object '{object}': the {engine} engine cannot build its scene: {cause}")]
    Engine {
        /// Object name.
        object: String,
        /// The engine.
        engine: &'static str,
        /// Cause.
        cause: crate::sim::rapier::RapierError,
    },
    /// The scenario's segmentation model cannot be used (`perception.segmenter_model`).
    #[error("perception.segmenter_model: {0}")]
    Segmenter(#[from] crate::segmentation::learned::ModelError),
    /// The pose estimator could not be set up for an object (templates, camera, cache).
    #[error("object '{object}': the pose estimator could not be set up: {cause}")]
    Estimator {
        /// Object name.
        object: String,
        /// Cause.
        cause: crate::estimator::EstimateError,
    },
}

/// The class-map model a `kind` of segmenter runs, loaded from `path` (`None` for ground
/// truth, which has no model).
pub fn load_class_map_model(
    kind: SegmenterKind,
    path: Option<&Path>,
) -> Result<Option<Arc<dyn ClassMapModel>>, ModelError> {
    let path =
        || path.expect("a learned or ONNX segmenter comes with its model (the scenario and the CLI require one)");
    Ok(match kind {
        SegmenterKind::GroundTruth => None,
        SegmenterKind::Learned => Some(Arc::new(LearnedModel::load(path())?)),
        SegmenterKind::Onnx => Some(Arc::new(OnnxModel::load(path())?)),
    })
}

/// The scenario's segmentation model, loaded once (`None` for ground truth).
pub fn load_segmentation_model(scenario: &Scenario) -> Result<Option<Arc<dyn ClassMapModel>>, SetupError> {
    let perception = &scenario.perception;
    let model = load_class_map_model(perception.segmenter, perception.segmenter_model.as_deref())?;
    // Every object must be a class of the model: an error now, not a failed trial each.
    if let Some(m) = &model {
        for o in &scenario.objects {
            m.class_of(&o.name)?;
        }
    }
    Ok(model)
}

/// The segmenter of a scene holding `objects` (instance order): `model` run as a `kind`
/// segmenter, or without a model the renderer's ground truth degraded by `noise`.
pub fn build_segmenter(
    kind: SegmenterKind,
    noise: &NoiseModel,
    model: Option<&Arc<dyn ClassMapModel>>,
    objects: &[&str],
) -> Result<Box<dyn Segmenter>, ModelError> {
    Ok(match model {
        None => Box::new(GroundTruthSegmenter { noise: noise.clone() }),
        Some(m) => Box::new(ClassMapSegmenter::new(m.clone(), objects, kind.name())?),
    })
}

/// The segmenter of a scene holding `objects` (scenario order): the scenario's model, or the
/// renderer's ground truth with the scenario's noise.
pub fn segmenter_for(
    scenario: &Scenario,
    model: Option<&Arc<dyn ClassMapModel>>,
    objects: &[&str],
) -> Result<Box<dyn Segmenter>, SetupError> {
    let perception = &scenario.perception;
    Ok(build_segmenter(perception.segmenter, &perception.noise, model, objects)?)
}

/// Builds every object model of a scenario (in parallel, in scenario order).
pub fn build_objects(scenario: &Scenario) -> Result<Vec<ObjectModel>, SetupError> {
    scenario
        .objects
        .par_iter()
        .map(|spec| {
            let what = || format!("building object '{}' (mesh, collision parts, point cloud, diameter)", spec.name);
            with_notice(what, SLOW_STEP, || ObjectModel::build(spec)).map_err(|cause| SetupError::Object {
                scenario: scenario.path.display().to_string(),
                object: spec.name.clone(),
                cause,
            })
        })
        .collect()
}

/// The pose estimator of a one-object scene's object, configured as the scenario's
/// `[perception]` says, for camera 1 of the scene; its errors name the object.
pub fn build_estimator(
    scenario: &Scenario,
    scene: &std::sync::Arc<Scene>,
    cache_dir: Option<&Path>,
) -> Result<crate::estimator::Estimator, SetupError> {
    use crate::estimator::{Estimator, EstimatorConfig, EstimatorModel, TemplateParams};
    use crate::sim::Physics;
    let sim = crate::sim::Sim::new(scene.clone());
    // Both engines hold a resting object its contact margin above the table (sim::description).
    let support = scenario.perception.settles_on_table().then(|| crate::estimator::SupportPlane {
        up: nalgebra::Vector3::z(),
        height: sim.table_top_z() + scene.object_margin(0),
    });
    let config = EstimatorConfig {
        method: scenario.perception.method,
        templates: TemplateParams { views: scenario.perception.views, ..Default::default() },
        up_prior: scenario.perception.upright_prior.then(nalgebra::Vector3::z),
        support,
        ..Default::default()
    };
    let cam1 = sim.camera(0);
    let object = &scene.spec.objects[0].0;
    Estimator::new(EstimatorModel::from_object(object), &cam1, config, cache_dir)
        .map_err(|cause| SetupError::Estimator { object: object.name.clone(), cause })
}

/// A step that takes longer than this says what it is doing.
pub const SLOW_STEP: std::time::Duration = std::time::Duration::from_secs(2);

/// Runs `work`; if it is still running after `after`, prints `what()` once on stderr (and how
/// long it took when it ends), so a large mesh is not a silent wait.
pub fn with_notice<T>(what: impl Fn() -> String + Sync, after: std::time::Duration, work: impl FnOnce() -> T) -> T {
    use std::sync::{Condvar, Mutex};
    let done = (Mutex::new(false), Condvar::new());
    let start = std::time::Instant::now();
    std::thread::scope(|s| {
        let watcher = s.spawn(|| {
            let (lock, cv) = &done;
            let guard = lock.lock().unwrap_or_else(|p| p.into_inner());
            let (finished, _) = cv.wait_timeout_while(guard, after, |d| !*d).unwrap_or_else(|p| p.into_inner());
            let slow = !*finished;
            if slow {
                eprintln!("{}…", what());
            }
            slow
        });
        let out = work();
        *done.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
        done.1.notify_all();
        if watcher.join().unwrap_or(false) {
            eprintln!("{} took {:.1} s", what(), start.elapsed().as_secs_f64());
        }
        out
    })
}

/// Compiles the scene holding `objects`, each parked on the floor behind the cameras until
/// a trial places it.
pub fn build_scene(scenario: &Scenario, objects: Vec<ObjectModel>, models_dir: &Path) -> Result<Scene, SetupError> {
    // Nominal masses: each trial scales them (Physics::set_object_physics), once.
    let placed = objects.into_iter().enumerate().map(|(i, o)| (o, crate::sim::physics::parking_pose(i))).collect();
    let spec = SceneSpec {
        models_dir: models_dir.to_path_buf(),
        cameras: scenario.cameras.clone(),
        objects: placed,
        timestep: scenario.physics.timestep,
        noslip_iterations: scenario.physics.noslip_iterations,
        rapier_substeps: scenario.physics.rapier_substeps,
        pad_friction: scenario.physics.friction[0],
    };
    let faces: usize = spec.objects.iter().map(|(o, _)| o.mesh.triangles.len()).sum();
    let what = || format!("compiling the MuJoCo scene ({faces} object faces)");
    Ok(with_notice(what, SLOW_STEP, || Scene::build(spec))?)
}
