//! One grasp trial, end to end: place the object, let it settle, look with both cameras,
//! estimate its pose (or take the truth), grasp, lift, judge. Plain data in, a record out.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::perturb::{CentreAndAngle, InjectedError, centre_and_angle, model_centre, perturb};
use super::placement::table_pose;
use super::scenario::{CalibrationError, Scenario};
use super::streams::{Purpose, trial_stream};
use crate::estimator::{CameraView, Estimator};
use crate::geometry::pose::pose_to_rows;
use crate::geometry::{Camera, Pose};
use crate::grasp::config::GraspConfig;
use crate::grasp::strategy::GraspPlanner;
use crate::grasp::trial::{ChosenGrasp, GraspExecutor, GraspOutcome, PadReading, TraceStep};
use crate::metrics::pose_error::{NearestNeighbours, adds};
use crate::render::{Frame, Outputs};
use crate::segmentation::{FrameInput, Mask, SegmentationError, Segmenter};
use crate::sim::{Physics, Scene, SceneRenderer, Sim};

/// Where the grasp's belief about the object pose comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerceptionMode {
    /// The ground-truth pose: isolates control failures.
    Oracle,
    /// Both cameras, the segmentation front end and the estimator.
    Estimated,
    /// The ground truth with a controlled error (`[perception.error]`): tolerance curves.
    Perturbed,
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
    /// The engine that simulated it ([`Physics::engine`]; records written before there was a
    /// choice read as `mujoco`).
    #[serde(default = "mujoco_engine")]
    pub engine: String,
    /// Perception mode.
    pub perception: PerceptionMode,
    /// Object sliding friction drawn for this trial.
    pub friction: f64,
    /// Object mass scale drawn for this trial.
    pub mass_scale: f64,
    /// The simulated object mass after that scale, kg.
    #[serde(default)]
    pub object_mass_kg: f64,
    /// True world-from-model pose after settling, 4×4, metres.
    pub true_pose: [[f64; 4]; 4],
    /// The pose the grasp used, 4×4 (equal to `true_pose` for the oracle; `null` if perception failed).
    pub estimated_pose: Option<[[f64; 4]; 4]>,
    /// ADD-S between the used and the true pose, metres.
    pub adds_m: Option<f64>,
    /// The used pose's centre displacement and symmetry-aware rotation error (what
    /// tolerance curves are drawn over).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_error: Option<CentreAndAngle>,
    /// The error injected by `perturbed` perception.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub injected_error: Option<InjectedError>,
    /// ADD-S over the object's diameter.
    pub adds_over_diameter: Option<f64>,
    /// Estimator confidence (silhouette agreement), when estimated.
    pub confidence: Option<f64>,
    /// Whether the estimate was settled on the table (`perception.rest_prior`); absent when
    /// the prior was off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settled_on_table: Option<bool>,
    /// The grasp chosen.
    pub grasp: Option<ChosenGrasp>,
    /// Lifted and held.
    pub success: bool,
    /// Failure reason (snake_case), `null` on success.
    pub reason: Option<String>,
    /// Human-readable detail of a failure.
    pub detail: Option<String>,
    /// The phase a failed grasp failed in (`reach` … `hold`, `transport`, `disturbance`, …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed_in: Option<String>,
    /// The protocol stages survived, in order.
    #[serde(default)]
    pub stages_passed: Vec<String>,
    /// Mean total pad normal force per phase, newton.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub grip_force_n: BTreeMap<String, f64>,
    /// Mean per-finger grip target per phase, newton: what the regulator commanded.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub grip_target_n: BTreeMap<String, f64>,
    /// Mean per-finger normal force per phase, newton: what the pads measured.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub grip_measured_n: BTreeMap<String, f64>,
    /// The grip target set from the believed mass, newton per finger.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grip_initial_target_n: Option<f64>,
    /// Slips the pressure images showed, each answered by a higher grip target.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub slips: Vec<crate::grasp::grip::SlipEvent>,
    /// Slips that could not raise the grip (at its maximum, or a slip gain of 1).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub slips_unanswered: usize,
    /// Each pad at the end of the hold: force, active taxels, peak pressure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pads_at_hold: Option<Vec<PadReading>>,
    /// The object's motion in the hand over the hold ([`crate::grasp::trial::HandDrift`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_drift: Option<crate::grasp::trial::HandDrift>,
    /// Where each grasping finger touched the object when the grip was declared, object
    /// model frame at its true pose, metres.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub achieved_contacts: Vec<[f64; 3]>,
    /// For each planned contact of a synthesised grasp (`grasp.planned_contacts`), the
    /// distance to the nearest achieved one, metres.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub contact_error_m: Vec<f64>,
    /// Estimated perception: per camera, what the segmenter gave the estimator.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segmentation: Vec<CameraSegmentation>,
    /// Height the object gained, metres.
    pub height_gain_m: f64,
    /// Pads touching the object at the end.
    pub pads_in_contact: usize,
    /// Wall times.
    pub timings_s: TrialTimings,
}

/// What the segmenter made of one camera's frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraSegmentation {
    /// Scene camera, 1-based.
    pub camera: usize,
    /// The segmenter's name (`ground_truth`, `learned`, `onnx`).
    pub segmenter: String,
    /// IoU of its mask against the renderer's visible-pixel ground truth (`None`: no mask).
    pub iou: Option<f64>,
    /// Its confidence, 0–1 (`None`: no mask).
    pub score: Option<f64>,
    /// The estimate was made without this camera, whose mask showed too little of the object
    /// ([`crate::estimator::Estimator::estimate`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub left_out: bool,
}

crate::names::named_enum!(PerceptionMode, "perception", {
    PerceptionMode::Oracle => "oracle",
    PerceptionMode::Estimated => "estimated",
    PerceptionMode::Perturbed => "perturbed",
});

/// Per-worker state for one object's scene: the worker's engine (a world of its own, as
/// per-trial friction and mass change it), its renderer and grasp executor.
pub struct TrialWorker {
    /// The world.
    pub world: Box<dyn Physics>,
    renderer: SceneRenderer,
    executor: GraspExecutor,
    nn: NearestNeighbours,
}

impl TrialWorker {
    /// A worker over any engine's world of a one-object scene.
    pub fn new(world: Box<dyn Physics>) -> Self {
        let nn = NearestNeighbours::new(&world.spec().objects[0].0.points);
        TrialWorker {
            renderer: SceneRenderer::new(world.as_ref()),
            executor: GraspExecutor::new(world.as_ref()),
            world,
            nn,
        }
    }

    /// A MuJoCo worker with its own copy of the compiled scene's model.
    pub fn mujoco(base: &Scene) -> Self {
        Self::new(Box::new(Sim::new(Arc::new(base.with_own_model()))))
    }

    /// A rapier worker over the same scene ([`rapier_world`]).
    ///
    /// # Errors
    /// The scene cannot be described or rapier cannot build it.
    pub fn rapier(base: &Scene) -> Result<Self, crate::sim::rapier::RapierError> {
        Ok(Self::new(Box::new(rapier_world(base)?)))
    }

    /// The same worker running `protocol`'s phases.
    pub fn with_protocol(mut self, protocol: &crate::grasp::protocol::Protocol) -> Self {
        *self.executor.phases_mut() = protocol.phases();
        self
    }

    /// The same worker with another source of candidate grasps.
    pub fn with_planner(mut self, planner: Box<dyn GraspPlanner>) -> Self {
        self.executor = self.executor.with_planner(planner);
        self
    }

    /// The grasp executor (its planner and phases).
    pub fn executor_mut(&mut self) -> &mut GraspExecutor {
        &mut self.executor
    }

    /// The renderer of the worker's world.
    pub fn renderer(&self) -> &SceneRenderer {
        &self.renderer
    }
}

/// Watches a trial as it runs (rerun logging); every method defaults to doing nothing.
pub trait TrialObserver {
    /// Whether camera frames should include RGB (costs a shaded render per camera).
    fn wants_rgb(&self) -> bool {
        false
    }
    /// The trial begins.
    fn begin(&mut self, _trial: usize, _object: &str, _world: &dyn Physics) {}
    /// Camera `index` saw `frame` (true camera) and segmentation produced `mask`.
    fn camera(&mut self, _world: &dyn Physics, _index: usize, _camera: &Camera, _frame: &Frame, _mask: Option<&Mask>) {}
    /// The true pose after settling and the pose the grasp will use.
    fn poses(&mut self, _world: &dyn Physics, _truth: &Pose, _believed: Option<&Pose>) {}
    /// One control step of the grasp.
    fn step(&mut self, _world: &dyn Physics, _step: &TraceStep) {}
    /// The trial ended.
    fn end(&mut self, _record: &TrialRecord) {}
}

/// An observer that watches nothing.
pub struct NoObserver;
impl TrialObserver for NoObserver {}

pub use super::streams::trial_seed;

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

fn sample_range(r: [f64; 2], rng: &mut impl Rng) -> f64 {
    if r[0] < r[1] { rng.random_range(r[0]..=r[1]) } else { r[0] }
}

/// Everything one trial uses: the scenario, the worker (its engine, renderer and grasp
/// executor with its planner), the segmenter, the estimator and the observer.
pub struct TrialContext<'a> {
    /// The scenario (placement, physics ranges, perception settings).
    pub scenario: &'a Scenario,
    /// The worker whose world runs the trial.
    pub worker: &'a mut TrialWorker,
    /// The segmentation front end.
    pub segmenter: &'a dyn Segmenter,
    /// The pose estimator of the object (`None`: estimated perception fails with the reason).
    pub estimator: Option<&'a Estimator>,
    /// Where the grasp's belief comes from.
    pub perception: PerceptionMode,
    /// Grasp settings.
    pub grasp: &'a GraspConfig,
    /// Who watches ([`NoObserver`] for none).
    pub observer: &'a mut dyn TrialObserver,
    /// Trial index in the run.
    pub trial: usize,
    /// The trial's seed ([`trial_seed`]).
    pub seed: u64,
}

fn mujoco_engine() -> String {
    "mujoco".into()
}

/// Runs one trial of object 0 of the worker's scene.
pub fn run_trial(ctx: TrialContext<'_>) -> TrialRecord {
    let TrialContext { scenario, worker, segmenter, estimator, perception, grasp, observer, trial, seed } = ctx;
    let t0 = Instant::now();
    let mut timings = TrialTimings::default();
    let mut placement_rng = trial_stream(seed, Purpose::Placement);
    let mut physics_rng = trial_stream(seed, Purpose::Physics);
    let mut calibration_rng = trial_stream(seed, Purpose::Calibration);
    let mut segmentation_rng = trial_stream(seed, Purpose::Segmentation);
    let mut pose_error_rng = trial_stream(seed, Purpose::PoseError);
    let friction = sample_range(scenario.physics.friction, &mut physics_rng);
    let mass_scale = sample_range(scenario.physics.mass_scale, &mut physics_rng);
    let world = worker.world.as_mut();
    let model = world.spec().objects[0].0.clone();
    let mut record = TrialRecord {
        trial,
        seed,
        object: model.name.clone(),
        engine: world.engine().to_string(),
        perception,
        friction,
        mass_scale,
        object_mass_kg: 0.0,
        true_pose: pose_to_rows(&Pose::identity()),
        estimated_pose: None,
        adds_m: None,
        pose_error: None,
        injected_error: None,
        adds_over_diameter: None,
        confidence: None,
        settled_on_table: None,
        grasp: None,
        success: false,
        reason: None,
        detail: None,
        failed_in: None,
        stages_passed: Vec::new(),
        grip_force_n: BTreeMap::new(),
        grip_target_n: BTreeMap::new(),
        grip_measured_n: BTreeMap::new(),
        grip_initial_target_n: None,
        slips: Vec::new(),
        slips_unanswered: 0,
        pads_at_hold: None,
        hold_drift: None,
        achieved_contacts: Vec::new(),
        contact_error_m: Vec::new(),
        segmentation: Vec::new(),
        height_gain_m: 0.0,
        pads_in_contact: 0,
        timings_s: TrialTimings::default(),
    };
    world.set_object_physics(0, friction, mass_scale);
    record.object_mass_kg = world.object_mass(0);
    world.reset();
    observer.begin(trial, &model.name, world);
    world.set_object_pose(0, &table_pose(&model, &scenario.placement, &mut placement_rng));
    world.forward();
    if let Err(e) = world.settle(scenario.placement.settle_s, 2e-3) {
        record.reason = Some("simulation_error".into());
        record.detail = Some(format!("while settling: {e}"));
        return finish(record, timings, t0, observer);
    }
    timings.settle = t0.elapsed().as_secs_f64();
    let truth = world.object_pose(0);
    record.true_pose = pose_to_rows(&truth);
    let renderer = &worker.renderer;
    let centre = model_centre(&model.points);
    let believed = match perception {
        PerceptionMode::Oracle | PerceptionMode::Perturbed => {
            // Only for the observer: nothing here draws from the trial's random streams.
            if observer.wants_rgb() {
                for c in 0..world.spec().cameras.len() {
                    let cam = world.camera(c);
                    let frame = renderer.render_with(world, &cam, Outputs { rgb: true });
                    observer.camera(world, c, &cam, &frame, None);
                }
            }
            if perception == PerceptionMode::Perturbed {
                let eye = world.camera(0).world_from_camera().translation.vector.into();
                let (believed, injected) =
                    perturb(&truth, &centre, &eye, &scenario.perception.error, &mut pose_error_rng);
                record.injected_error = Some(injected);
                Some(believed)
            } else {
                Some(truth)
            }
        }
        PerceptionMode::Estimated => {
            let t = Instant::now();
            let n = scenario.perception.cameras_used(world.spec().cameras.len());
            let mut cams = Vec::new();
            let mut masks = Vec::new();
            let mut failure = None;
            let mut unseen = Vec::new();
            let outputs = Outputs { rgb: observer.wants_rgb() || segmenter.needs_rgb() };
            for c in 0..n {
                let cam = world.camera(c);
                let frame = renderer.render_with(world, &cam, outputs);
                let found = segmenter
                    .segment(&FrameInput::from_frame(&frame, c), 1, &mut segmentation_rng)
                    .and_then(|mut instances| instances.swap_remove(0));
                let truth = Mask::from_labels(&frame.seg, frame.width, frame.height, crate::render::seg::object_id(0));
                record.segmentation.push(CameraSegmentation {
                    camera: c + 1,
                    segmenter: segmenter.name().to_string(),
                    iou: found.as_ref().ok().zip(truth.ok()).and_then(|(d, t)| d.mask.iou(&t).ok()),
                    score: found.as_ref().ok().map(|d| d.score),
                    left_out: false,
                });
                let mask = match found {
                    Ok(d) => Ok(d.mask),
                    // An empty mask, which the estimator leaves out while another camera sees it.
                    Err(e @ (SegmentationError::NotFound { .. } | SegmentationError::NotVisible { .. })) => {
                        unseen.push(format!("camera {}: {e}", c + 1));
                        Ok(Mask::empty(frame.width, frame.height))
                    }
                    Err(e) => Err(e),
                };
                observer.camera(world, c, &cam, &frame, mask.as_ref().ok());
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
            if unseen.len() == n {
                failure = failure.or(Some(unseen.join("; ")));
            }
            let t = Instant::now();
            let result = match (failure, estimator) {
                (Some(f), _) => Err(f),
                (None, None) => Err("no estimator for this object".to_string()),
                (None, Some(est)) => {
                    let views: Vec<CameraView> =
                        cams.iter().zip(&masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
                    let e = est.estimate(&views).map_err(|e| match unseen.is_empty() {
                        true => e.to_string(),
                        false => format!("{e} ({})", unseen.join("; ")),
                    });
                    record.settled_on_table = est.config.support.and(e.as_ref().ok()).map(|e| e.settled);
                    e
                }
            };
            timings.estimate = t.elapsed().as_secs_f64();
            match result {
                Ok(e) => {
                    record.confidence = Some(e.confidence);
                    for (c, seg) in record.segmentation.iter_mut().enumerate() {
                        seg.left_out = !e.cameras.contains(&c);
                    }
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
    observer.poses(world, &truth, believed.as_ref());
    let Some(believed) = believed else { return finish(record, timings, t0, observer) };
    let a = adds(&worker.nn, &model.points, &believed, &truth);
    record.estimated_pose = Some(pose_to_rows(&believed));
    record.adds_m = Some(a);
    record.pose_error = Some(centre_and_angle(&believed, &truth, &centre, &model.symmetries));
    record.adds_over_diameter = Some(a / model.diameter);
    // The protocol sets how far to lift and how long to hold.
    let grasp = &GraspConfig { lift_m: scenario.protocol.lift_m, hold_s: scenario.protocol.hold_s, ..grasp.clone() };
    let outcome: GraspOutcome =
        worker.executor.execute_with(world, 0, &believed, grasp, &mut |w, step| observer.step(w, step));
    timings.plan = outcome.timings_s.planning;
    timings.execute = outcome.timings_s.execution;
    record.success = outcome.success;
    record.reason = outcome
        .reason
        .map(|r| serde_json::to_value(r).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default());
    record.detail = outcome.detail.clone();
    record.failed_in = outcome.failed_in.map(|p| p.to_string());
    record.stages_passed = outcome.stages_passed.iter().map(|p| p.to_string()).collect();
    record.grip_force_n = outcome.grip_force_n.clone();
    record.grip_target_n = outcome.grip_target_n.clone();
    record.grip_measured_n = outcome.grip_measured_n.clone();
    record.grip_initial_target_n = outcome.grip_initial_target_n;
    record.slips = outcome.slips.clone();
    record.slips_unanswered = outcome.slips_unanswered;
    record.pads_at_hold = outcome.pads_at_hold.clone();
    record.hold_drift = outcome.hold_drift;
    record.achieved_contacts = outcome.achieved_contacts.clone();
    record.contact_error_m = outcome.contact_error_m.clone();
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

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// `scene` in rapier: the MJCF described ([`crate::sim::mujoco::describe`]) and built by
/// [`crate::sim::rapier::RapierWorld`], with the MJCF's robot model as the controller's model.
///
/// # Errors
/// The URDF cannot be written or rapier cannot build the world.
pub fn rapier_world(scene: &Scene) -> Result<crate::sim::rapier::RapierWorld, crate::sim::rapier::RapierError> {
    use crate::sim::rapier::{RapierError, RapierWorld};
    let desc = crate::sim::mujoco::describe::describe(scene).map_err(|e| RapierError::Urdf(e.to_string()))?;
    let own = Arc::new(scene.clone());
    let factory: crate::sim::rapier::RobotModelFactory = Arc::new(move || {
        Box::new(crate::sim::mujoco::MujocoRobot::new(own.clone())) as Box<dyn crate::sim::RobotModel>
    });
    RapierWorld::new(Arc::new(desc), factory)
}
