//! Grasp annotations: candidate grasps of an object in its model frame.
//!
//! A grasp is a frame at the point the pads close on: z is the approach (the direction the
//! fingers point and the hand moves in the last straight stretch), y the closing direction
//! (from finger 2 to finger 1 in a pinch; for three fingers it fixes the hand's turn about the
//! approach, x then points from the thumb to the fingers). The hand's opening is not
//! annotated: the planner measures the object across the fingers' path and opens by a
//! clearance beyond it, so the same annotation works in either orientation mode.
//!
//! The paper's five objects have hand-made annotations ([`paper_annotations`]); any other
//! object gets default grasps from its point cloud ([`default_annotations`]).

use nalgebra::{Matrix3, Point3, SymmetricEigen, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::hand::{FingerSet, palm_rotation};
use crate::geometry::Pose;
use crate::models::ObjectModel;
use crate::models::PaperObject;
use crate::models::procedural::{
    BOTTLE_PROFILE, BOX_SIZE, CUP_HEIGHT, CUP_OUTER_RADIUS, PLATE_PROFILE, SPOON_BOWL, SPOON_LENGTH,
};

/// Where the hand waits before the final straight approach.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ApproachPath {
    /// Back along the grasp's approach direction: the hand moves along its fingers.
    AlongApproach,
    /// Above the grasp along the object's +z (the paper's plate): the hand comes straight
    /// down whatever its tilt, so a tilted finger does not sweep through the object.
    ObjectZ,
}

/// One candidate grasp of an object, in its model frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspAnnotation {
    /// Short name (`handle`, `body`, ...).
    pub name: String,
    /// The point the pads close on, model frame, metres.
    pub point: Point3<f64>,
    /// Direction the fingers point (palm z), model frame; need not be normalised.
    pub approach: Vector3<f64>,
    /// Closing direction (palm y: finger 2 towards finger 1), model frame; its part along the
    /// approach is ignored.
    pub closing: Vector3<f64>,
    /// How far the fingertips of the open hand reach past `point` along the approach, metres.
    pub tip_depth_m: f64,
    /// Where the pre-grasp lies.
    pub path: ApproachPath,
    /// The finger set this grasp is made for; `None` suits both.
    pub fingers: Option<FingerSet>,
    /// The grasp works as well turned half a turn about its approach (fingers swapped).
    pub flippable: bool,
    /// The object's declared symmetries may move this grasp (a bottle grasp turns about the
    /// bottle's axis) to make it more reachable.
    pub use_symmetry: bool,
    /// Outward lean of the distal links in the preshape, radians (see [`super::hand::Preshape`]).
    #[serde(default)]
    pub splay_rad: f64,
    /// Gap between each open pad and the object, metres; `None` takes the configuration's.
    #[serde(default)]
    pub clearance_m: Option<f64>,
    /// Close only the distal joints (see [`super::hand::Preshape::distal_only`]).
    #[serde(default)]
    pub distal_only: bool,
    /// Farthest the planner may raise the hand to clear the table, metres; `None`: as far
    /// as it takes (a grasp planned at its contacts sets a limit, past which the pads miss them).
    #[serde(default)]
    pub max_raise_m: Option<f64>,
    /// The pads must open at least this far from the closing axis at the grasp point, metres:
    /// a grasp planned at its contacts starts with the pads outside them, never inside a
    /// hollow of the object.
    #[serde(default)]
    pub min_half_opening_m: Option<f64>,
    /// The believed weight's lever about a two-finger grasp's planned contact line, metres,
    /// which the grip must hold with the pads' torsion ([`super::grip::grip_target_n`]); `None`
    /// where the contacts are not planned (hand annotations: their pinches may lean on links
    /// other than the pads).
    #[serde(default)]
    pub weight_lever_m: Option<f64>,
    /// A pinch of a part that overhangs the table's edge, from the side: how far the pads
    /// bear on it along the approach, metres. Its weight's lever (`weight_lever_m`) tips it
    /// about the pads, which hold the moment by how their pressure shifts along that length
    /// ([`super::grip::edge_pinch_need_n`]). Such a grasp is planned from the side and is not
    /// held to `max_tilt_rad`.
    #[serde(default)]
    pub edge_patch_m: Option<f64>,
}

impl GraspAnnotation {
    /// A grasp from above (approach −z of the model) closing along `closing`, flippable,
    /// moved by the object's symmetries, for either finger set.
    pub fn from_above(name: &str, point: Point3<f64>, closing: Vector3<f64>, tip_depth_m: f64) -> Self {
        GraspAnnotation {
            name: name.into(),
            point,
            approach: -Vector3::z(),
            closing,
            tip_depth_m,
            path: ApproachPath::AlongApproach,
            fingers: None,
            flippable: true,
            use_symmetry: true,
            splay_rad: 0.0,
            clearance_m: None,
            distal_only: false,
            max_raise_m: None,
            min_half_opening_m: None,
            weight_lever_m: None,
            edge_patch_m: None,
        }
    }

    /// A user's grasp (`[[mesh_object.grasp]]`): flippable, not moved by symmetries (the user
    /// placed it).
    pub fn from_spec(g: &crate::models::object::GraspSpec) -> Self {
        GraspAnnotation {
            name: g.name.clone(),
            point: Point3::from(g.point),
            approach: Vector3::from(g.approach),
            closing: Vector3::from(g.closing),
            tip_depth_m: g.tip_depth_m,
            path: ApproachPath::AlongApproach,
            // The scenario validated the name.
            fingers: g.fingers.as_deref().and_then(|f| f.parse::<FingerSet>().ok()),
            flippable: true,
            use_symmetry: false,
            splay_rad: 0.0,
            clearance_m: None,
            distal_only: false,
            max_raise_m: None,
            min_half_opening_m: None,
            weight_lever_m: None,
            edge_patch_m: None,
        }
    }

    /// The grasp frame in the model frame, `None` when approach and closing are degenerate.
    pub fn model_from_grasp(&self) -> Option<Pose> {
        let r = palm_rotation(&self.approach, &self.closing)?;
        self.point.iter().all(|v| v.is_finite()).then(|| Pose::from_parts(self.point.coords.into(), r))
    }
}

/// The grasps of an object: the paper objects' annotations, or defaults from the point cloud.
pub fn annotations_for(object: &ObjectModel) -> Vec<GraspAnnotation> {
    paper_object(object).map(|p| paper_annotations(p, object)).unwrap_or_else(|| default_annotations(object))
}

/// Which paper object a model was built from.
pub fn paper_object(object: &ObjectModel) -> Option<PaperObject> {
    object.paper_object()
}

/// The annotated grasps of a paper object, best first. All approach from above; why each was
/// chosen is documented at each arm.
pub fn paper_annotations(object: PaperObject, model: &ObjectModel) -> Vec<GraspAnnotation> {
    let (lo, _) = model.bounds();
    match object {
        PaperObject::Box => {
            // Pinch across the 65 mm side, 45 mm below the top: the pads cover the upper
            // ~70 mm of the 110 mm faces, well above the centre of mass. The 110 mm side is the
            // fallback (a wider opening, so less tolerant of position error).
            let z = 0.5 * BOX_SIZE[2] - 0.045;
            vec![
                GraspAnnotation::from_above("narrow_side", Point3::new(0.0, 0.0, z), Vector3::x(), 0.035),
                GraspAnnotation::from_above("wide_side", Point3::new(0.0, 0.0, z), Vector3::y(), 0.035),
            ]
        }
        PaperObject::Bottle => {
            // Round the body 125 mm above the base, where it is a straight 66 mm cylinder (the
            // shoulder starts at 140 mm), the fingertips 95 mm above the table: the 155 mm
            // fingers are nearly as long as the bottle is tall, and only this high do their
            // roots and the palm pass ~35 mm above the cap. The bottle's revolution symmetry
            // lets the planner pick the most reachable turn.
            let body_top = BOTTLE_PROFILE[2].1;
            let z = lo.z + 0.125_f64.min(body_top - 0.01);
            vec![GraspAnnotation::from_above("body", Point3::new(0.0, 0.0, z), Vector3::x(), 0.030)]
        }
        PaperObject::Cup => cup_annotations(model),
        PaperObject::Spoon => spoon_annotations(model),
        PaperObject::Plate => plate_annotations(model),
    }
}

/// The cup: across the body below the rim first, a pinch whose axis passes the cup's axis, so
/// its weight has almost no moment about it. Fallback: by the handle, a D-shaped loop on the
/// model's +x side in the xz-plane, 13 mm thick, the pads closing across it (along y). The
/// handle pinch holds the cup's whole moment about the pinch axis in torsional friction, which
/// a 5 mm pad patch cannot give (`models/schunk_sdh/README.md`), so it comes second.
fn cup_annotations(model: &ObjectModel) -> Vec<GraspAnnotation> {
    let (lo, _) = model.bounds();
    // The rim's −x point is the bounding box's −x face; the base is its bottom.
    let axis_x = lo.x + CUP_OUTER_RADIUS;
    let base_z = lo.z;
    let outside = axis_x + CUP_OUTER_RADIUS + 0.002;
    let handle: Vec<&Point3<f64>> = model.points.iter().filter(|p| p.x > outside).collect();
    let z = base_z + CUP_HEIGHT - 0.03;
    let mut body = GraspAnnotation::from_above("body", Point3::new(axis_x, 0.0, z), Vector3::y(), 0.035);
    body.use_symmetry = false;
    let mut out = vec![body];
    if !handle.is_empty() {
        let (mut x1, mut z0, mut z1) = (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for p in &handle {
            x1 = x1.max(p.x);
            z0 = z0.min(p.z);
            z1 = z1.max(p.z);
        }
        // Pads are 30 mm wide: centre them where their inner edge clears the rim.
        let x = (0.5 * (outside + x1)).max(axis_x + CUP_OUTER_RADIUS + 0.017).min(x1 - 0.004);
        let z = 0.5 * (z0 + z1);
        // Fingertips 12 mm above the table: the distal pads then cover the whole loop.
        let tip_depth = z - (base_z + 0.012);
        let mut a = GraspAnnotation::from_above("handle", Point3::new(x, 0.0, z), Vector3::y(), tip_depth);
        a.use_symmetry = false;
        out.push(a);
    }
    out
}

/// The spoon lies on its bowl and handle end. Best: across the bowl at its widest, whose rim
/// stands 15–19 mm above the table; fallback: across the handle near the neck (its edges are
/// only 4–9 mm above the table, so the fingertips must come within millimetres of it). Both
/// approach along the model's −z, which the resting spoon tilts by ~10°; the planner raises
/// the hand until the fingertips clear the table.
fn spoon_annotations(model: &ObjectModel) -> Vec<GraspAnnotation> {
    let half = 0.5 * SPOON_LENGTH;
    let bowl_x = half - SPOON_BOWL.0;
    let handle_x = half - 2.0 * SPOON_BOWL.0 - 0.025;
    let mut out = Vec::new();
    for (name, x) in [("bowl", bowl_x), ("handle", handle_x)] {
        // The sheet's mid-height there, from the point cloud.
        let near: Vec<f64> = model.points.iter().filter(|p| (p.x - x).abs() < 0.004).map(|p| p.z).collect();
        let z = if near.is_empty() {
            0.0
        } else {
            let (a, b) = near.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| (a.min(z), b.max(z)));
            if name == "bowl" { b - 0.004 } else { 0.5 * (a + b) }
        };
        let mut g = GraspAnnotation::from_above(name, Point3::new(x, 0.0, z), Vector3::y(), 0.03);
        g.use_symmetry = false;
        out.push(g);
    }
    out
}

/// Outward lean of the plate grasp's distal links, radians.
pub const PLATE_SPLAY_RAD: f64 = 0.4;

/// The plate, across its whole diameter at the rim. A pinch at one point of the rim cannot lift
/// it level: with the table under the rim, no contact can oppose the plate's weight about the
/// rim's tangent (0.44 kg at 0.11 m), so it hinges down. Across the diameter the centre of
/// mass lies between the pads. Parallel fingers span at most ~215 mm, less than the 224 mm
/// plate, so the distal links lean outward and come down just outside the rim; closing, the
/// pads press on the rim's outer edge, inward and a little down. The approach is along the
/// plate's z (the paper's approach offset); its revolution symmetry picks the turn.
fn plate_annotations(model: &ObjectModel) -> Vec<GraspAnnotation> {
    let (lo, _) = model.bounds();
    let rim = PLATE_PROFILE[3];
    let mut g =
        GraspAnnotation::from_above("rim_diameter", Point3::new(0.0, 0.0, lo.z + rim.1 - 0.002), Vector3::x(), 0.012);
    g.path = ApproachPath::ObjectZ;
    g.fingers = Some(FingerSet::Two);
    g.splay_rad = PLATE_SPLAY_RAD;
    g.clearance_m = Some(0.008);
    g.distal_only = true;
    vec![g]
}

/// Default grasps from the point cloud, for objects without annotations: for each principal
/// axis of the cloud and both of its directions, an approach along it, closing along the
/// narrower of the other two axes (then the wider), 40 mm (or half the extent, if less) past
/// the first surface met, the fingertips 30 mm further. The planner keeps only those that
/// approach from above and fit the hand's opening.
pub fn default_annotations(model: &ObjectModel) -> Vec<GraspAnnotation> {
    let pts = &model.points;
    if pts.len() < 4 {
        return vec![];
    }
    let n = pts.len() as f64;
    let centroid = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cov = pts.iter().fold(Matrix3::zeros(), |a, p| {
        let d = p.coords - centroid;
        a + d * d.transpose()
    }) / n;
    if !cov.iter().all(|v| v.is_finite()) {
        return vec![];
    }
    let eig = SymmetricEigen::new(cov);
    let axes: Vec<Vector3<f64>> = (0..3).map(|i| eig.eigenvectors.column(i).into_owned()).collect();
    let extent = |d: &Vector3<f64>| {
        let (a, b) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            let v = (p.coords - centroid).dot(d);
            (a.min(v), b.max(v))
        });
        (a, b)
    };
    let mut out = Vec::new();
    for (i, axis) in axes.iter().enumerate() {
        for sign in [1.0, -1.0] {
            let approach = axis * sign;
            let (lo, hi) = extent(&approach);
            let depth = 0.04f64.min(0.5 * (hi - lo));
            let point = Point3::from(centroid + approach * (lo + depth));
            let mut others: Vec<(f64, Vector3<f64>)> = (0..3)
                .filter(|&j| j != i)
                .map(|j| {
                    let (a, b) = extent(&axes[j]);
                    (b - a, axes[j])
                })
                .collect();
            others.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (k, (_, closing)) in others.iter().enumerate() {
                out.push(GraspAnnotation {
                    name: format!("axis{i}{}_{}", if sign > 0.0 { "+" } else { "-" }, ["narrow", "wide"][k]),
                    point,
                    approach,
                    closing: *closing,
                    tip_depth_m: 0.03,
                    path: ApproachPath::AlongApproach,
                    fingers: None,
                    flippable: true,
                    use_symmetry: true,
                    splay_rad: 0.0,
                    clearance_m: None,
                    distal_only: false,
                    max_raise_m: None,
                    min_half_opening_m: None,
                    weight_lever_m: None,
                    edge_patch_m: None,
                });
            }
        }
    }
    out
}

/// Rotation by half a turn about a grasp's approach (its z axis).
pub fn flip() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Unit::new_unchecked(Vector3::z()), std::f64::consts::PI)
}
