//! Motion planning of a grasp: from a believed object pose and ranked candidate grasps (a
//! [`super::strategy::GraspPlanner`]'s) to TCP poses (pre-grasp, grasp, lift), a preshape and
//! arm trajectories.
//!
//! Candidates are every annotation under every symmetry of the object (and half a turn about
//! the approach, where the hand allows it), mapped into the world by the believed pose, or
//! in [`OrientationMode::Fixed`] only their position. They are tried annotation by annotation,
//! least wrist turn from home first. A candidate is planned when:
//! 1. the object, measured across the fingers' path, fits the hand's opening (the opening is
//!    that width plus the clearance on each side);
//! 2. the fingertips clear the table (else the hand is raised until they do);
//! 3. the open hand overlaps the believed object neither at the grasp nor on the straight
//!    approach to it;
//! 4. IK reaches the pre-grasp, the straight approach line and the lift line, and Ruckig
//!    plans the joint motion from the start to the pre-grasp.
//!
//! Nothing is forced: when no candidate passes, the error says why the best one failed.

use std::collections::BTreeMap;
use std::sync::Arc;

use nalgebra::{Point3, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d::shape::ConvexPolyhedron;

use super::annotation::{ApproachPath, GraspAnnotation, flip};
use super::cartesian::cartesian_line;
use super::collision::{Obstacle, Obstacles, PointIndex};
use super::config::{GraspConfig, OrientationMode};
use super::hand::{FingerSet, HandGeom, HandModel, HandShape, Preshape};
use super::ik::IkSolver;
use super::strategy::RankedGrasps;
use super::trajectory::{JointLimits, JointTrajectory, point_to_point};
use crate::geometry::Pose;
use crate::models::ObjectModel;
use crate::models::object::ModelKey;
use crate::sim::physics::{Physics, TableTop};
use crate::sim::spec::ARM_HOME;

/// Why no grasp could be planned.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Inputs that cannot be planned with (no such object, a non-finite pose).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// No candidate passed; the reason of the most promising one.
    #[error("no reachable grasp among {candidates} candidates: {reason}")]
    Unreachable {
        /// Candidates considered.
        candidates: usize,
        /// Why the first candidate in preference order failed.
        reason: String,
    },
}

/// One candidate grasp in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Index of its annotation.
    pub annotation: usize,
    /// Index of the symmetry transform applied (0: identity).
    pub symmetry: usize,
    /// Turned half a turn about the approach.
    pub flipped: bool,
    /// Grasping fingers.
    pub fingers: FingerSet,
    /// The grasp frame in the world.
    pub world_from_grasp: Pose,
    /// Unit direction from the grasp to the pre-grasp, world frame.
    pub retreat: Unit<Vector3<f64>>,
    /// Preference cost (smaller first): the palm's rotation away from its home orientation.
    pub cost: f64,
}

/// A planned grasp.
#[derive(Clone, Debug)]
pub struct GraspPlan {
    /// The chosen candidate.
    pub candidate: Candidate,
    /// Its annotation's name.
    pub name: String,
    /// The open hand.
    pub preshape: Preshape,
    /// Opening between the grasping pads, metres.
    pub opening_m: f64,
    /// How far the hand was raised to clear the table, metres.
    pub raised_m: f64,
    /// The palm at the grasp, world frame.
    pub world_from_palm: Pose,
    /// TCP at the pre-grasp, grasp and top of the lift.
    pub tcp: [Pose; 3],
    /// Arm joints at the pre-grasp and grasp.
    pub q_pregrasp: [f64; 7],
    /// Arm joints at the grasp.
    pub q_grasp: [f64; 7],
    /// From the start configuration to the pre-grasp (Ruckig).
    pub reach: JointTrajectory,
    /// The straight approach from the pre-grasp to the grasp.
    pub approach: JointTrajectory,
    /// Candidates considered.
    pub candidates: usize,
    /// Candidates the motion planner rejected before this one, by filter (opening, table,
    /// collision, ik).
    pub rejected: BTreeMap<String, usize>,
    /// Lever of the believed weight about a two-finger grasp's planned contact line, metres
    /// (the annotation's; 0 for three fingers, which hold a moment by their forces).
    pub weight_lever_m: f64,
    /// For a pinch at the table's edge, the pads' bearing length (the annotation's
    /// `edge_patch_m`): the weight's lever then tips the object about the pads.
    pub edge_patch_m: Option<f64>,
}

/// What every candidate of one request is planned against.
struct Setting<'a> {
    annotations: &'a [GraspAnnotation],
    /// The believed object's points in the world.
    object: PointIndex,
    table: TableTop,
    q_start: [f64; 7],
    dt: f64,
    config: &'a GraspConfig,
    obstacles: Obstacles,
}

/// Why one candidate was not planned.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
enum Rejection {
    #[error(
        "at no opening do the fingers keep {:.0} mm from the object (it is too wide for the hand, or the open \
         fingers would lie across it)",
        1e3 * clearance_m
    )]
    NoOpening { clearance_m: f64 },
    #[error("the open hand would overlap the object {:.0} mm before the grasp (at {:.3?})", 1e3 * before_m, at.coords.as_slice())]
    Overlap { before_m: f64, at: Point3<f64> },
    #[error("the hand would have to rise {:.0} mm above the table, {:.0} mm more than the grasp allows", 1e3 * raise_m, 1e3 * (raise_m - allowed_m))]
    Table { raise_m: f64, allowed_m: f64 },
    #[error("the open hand would touch the {} {:.0} mm before the grasp", match obstacle { Obstacle::Table => "table", Obstacle::Object => "object's convex parts" }, 1e3 * before_m)]
    Collision { obstacle: Obstacle, before_m: f64 },
    #[error("{stage}: {error}")]
    Motion { stage: &'static str, error: String },
}

impl Rejection {
    /// The filter that rejected, for the record's counts.
    fn filter(&self) -> &'static str {
        match self {
            Rejection::NoOpening { .. } => "opening",
            Rejection::Table { .. } => "table",
            Rejection::Overlap { .. } | Rejection::Collision { .. } => "collision",
            Rejection::Motion { .. } => "ik",
        }
    }
}

/// Plans grasps in one scene; owns its IK solver and hand model (scratch data of their own).
pub struct MotionPlanner {
    ik: IkSolver,
    hand: HandModel,
    home_palm: UnitQuaternion<f64>,
    palm_from_tcp: Pose,
    /// The last model's convex parts.
    parts: Option<(ModelKey, Arc<Vec<ConvexPolyhedron>>)>,
}

impl std::fmt::Debug for MotionPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MotionPlanner").finish_non_exhaustive()
    }
}

/// The palm, the finger bases and a parked thumb keep at most this far from the believed
/// object at the grasp, metres (less if the clearance is less).
const PALM_CLEARANCE: f64 = 0.01;
/// The open hand must stay this far from the believed object's points, metres.
const HAND_MARGIN: f64 = 0.002;
/// The open fingertips at the pre-grasp stay this far from the object along the approach, metres.
const PREGRASP_MARGIN: f64 = 0.02;
/// Positions checked along the straight approach.
const APPROACH_SAMPLES: usize = 16;

impl MotionPlanner {
    /// A planner for a world's robot (IK and hand model on scratch state of their own).
    pub fn new(world: &dyn Physics) -> Self {
        let mut ik = IkSolver::tcp(world.robot_model());
        let mut hand = HandModel::new(world.robot_model());
        let home_palm = ik.forward_kinematics(&ARM_HOME).rotation
            * hand.shape(&[0.0; 7], FingerSet::Two).palm_from_tcp.rotation.inverse();
        let palm_from_tcp = hand.shape(&[0.0; 7], FingerSet::Two).palm_from_tcp;
        MotionPlanner { ik, hand, home_palm, palm_from_tcp, parts: None }
    }

    /// The convex parts of `model`, built once while the planner plans for it.
    fn parts_of(&mut self, model: &ObjectModel) -> Arc<Vec<ConvexPolyhedron>> {
        let key = model.cache_key();
        match &self.parts {
            Some((k, parts)) if *k == key => parts.clone(),
            _ => {
                let parts = Arc::new(Obstacles::parts(model));
                self.parts = Some((key, parts.clone()));
                parts
            }
        }
    }

    /// The IK solver (for planning the lift from where the arm actually is).
    pub fn ik(&mut self) -> &mut IkSolver {
        &mut self.ik
    }

    /// The hand model.
    pub fn hand(&mut self) -> &mut HandModel {
        &mut self.hand
    }

    /// The palm's orientation at the arm's home pose (fingers down).
    pub fn home_palm(&self) -> UnitQuaternion<f64> {
        self.home_palm
    }

    /// The TCP pose that puts the palm at `world_from_palm`.
    pub fn tcp_of_palm(&self, world_from_palm: &Pose) -> Pose {
        world_from_palm * self.palm_from_tcp
    }

    /// Every candidate of `annotations` for `model` believed at `world_from_model`, in
    /// preference order ([`rank_candidates`] with this robot's home palm).
    pub fn candidates(
        &self,
        model: &ObjectModel,
        world_from_model: &Pose,
        annotations: &[GraspAnnotation],
        config: &GraspConfig,
    ) -> Vec<Candidate> {
        rank_candidates(model, world_from_model, annotations, config, self.home_palm)
    }

    /// Plans a grasp of `object` believed at `world_from_model` from its `annotations`
    /// (ranked by [`rank_candidates`]), from the arm's configuration in `world`.
    pub fn plan(
        &mut self,
        world: &dyn Physics,
        object: usize,
        world_from_model: &Pose,
        annotations: &[GraspAnnotation],
        config: &GraspConfig,
    ) -> Result<GraspPlan, PlanError> {
        let Some((model, _)) = world.spec().objects.get(object) else {
            return Err(PlanError::InvalidInput(format!(
                "object {object} does not exist (the scene has {})",
                world.object_count()
            )));
        };
        let ranked = RankedGrasps {
            annotations: annotations.to_vec(),
            candidates: self.candidates(model, world_from_model, annotations, config),
            ..RankedGrasps::default()
        };
        self.plan_ranked(world, object, world_from_model, &ranked, config)
    }

    /// Plans a grasp of `object` believed at `world_from_model` from ranked candidates, tried
    /// in their order, from the arm's configuration in `world`.
    pub fn plan_ranked(
        &mut self,
        world: &dyn Physics,
        object: usize,
        world_from_model: &Pose,
        ranked: &RankedGrasps,
        config: &GraspConfig,
    ) -> Result<GraspPlan, PlanError> {
        self.plan_ranked_from(world, object, world_from_model, ranked, config, None)
    }

    /// As [`Self::plan_ranked`], the reach starting at arm configuration `q_start` (the arm's
    /// own in `world` if `None`): a grasp planned to follow another motion.
    pub fn plan_ranked_from(
        &mut self,
        world: &dyn Physics,
        object: usize,
        world_from_model: &Pose,
        ranked: &RankedGrasps,
        config: &GraspConfig,
        q_start: Option<[f64; 7]>,
    ) -> Result<GraspPlan, PlanError> {
        let annotations = &ranked.annotations[..];
        let objects = &world.spec().objects;
        if object >= objects.len() {
            return Err(PlanError::InvalidInput(format!(
                "object {object} does not exist (the scene has {})",
                objects.len()
            )));
        }
        let finite = world_from_model.translation.vector.iter().chain(world_from_model.rotation.coords.iter());
        if !finite.into_iter().all(|v| v.is_finite()) {
            return Err(PlanError::InvalidInput("the believed object pose is not finite".into()));
        }
        if annotations.is_empty() {
            let reason = if ranked.filters.stages.is_empty() {
                "the object has no grasp annotations".to_string()
            } else {
                let counts = ranked.filters.listed();
                let last = ranked.filters.stages.iter().rev().find(|(_, n)| *n > 0).map(|(k, _)| k.as_str());
                let removed = ranked.filters.stages.iter().find(|(_, n)| *n == 0).map(|(k, _)| k.as_str());
                format!(
                    "no candidate survived the planner's filters (the last ones fell at '{}' after '{}'; {})",
                    removed.unwrap_or("?"),
                    last.unwrap_or("nothing"),
                    counts.join(", ")
                )
            };
            return Err(PlanError::Unreachable { candidates: 0, reason });
        }
        let model = &objects[object].0;
        let candidates = &ranked.candidates;
        if candidates.is_empty() {
            return Err(PlanError::Unreachable {
                candidates: 0,
                reason: format!(
                    "no annotated grasp approaches within {:.0}° of straight down",
                    config.max_tilt_rad.to_degrees()
                ),
            });
        }
        let setting = Setting {
            annotations,
            object: PointIndex::new(model.points.iter().map(|p| world_from_model * p).collect()),
            table: world.table_top(),
            q_start: q_start.unwrap_or_else(|| world.arm_q()),
            dt: world.timestep(),
            config,
            obstacles: Obstacles::with_parts(self.parts_of(model), world_from_model, &world.table_top()),
        };
        let mut first_reason: Option<String> = None;
        let mut ik_tries = 0;
        let mut rejected: BTreeMap<String, usize> = BTreeMap::new();
        for cand in candidates {
            let result = self.try_candidate(cand, &setting, &mut ik_tries);
            match result {
                Ok(mut plan) => {
                    plan.candidates = candidates.len();
                    plan.rejected = rejected;
                    return Ok(plan);
                }
                Err(reason) => {
                    *rejected.entry(reason.filter().to_string()).or_insert(0) += 1;
                    if first_reason.is_none() {
                        first_reason = Some(format!("{} (annotation '{}')", reason, annotations[cand.annotation].name));
                    }
                }
            }
            if ik_tries >= config.max_ik_candidates.max(1) {
                break;
            }
        }
        let mut counts = ranked.filters.listed();
        counts.extend(rejected.iter().map(|(k, n)| format!("rejected by {k} {n}")));
        let reason = first_reason.unwrap_or_default();
        let reason = if counts.is_empty() { reason } else { format!("{reason}; candidates: {}", counts.join(", ")) };
        Err(PlanError::Unreachable { candidates: candidates.len(), reason })
    }

    fn try_candidate(
        &mut self,
        cand: &Candidate,
        setting: &Setting<'_>,
        ik_tries: &mut usize,
    ) -> Result<GraspPlan, Rejection> {
        let Setting { annotations, ref object, ref table, ref q_start, dt, config, ref obstacles } = *setting;
        let ann = &annotations[cand.annotation];
        let fingers = cand.fingers;
        // 1. The opening: the narrowest at which every link of the grasping fingers keeps the
        //    clearance from the believed object, and the rest of the hand (palm, finger bases,
        //    parked thumb) up to PALM_CLEARANCE of it.
        let clearance = ann.clearance_m.unwrap_or(config.opening_clearance_m).max(0.0);
        let palm_clearance = clearance.min(PALM_CLEARANCE);
        let grasp_in_palm =
            |shape: &HandShape| Point3::new(shape.pinch_centre.x, shape.pinch_centre.y, shape.tip_z - ann.tip_depth_m);
        let world_from_grasp = cand.world_from_grasp;
        let min_half_opening = ann.min_half_opening_m;
        let last_inside = std::cell::Cell::new(0);
        let fits = |shape: &HandShape| {
            if min_half_opening.is_some_and(|m| shape.half_opening_at(shape.tip_z - ann.tip_depth_m) < m) {
                return false;
            }
            // The palm frame is the grasp frame shifted by the grasp point in the palm.
            let grasp_in_palm = grasp_in_palm(shape).coords;
            let closing = shape.fingers.closing();
            let margins: Vec<(&HandGeom, f64)> = shape
                .geoms
                .iter()
                .map(|g| (g, if g.finger.is_some_and(|f| closing[f]) { clearance } else { palm_clearance }))
                .collect();
            let palm_point = |i: usize| world_from_grasp.inverse_transform_point(&object.points[i]) + grasp_in_palm;
            // Openings next to each other collide at the same point: test the last one first.
            let last = last_inside.get();
            if last < object.points.len() && margins.iter().any(|(g, m)| g.contains(&palm_point(last), *m)) {
                return false;
            }
            for (g, m) in &margins {
                let centre = world_from_grasp * Point3::from(g.palm_from_geom.translation.vector - grasp_in_palm);
                if let Some(i) =
                    object.near(&centre, g.bounding_radius() + m).into_iter().find(|&i| g.contains(&palm_point(i), *m))
                {
                    last_inside.set(i);
                    return false;
                }
            }
            true
        };
        let Some((mut preshape, shape)) = self.hand.narrowest_preshape(fingers, ann.splay_rad, fits) else {
            return Err(Rejection::NoOpening { clearance_m: clearance });
        };
        preshape.distal_only = ann.distal_only;
        let opening = shape.half_opening_at(shape.tip_z - ann.tip_depth_m);
        // 2. Palm pose with the open hand; raised until the hand clears the table (the geoms
        //    over it: beyond its edge a finger may pass below the top).
        let g = grasp_in_palm(&shape);
        let mut world_from_palm = cand.world_from_grasp * Translation3::from(-g.coords);
        let down_in_palm = world_from_palm.rotation.inverse() * -Vector3::z();
        let extent = |g: &HandGeom, d: Vector3<f64>| {
            (world_from_palm * g.support(&(world_from_palm.rotation.inverse() * d))).coords.dot(&d)
        };
        let lowest = shape
            .geoms
            .iter()
            .filter(|g| {
                let [x0, x1] = [-extent(g, -Vector3::x()), extent(g, Vector3::x())];
                let [y0, y1] = [-extent(g, -Vector3::y()), extent(g, Vector3::y())];
                table.overlaps([x0, x1], [y0, y1])
            })
            .map(|g| (world_from_palm * g.support(&down_in_palm)).z)
            .fold(f64::INFINITY, f64::min);
        let raised_m = (table.z() + config.table_clearance_m - lowest).max(0.0);
        if let Some(allowed_m) = ann.max_raise_m.filter(|&a| raised_m > a) {
            return Err(Rejection::Table { raise_m: raised_m, allowed_m });
        }
        world_from_palm = Translation3::new(0.0, 0.0, raised_m) * world_from_palm;
        // 3. The pre-grasp lies far enough back that the fingertips clear the whole object, so
        //    the joint motion to it cannot sweep a finger through it; the open hand must not
        //    overlap the believed object at the grasp or on the straight way there.
        let along = -(world_from_palm.rotation * Vector3::z()).dot(&cand.retreat);
        let min_z =
            object.points.iter().map(|p| world_from_palm.inverse_transform_point(p).z).fold(f64::INFINITY, f64::min);
        let clear_m = if along > 0.2 { (shape.tip_z + PREGRASP_MARGIN - min_z) / along } else { 0.0 };
        let approach_m = config.approach_m.max(clear_m).max(0.0);
        for k in 0..=APPROACH_SAMPLES {
            let s = approach_m * k as f64 / APPROACH_SAMPLES as f64;
            let pose = Translation3::from(cand.retreat.into_inner() * s) * world_from_palm;
            let inv = pose.inverse();
            // The first point in order that any geom holds, as a scan of all points finds it.
            let first = shape
                .geoms
                .iter()
                .filter_map(|g| {
                    let centre = pose * Point3::from(g.palm_from_geom.translation.vector);
                    let near = object.near(&centre, g.bounding_radius() + HAND_MARGIN);
                    near.into_iter().filter(|&i| g.contains(&(inv * object.points[i]), HAND_MARGIN)).min()
                })
                .min();
            if let Some(i) = first {
                return Err(Rejection::Overlap { before_m: s, at: object.points[i] });
            }
        }
        // The same path against the convex parts (no gap between samples) and the table; the
        // grasping fingers keep the clearance from the parts only at the grasp itself, where
        // the point test above has measured the opening against the surface.
        for k in (0..=APPROACH_SAMPLES).rev() {
            let s = approach_m * k as f64 / APPROACH_SAMPLES as f64;
            let pose = Translation3::from(cand.retreat.into_inner() * s) * world_from_palm;
            let object_margin = if k == 0 { 0.0 } else { HAND_MARGIN };
            if let Some(obstacle) = obstacles.hit(&shape, &pose, object_margin, 0.0) {
                return Err(Rejection::Collision { obstacle, before_m: s });
            }
        }
        // 4. IK and trajectories.
        let grasp_tcp = world_from_palm * self.palm_from_tcp;
        let pre_tcp = Translation3::from(cand.retreat.into_inner() * approach_m) * grasp_tcp;
        let lift_tcp = Translation3::new(0.0, 0.0, config.lift_m) * grasp_tcp;
        *ik_tries += 1;
        let motion =
            |stage: &'static str| move |e: &dyn std::fmt::Display| Rejection::Motion { stage, error: e.to_string() };
        let q_pre = self.ik.solve(&pre_tcp, q_start).map_err(|e| motion("pre-grasp")(&e))?.q;
        let approach = cartesian_line(&mut self.ik, &pre_tcp, &grasp_tcp, &q_pre, config.approach_speed_m_s, dt)
            .map_err(|e| motion("approach line")(&e))?;
        let q_grasp = *approach.last_position().unwrap_or(&q_pre);
        cartesian_line(&mut self.ik, &grasp_tcp, &lift_tcp, &q_grasp, config.lift_speed_m_s, dt)
            .map_err(|e| motion("lift line")(&e))?;
        let limits =
            JointLimits::lwr4(self.ik.limits()).with_speed_fraction(config.reach_speed_fraction.clamp(0.01, 1.0));
        let reach = point_to_point(q_start, &q_pre, &limits, dt).map_err(|e| motion("reach")(&e))?;
        Ok(GraspPlan {
            candidate: cand.clone(),
            name: ann.name.clone(),
            preshape,
            opening_m: 2.0 * opening,
            raised_m,
            world_from_palm,
            tcp: [pre_tcp, grasp_tcp, lift_tcp],
            q_pregrasp: q_pre,
            q_grasp,
            reach,
            approach,
            candidates: 0,
            rejected: BTreeMap::new(),
            weight_lever_m: match fingers {
                FingerSet::Two | FingerSet::Cylindrical => ann.weight_lever_m.unwrap_or(0.0),
                FingerSet::Three => 0.0,
            },
            edge_patch_m: ann.edge_patch_m,
        })
    }
}

/// Every candidate of `annotations` for `model` believed at `world_from_model`, in preference
/// order: annotation by annotation, each under every symmetry of the object (and half a turn
/// about the approach where allowed), cheapest wrist turn from `home_palm` first.
pub fn rank_candidates(
    model: &ObjectModel,
    world_from_model: &Pose,
    annotations: &[GraspAnnotation],
    config: &GraspConfig,
    home_palm: UnitQuaternion<f64>,
) -> Vec<Candidate> {
    let symmetries = model.symmetries.transforms(config.symmetry_steps.clamp(1, 720));
    // Annotations for the requested finger set (the paper's pinch unless one is asked for); if
    // there are none, the others.
    let wanted = config.fingers.only().unwrap_or(FingerSet::Two);
    let matching: Vec<usize> =
        (0..annotations.len()).filter(|&i| annotations[i].fingers.is_none_or(|f| f == wanted)).collect();
    let usable = if matching.is_empty() { (0..annotations.len()).collect() } else { matching };
    let down = -Vector3::z();
    let mut out = Vec::new();
    for &a in &usable {
        let ann = &annotations[a];
        let fingers = ann.fingers.unwrap_or(wanted);
        let Some(model_from_grasp) = ann.model_from_grasp() else { continue };
        let syms: Vec<usize> = if ann.use_symmetry { (0..symmetries.len()).collect() } else { vec![0] };
        let mut per_annotation = Vec::new();
        for &s in &syms {
            let sym = symmetries.get(s).copied().unwrap_or_else(Pose::identity);
            for flipped in [false, true] {
                if flipped && !ann.flippable {
                    continue;
                }
                let mut grasp = sym * model_from_grasp;
                if flipped {
                    grasp.rotation *= flip();
                }
                let estimated = world_from_model * grasp;
                let (world_from_grasp, retreat, cost) = match config.orientation {
                    OrientationMode::Estimated => {
                        let retreat = match ann.path {
                            ApproachPath::AlongApproach => -(estimated.rotation * Vector3::z()),
                            ApproachPath::ObjectZ => world_from_model.rotation * (sym.rotation * Vector3::z()),
                        };
                        (estimated, retreat, estimated.rotation.angle_to(&home_palm))
                    }
                    OrientationMode::Fixed => {
                        let fixed = if flipped {
                            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI) * home_palm
                        } else {
                            home_palm
                        };
                        // Of the symmetric variants, the one whose annotated frame is
                        // closest to the fixed hand.
                        let cost = estimated.rotation.angle_to(&fixed);
                        (Pose::from_parts(estimated.translation, fixed), Vector3::z(), cost)
                    }
                };
                let approach = world_from_grasp.rotation * Vector3::z();
                if approach.angle(&down) > config.max_tilt_rad && ann.edge_patch_m.is_none() {
                    continue;
                }
                let Some(retreat) = Unit::try_new(retreat, 1e-9) else { continue };
                per_annotation.push(Candidate {
                    annotation: a,
                    symmetry: s,
                    flipped,
                    fingers,
                    world_from_grasp,
                    retreat,
                    cost,
                });
            }
        }
        // Cheapest first; ties keep generation order (deterministic).
        per_annotation.sort_by(|x, y| x.cost.total_cmp(&y.cost));
        out.extend(per_annotation);
    }
    out
}
