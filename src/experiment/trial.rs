//! One grasp trial, end to end: place the object, let it settle, look with both cameras,
//! estimate its pose (or take the truth), grasp, lift, judge. Plain data in, a record out.

use std::sync::Arc;
use std::time::Instant;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::dataset::image_rng;
use super::placement::table_pose;
use super::scenario::{CalibrationError, Scenario};
use crate::estimator::{CameraView, Estimator};
use crate::geometry::pose::pose_to_rows;
use crate::geometry::{Camera, Pose};
use crate::grasp::annotation::annotations_for;
use crate::grasp::config::GraspConfig;
use crate::grasp::trial::{ChosenGrasp, GraspExecutor, GraspOutcome, TraceStep};
use crate::metrics::pose_error::{NearestNeighbours, adds};
use crate::render::{Frame, Outputs, SceneRenderer, seg};
use crate::segmentation::Mask;
use crate::segmentation::{GroundTruthSegmenter, Segmenter};
use crate::sim::{Scene, Sim};

/// Where the grasp's belief about the object pose comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PerceptionMode {
    /// The ground-truth pose: isolates control failures.
    Oracle,
    /// Both cameras, the segmentation front end and the estimator.
    Estimated,
}

/// Wall times of one trial, seconds.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct TrialTimings {
    /// Placing and settling the object.
    pub settle: f64,
    /// Rendering and segmenting both cameras.
    pub render: f64,
    /// Pose estimation.
    pub estimate: f64,
    /// Grasp planning (IK and trajectories).
    pub plan: f64,
    /// Executing, lifting and holding.
    pub execute: f64,
    /// Everything.
    pub total: f64,
}

/// One line of `trials.jsonl`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TrialRecord {
    /// Trial index in the run (object-major).
    pub trial: usize,
    /// The trial's seed (its random stream).
    pub seed: u64,
    /// Object name.
    pub object: String,
    /// Perception mode.
    pub perception: PerceptionMode,
    /// Object sliding friction drawn for this trial.
    pub friction: f64,
    /// Object mass scale drawn for this trial.
    pub mass_scale: f64,
    /// True world-from-model pose after settling, 4×4, metres.
    pub true_pose: [[f64; 4]; 4],
    /// The pose the grasp used, 4×4 (equal to `true_pose` for the oracle; `null` if perception failed).
    pub estimated_pose: Option<[[f64; 4]; 4]>,
    /// ADD-S between the used and the true pose, metres.
    pub adds_m: Option<f64>,
    /// ADD-S over the object's diameter.
    pub adds_over_diameter: Option<f64>,
    /// Estimator confidence (silhouette agreement), when estimated.
    pub confidence: Option<f64>,
    /// The grasp chosen.
    pub grasp: Option<ChosenGrasp>,
    /// Lifted and held.
    pub success: bool,
    /// Failure reason (snake_case), `null` on success.
    pub reason: Option<String>,
    /// Human-readable detail of a failure.
    pub detail: Option<String>,
    /// Height the object gained, metres.
    pub height_gain_m: f64,
    /// Pads touching the object at the end.
    pub pads_in_contact: usize,
    /// Wall times.
    pub timings_s: TrialTimings,
}

/// Per-worker state for one object's scene: a simulation with its own model copy (per-trial
/// friction and mass change it), its renderer and grasp executor.
pub struct TrialWorker {
    /// The simulation.
    pub sim: Sim,
    /// The scene as compiled, shared: the nominal physics per-trial values scale from.
    base: Arc<Scene>,
    renderer: SceneRenderer,
    executor: GraspExecutor,
    nn: NearestNeighbours,
}

impl TrialWorker {
    /// A worker for a one-object scene.
    pub fn new(base: Arc<Scene>) -> Self {
        let scene = Arc::new(base.with_own_model());
        let nn = NearestNeighbours::new(&scene.spec.objects[0].0.points);
        TrialWorker {
            renderer: SceneRenderer::new(&scene),
            executor: GraspExecutor::new(scene.clone()),
            sim: Sim::new(scene),
            base,
            nn,
        }
    }
}

/// Watches a trial as it runs (rerun logging); every method defaults to doing nothing.
pub trait TrialObserver {
    /// Whether camera frames should include RGB (costs a shaded render per camera).
    fn wants_rgb(&self) -> bool {
        false
    }
    /// The trial begins.
    fn begin(&mut self, _trial: usize, _object: &str, _sim: &Sim) {}
    /// Camera `index` saw `frame` (true camera) and segmentation produced `mask`.
    fn camera(&mut self, _sim: &Sim, _index: usize, _camera: &Camera, _frame: &Frame, _mask: Option<&Mask>) {}
    /// The true pose after settling and the pose the grasp will use.
    fn poses(&mut self, _sim: &Sim, _truth: &Pose, _believed: Option<&Pose>) {}
    /// One control step of the grasp.
    fn step(&mut self, _sim: &Sim, _step: &TraceStep) {}
    /// The trial ended.
    fn end(&mut self, _record: &TrialRecord) {}
}

/// An observer that watches nothing.
pub struct NoObserver;
impl TrialObserver for NoObserver {}

/// The seed of trial `trial` of a run seeded with `seed`.
pub fn trial_seed(seed: u64, trial: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(trial as u64)
}

/// A copy of `camera` with calibration error drawn from `error`: the intrinsics and
/// extrinsics a miscalibrated estimator believes in.
pub fn miscalibrated(camera: &Camera, error: &CalibrationError, rng: &mut impl Rng) -> Camera {
    let mut normal =
        |sigma: f64| if sigma > 0.0 { Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng)) } else { 0.0 };
    let mut cam = camera.clone();
    let (dfx, dfy) = (normal(error.focal_rel), normal(error.focal_rel));
    let (dcx, dcy) = (normal(error.principal_px), normal(error.principal_px));
    cam.k[(0, 0)] *= 1.0 + dfx;
    cam.k[(1, 1)] *= 1.0 + dfy;
    cam.k[(0, 2)] += dcx;
    cam.k[(1, 2)] += dcy;
    let angle = normal(error.rotation_rad);
    let axis = nalgebra::Vector3::new(normal(1.0), normal(1.0), normal(1.0));
    let shift =
        nalgebra::Vector3::new(normal(error.translation_m), normal(error.translation_m), normal(error.translation_m));
    let mut world_from_camera = camera.world_from_camera();
    if let Some(axis) = nalgebra::Unit::try_new(axis, 1e-12) {
        world_from_camera.rotation =
            nalgebra::UnitQuaternion::from_axis_angle(&axis, angle) * world_from_camera.rotation;
    }
    world_from_camera.translation.vector += shift;
    cam.camera_from_world = world_from_camera.inverse();
    cam
}

/// Random streams of a trial, one per purpose, so adding a draw to one never shifts another.
const PLACEMENT_STREAM: u32 = 0;
const PHYSICS_STREAM: u32 = 1000;
const CALIBRATION_STREAM: u32 = 1001;

fn sample_range(r: [f64; 2], rng: &mut impl Rng) -> f64 {
    if r[0] < r[1] { rng.random_range(r[0]..=r[1]) } else { r[0] }
}

/// Runs one trial of object 0 of the worker's scene, with `observer` watching
/// ([`NoObserver`] for none).
#[allow(clippy::too_many_arguments)]
pub fn run_trial(
    scenario: &Scenario,
    worker: &mut TrialWorker,
    estimator: Option<&Estimator>,
    perception: PerceptionMode,
    grasp: &GraspConfig,
    trial: usize,
    seed: u64,
    observer: &mut dyn TrialObserver,
) -> TrialRecord {
    let t0 = Instant::now();
    let mut timings = TrialTimings::default();
    let mut rng = image_rng(seed, PLACEMENT_STREAM);
    let mut physics_rng = image_rng(seed, PHYSICS_STREAM);
    let mut calibration_rng = image_rng(seed, CALIBRATION_STREAM);
    let friction = sample_range(scenario.physics.friction, &mut physics_rng);
    let mass_scale = sample_range(scenario.physics.mass_scale, &mut physics_rng);
    let sim = &mut worker.sim;
    let model = sim.scene().spec.objects[0].0.clone();
    let mut record = TrialRecord {
        trial,
        seed,
        object: model.name.clone(),
        perception,
        friction,
        mass_scale,
        true_pose: pose_to_rows(&Pose::identity()),
        estimated_pose: None,
        adds_m: None,
        adds_over_diameter: None,
        confidence: None,
        grasp: None,
        success: false,
        reason: None,
        detail: None,
        height_gain_m: 0.0,
        pads_in_contact: 0,
        timings_s: TrialTimings::default(),
    };
    sim.set_object_physics(&worker.base, 0, friction, mass_scale);
    sim.reset();
    observer.begin(trial, &model.name, sim);
    sim.set_object_pose(0, &table_pose(&model, &scenario.placement, &mut rng));
    sim.forward();
    if let Err(e) = sim.settle(scenario.placement.settle_s, 2e-3) {
        record.reason = Some("simulation_error".into());
        record.detail = Some(format!("while settling: {e}"));
        return finish(record, timings, t0, observer);
    }
    timings.settle = t0.elapsed().as_secs_f64();
    let truth = sim.object_pose(0);
    record.true_pose = pose_to_rows(&truth);
    let believed = match perception {
        PerceptionMode::Oracle => {
            // Only for the observer: nothing here draws from the trial's random streams.
            if observer.wants_rgb() {
                for c in 0..sim.scene().cameras().len() {
                    let cam = sim.camera(c);
                    let frame = worker.renderer.render_with(sim, &cam, Outputs { rgb: true });
                    observer.camera(sim, c, &cam, &frame, None);
                }
            }
            Some(truth)
        }
        PerceptionMode::Estimated => {
            let t = Instant::now();
            let n = scenario.perception.cameras.min(sim.scene().cameras().len());
            let segmenter = GroundTruthSegmenter { noise: scenario.perception.noise.clone() };
            let mut cams = Vec::new();
            let mut masks = Vec::new();
            let mut failure = None;
            let outputs = Outputs { rgb: observer.wants_rgb(), ..Outputs::default() };
            for c in 0..n {
                let cam = sim.camera(c);
                let frame = worker.renderer.render_with(sim, &cam, outputs);
                let mask = segmenter.segment(&frame.seg, frame.width, frame.height, seg::object_id(0), &mut rng);
                observer.camera(sim, c, &cam, &frame, mask.as_ref().ok());
                match mask {
                    Ok(m) => masks.push(m),
                    Err(e) => failure = Some(format!("camera {}: {e}", c + 1)),
                }
                let calibration = &scenario.perception.calibration;
                cams.push(if calibration.is_zero() {
                    cam
                } else {
                    miscalibrated(&cam, calibration, &mut calibration_rng)
                });
            }
            timings.render = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let result = match (failure, estimator) {
                (Some(f), _) => Err(f),
                (None, None) => Err("no estimator for this object".to_string()),
                (None, Some(est)) => {
                    let views: Vec<CameraView> =
                        cams.iter().zip(&masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
                    est.estimate(&views).map_err(|e| e.to_string())
                }
            };
            timings.estimate = t.elapsed().as_secs_f64();
            match result {
                Ok(e) => {
                    record.confidence = Some(e.confidence);
                    Some(e.world_from_model)
                }
                Err(e) => {
                    record.reason = Some("perception_failed".into());
                    record.detail = Some(e);
                    None
                }
            }
        }
    };
    observer.poses(sim, &truth, believed.as_ref());
    let Some(believed) = believed else { return finish(record, timings, t0, observer) };
    let a = adds(&worker.nn, &model.points, &believed, &truth);
    record.estimated_pose = Some(pose_to_rows(&believed));
    record.adds_m = Some(a);
    record.adds_over_diameter = Some(a / model.diameter);
    let annotations = annotations_for(&model);
    let outcome: GraspOutcome =
        worker.executor.execute_with(sim, 0, &believed, &annotations, grasp, &mut |s, step| observer.step(s, step));
    timings.plan = outcome.timings_s.planning;
    timings.execute = outcome.timings_s.execution;
    record.success = outcome.success;
    record.reason = outcome
        .reason
        .map(|r| serde_json::to_value(r).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default());
    record.detail = outcome.detail.clone();
    record.grasp = outcome.grasp.clone();
    record.height_gain_m = outcome.height_gain_m;
    record.pads_in_contact = outcome.pads_in_contact;
    finish(record, timings, t0, observer)
}

fn finish(
    mut record: TrialRecord,
    mut timings: TrialTimings,
    t0: Instant,
    observer: &mut dyn TrialObserver,
) -> TrialRecord {
    timings.total = t0.elapsed().as_secs_f64();
    record.timings_s = timings;
    observer.end(&record);
    record
}
