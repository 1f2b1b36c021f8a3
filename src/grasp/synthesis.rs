//! Grasp synthesis from the object's model at its believed pose, for any mesh.
//!
//! Candidates are sampled over the surface for two of the SDH's modes:
//! - **pinch** (two fingers, knuckle 90°): a surface point and the point a ray from it meets
//!   going straight in, kept when the line between them lies inside both friction cones
//!   (an antipodal pair); the approach is the direction nearest straight down across it;
//! - **tripod** (three fingers, knuckle 60°): three rays 120° apart towards an axis along the
//!   approach, at several heights and turns, the contacts where they meet the surface;
//! - **cylindrical** (three fingers, knuckle 0°): a pinch's thumb-side point, and the two points
//!   its line meets on the far side shifted by the fingers' offset either way across it: two
//!   fingers side by side against the thumb resist a moment about the line between them, which
//!   one pad's torsion barely does.
//!
//! Each candidate is scored by the Ferrari–Canny ε of its contacts ([`super::quality`]) with
//! the pads' friction and torsion, times how much of the grip its weight needs the fingers can
//! give (a pinch of a heavy object saturates sooner than a tripod, and one far off the centre
//! of mass must hold the weight's moment with the pads' torsion), times the margin of its
//! contacts to the object's edges (a pad half off an edge loses its patch). Candidates whose
//! contacts the pads cannot reach above the table are dropped. The planner sees the model and
//! the believed pose only, never the true pose; the motion planner then filters the ranked
//! list for the opening, collisions of the open hand with the object's convex parts and the
//! table (parry3d), and IK, in that order.

use std::sync::{Arc, Mutex};

use nalgebra::{Point3, Unit, Vector3};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::CompositeShapeRef;
use serde::{Deserialize, Serialize};

use super::annotation::{ApproachPath, GraspAnnotation};
use super::config::GraspConfig;
use super::grip::{grip_need_n, largest_target_n};
use super::hand::{CYLINDRICAL_FINGER_OFFSET_M, FingerSet};
use super::planner::rank_candidates;
use super::quality::{Contact, ContactModel, perpendicular, wrench_space_quality};
use super::strategy::{GraspPlanner, GraspRequest, RankedGrasps};
use crate::geometry::mesh::{from_parry, to_parry};
use crate::models::ObjectModel;
use crate::models::object::ModelKey;
use crate::sim::spec::pad_torsional_friction;

/// Surface samples a pinch is sought from.
const PINCH_SAMPLES: usize = 400;
/// Widest pinch the open hand spans with its distal links splayed outward, metres.
const MAX_PINCH_WIDTH_M: f64 = 0.28;
/// Widest pinch parallel fingers take with the planner's clearance on both sides, metres
/// (they span ~215 mm, models/schunk_sdh/README.md); a wider one is a splayed pinch.
const MAX_PARALLEL_PINCH_M: f64 = 0.185;
/// Outward lean of the distal links in a splayed pinch, radians: as for the paper's plate,
/// the pads then come down just outside the object and press on its edge inward and a little
/// down.
const SPLAY_RAD: f64 = 0.4;
/// Clearance of a splayed pinch's pads, metres (less than the default 15 mm: the span is
/// the limit).
const SPLAYED_CLEARANCE_M: f64 = 0.008;
/// Narrowest object a pinch takes, metres.
const MIN_PINCH_WIDTH_M: f64 = 0.003;
/// Largest radius from the palm axis a tripod's pads reach, metres.
const MAX_TRIPOD_RADIUS_M: f64 = 0.11;
/// Planning uses this fraction of the pads' friction for the antipodal test: a candidate on
/// the cone's edge would slip at the first pose error.
const PLANNING_FRICTION_FRACTION: f64 = 0.5;
/// Edges of the linearised friction cone.
pub(crate) const CONE_EDGES: usize = 6;
/// Candidates scored by ε at most (the best-spread subset of those generated).
const MAX_SCORED: usize = 48;
/// Candidates passed on to the motion planner.
const MAX_RANKED: usize = 24;
/// Half the width of a distal pad, metres: the edge margin that counts as full.
const PAD_HALF_WIDTH_M: f64 = 0.015;
/// The fingertips reach this far past the contacts along the approach, metres, when the
/// table allows: the pads' centre lies 34 mm from the tip, their end a few millimetres.
const TIP_DEPTH_M: f64 = 0.01;
/// Deepest the contacts may lie below the object's top within the palm's footprint, metres:
/// the 155 mm fingers less the 34 mm from tip to pad centre, the palm's clearance and the
/// proximal links' tilt when open (models/schunk_sdh/README.md).
const MAX_REACH_DEPTH_M: f64 = 0.075;
/// Radius about the grasp axis the palm and finger bases cover, metres.
const PALM_FOOTPRINT_M: f64 = 0.06;
/// The contacts must lie this far above the table, metres: below it the pads' ends cannot
/// reach them.
const MIN_CONTACT_HEIGHT_M: f64 = 0.006;

/// The pads' usable surface ends this far short of the fingertip, metres.
const PAD_END_M: f64 = 0.004;

/// One synthesised grasp: the annotation the motion planner takes, with what it was chosen by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthesizedGrasp {
    /// The grasp, model frame.
    pub annotation: GraspAnnotation,
    /// Its mode.
    pub mode: GraspMode,
    /// Planned contacts, model frame (pinch: finger 1 then finger 2; tripod and cylindrical:
    /// thumb, finger 1, finger 2).
    pub contacts: Vec<[f64; 3]>,
    /// Its scores.
    pub quality: GraspQuality,
}

/// A grasp's scores.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GraspQuality {
    /// Ferrari–Canny ε (L1, moments over the object's radius).
    pub epsilon: f64,
    /// The largest force through the centre of mass resisted in every direction, per newton
    /// of total normal force ([`super::quality::WrenchSpaceRadii::force_radius`]); recorded,
    /// not ranked on (see README: it did not tell the paper spoon's robust grasps apart).
    #[serde(default)]
    pub force_radius: f64,
    /// Least distance of a contact to an edge of the surface, metres (capped at a pad's half width).
    pub edge_margin_m: f64,
    /// The fraction of the weight's grip need the fingers can give (1: within their force).
    pub load_fraction: f64,
    /// The ranking score: ε × load fraction × (½ + ½ margin / pad half width).
    pub score: f64,
}

/// The SDH's grasp modes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspMode {
    /// Two fingers facing each other (knuckle 90°), the thumb parked.
    Pinch,
    /// Three fingers 120° apart towards the palm axis (knuckle 60°).
    Tripod,
    /// Fingers 1 and 2 side by side against the thumb (knuckle 0°).
    Cylindrical,
}

impl GraspMode {
    /// The finger set it closes.
    pub fn fingers(self) -> FingerSet {
        match self {
            GraspMode::Pinch => FingerSet::Two,
            GraspMode::Tripod => FingerSet::Three,
            GraspMode::Cylindrical => FingerSet::Cylindrical,
        }
    }
}

/// How many candidates survived each of the planner's filters, in order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FilterCounts {
    /// (filter, candidates left after it).
    pub stages: Vec<(String, usize)>,
}

impl FilterCounts {
    /// Records that `left` candidates survived `stage`.
    pub fn push(&mut self, stage: &str, left: usize) {
        self.stages.push((stage.to_string(), left));
    }

    /// Each stage as `name count`, in order (for failure messages).
    pub fn listed(&self) -> Vec<String> {
        self.stages.iter().map(|(k, n)| format!("{k} {n}")).collect()
    }
}

/// A model's surface, prepared for queries (cached per model).
struct Surface {
    mesh: parry3d::shape::TriMesh,
    /// Outward unit normal per triangle.
    normals: Vec<Vector3<f64>>,
    /// Surface samples with their outward normals.
    samples: Vec<(Point3<f64>, Vector3<f64>)>,
}

impl Surface {
    fn new(model: &ObjectModel) -> Option<Surface> {
        let m = &model.mesh;
        let vertices = m.vertices.iter().map(to_parry).collect();
        let mesh = parry3d::shape::TriMesh::new(vertices, m.triangles.clone()).ok()?;
        let normals: Vec<Vector3<f64>> = m
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.vertices[i as usize]);
                (b - a).cross(&(c - a)).try_normalize(1e-18).unwrap_or_default()
            })
            .collect();
        let step = (model.points.len() / PINCH_SAMPLES).max(1);
        let samples = model
            .points
            .iter()
            .step_by(step)
            .filter_map(|p| {
                let (id, proj, _) =
                    CompositeShapeRef(&mesh).project_local_point_and_get_location(to_parry(p), 0.01, false)?;
                let n = normals[id as usize];
                (n.norm() > 0.5).then(|| (from_parry(&proj.point), n))
            })
            .collect();
        Some(Surface { mesh, normals, samples })
    }

    /// The first surface crossing of a ray, with its outward normal.
    fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<(Point3<f64>, Vector3<f64>, f64)> {
        let ray = Ray::new(to_parry(origin), to_parry(&Point3::from(*dir)));
        let hit = self.mesh.cast_local_ray_and_get_normal(&ray, max as f32, false)?;
        let t = hit.time_of_impact as f64;
        let n = *self.normals.get(hit.subshape as usize)?;
        Some((origin + dir * t, n, t))
    }

    /// The last surface crossing of a ray within `max`, with its outward normal: the first
    /// one met coming back from the ray's far end (one cast instead of one per crossing).
    fn last_crossing(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max: f64,
    ) -> Option<(Point3<f64>, Vector3<f64>, f64)> {
        let (p, n, back) = self.cast(&(origin + dir * max), &-dir, max)?;
        Some((p, n, max - back))
    }

    /// How far around `p` (normal `n`) the surface stays flat: the largest probe radius up to
    /// a pad's half width at which every probe lands on the surface within 2 mm, its normal
    /// within 25° of `n`.
    fn edge_margin(&self, p: &Point3<f64>, n: &Vector3<f64>) -> f64 {
        let u = perpendicular(n);
        let v = n.cross(&u);
        let cos_limit = 25f64.to_radians().cos();
        let mut margin = 0.0;
        for r in [0.003, 0.006, 0.01, PAD_HALF_WIDTH_M] {
            for k in 0..8 {
                let a = std::f64::consts::TAU * k as f64 / 8.0;
                let q = p + (u * a.cos() + v * a.sin()) * r;
                let Some((id, proj, _)) =
                    CompositeShapeRef(&self.mesh).project_local_point_and_get_location(to_parry(&q), 0.01, false)
                else {
                    return margin;
                };
                let off = (from_parry(&proj.point) - q).norm();
                if off > 0.002 || self.normals[id as usize].dot(n) < cos_limit {
                    return margin;
                }
            }
            margin = r;
        }
        margin
    }
}

/// Synthesises grasps for any object from its model at the believed pose.
#[derive(Default)]
pub struct SynthesizedGrasps {
    surfaces: Mutex<Vec<(ModelKey, Arc<Surface>)>>,
}

impl std::fmt::Debug for SynthesizedGrasps {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SynthesizedGrasps").finish_non_exhaustive()
    }
}

impl SynthesizedGrasps {
    fn surface(&self, model: &ObjectModel) -> Option<Arc<Surface>> {
        let key = model.cache_key();
        let mut cache = self.surfaces.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, s)) = cache.iter().find(|(k, _)| *k == key) {
            return Some(s.clone());
        }
        let s = Arc::new(Surface::new(model)?);
        cache.push((key, s.clone()));
        Some(s)
    }

    /// The synthesised grasps of a request, best first, and how many survived each filter.
    pub fn synthesize(&self, request: &GraspRequest<'_>) -> (Vec<SynthesizedGrasp>, FilterCounts) {
        let mut counts = FilterCounts::default();
        let Some(surface) = self.surface(request.model) else {
            counts.push("generated", 0);
            return (vec![], counts);
        };
        let model = request.model;
        let config = request.config;
        let pose = request.world_from_model;
        let down = pose.rotation.inverse() * -Vector3::z();
        let mu_plan = config.grip_friction * PLANNING_FRICTION_FRACTION;
        let cos_cone = (1.0 / (1.0 + mu_plan * mu_plan)).sqrt();
        let min_z = request.table_top_z + config.table_clearance_m + MIN_CONTACT_HEIGHT_M;
        let height_above_table = |p: &Point3<f64>| (pose * p).z - request.table_top_z;

        let mut raw: Vec<Raw> = Vec::new();
        // Pinches: antipodal pairs of outermost surface points along a line, as two fingers
        // closing from outside meet them (across a bowl, not across its wall).
        for (p1, n1) in &surface.samples {
            let inward = -n1;
            if surface.cast(&(p1 + n1 * 1e-4), n1, MAX_PINCH_WIDTH_M).is_some() {
                continue;
            }
            let Some((p2, n2, width)) = surface.last_crossing(&(p1 + inward * 1e-4), &inward, MAX_PINCH_WIDTH_M) else {
                continue;
            };
            if !(MIN_PINCH_WIDTH_M..=MAX_PINCH_WIDTH_M).contains(&width) || n2.dot(&inward) < cos_cone {
                continue;
            }
            // The approach nearest straight down, across the closing line.
            let closing = inward;
            let approach = down - closing * down.dot(&closing);
            let Some(approach) = approach.try_normalize(1e-9).filter(|a| a.dot(&down) > config.max_tilt_rad.cos())
            else {
                continue;
            };
            raw.push(Raw {
                mode: GraspMode::Pinch,
                splayed: width > MAX_PARALLEL_PINCH_M,
                contacts: vec![(*p1, inward), (p2, -n2)],
                centre: Point3::from((p1.coords + p2.coords) * 0.5),
                approach,
                closing,
                weight_lever_m: 0.0,
            });
            if width <= MAX_PARALLEL_PINCH_M
                && let Some(c) = cylindrical(&surface, p1, n1, &approach, cos_cone)
            {
                raw.push(c);
            }
        }
        // Tripods: three rays towards an axis along straight down, at three heights and eight turns.
        let (lo, hi) = extent(&model.points, &down);
        let u0 = perpendicular(&down);
        let v0 = down.cross(&u0);
        let com = model.center_of_mass;
        let axis_point = com - down * down.dot(&com.coords);
        for level in [0.3, 0.5, 0.7] {
            let h = lo + (hi - lo) * level;
            let centre = axis_point + down * h;
            for turn in 0..8 {
                let base = std::f64::consts::TAU / 3.0 * turn as f64 / 8.0;
                let mut contacts = Vec::new();
                for k in 0..3 {
                    let a = base + std::f64::consts::TAU / 3.0 * k as f64;
                    let u = u0 * a.cos() + v0 * a.sin();
                    let from = centre + u * (MAX_TRIPOD_RADIUS_M + 0.02);
                    let Some((p, n, _)) = surface.cast(&from, &-u, MAX_TRIPOD_RADIUS_M + 0.02) else { break };
                    if n.dot(&u) < cos_cone {
                        break;
                    }
                    contacts.push((p, -n));
                }
                if contacts.len() == 3 {
                    // Palm x points from the thumb (the first ray's finger) to the fingers.
                    let thumb_dir = (contacts[0].0 - centre) - down * (contacts[0].0 - centre).dot(&down);
                    let x = -thumb_dir;
                    let closing = down.cross(&x);
                    raw.push(Raw {
                        mode: GraspMode::Tripod,
                        splayed: false,
                        contacts,
                        centre,
                        approach: down,
                        closing,
                        weight_lever_m: 0.0,
                    });
                }
            }
        }
        counts.push("generated", raw.len());
        if config.fingers.only().is_some() {
            raw.retain(|r| config.fingers.allows(r.mode.fingers()));
            counts.push("fingers", raw.len());
        }
        raw.retain(|r| r.contacts.iter().all(|(p, _)| height_above_table(p) + request.table_top_z >= min_z));
        counts.push("above_table", raw.len());
        // The palm stays above the object: the contacts no deeper below the highest point
        // under the palm than the fingers reach.
        raw.retain(|r| {
            let top = highest_under_palm(&model.points, &r.centre, &r.approach);
            let deepest = r.contacts.iter().map(|(p, _)| (p - r.centre).dot(&r.approach)).fold(0.0, f64::max);
            top + deepest <= MAX_REACH_DEPTH_M
        });
        counts.push("within_reach", raw.len());

        // Score ε on an evenly spread subset, then the edge margins of the best.
        let spread = spread_subset(raw, MAX_SCORED);
        counts.push("scored", spread.len());
        let centre = model.center_of_mass;
        let radius = model.points.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max).max(1e-3);
        let contact_model = ContactModel {
            friction: config.grip_friction,
            cone_edges: CONE_EDGES,
            torsion_m: pad_torsional_friction(config.grip_friction),
        };
        let mut scored: Vec<(Raw, GraspQuality)> = spread
            .into_iter()
            .filter_map(|mut r| {
                let contacts: Vec<Contact> =
                    r.contacts.iter().map(|(p, n)| Contact { point: *p, normal: Unit::new_normalize(*n) }).collect();
                let radii = wrench_space_quality(&contacts, &centre, radius, &contact_model);
                let eps = radii.epsilon;
                if eps <= 0.0 {
                    return None;
                }
                // The weight's moment about the closing line: a pinch holds it with the pads'
                // torsion, a cylindrical grasp with its fingers' friction (a tripod's axis
                // passes through the centre of mass).
                let lever = match r.mode {
                    GraspMode::Pinch | GraspMode::Cylindrical => down.cross(&r.closing).dot(&(com - r.centre)).abs(),
                    GraspMode::Tripod => 0.0,
                };
                let need = grip_need_n(config, model.mass, r.mode.fingers(), lever);
                r.weight_lever_m = lever;
                let load_fraction = (largest_target_n(config, r.mode.fingers()) / need.max(1e-9)).min(1.0);
                let quality = GraspQuality {
                    epsilon: eps,
                    force_radius: radii.force_radius,
                    edge_margin_m: 0.0,
                    load_fraction,
                    score: eps * load_fraction,
                };
                Some((r, quality))
            })
            .collect();
        counts.push("force_closure", scored.len());
        scored.sort_by(|a, b| b.1.score.total_cmp(&a.1.score));
        scored.truncate(MAX_RANKED * 2);
        for (r, q) in &mut scored {
            let margin = r.contacts.iter().map(|(p, n)| surface.edge_margin(p, &-n)).fold(f64::INFINITY, f64::min);
            q.edge_margin_m = margin;
            q.score = q.epsilon * q.load_fraction * (0.5 + 0.5 * margin / PAD_HALF_WIDTH_M);
        }
        scored.sort_by(|a, b| b.1.score.total_cmp(&a.1.score));
        scored.truncate(MAX_RANKED);
        counts.push("ranked", scored.len());
        let out = scored
            .into_iter()
            .enumerate()
            .map(|(i, (r, quality))| {
                let lowest = r.contacts.iter().map(|(p, _)| height_above_table(p)).fold(f64::INFINITY, f64::min);
                let centre_height = height_above_table(&r.centre);
                // The tips go TIP_DEPTH_M past the contacts, less where the table is nearer.
                let tip_depth = TIP_DEPTH_M
                    .min(centre_height - config.table_clearance_m - 0.001)
                    .max((centre_height - lowest).max(0.0) + 0.004);
                let annotation = GraspAnnotation {
                    name: format!("{}_{i}", r.mode.name()),
                    point: r.centre,
                    approach: r.approach,
                    closing: r.closing,
                    tip_depth_m: tip_depth,
                    path: ApproachPath::AlongApproach,
                    fingers: Some(r.mode.fingers()),
                    flippable: r.mode == GraspMode::Pinch,
                    use_symmetry: false,
                    splay_rad: if r.splayed { SPLAY_RAD } else { 0.0 },
                    clearance_m: r.splayed.then_some(SPLAYED_CLEARANCE_M),
                    // With the proximal links near horizontal, closing them would swing the
                    // tips down into the table.
                    distal_only: r.splayed,
                    // Raised further, the pads' ends would pass above the lowest contact. A
                    // splayed pad leans over the edge it presses, its lowest corner below the
                    // tip: the raise that clears that corner slides the contact up the pad's
                    // face, so it is not limited (as for the paper plate's annotation).
                    max_raise_m: (!r.splayed)
                        .then(|| (tip_depth - (centre_height - lowest).max(0.0) - PAD_END_M).max(0.0)),
                    min_half_opening_m: Some(
                        r.contacts
                            .iter()
                            .map(|(p, _)| {
                                let d = p - r.centre;
                                match r.mode {
                                    GraspMode::Pinch => d.dot(&r.closing).abs(),
                                    GraspMode::Tripod => (d - r.approach * d.dot(&r.approach)).norm(),
                                    // Across the thumb's line: palm x.
                                    GraspMode::Cylindrical => d.dot(&r.closing.cross(&r.approach)).abs(),
                                }
                            })
                            .fold(0.0, f64::max),
                    ),
                    weight_lever_m: (r.mode != GraspMode::Tripod).then_some(r.weight_lever_m),
                    edge_patch_m: None,
                };
                SynthesizedGrasp {
                    annotation,
                    mode: r.mode,
                    contacts: r.contacts.iter().map(|(p, _)| [p.x, p.y, p.z]).collect(),
                    quality,
                }
            })
            .collect();
        (out, counts)
    }
}

impl GraspMode {
    /// Its name in records.
    pub fn name(self) -> &'static str {
        match self {
            GraspMode::Pinch => "pinch",
            GraspMode::Tripod => "tripod",
            GraspMode::Cylindrical => "cylindrical",
        }
    }
}

/// A candidate before scoring.
struct Raw {
    mode: GraspMode,
    /// A pinch wider than parallel fingers span: distal links splayed, only they close.
    splayed: bool,
    /// (point, direction the finger pushes), model frame.
    contacts: Vec<(Point3<f64>, Vector3<f64>)>,
    centre: Point3<f64>,
    approach: Vector3<f64>,
    closing: Vector3<f64>,
    /// The believed weight's lever about a pinch's contact line, metres (set when scored).
    weight_lever_m: f64,
}

/// At most `n` of `raw`, spread evenly over the list (samples are spread over the surface, so
/// this keeps coverage); every mode keeps its share (a quarter each for the three-finger ones
/// beside pinches; without pinches, as with `--fingers three`, they share the whole budget).
fn spread_subset(raw: Vec<Raw>, n: usize) -> Vec<Raw> {
    let (pinch, rest): (Vec<Raw>, Vec<Raw>) = raw.into_iter().partition(|r| r.mode == GraspMode::Pinch);
    let (tripod, cylindrical): (Vec<Raw>, Vec<Raw>) = rest.into_iter().partition(|r| r.mode == GraspMode::Tripod);
    let (tripod_share, cylindrical_share) = if pinch.is_empty() {
        let t = tripod.len().min(if cylindrical.is_empty() { n } else { n / 2 });
        (t, cylindrical.len().min(n - t))
    } else {
        (tripod.len().min(n / 4), cylindrical.len().min(n / 4))
    };
    let take = |v: Vec<Raw>, k: usize| -> Vec<Raw> {
        if v.len() <= k || k == 0 {
            return if k == 0 { vec![] } else { v };
        }
        let step = v.len() as f64 / k as f64;
        let keep: Vec<usize> = (0..k).map(|i| (i as f64 * step) as usize).collect();
        v.into_iter().enumerate().filter(|(i, _)| keep.binary_search(i).is_ok()).map(|(_, r)| r).collect()
    };
    let mut out = take(pinch, n - tripod_share - cylindrical_share);
    out.extend(take(tripod, tripod_share));
    out.extend(take(cylindrical, cylindrical_share));
    out
}

/// A cylindrical grasp with the thumb at `thumb` (outward normal `n`, closing straight in),
/// the fingers where the thumb's line, shifted by their offset either way across the
/// approach, last leaves the surface; `None` where either line misses or a far-side normal
/// lies outside the cone.
fn cylindrical(
    surface: &Surface,
    thumb: &Point3<f64>,
    n: &Vector3<f64>,
    approach: &Vector3<f64>,
    cos_cone: f64,
) -> Option<Raw> {
    let inward = -n;
    // Palm y: finger 1's side (palm x runs from the thumb to the fingers).
    let across = approach.cross(&inward).try_normalize(1e-9)?;
    let mut contacts = vec![(*thumb, inward)];
    for side in [1.0, -1.0] {
        let from = thumb + across * (side * CYLINDRICAL_FINGER_OFFSET_M) + n * 0.02;
        let (p, normal, _) = surface.last_crossing(&from, &inward, MAX_PARALLEL_PINCH_M + 0.02)?;
        if normal.dot(&inward) < cos_cone || (p - thumb).dot(&inward) < MIN_PINCH_WIDTH_M {
            return None;
        }
        contacts.push((p, -normal));
    }
    let fingers = (contacts[1].0.coords + contacts[2].0.coords) * 0.5;
    Some(Raw {
        mode: GraspMode::Cylindrical,
        splayed: false,
        centre: Point3::from((thumb.coords + fingers) * 0.5),
        contacts,
        approach: *approach,
        closing: across,
        weight_lever_m: 0.0,
    })
}

/// How far above `centre`, against the unit `approach`, the highest of `points` within
/// [`PALM_FOOTPRINT_M`] of the approach axis lies (0 if none is above).
fn highest_under_palm(points: &[Point3<f64>], centre: &Point3<f64>, approach: &Vector3<f64>) -> f64 {
    // Cheap rejections first (no higher than the best so far, or off the axis by the squared
    // distance with a margin far above rounding), then the exact test: the same maximum as
    // testing every point exactly. (A BVH query along the axis was slower: the palm's
    // cylinder crosses much of the object.)
    let skip_sq = (PALM_FOOTPRINT_M * 1.01).powi(2);
    let mut top = 0.0;
    for p in points {
        let d = p - centre;
        let along = d.dot(approach);
        if -along <= top || d.norm_squared() - along * along > skip_sq {
            continue;
        }
        if (d - approach * along).norm() < PALM_FOOTPRINT_M {
            top = -along;
        }
    }
    top
}

/// The range of `points` along `d`.
fn extent(points: &[Point3<f64>], d: &Vector3<f64>) -> (f64, f64) {
    points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.coords.dot(d)), b.max(p.coords.dot(d))))
}

impl GraspPlanner for SynthesizedGrasps {
    fn name(&self) -> &str {
        "synthesis"
    }

    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps {
        let (grasps, counts) = self.synthesize(request);
        let mut ranked = RankedGrasps { filters: counts, ..RankedGrasps::default() };
        for g in grasps {
            let config = GraspConfig { fingers: g.mode.fingers().into(), ..request.config.clone() };
            let index = ranked.annotations.len();
            let mut candidates = rank_candidates(
                request.model,
                request.world_from_model,
                std::slice::from_ref(&g.annotation),
                &config,
                request.home_palm,
            );
            for c in &mut candidates {
                c.annotation = index;
            }
            ranked.candidates.extend(candidates);
            ranked.annotations.push(g.annotation.clone());
            ranked.synthesized.push(g);
        }
        let tilt = request.config.max_tilt_rad;
        // Grasps with at least one candidate within the tilt limit (a pinch has two, flipped).
        let kept: std::collections::BTreeSet<usize> = ranked.candidates.iter().map(|c| c.annotation).collect();
        ranked.filters.push(&format!("tilt_within_{:.0}_deg", tilt.to_degrees()), kept.len());
        ranked
    }
}
