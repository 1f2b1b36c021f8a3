//! From a checked scenario to a compiled scene.

use std::path::Path;

use rayon::prelude::*;

use super::scenario::Scenario;
use crate::models::ObjectModel;
use crate::models::object::ObjectError;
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
    #[error("scenario {scenario}: object '{object}': {source}")]
    Object {
        /// Scenario file.
        scenario: String,
        /// Object name.
        object: String,
        /// Cause.
        source: ObjectError,
    },
    /// The model did not compile.
    #[error(transparent)]
    Compose(#[from] ComposeError),
    /// The pose estimator could not be set up for an object (templates, camera, cache).
    #[error("object '{object}': the pose estimator could not be set up: {source}")]
    Estimator {
        /// Object name.
        object: String,
        /// Cause.
        source: crate::estimator::EstimateError,
    },
}

/// Builds every object model of a scenario (in parallel, in scenario order).
pub fn build_objects(scenario: &Scenario) -> Result<Vec<ObjectModel>, SetupError> {
    scenario
        .objects
        .par_iter()
        .map(|spec| {
            ObjectModel::build(spec).map_err(|source| SetupError::Object {
                scenario: scenario.path.display().to_string(),
                object: spec.name.clone(),
                source,
            })
        })
        .collect()
}

/// Compiles the scene holding `objects`, each parked on the floor behind the cameras until
/// a trial places it.
pub fn build_scene(scenario: &Scenario, objects: Vec<ObjectModel>, models_dir: &Path) -> Result<Scene, SetupError> {
    let scale = scenario.physics.mass_scale[0];
    let placed = objects
        .into_iter()
        .enumerate()
        .map(|(i, mut o)| {
            o.mass *= scale;
            o.inertia *= scale;
            (o, crate::sim::physics::parking_pose(i))
        })
        .collect();
    let spec = SceneSpec {
        models_dir: models_dir.to_path_buf(),
        cameras: scenario.cameras.clone(),
        objects: placed,
        timestep: scenario.physics.timestep,
        noslip_iterations: scenario.physics.noslip_iterations,
        object_friction: scenario.physics.friction[0],
    };
    Ok(Scene::build(spec)?)
}
