//! The SDH hand as the grasp layer sees it: finger sets, preshapes and the hand's geometry in
//! the palm frame, measured from the engine's robot model (so the layer follows `sdh.xml`).
//!
//! Palm frame (as in `models/schunk_sdh/README.md`): origin at the mounting face, z along the
//! fingers, thumb on −x, finger 1 on +y, finger 2 on −y.

use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose;
pub use crate::sim::physics::Primitive;
use crate::sim::physics::{HandGeomInfo, RobotFrame, RobotModel};

/// Hand actuators (see [`crate::sim::spec::HAND_ACTUATORS`]): knuckle, then proximal and
/// distal flexion of finger 1, finger 2 and the thumb.
pub const KNUCKLE: usize = 0;
/// Actuator indices of the proximal flexion joints (finger 1, finger 2, thumb).
pub const PROXIMAL: [usize; 3] = [1, 3, 5];
/// Actuator indices of the distal flexion joints (finger 1, finger 2, thumb).
pub const DISTAL: [usize; 3] = [2, 4, 6];
/// Largest joint speed the hand's servos accept, rad/s (their `ctrlrange`).
pub const MAX_JOINT_SPEED: f64 = 1.5;
/// Thumb proximal angle when the thumb is parked for a two-finger pinch (flexed away from the
/// fingers, nearly horizontal, far above the pinch).
pub const THUMB_PARKED: f64 = -1.45;
/// Offset of fingers 1 and 2 from the thumb's plane in a cylindrical grasp, metres: their
/// bases sit at y = ±0.033 m (models/schunk_sdh/README.md, derivation step 2).
pub const CYLINDRICAL_FINGER_OFFSET_M: f64 = 0.033;

/// Which fingers grasp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FingerSet {
    /// Fingers 1 and 2 pinch, facing each other (knuckle at 90°); the thumb is parked.
    Two,
    /// All three fingers close towards the palm axis (knuckle at 60°, pads 120° apart).
    Three,
    /// Fingers 1 and 2 side by side face the thumb (knuckle at 0°): a cylindrical grasp, whose
    /// two finger contacts 66 mm apart resist a moment about the thumb's line.
    Cylindrical,
}

crate::names::named_enum!(FingerSet, "finger set", {
    FingerSet::Two => "two",
    FingerSet::Three => "three",
    FingerSet::Cylindrical => "cylindrical",
});

impl FingerSet {
    /// The knuckle angle of this finger set, radians.
    pub fn knuckle_rad(self) -> f64 {
        match self {
            FingerSet::Two => std::f64::consts::FRAC_PI_2,
            FingerSet::Three => std::f64::consts::FRAC_PI_3,
            FingerSet::Cylindrical => 0.0,
        }
    }

    /// The fingers that close: finger 1, finger 2, thumb.
    pub fn closing(self) -> [bool; 3] {
        match self {
            FingerSet::Two => [true, true, false],
            FingerSet::Three | FingerSet::Cylindrical => [true, true, true],
        }
    }

    /// Number of closing fingers.
    pub fn count(self) -> usize {
        self.closing().iter().filter(|&&c| c).count()
    }

    /// Each finger's share of the grip (finger 1, finger 2, thumb), in per-finger targets:
    /// opposite two fingers, the thumb carries both their forces.
    pub fn force_shares(self) -> [f64; 3] {
        match self {
            FingerSet::Two => [1.0, 1.0, 0.0],
            FingerSet::Three => [1.0, 1.0, 1.0],
            FingerSet::Cylindrical => [1.0, 1.0, 2.0],
        }
    }

    /// The grip's total normal force in per-finger targets (the friction that carries the
    /// weight is μ times this times the target).
    pub fn grip_units(self) -> usize {
        self.force_shares().iter().sum::<f64>() as usize
    }

    /// The largest share one finger carries: a per-finger target may be at most the force one
    /// finger gives over this (a cylindrical grasp's thumb gives twice the target).
    pub fn largest_share(self) -> f64 {
        self.force_shares().into_iter().fold(0.0, f64::max)
    }
}

/// Which fingers a grasp may close: the planner's choice, or one finger set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FingerChoice {
    /// The planner chooses: synthesis takes the mode its ranking prefers per object; hand-written
    /// annotations take their two-finger pinch where they have one (the paper's grasp).
    #[default]
    Auto,
    /// Only [`FingerSet::Two`].
    Two,
    /// Only [`FingerSet::Three`].
    Three,
    /// Only [`FingerSet::Cylindrical`].
    Cylindrical,
}

crate::names::named_enum!(FingerChoice, "finger choice", {
    FingerChoice::Auto => "auto",
    FingerChoice::Two => "two",
    FingerChoice::Three => "three",
    FingerChoice::Cylindrical => "cylindrical",
});

impl FingerChoice {
    /// The one finger set allowed, or `None` when the planner chooses.
    pub fn only(self) -> Option<FingerSet> {
        match self {
            FingerChoice::Auto => None,
            FingerChoice::Two => Some(FingerSet::Two),
            FingerChoice::Three => Some(FingerSet::Three),
            FingerChoice::Cylindrical => Some(FingerSet::Cylindrical),
        }
    }

    /// Whether a grasp closing `fingers` is allowed.
    pub fn allows(self, fingers: FingerSet) -> bool {
        self.only().is_none_or(|f| f == fingers)
    }
}

impl From<FingerSet> for FingerChoice {
    fn from(f: FingerSet) -> Self {
        match f {
            FingerSet::Two => FingerChoice::Two,
            FingerSet::Three => FingerChoice::Three,
            FingerSet::Cylindrical => FingerChoice::Cylindrical,
        }
    }
}

/// An open hand posture before closing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preshape {
    /// The grasping fingers.
    pub fingers: FingerSet,
    /// Knuckle angle, radians.
    pub knuckle_rad: f64,
    /// Proximal angle of the closing fingers, radians (negative opens the hand); their distal
    /// joints take the opposite angle, so the distal links stay parallel to the approach...
    pub proximal_rad: f64,
    /// ...unless splayed: the distal links then lean outward by this much, radians (to span
    /// more than parallel fingers can, as for the plate).
    #[serde(default)]
    pub distal_splay_rad: f64,
    /// Only the distal joints close (the proximal ones hold): with the proximal links near
    /// horizontal, closing them would swing the fingertips down into the table.
    #[serde(default)]
    pub distal_only: bool,
}

impl Preshape {
    /// The preshape of a finger set with straight fingers.
    pub fn straight(fingers: FingerSet) -> Self {
        Preshape {
            fingers,
            knuckle_rad: fingers.knuckle_rad(),
            proximal_rad: 0.0,
            distal_splay_rad: 0.0,
            distal_only: false,
        }
    }

    /// Joint targets in actuator order.
    pub fn joints(&self) -> [f64; 7] {
        let mut q = [0.0; 7];
        q[KNUCKLE] = self.knuckle_rad;
        for (f, closing) in self.fingers.closing().into_iter().enumerate() {
            if closing {
                q[PROXIMAL[f]] = self.proximal_rad;
                q[DISTAL[f]] = -self.proximal_rad - self.distal_splay_rad;
            } else {
                q[PROXIMAL[f]] = THUMB_PARKED;
                q[DISTAL[f]] = 0.0;
            }
        }
        q
    }

    /// Which actuators close the hand (the flexion joints of the grasping fingers).
    pub fn closing_joints(&self) -> [bool; 7] {
        let mut c = [false; 7];
        for (f, closing) in self.fingers.closing().into_iter().enumerate() {
            c[PROXIMAL[f]] = closing && !self.distal_only;
            c[DISTAL[f]] = closing;
        }
        c
    }
}

/// One collision geom of the hand, posed in the palm frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandGeom {
    /// The engine's geom id.
    pub geom: usize,
    /// Palm-frame pose of the geom.
    pub palm_from_geom: Pose,
    /// Its shape.
    pub shape: Primitive,
    /// The finger (0: finger 1, 1: finger 2, 2: thumb) whose flexing links carry it; `None`
    /// for the palm and the finger bases.
    pub finger: Option<usize>,
}

impl HandGeom {
    /// The farthest point of the geom along `d` (palm frame).
    pub fn support(&self, d: &Vector3<f64>) -> Point3<f64> {
        let r = self.palm_from_geom.rotation;
        let local = r.inverse() * d;
        let p = match self.shape {
            Primitive::Box(h) => Vector3::new(h.x * local.x.signum(), h.y * local.y.signum(), h.z * local.z.signum()),
            Primitive::Cylinder(rad, half) => {
                let radial = Vector3::new(local.x, local.y, 0.0);
                let radial = radial.try_normalize(1e-12).unwrap_or_default() * rad;
                radial + Vector3::z() * half * local.z.signum()
            }
            Primitive::Capsule(rad, half) => {
                Vector3::z() * half * local.z.signum() + local.try_normalize(1e-12).unwrap_or_default() * rad
            }
            Primitive::Sphere(rad) => local.try_normalize(1e-12).unwrap_or_default() * rad,
        };
        self.palm_from_geom * Point3::from(p)
    }

    /// Radius of a sphere about the geom's origin that holds it, metres.
    pub fn bounding_radius(&self) -> f64 {
        match self.shape {
            Primitive::Box(h) => h.norm(),
            Primitive::Cylinder(rad, half) => (rad * rad + half * half).sqrt(),
            Primitive::Capsule(rad, half) => half + rad,
            Primitive::Sphere(rad) => rad,
        }
    }

    /// Whether palm-frame point `p` lies within `margin` metres of the geom (or inside it).
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        // Most points tested lie far from any one geom: a sphere test rules them out cheaply.
        let reach = self.bounding_radius() + margin;
        if (p.coords - self.palm_from_geom.translation.vector).norm_squared() > reach * reach {
            return false;
        }
        let l = self.palm_from_geom.inverse_transform_point(p);
        let outside = match self.shape {
            Primitive::Box(h) => {
                Vector3::new((l.x.abs() - h.x).max(0.0), (l.y.abs() - h.y).max(0.0), (l.z.abs() - h.z).max(0.0)).norm()
            }
            // sqrt, not hypot: this runs for every point and geom of every opening tried.
            Primitive::Cylinder(rad, half) => {
                let (radial, axial) = (((l.x * l.x + l.y * l.y).sqrt() - rad).max(0.0), (l.z.abs() - half).max(0.0));
                (radial * radial + axial * axial).sqrt()
            }
            Primitive::Capsule(rad, half) => {
                let z = l.z.clamp(-half, half);
                ((l.coords - Vector3::z() * z).norm() - rad).max(0.0)
            }
            Primitive::Sphere(rad) => (l.coords.norm() - rad).max(0.0),
        };
        outside <= margin
    }
}

/// The hand in one joint configuration, in the palm frame.
#[derive(Clone, Debug, PartialEq)]
pub struct HandShape {
    /// Hand joints, actuator order.
    pub q: [f64; 7],
    /// The collision geoms of palm and fingers.
    pub geoms: Vec<HandGeom>,
    /// Centre and outward normal of each pad's contact face ([`crate::sim::spec::PADS`] order).
    pub pad_faces: [(Point3<f64>, Vector3<f64>); 6],
    /// The TCP site in the palm frame.
    pub palm_from_tcp: Pose,
    /// The grasping fingers' tips: the largest palm z of their distal links.
    pub tip_z: f64,
    /// The point the grasping pads close towards at the height of their distal pad centres: the
    /// mean of those pad centres, on the pinch axis (two fingers) or palm axis (three); for a
    /// cylindrical grasp, midway between the thumb's and the fingers' mean.
    pub pinch_centre: Point3<f64>,
    /// Distance of each grasping distal pad face from the pinch centre, across the closing
    /// direction (half the opening), metres.
    pub half_opening_m: f64,
    /// The grasping fingers.
    pub fingers: FingerSet,
    /// Width axis (pad y) of each finger's distal pad, palm frame.
    pub pad_width_axis: [Vector3<f64>; 3],
    /// Half length of the distal pads along their links, metres.
    pub distal_pad_half_length: f64,
}

impl HandShape {
    /// The farthest point of the whole hand along `d` (palm frame).
    pub fn support(&self, d: &Vector3<f64>) -> Point3<f64> {
        let mut best = Point3::origin();
        let mut best_v = f64::NEG_INFINITY;
        for g in &self.geoms {
            let p = g.support(d);
            let v = p.coords.dot(d);
            if v > best_v {
                best_v = v;
                best = p;
            }
        }
        best
    }

    /// Distance from the pinch axis (two fingers) or palm axis (three) to the grasping distal
    /// pad faces at palm height `z`, averaged over the fingers, metres. Along a splayed pad
    /// this grows towards the tip.
    pub fn half_opening_at(&self, z: f64) -> f64 {
        let closing = self.fingers.closing();
        let mut sum = 0.0;
        let mut n = 0.0;
        for f in (0..3).filter(|&f| closing[f]) {
            let (c, normal) = self.pad_faces[distal_pad(f)];
            // Along the pad in the finger's flexion plane: normal × (pad width axis).
            let width_axis = self.pad_width_axis[f];
            let along = normal.cross(&width_axis);
            let t = if along.z.abs() > 1e-6 { (z - c.z) / along.z } else { 0.0 };
            let t = t.clamp(-self.distal_pad_half_length, self.distal_pad_half_length);
            let p = c + along * t;
            let axis = Point3::new(self.pinch_centre.x, self.pinch_centre.y, p.z);
            let d = match self.fingers {
                FingerSet::Two | FingerSet::Cylindrical => (axis - p).dot(&normal),
                FingerSet::Three => (axis - p).xy().norm(),
            };
            sum += d;
            n += 1.0;
        }
        sum / n
    }

    /// Whether a palm-frame point lies inside any hand geom grown by `margin`.
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        self.geoms.iter().any(|g| g.contains(p, margin))
    }
}

/// Measures [`HandShape`]s on the robot model's scratch state.
pub struct HandModel {
    robot: Box<dyn RobotModel>,
    /// Collision geoms of the palm and its descendants, with the finger whose links carry them.
    geoms: Vec<HandGeomInfo>,
    /// Shapes measured so far, by joint bits and fingers: the opening scan visits the same
    /// configurations in every plan, and a shape depends on nothing else.
    measured: std::collections::HashMap<([u64; 7], FingerSet), HandShape>,
}

/// Most shapes [`HandModel`] keeps (a few hundred configurations recur; this bounds the rest).
const MAX_MEASURED_SHAPES: usize = 4096;

impl std::fmt::Debug for HandModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandModel").field("geoms", &self.geoms.len()).finish()
    }
}

/// Index of the distal pad of finger `f` in [`crate::sim::spec::PADS`] order.
pub fn distal_pad(f: usize) -> usize {
    2 * f + 1
}

impl HandModel {
    /// Reads the hand's collision geoms from `robot`, whose scratch state it takes.
    pub fn new(robot: Box<dyn RobotModel>) -> Self {
        let geoms = robot.hand_geoms().to_vec();
        HandModel { robot, geoms, measured: std::collections::HashMap::new() }
    }

    /// The hand's shape at joint configuration `q` (actuator order) for a grasp with `fingers`.
    pub fn shape(&mut self, q: &[f64; 7], fingers: FingerSet) -> HandShape {
        let key = (q.map(f64::to_bits), fingers);
        if let Some(shape) = self.measured.get(&key) {
            return shape.clone();
        }
        let shape = self.measure(q, fingers);
        if self.measured.len() >= MAX_MEASURED_SHAPES {
            self.measured.clear();
        }
        self.measured.insert(key, shape.clone());
        shape
    }

    /// [`HandModel::shape`] from the robot model's kinematics.
    fn measure(&mut self, q: &[f64; 7], fingers: FingerSet) -> HandShape {
        self.robot.set_hand_q(q);
        self.robot.kinematics();
        let robot = &self.robot;
        let palm_from_world = robot.frame_pose(RobotFrame::Palm).inverse();
        let in_palm = |frame: RobotFrame| palm_from_world * robot.frame_pose(frame);
        let geoms: Vec<HandGeom> = self
            .geoms
            .iter()
            .enumerate()
            .map(|(k, g)| HandGeom {
                geom: g.id,
                palm_from_geom: in_palm(RobotFrame::HandGeom(k)),
                shape: g.shape,
                finger: g.finger,
            })
            .collect();
        let pad_width_axis = std::array::from_fn(|f| in_palm(RobotFrame::Pad(distal_pad(f))).rotation * Vector3::y());
        let distal_pad_half_length = robot.pad_half_size(1).z;
        let pad_faces = std::array::from_fn(|p| {
            let pose = in_palm(RobotFrame::Pad(p));
            // Pads are boxes on the links' −x faces: x is the thickness.
            let normal = pose.rotation * -Vector3::x();
            (Point3::from(pose.translation.vector + normal * robot.pad_half_size(p).x), normal)
        });
        let palm_from_tcp = in_palm(RobotFrame::Tcp);
        let closing = fingers.closing();
        let mut tip_z = f64::NEG_INFINITY;
        for (g, info) in geoms.iter().zip(&self.geoms) {
            if info.distal && info.finger.is_some_and(|f| closing[f]) {
                tip_z = tip_z.max(g.support(&Vector3::z()).z);
            }
        }
        let faces: Vec<(Point3<f64>, Vector3<f64>)> =
            (0..3).filter(|&f| closing[f]).map(|f| pad_faces[distal_pad(f)]).collect();
        let n = faces.len() as f64;
        // Midway between the thumb and its two opposing fingers, for a cylindrical grasp.
        let weights = fingers.force_shares();
        let centre = (0..3)
            .filter(|&f| closing[f])
            .fold(Vector3::zeros(), |a, f| a + pad_faces[distal_pad(f)].0.coords * weights[f])
            / weights.iter().sum::<f64>();
        // Half opening: each face's distance from the centre along its own normal.
        let half_opening_m = faces.iter().map(|(p, nrm)| (centre - p.coords).dot(nrm)).sum::<f64>() / n;
        HandShape {
            q: *q,
            geoms,
            pad_faces,
            palm_from_tcp,
            tip_z,
            pinch_centre: Point3::from(centre),
            half_opening_m,
            fingers,
            pad_width_axis,
            distal_pad_half_length,
        }
    }

    /// The narrowest preshape of `fingers` (distal links splayed by `splay_rad`) that `fits`
    /// accepts, and its shape; `None` if none does. Openings are scanned from narrow to wide
    /// (fitting need not be monotonic: a wide-open hand's proximal links lie across the
    /// object's top), then refined by bisection within the first step that fits.
    pub fn narrowest_preshape(
        &mut self,
        fingers: FingerSet,
        splay_rad: f64,
        mut fits: impl FnMut(&HandShape) -> bool,
    ) -> Option<(Preshape, HandShape)> {
        let splay = if splay_rad.is_finite() { splay_rad.clamp(0.0, 1.0) } else { 0.0 };
        let eval = |model: &mut Self, a: f64| {
            let pre = Preshape { proximal_rad: -a, distal_splay_rad: splay, ..Preshape::straight(fingers) };
            let s = model.shape(&pre.joints(), fingers);
            (pre, s)
        };
        let steps = ((MAX_OPENING_RAD - MIN_OPENING_RAD) / OPENING_STEP_RAD).ceil() as usize;
        let mut previous = None;
        for k in 0..=steps {
            let a = (MIN_OPENING_RAD + k as f64 * OPENING_STEP_RAD).min(MAX_OPENING_RAD);
            let found = eval(self, a);
            if !fits(&found.1) {
                previous = Some(a);
                continue;
            }
            let Some(mut lo) = previous else { return Some(found) };
            let (mut hi, mut best) = (a, found);
            for _ in 0..OPENING_BISECTIONS {
                let mid = 0.5 * (lo + hi);
                let candidate = eval(self, mid);
                if fits(&candidate.1) {
                    hi = mid;
                    best = candidate;
                } else {
                    lo = mid;
                }
            }
            return Some(best);
        }
        None
    }
}

/// Step of the opening scan, radians.
const OPENING_STEP_RAD: f64 = 0.025;
/// Bisection steps within one scan step (resolution ~0.1 mrad).
const OPENING_BISECTIONS: usize = 8;

/// Narrowest proximal opening a preshape uses, radians (negative: slightly closed, for thin
/// objects).
pub const MIN_OPENING_RAD: f64 = -0.35;

/// Widest proximal opening a preshape uses, radians (the joints stop at 1.5708).
pub const MAX_OPENING_RAD: f64 = 1.5;

/// Rotation of the palm axes given approach (palm z) and closing (palm y) directions; the
/// closing direction is made orthogonal to the approach.
pub fn palm_rotation(approach: &Vector3<f64>, closing: &Vector3<f64>) -> Option<nalgebra::UnitQuaternion<f64>> {
    let z = approach.try_normalize(1e-9)?;
    let y = (closing - z * closing.dot(&z)).try_normalize(1e-6)?;
    let x = y.cross(&z);
    let m = Matrix3::from_columns(&[x, y, z]);
    Some(nalgebra::UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m)))
}
