//! A slide to the table's edge before the grasp, for a dish wider than the hand can span.
//!
//! A plate lying on the table offers the hand nothing it can reach around: its rim is wider
//! than the fingers open, and there is no room under it. So the hand first moves it. The two
//! pinch fingers, side by side, come down behind the dish and push it by the steep face of
//! its lip (not the underside of its rim, which would lift it) until part of it overhangs an
//! edge of the table. The regrasp's pre-grasp is outside that edge: the hand comes in from
//! the side, level with the table, one pad under the overhang and one on it.
//!
//! Planning sees only the believed pose and the model. Where the slide leaves the object is
//! dead reckoning: the believed pose moved as far as the fingers push it. [`plan_slide`]
//! tries stopping places along every edge, nearest first, and keeps the first whose regrasp
//! and slide are both reachable.

use nalgebra::{Point3, Translation3, Unit, Vector3};
use parry3d::query::{Ray, RayCast};
use serde::{Deserialize, Serialize};

use super::annotation::{ApproachPath, GraspAnnotation};
use super::cartesian::cartesian_line;
use super::collision::{Obstacle, Obstacles};
use super::config::GraspConfig;
use super::hand::{FingerSet, Preshape, palm_rotation};
use super::planner::{GraspPlan, MotionPlanner, PlanError};
use super::quality::{Contact, ContactModel, wrench_space_quality};
use super::strategy::RankedGrasps;
use super::synthesis::{CONE_EDGES, GraspMode, GraspQuality, SynthesizedGrasp};
use super::trajectory::{JointLimits, JointTrajectory, point_to_point};
use crate::geometry::Pose;
use crate::geometry::mesh::{from_parry, to_parry};
use crate::models::ObjectModel;
use crate::sim::physics::{Physics, TableTop};
use crate::sim::spec::pad_torsional_friction;

/// The fingertips stay this far above the table while pushing, metres.
const PUSH_FLOOR_CLEARANCE_M: f64 = 0.003;
/// A side is steep enough to push where its normal is within this of horizontal, radians
/// (a steeper push would slide the finger up or down it).
const MAX_FACE_SLOPE_RAD: f64 = 0.5;
/// Heights are searched for a face to push in steps of this, metres.
const FACE_STEP_M: f64 = 0.0005;
/// The fingers come down this far behind the face they push, metres.
const PUSH_START_M: f64 = 0.04;
/// The fingers move in towards the face they push in steps of this, metres.
const PUSH_STEP_M: f64 = 0.002;
/// Leans of the pushing fingers from straight down, radians, tried in order.
const PUSH_LEANS_RAD: [f64; 3] = [0.0, 0.35, 0.7];
/// Where the slide leaves the centre of mass, inside the edge, metres: room for the slide's
/// stopping error (its play of [`PUSH_STEP_M`], the servo's lag and the object turning on
/// the fingers), so the dish cannot tip off.
const EDGE_MARGIN_M: f64 = 0.03;
/// The regrasp's lower fingertip stops this far beyond the table's edge, metres.
const TIP_MARGIN_M: f64 = 0.005;
/// The least length the pads must bear on the overhang, metres.
const MIN_PATCH_M: f64 = 0.02;
/// Stopping places along each edge are this far apart, metres.
const ALONG_EDGE_STEP_M: f64 = 0.05;
/// Slide and rise speed, metres per second (a slow push keeps the dish at the fingers).
const SLIDE_SPEED_M_S: f64 = 0.1;
/// The hand starts this far above where the push starts, metres, and rises as far after.
const HOVER_M: f64 = 0.08;
/// The regrasp comes down to its pre-grasp beyond the edge from this far above it, metres.
const REGRASP_DROP_M: f64 = 0.15;
/// A ray starts this far past the first surface it met to find the next one, metres.
const LAYER_GAP_M: f64 = 1e-4;
/// Longest vertical ray, metres.
const RAY_LENGTH_M: f64 = 2.0;

/// A planned slide: the hand's joints and the arm's four motions.
#[derive(Clone, Debug)]
pub struct SlidePlan {
    /// Hand joints through the slide (the two pinch fingers straight, the thumb parked).
    pub hand: [f64; 7],
    /// From the arm's start to above where the fingers start the push.
    pub reach: JointTrajectory,
    /// Straight down behind the object.
    pub descend: JointTrajectory,
    /// The slide itself.
    pub push: JointTrajectory,
    /// Straight up.
    pub rise: JointTrajectory,
    /// What is recorded of it.
    pub record: SlideRecord,
}

/// A slide as trial records show it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlideRecord {
    /// The edge the object was slid to: `+x`, `-x`, `+y` or `-y`.
    pub edge: String,
    /// How far the object was believed to move, world frame, metres.
    pub planned_m: [f64; 3],
    /// How far the fingers travel before they meet the face they push, metres.
    pub play_m: f64,
    /// Stopping places tried before one was reachable (this one included).
    pub targets_tried: usize,
}

/// Why no slide was planned.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SlideError {
    /// The object has no side the fingers can push.
    #[error("no slide: {0}")]
    NothingToPush(String),
    /// No stopping place gave a reachable slide and regrasp.
    #[error("no slide to a table edge was reachable ({tried} stopping places; the nearest: {first})")]
    Unreachable {
        /// Stopping places tried.
        tried: usize,
        /// Why the nearest one failed.
        first: String,
    },
}

/// The object's surface in its model frame, built once per plan.
struct Surface {
    mesh: parry3d::shape::TriMesh,
}

impl Surface {
    fn new(model: &ObjectModel) -> Option<Self> {
        let m = &model.mesh;
        let mesh = parry3d::shape::TriMesh::new(m.vertices.iter().map(to_parry).collect(), m.triangles.clone()).ok()?;
        Some(Surface { mesh })
    }

    /// The surface at `world_from_model`, for rays in the world.
    fn at<'a>(&'a self, world_from_model: &Pose) -> Layers<'a> {
        Layers { mesh: &self.mesh, model_from_world: world_from_model.inverse() }
    }
}

/// The object's surface at one pose, for rays in the world.
struct Layers<'a> {
    mesh: &'a parry3d::shape::TriMesh,
    model_from_world: Pose,
}

impl Layers<'_> {
    /// The first surface crossing from `origin` along `dir` (world, unit) within `max`:
    /// distance and the outward normal (world).
    fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<(f64, Vector3<f64>)> {
        let o = self.model_from_world * origin;
        let d = self.model_from_world.rotation * dir;
        let ray = Ray::new(to_parry(&o), to_parry(&Point3::from(d)));
        let hit = self.mesh.cast_local_ray_and_get_normal(&ray, max as f32, false)?;
        let n = self.model_from_world.rotation.inverse() * from_parry(&hit.normal).coords;
        Some((hit.time_of_impact as f64, n))
    }

    /// The lowest surface on the vertical line through `(x, y)` and the next surface above it:
    /// the underside and top of a dish's floor, world heights.
    fn at(&self, x: f64, y: f64, below_z: f64) -> Option<(f64, f64)> {
        let up_from = |z: f64| self.cast(&Point3::new(x, y, z), &Vector3::z(), RAY_LENGTH_M).map(|(t, _)| t);
        let low = below_z + up_from(below_z)?;
        let top = low + LAYER_GAP_M + up_from(low + LAYER_GAP_M)?;
        Some((low, top))
    }
}

/// Where the fingers start the push: just behind the object, short of the face they push.
struct PushStart {
    preshape: Preshape,
    world_from_palm: Pose,
    /// How far the fingers travel before they meet the face, metres.
    play_m: f64,
}

/// The fingers of the two-finger pinch side by side across `u`, leaning `tilt` radians from
/// straight down towards `u` (which keeps the wrist back), behind the object: at the lowest
/// height where the object's side facing them is steep enough to push (its normal within
/// [`MAX_FACE_SLOPE_RAD`] of horizontal; a plate's lip, not the underside of its rim), moved
/// in along `u` until the next step would touch it.
fn find_push_start(
    motion: &mut MotionPlanner,
    layers: &Layers,
    obstacles: &Obstacles,
    (com, u): (&Point3<f64>, &Vector3<f64>),
    (tilt, flipped): (f64, bool),
    (table_z, top, reach): (f64, f64, f64),
) -> Result<PushStart, String> {
    let across = Vector3::z().cross(u) * if flipped { -1.0 } else { 1.0 };
    let approach = u * tilt.sin() - Vector3::z() * tilt.cos();
    let rotation = palm_rotation(&approach, &across).ok_or("the slide direction is vertical")?;
    let preshape = Preshape::straight(FingerSet::Two);
    let shape = motion.hand().shape(&preshape.joints(), FingerSet::Two);
    // The face to push: the lowest steep one met from behind along `u`.
    let behind = com - u * (reach + 0.05);
    let steep = MAX_FACE_SLOPE_RAD.sin();
    let steep_at = |z: f64| {
        let origin = Point3::new(behind.x, behind.y, z);
        let (t, n) = layers.cast(&origin, u, 2.0 * (reach + 0.05))?;
        (n.z.abs() <= steep && n.dot(u) < 0.0).then(|| origin + u * t)
    };
    let heights = |from: f64| (0..).map(move |k| from + k as f64 * FACE_STEP_M).take_while(|&z| z <= top);
    let Some((low, face)) = heights(table_z + PUSH_FLOOR_CLEARANCE_M).find_map(|z| steep_at(z).map(|p| (z, p))) else {
        return Err("no side of the object steep enough to push".into());
    };
    // Pushed below its middle, a face tips the object towards the fingers; above, over them.
    let high = heights(low).take_while(|&z| steep_at(z).is_some()).last().unwrap_or(low);
    let face = Point3::new(face.x, face.y, 0.5 * (low + high));
    // The tips' lowest point a little under the face's height, clear of the table.
    let tips = Point3::new(shape.pinch_centre.x, shape.pinch_centre.y, shape.tip_z);
    let down = rotation.inverse() * -Vector3::z();
    let palm_at = |p: &Point3<f64>| Pose::from_parts((p.coords - rotation * tips.coords).into(), rotation);
    let lowest_below_tips = -(palm_at(&Point3::origin()) * shape.support(&down)).z;
    let tip_z = (low + 0.25 * (high - low)).max(table_z + PUSH_FLOOR_CLEARANCE_M);
    let mut last_free = None;
    for k in 0..=(((PUSH_START_M + reach) / PUSH_STEP_M) as usize) {
        let c = face - u * (PUSH_START_M - k as f64 * PUSH_STEP_M);
        let pose = palm_at(&Point3::new(c.x, c.y, tip_z + lowest_below_tips));
        match obstacles.hit(&shape, &pose, 0.001, 0.001) {
            None => last_free = Some(pose),
            Some(Obstacle::Object) => {
                return last_free
                    .map(|world_from_palm| PushStart { preshape, world_from_palm, play_m: PUSH_STEP_M })
                    .ok_or_else(|| "the fingers do not fit behind the object".into());
            }
            Some(Obstacle::Table) => return Err("the fingers would touch the table behind the object".into()),
        }
    }
    Err("the fingers found nothing to push".into())
}

/// The edge pinch of an object that overhangs table edge `(n, d)` (outward normal, offset),
/// model frame, with its planned contacts and quality; `None` where the overhang is too short.
fn edge_pinch(
    model: &ObjectModel,
    world_from_model: &Pose,
    surface: &Surface,
    edge: (Vector3<f64>, f64),
    pad_length_m: f64,
    tip_reach_m: f64,
    config: &GraspConfig,
) -> Option<SynthesizedGrasp> {
    let (n, d) = edge;
    let points: Vec<Point3<f64>> = model.points.iter().map(|p| world_from_model * p).collect();
    let layers = surface.at(world_from_model);
    let below = points.iter().map(|p| p.z).fold(f64::INFINITY, f64::min) - 1.0;
    let com = world_from_model * model.center_of_mass;
    // The pinch line: on the edge's normal through the centre of mass, the pads' tips just
    // beyond the edge and their centres a tip's reach further out.
    let along = com.coords - n * com.coords.dot(&n);
    let at = |s: f64| along + n * s;
    let line = at(d + TIP_MARGIN_M + tip_reach_m);
    let (low, top) = layers.at(line.x, line.y, below)?;
    // The length the lower pad bears on: from its tip outward while the underside stays
    // within a millimetre of the contact's height.
    let mut patch = 0.0;
    let mut s = d + TIP_MARGIN_M;
    while s < d + TIP_MARGIN_M + pad_length_m {
        let p = at(s);
        match layers.at(p.x, p.y, below) {
            Some((l, _)) if (l - low).abs() <= 0.001 => patch = s - d - TIP_MARGIN_M,
            _ => break,
        }
        s += 0.002;
    }
    if patch < MIN_PATCH_M {
        return None;
    }
    let point = Point3::new(line.x, line.y, 0.5 * (low + top));
    let model_from_world = world_from_model.inverse();
    let approach = model_from_world.rotation * -n;
    let closing = model_from_world.rotation * Vector3::z();
    let lever = (point.coords - com.coords).dot(&n).abs();
    // Everything of the object beyond the edge stays under the upper finger's opening.
    let highest_beyond = points.iter().filter(|p| p.coords.dot(&n) > d).map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let annotation = GraspAnnotation {
        name: "edge pinch after a slide".into(),
        point: model_from_world * point,
        approach,
        closing,
        tip_depth_m: tip_reach_m,
        path: ApproachPath::AlongApproach,
        fingers: Some(FingerSet::Two),
        flippable: true,
        use_symmetry: false,
        splay_rad: 0.0,
        clearance_m: None,
        distal_only: false,
        // Raised, the lower finger would miss the underside.
        max_raise_m: Some(config.table_clearance_m),
        min_half_opening_m: Some((highest_beyond - point.z).max(0.0) + config.opening_clearance_m),
        weight_lever_m: Some(lever),
        edge_patch_m: Some(patch),
    };
    let lower = model_from_world * Point3::new(point.x, point.y, low);
    let upper = model_from_world * Point3::new(point.x, point.y, top);
    let contacts = [
        Contact { point: lower, normal: Unit::new_normalize(closing) },
        Contact { point: upper, normal: Unit::new_normalize(-closing) },
    ];
    let radius = model.points.iter().map(|p| (p - model.center_of_mass).norm()).fold(1e-3, f64::max);
    let contact_model = ContactModel {
        friction: config.grip_friction,
        cone_edges: CONE_EDGES,
        torsion_m: pad_torsional_friction(config.grip_friction),
    };
    let radii = wrench_space_quality(&contacts, &model.center_of_mass, radius, &contact_model);
    let need = super::grip::edge_pinch_need_n(config, model.mass, lever, patch);
    let load_fraction = (super::grip::largest_target_n(config, FingerSet::Two) / need.max(1e-9)).min(1.0);
    Some(SynthesizedGrasp {
        annotation,
        mode: GraspMode::Pinch,
        contacts: vec![[lower.x, lower.y, lower.z], [upper.x, upper.y, upper.z]],
        quality: GraspQuality {
            epsilon: radii.epsilon,
            force_radius: radii.force_radius,
            edge_margin_m: 0.0,
            load_fraction,
            score: radii.epsilon * load_fraction,
        },
    })
}

/// Stopping places for the centre of mass along each table edge, nearest first: on the edge's
/// normal, [`EDGE_MARGIN_M`] inside it, every [`ALONG_EDGE_STEP_M`] along it.
fn stopping_places(table: &TableTop, com: &Point3<f64>) -> Vec<(usize, Point3<f64>)> {
    let mut out = Vec::new();
    for (e, (n, d)) in table.edges().into_iter().enumerate() {
        let t = Vector3::new(-n.y, n.x, 0.0);
        // The centre of mass keeps the margin from the other edges too.
        let half_along = if n.x != 0.0 { table.half_extent[1] } else { table.half_extent[0] } - EDGE_MARGIN_M;
        let centre_along = table.centre.coords.dot(&t);
        let steps = (half_along.max(0.0) / ALONG_EDGE_STEP_M).floor() as i64;
        for k in -steps..=steps {
            let s = centre_along + k as f64 * ALONG_EDGE_STEP_M;
            let p = n * (d - EDGE_MARGIN_M) + t * s;
            out.push((e, Point3::new(p.x, p.y, com.z)));
        }
    }
    let dist = |p: &Point3<f64>| (p.xy() - com.xy()).norm();
    out.sort_by(|a, b| dist(&a.1).total_cmp(&dist(&b.1)).then(a.0.cmp(&b.0)));
    out
}

/// `a` then `b` (which starts where `a` ends, both at rest there).
fn then(a: JointTrajectory, b: JointTrajectory) -> JointTrajectory {
    let mut out = a;
    out.positions.extend(b.positions.into_iter().skip(1));
    out.velocities.extend(b.velocities.into_iter().skip(1));
    out.accelerations.extend(b.accelerations.into_iter().skip(1));
    out.duration += b.duration;
    out
}

/// The same motion run backwards.
fn reversed(t: JointTrajectory) -> JointTrajectory {
    let rev = |v: Vec<[f64; 7]>, sign: f64| v.into_iter().rev().map(|q| q.map(|x| sign * x)).collect();
    JointTrajectory {
        dt: t.dt,
        positions: rev(t.positions, 1.0),
        velocities: rev(t.velocities, -1.0),
        accelerations: rev(t.accelerations, 1.0),
        duration: t.duration,
    }
}

const EDGE_NAMES: [&str; 4] = ["+x", "-x", "+y", "-y"];

/// Plans a slide of `object` (believed at `believed`) to an edge of the table and the grasp
/// after it: the slide, the regrasp planned from where the slide leaves the arm at the
/// believed pose moved by the slide, and the candidates it was ranked from.
pub fn plan_slide(
    motion: &mut MotionPlanner,
    world: &dyn Physics,
    object: usize,
    believed: &Pose,
    config: &GraspConfig,
) -> Result<(SlidePlan, GraspPlan, RankedGrasps), SlideError> {
    let model = &world.spec().objects.get(object).ok_or(SlideError::NothingToPush("no such object".into()))?.0;
    let table = world.table_top();
    let points: Vec<Point3<f64>> = model.points.iter().map(|p| believed * p).collect();
    let com = believed * model.center_of_mass;
    let obstacles = Obstacles::new(model, believed, &table);
    let surface = Surface::new(model).ok_or(SlideError::NothingToPush("the model's mesh has no triangles".into()))?;
    let layers = surface.at(believed);
    let q_start = world.arm_q();
    let dt = world.timestep();
    let limits =
        JointLimits::lwr4(motion.ik().limits()).with_speed_fraction(config.reach_speed_fraction.clamp(0.01, 1.0));
    let places = stopping_places(&table, &com);
    let mut first: Option<String> = None;
    let mut push_error: Option<String> = None;
    let (mut tried, mut pushable) = (0, 0);
    let top = points.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let reach = points.iter().map(|p| (p.xy() - com.xy()).norm()).fold(0.0, f64::max);
    let straight = motion.hand().shape(&Preshape::straight(FingerSet::Two).joints(), FingerSet::Two);
    let (tip_reach, pad_length) = (straight.tip_z - straight.pinch_centre.z, 2.0 * straight.distal_pad_half_length);
    for (e, place) in places {
        let shift = Vector3::new(place.x - com.x, place.y - com.y, 0.0);
        let Some(u) = shift.try_normalize(1e-6) else { continue };
        tried += 1;
        let mut fail = |why: String| {
            if first.is_none() {
                first = Some(format!("to {} at ({:.2}, {:.2}) m: {why}", EDGE_NAMES[e], place.x, place.y));
            }
        };
        // The regrasp first: most edges are out of the arm's reach from the side.
        let after = Translation3::from(shift) * believed;
        let Some(grasp) = edge_pinch(model, &after, &surface, table.edges()[e], pad_length, tip_reach, config) else {
            fail("the slide leaves too little of the object beyond the edge for the pads".into());
            continue;
        };
        let ranked = RankedGrasps {
            candidates: motion.candidates(model, &after, std::slice::from_ref(&grasp.annotation), config),
            annotations: vec![grasp.annotation.clone()],
            synthesized: vec![grasp],
            ..RankedGrasps::default()
        };
        if let Err(PlanError::Unreachable { reason, .. } | PlanError::InvalidInput(reason)) =
            motion.plan_ranked_from(world, object, &after, &ranked, config, Some(q_start))
        {
            fail(format!("regrasp: {reason}"));
            continue;
        }
        let mut slide = None;
        for (tilt, flipped) in PUSH_LEANS_RAD.iter().flat_map(|&t| [(t, false), (t, true)]) {
            let start = match find_push_start(
                motion,
                &layers,
                &obstacles,
                (&com, &u),
                (tilt, flipped),
                (table.z(), top, reach),
            ) {
                Ok(h) => h,
                Err(why) => {
                    push_error.get_or_insert(why.clone());
                    fail(why);
                    continue;
                }
            };
            pushable += 1;
            let hand = start.preshape.joints();
            motion.ik().set_hand_q(&hand);
            let tcp = motion.tcp_of_palm(&start.world_from_palm);
            let above = Translation3::new(0.0, 0.0, HOVER_M) * tcp;
            let pushed = Translation3::from(u * (shift.norm() + start.play_m)) * tcp;
            let lifted = Translation3::new(0.0, 0.0, HOVER_M) * pushed;
            // Planned back from the slide's end, where the arm is folded nearest its limits: the
            // IK's restarts choose the arm's posture there, and the path follows it back.
            let motions = (|| -> Result<[JointTrajectory; 4], String> {
                let q_pushed = motion.ik().solve(&pushed, &q_start).map_err(|e| format!("the slide's end: {e}"))?.q;
                let push = cartesian_line(motion.ik(), &pushed, &tcp, &q_pushed, SLIDE_SPEED_M_S, dt)
                    .map_err(|e| format!("slide: {e}"))?;
                let q_push = *push.last_position().unwrap_or(&q_pushed);
                let descend = cartesian_line(motion.ik(), &tcp, &above, &q_push, SLIDE_SPEED_M_S, dt)
                    .map_err(|e| format!("descent: {e}"))?;
                let q_above = *descend.last_position().unwrap_or(&q_push);
                let reach = point_to_point(&q_start, &q_above, &limits, dt).map_err(|e| format!("reach: {e}"))?;
                let rise = cartesian_line(motion.ik(), &pushed, &lifted, &q_pushed, SLIDE_SPEED_M_S, dt)
                    .map_err(|e| format!("rise: {e}"))?;
                Ok([reach, reversed(descend), reversed(push), rise])
            })();
            match motions {
                Ok([reach, descend, push, rise]) => {
                    slide = Some((hand, start.play_m, reach, descend, push, rise));
                    break;
                }
                Err(why) => {
                    fail(format!("leaning {:.0}°{}: {why}", tilt.to_degrees(), if flipped { ", turned" } else { "" }))
                }
            }
        }
        let Some((hand, play_m, reach, descend, push, rise)) = slide else { continue };
        let q_end = *rise.last_position().unwrap_or(&q_start);
        match motion.plan_ranked_from(world, object, &after, &ranked, config, Some(q_end)) {
            Ok(mut plan) => {
                // The pre-grasp lies beyond the edge at the table's height: come down to it from
                // above, where the joint motion sweeps nothing.
                let via = Translation3::new(0.0, 0.0, REGRASP_DROP_M) * plan.tcp[0];
                let regrasp_reach = (|| -> Result<JointTrajectory, String> {
                    let q_via = motion.ik().solve(&via, &plan.q_pregrasp).map_err(|e| e.to_string())?.q;
                    let to_via = point_to_point(&q_end, &q_via, &limits, dt).map_err(|e| e.to_string())?;
                    let drop = cartesian_line(motion.ik(), &via, &plan.tcp[0], &q_via, SLIDE_SPEED_M_S, dt)
                        .map_err(|e| e.to_string())?;
                    Ok(then(to_via, drop))
                })();
                match regrasp_reach {
                    Ok(r) => plan.reach = r,
                    Err(why) => {
                        fail(format!("regrasp: down to the pre-grasp: {why}"));
                        continue;
                    }
                }
                let record = SlideRecord {
                    edge: EDGE_NAMES[e].into(),
                    planned_m: [shift.x, shift.y, shift.z],
                    play_m,
                    targets_tried: tried,
                };
                return Ok((SlidePlan { hand, reach, descend, push, rise, record }, plan, ranked));
            }
            Err(PlanError::Unreachable { reason, .. } | PlanError::InvalidInput(reason)) => {
                fail(format!("regrasp after the slide: {reason}"));
            }
        }
    }
    match push_error {
        Some(why) if pushable == 0 => Err(SlideError::NothingToPush(why)),
        _ => Err(SlideError::Unreachable { tried, first: first.unwrap_or_else(|| "none".into()) }),
    }
}
