//! The physics seam: everything a trial asks of a physics engine, as two traits.
//!
//! - [`Physics`] is one running world: stepping, reset, the robot's joints and servos, the
//!   objects' poses and per-trial friction and mass, contacts and pad forces, cameras, and the
//!   poses of everything drawn or logged.
//! - [`RobotModel`] is the robot's kinematics and dynamics on scratch state of its own: site
//!   poses and Jacobians for IK, inverse dynamics for servo feed-forward, the hand's collision
//!   geometry for grasp planning. It never disturbs a running world.
//!
//! Both speak plain data in SI units and know nothing of any engine's types. MuJoCo
//! ([`crate::sim::mujoco`]) and rapier ([`crate::sim::rapier`]) implement [`Physics`]; the
//! controller's [`RobotModel`] stays the MJCF's in both. The shape fits rapier's API: a `Multibody`'s links give world poses and per-link Jacobians over its reduced
//! coordinates (the IK's [`RobotModel::jacobian`]); `MultibodyJoint`'s motors take position
//! targets with stiffness and damping (the arm servos) and velocity targets (the fingers); the
//! narrow phase's `ContactPair`s hold manifolds whose points carry their normal impulse
//! (`ContactData::impulse`, divided by the step: a force) and local positions, which is what
//! [`Physics::tactile`], [`Physics::pad_object_forces`] and [`Physics::robot_collision`] need;
//! per-collider friction and per-body mass properties cover [`Physics::set_object_physics`].

use nalgebra::{Point3, SMatrix, Vector3};

use super::spec::SceneSpec;
use super::tactile::{PAD_COUNT, Tactile};
use crate::geometry::{Camera, Pose};
use crate::render::{Lighting, RenderMesh};

/// A failure of the simulation itself (the trial that hit it fails; the run goes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The engine raised a warning (instability, contact buffer full, bad inertia, ...).
    #[error("MuJoCo warning at t = {time:.3} s: {warning} (info {info})")]
    Warning {
        /// Simulation time.
        time: f64,
        /// Warning kind.
        warning: String,
        /// The engine's info field (usually the offending index).
        info: i32,
    },
    /// The state became non-finite.
    #[error("non-finite simulation state at t = {time:.3} s")]
    NonFinite {
        /// Simulation time.
        time: f64,
    },
}

/// What a robot geom touched.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Obstacle {
    /// The table top.
    Table,
    /// The object being grasped.
    Object,
}

/// A contact between the robot and the table or the object.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RobotContact {
    /// Name of the robot body that touched (`hand/f1_distal`, `arm/link7`, ...).
    pub robot_body: String,
    /// What it touched.
    pub obstacle: Obstacle,
    /// Normal force, newton.
    pub force_n: f64,
}

/// The table's top face, world frame: an axis-aligned rectangle (plain data).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableTop {
    /// Centre of the top face, metres.
    pub centre: Point3<f64>,
    /// Half its extent along world x and y, metres.
    pub half_extent: [f64; 2],
}

impl TableTop {
    /// A top at height `z` wider than any reach (for callers that know only the height).
    pub fn unbounded(z: f64) -> Self {
        TableTop { centre: Point3::new(0.0, 0.0, z), half_extent: [1e3, 1e3] }
    }

    /// Height of the top, metres.
    pub fn z(&self) -> f64 {
        self.centre.z
    }

    /// Whether `(x, y)` lies over the top, grown by `margin` metres on every side.
    pub fn covers(&self, x: f64, y: f64, margin: f64) -> bool {
        (x - self.centre.x).abs() <= self.half_extent[0] + margin
            && (y - self.centre.y).abs() <= self.half_extent[1] + margin
    }

    /// Whether the rectangle `x` × `y` (each `[min, max]`, metres) overlaps the top.
    pub fn overlaps(&self, x: [f64; 2], y: [f64; 2]) -> bool {
        let (c, [hx, hy]) = (self.centre, self.half_extent);
        x[0] <= c.x + hx && x[1] >= c.x - hx && y[0] <= c.y + hy && y[1] >= c.y - hy
    }

    /// The four edges as (outward unit normal, distance of the edge from the origin along it),
    /// in the order +x, −x, +y, −y.
    pub fn edges(&self) -> [(Vector3<f64>, f64); 4] {
        let c = self.centre;
        let [hx, hy] = self.half_extent;
        [(Vector3::x(), c.x + hx), (-Vector3::x(), -(c.x - hx)), (Vector3::y(), c.y + hy), (-Vector3::y(), -(c.y - hy))]
    }
}

/// Joint limits of the 7-DoF arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmLimits {
    /// Joint ranges, radians.
    pub range: [[f64; 2]; 7],
    /// Velocity limits, rad/s.
    pub velocity: [f64; 7],
    /// Torque limits, N·m.
    pub torque: [f64; 7],
}

/// A collision or visual primitive, in its own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    /// Half extents.
    Box(Vector3<f64>),
    /// Radius and half length along the local z.
    Cylinder(f64, f64),
    /// Radius and half length of the segment along the local z.
    Capsule(f64, f64),
    /// Radius.
    Sphere(f64),
}

/// A frame of the robot that [`RobotModel`] can pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotFrame {
    /// The tool centre point between the fingers.
    Tcp,
    /// The arm's flange.
    Flange,
    /// The palm body.
    Palm,
    /// Tactile pad `k` ([`crate::sim::spec::PADS`] order).
    Pad(usize),
    /// Hand collision geom `k` (index into [`RobotModel::hand_geoms`]).
    HandGeom(usize),
}

/// One collision geom of the hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandGeomInfo {
    /// The engine's id of the geom (for names and logs).
    pub id: usize,
    /// Its shape.
    pub shape: Primitive,
    /// The finger (0: finger 1, 1: finger 2, 2: thumb) whose flexing links carry it; `None`
    /// for the palm and the finger bases.
    pub finger: Option<usize>,
    /// It sits on its finger's distal link.
    pub distal: bool,
}

/// A 6 × 7 Jacobian: rows linear (x, y, z) then angular velocity, columns the arm joints.
pub type ArmJacobian = SMatrix<f64, 6, 7>;

/// Kinematics and dynamics of the robot on scratch state of its own.
pub trait RobotModel: Send {
    /// Sets the arm joints of the scratch state, radians (call [`RobotModel::kinematics`] after).
    fn set_arm_q(&mut self, q: &[f64; 7]);
    /// Sets the hand joints (actuator order; the second knuckle follows the first).
    fn set_hand_q(&mut self, q: &[f64; 7]);
    /// Recomputes every frame's pose from the joints.
    fn kinematics(&mut self);
    /// World pose of a frame at the configuration last computed.
    fn frame_pose(&self, frame: RobotFrame) -> Pose;
    /// Jacobian of a frame's origin and orientation over the arm joints, world frame.
    fn jacobian(&mut self, frame: RobotFrame) -> ArmJacobian;
    /// Joint torques the arm needs for position `q`, velocity `v` and acceleration `a`
    /// (inertia with rotor armature, Coriolis, uncompensated gravity, minus passive forces),
    /// with the hand at the configuration last set.
    fn inverse_dynamics(&mut self, q: &[f64; 7], v: &[f64; 7], a: &[f64; 7]) -> [f64; 7];
    /// Stiffness and damping of the arm's joint servos, N·m/rad and N·m·s/rad.
    fn servo_gains(&self) -> ([f64; 7], [f64; 7]);
    /// The arm's joint limits.
    fn arm_limits(&self) -> ArmLimits;
    /// The hand's collision geoms.
    fn hand_geoms(&self) -> &[HandGeomInfo];
    /// Half sizes of tactile pad `k`'s box: thickness, width, length (metres).
    fn pad_half_size(&self, pad: usize) -> Vector3<f64>;
}

/// A drawable thing of a scene, described once.
#[derive(Clone, Debug)]
pub struct Visual {
    /// Its mesh in its own frame.
    pub mesh: RenderMesh,
    /// Segmentation id ([`crate::render::seg`]).
    pub seg_id: u16,
    /// Diffuse colour.
    pub color: [f32; 3],
    /// Object instance it belongs to, if any.
    pub object: Option<usize>,
}

/// A visual primitive of a robot link, in the link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkVisual {
    /// The engine's geom id (names log entities).
    pub id: usize,
    /// Its shape.
    pub shape: Primitive,
    /// Link-frame pose.
    pub link_from_geom: Pose,
    /// Colour, RGBA in 0–1.
    pub rgba: [f32; 4],
}

/// One rigid link of the robot, for logging.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotLink {
    /// Its name with `/` replaced by `_` (an entity name).
    pub name: String,
    /// Its visual primitives.
    pub visuals: Vec<LinkVisual>,
}

/// One running world. Object `i` is the scene's `i`-th object (scenario order).
pub trait Physics: Send {
    /// The engine's name (`mujoco`, `rapier`), for records.
    fn engine(&self) -> &'static str;
    /// What the scene holds.
    fn spec(&self) -> &SceneSpec;
    /// A fresh [`RobotModel`] of this world's robot, with scratch state of its own.
    fn robot_model(&self) -> Box<dyn RobotModel>;

    /// Back to the model's defaults, the arm at home with matching servo targets, hand open.
    fn reset(&mut self);
    /// Positions to kinematics, contacts and sensors (after teleporting anything).
    fn forward(&mut self);
    /// Advances `n` steps; stops at the first warning or non-finite state.
    fn step(&mut self, n: usize) -> Result<(), SimError>;
    /// Simulation time, seconds.
    fn time(&self) -> f64;
    /// Timestep, seconds.
    fn timestep(&self) -> f64;

    /// Arm joint positions, radians.
    fn arm_q(&self) -> [f64; 7];
    /// Arm joint velocities, rad/s.
    fn arm_qd(&self) -> [f64; 7];
    /// Teleports the arm joints (zero velocity).
    fn set_arm_q(&mut self, q: &[f64; 7]);
    /// Commands the joint servos' position targets, radians.
    fn set_arm_target(&mut self, q: &[f64; 7]);
    /// Hand joint positions ([`crate::sim::spec::HAND_JOINTS`] order).
    fn hand_q(&self) -> [f64; 8];
    /// Commands hand joint velocities, rad/s ([`crate::sim::spec::HAND_ACTUATORS`] order).
    fn set_hand_velocity(&mut self, v: &[f64; 7]);
    /// Teleports the hand joints and their servo states (actuator order).
    fn set_hand_q(&mut self, q: &[f64; 7]);
    /// Upper limit of each hand actuator's joint, radians.
    fn hand_upper_limits(&self) -> [f64; 7];
    /// World pose of the tool centre point.
    fn tcp_pose(&self) -> Pose;
    /// World pose of the arm's flange.
    fn flange_pose(&self) -> Pose;

    /// World pose of object `i` (its model frame).
    fn object_pose(&self, i: usize) -> Pose;
    /// Linear and angular speed of object `i`.
    fn object_speed(&self, i: usize) -> (f64, f64);
    /// Places object `i` at a world pose with zero velocity.
    fn set_object_pose(&mut self, i: usize, pose: &Pose);
    /// Sets the pad–object sliding friction `friction` for object `i` (with the torsional and
    /// rolling friction that follow from it) and its mass and inertia to `mass_scale` times
    /// the scene's nominal ones.
    fn set_object_physics(&mut self, i: usize, friction: f64, mass_scale: f64);
    /// Object `i`'s simulated mass, kg (after [`Physics::set_object_physics`]).
    fn object_mass(&self, i: usize) -> f64;
    /// An external force on object `i`'s centre of mass, world frame, newton, applied at
    /// every step until changed; [`Physics::reset`] clears it.
    fn set_object_force(&mut self, i: usize, force: &Vector3<f64>);
    /// Height of the table top, world z, metres.
    fn table_top_z(&self) -> f64;
    /// The table's top face (its height and extent).
    fn table_top(&self) -> TableTop;

    /// The taxel grids.
    fn tactile(&self) -> Tactile;
    /// Each pad's total normal force as the engine's own sensor measures it, newton.
    fn pad_touch(&self) -> [f64; PAD_COUNT];
    /// The strongest contact above `min_force_n` of the robot with the table or object `object`.
    fn robot_collision(&self, object: usize, min_force_n: f64) -> Option<RobotContact>;
    /// Normal force each pad receives from object `object`, newton.
    fn pad_object_forces(&self, object: usize) -> [f64; PAD_COUNT];
    /// Total normal force between any robot geom and object `object`, newton.
    fn robot_object_force(&self, object: usize) -> f64;
    /// Where each pad touches object `object`: the force-weighted mean of its contact points,
    /// world frame; `None` for a pad that does not touch it.
    fn pad_object_contacts(&self, object: usize) -> [Option<Point3<f64>>; PAD_COUNT];

    /// Camera `i` as the OpenCV model of its current pose.
    fn camera(&self, i: usize) -> Camera;
    /// Everything drawn, described once (meshes in their own frames).
    fn visuals(&self) -> Vec<Visual>;
    /// Segmentation labels `(id, name)` of the visuals, sorted by id.
    fn labels(&self) -> Vec<(u16, String)>;
    /// Current world pose of each of [`Physics::visuals`], in the same order.
    fn visual_poses(&self) -> Vec<Pose>;
    /// The scene's lights.
    fn lighting(&self) -> Lighting;
    /// The robot's links with their visual primitives, for logging.
    fn robot_links(&self) -> Vec<RobotLink>;
    /// Current world pose of each of [`Physics::robot_links`], in the same order.
    fn robot_link_poses(&self) -> Vec<Pose>;

    /// Number of objects.
    fn object_count(&self) -> usize {
        self.spec().objects.len()
    }

    /// Lets the objects settle until they are still (or `max_s` passes); returns the time taken.
    fn settle(&mut self, max_s: f64, speed_tol: f64) -> Result<f64, SimError> {
        let start = self.time();
        let chunk = (0.05 / self.timestep()).ceil() as usize;
        loop {
            self.step(chunk)?;
            let still = (0..self.object_count()).all(|i| {
                let (v, w) = self.object_speed(i);
                v < speed_tol && w < 10.0 * speed_tol
            });
            if still || self.time() - start >= max_s {
                return Ok(self.time() - start);
            }
        }
    }

    /// Parks every object but `keep` on the floor behind the cameras, out of every view.
    fn park_objects_except(&mut self, keep: Option<usize>) {
        for i in 0..self.object_count() {
            if Some(i) != keep {
                self.set_object_pose(i, &parking_pose(i));
            }
        }
    }

    /// Lowest point of object `i`'s surface in the world, metres.
    fn object_min_z(&self, i: usize) -> f64 {
        let pose = self.object_pose(i);
        let obj = &self.spec().objects[i].0;
        obj.mesh.vertices.iter().map(|v: &Point3<f64>| (pose * v).z).fold(f64::INFINITY, f64::min)
    }
}

/// Where object `i` waits while another object is on the table: on the floor, behind both
/// cameras (they look towards +x+y and down), far enough apart not to touch.
pub fn parking_pose(i: usize) -> Pose {
    Pose::translation(-3.0 - 0.5 * i as f64, -3.0, -0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_top_knows_what_lies_over_it_and_where_its_edges_are() {
        let t = TableTop { centre: Point3::new(0.1, -0.2, 0.7), half_extent: [0.45, 0.40] };
        assert_eq!(t.z(), 0.7);
        assert!(t.covers(0.54, 0.19, 0.0) && !t.covers(0.56, 0.19, 0.0) && t.covers(0.56, 0.19, 0.011));
        assert!(t.overlaps([0.5, 0.7], [-0.3, -0.1]) && !t.overlaps([0.56, 0.7], [-0.3, -0.1]));
        let edges = t.edges();
        // Each edge's offset along its outward normal: +x at 0.55, −x at −0.35, +y at 0.2, −y at −0.6.
        for ((n, d), (n0, d0)) in
            edges.iter().zip([(Vector3::x(), 0.55), (-Vector3::x(), 0.35), (Vector3::y(), 0.2), (-Vector3::y(), 0.6)])
        {
            assert_eq!(*n, n0);
            assert!((d - d0).abs() < 1e-12, "{d} vs {d0}");
        }
    }
}
