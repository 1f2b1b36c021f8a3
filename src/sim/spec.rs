//! What a scene is made of, whatever engine simulates it: the robot's joint and pad names, the
//! cameras and the objects. Plain data; the engines compile it into their own models.

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};

use crate::geometry::Pose;
use crate::models::ObjectModel;

/// Name prefix of everything from `models/kuka_lwr4`.
pub const ARM_PREFIX: &str = "arm/";
/// Name prefix of everything from `models/schunk_sdh`.
pub const HAND_PREFIX: &str = "hand/";
/// Name prefix of object bodies, geoms and meshes.
pub const OBJECT_PREFIX: &str = "object/";

/// A camera as placed in the scene.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraSpec {
    /// Name (`cam1`, `cam2`).
    pub name: String,
    /// Optical centre, world frame, metres.
    pub position: Vector3<f64>,
    /// Orientation of MuJoCo's camera frame (looks along -z, y up) in the world.
    pub orientation: UnitQuaternion<f64>,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Vertical field of view, radians.
    pub fovy: f64,
}

impl CameraSpec {
    /// A camera from a lens and sensor (the paper: 16 mm on a 36 mm-wide sensor), square pixels.
    pub fn from_lens(
        name: &str,
        position: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        width: u32,
        height: u32,
        focal_mm: f64,
        sensor_width_mm: f64,
    ) -> Self {
        let fx = width as f64 * focal_mm / sensor_width_mm;
        let fovy = 2.0 * (0.5 * height as f64 / fx).atan();
        CameraSpec { name: name.into(), position, orientation, width, height, fovy }
    }

    /// The OpenCV camera model of this camera.
    pub fn camera(&self) -> crate::geometry::Camera {
        let world_from_mj = Pose::from_parts(self.position.into(), self.orientation);
        crate::geometry::Camera::from_mujoco(&self.name, self.width, self.height, self.fovy, &world_from_mj)
    }
}

/// Everything that goes into one compiled model.
#[derive(Clone, Debug)]
pub struct SceneSpec {
    /// Folder holding `kuka_lwr4/`, `schunk_sdh/` and `testbed/`.
    pub models_dir: PathBuf,
    /// Cameras.
    pub cameras: Vec<CameraSpec>,
    /// Objects; each gets a free body placed at its initial pose.
    pub objects: Vec<(ObjectModel, Pose)>,
    /// Timestep, seconds.
    pub timestep: f64,
    /// Noslip iterations (0 disables).
    pub noslip_iterations: u32,
    /// Substeps (solver iterations) per step in rapier; MuJoCo does not use it.
    pub rapier_substeps: u32,
    /// Sliding friction of the pads, so of every pad–object contact (pads have contact
    /// priority); trials change it ([`crate::sim::Physics::set_object_physics`]).
    pub pad_friction: f64,
}

/// Arm joint names, base to flange (without prefix).
pub const ARM_JOINTS: [&str; 7] = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"];
/// Hand actuators (without prefix): one knuckle motor and two flexion motors per finger.
pub const HAND_ACTUATORS: [&str; 7] =
    ["knuckle", "f1_proximal", "f1_distal", "f2_proximal", "f2_distal", "thumb_proximal", "thumb_distal"];
/// Hand joints, in actuator order plus the coupled second knuckle last.
pub const HAND_JOINTS: [&str; 8] = [
    "f1_knuckle",
    "f1_proximal",
    "f1_distal",
    "f2_proximal",
    "f2_distal",
    "thumb_proximal",
    "thumb_distal",
    "f2_knuckle",
];
/// Standard gravity, m/s²: the scene's (MuJoCo's default gravity, along −z).
pub const STANDARD_GRAVITY: f64 = 9.81;

/// Radius of a pad's contact patch, metres: a few millimetres of elastomer skin pressed on a
/// face (models/schunk_sdh/README.md), which sets the torsional friction.
pub const PAD_PATCH_RADIUS_M: f64 = 0.005;
/// Rolling friction of a pad, metres (MuJoCo's default).
pub const PAD_ROLLING_M: f64 = 0.0001;

/// The torsional friction coefficient (metres) of a pad contact of sliding friction `mu`: the
/// largest frictional torque of a circular Hertzian patch of radius a over its normal force,
/// (3π/16)·μ·a (Johnson, "Contact Mechanics", 1985, §7.4).
pub fn pad_torsional_friction(mu: f64) -> f64 {
    3.0 * std::f64::consts::PI / 16.0 * mu * PAD_PATCH_RADIUS_M
}

/// The six tactile pads, in `[pad]` order of every tactile array.
pub const PADS: [&str; 6] = ["f1_proximal", "f1_distal", "f2_proximal", "f2_distal", "thumb_proximal", "thumb_distal"];

/// Home pose of the arm (radians): hand above the table's robot-side edge, pointing down,
/// clear of both cameras' view of the workspace.
pub const ARM_HOME: [f64; 7] = [0.0, 0.3, 0.0, 1.9, 0.0, -1.54, 0.0];

/// The default models folder: `models/` of this repository.
pub fn default_models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}
