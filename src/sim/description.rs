//! A scene as a second engine builds it: the robot as URDF text plus what URDF cannot say
//! (servos, armature, gravity compensation, pads, sites), the fixed colliders and what is
//! drawn. Plain data, read once from the compiled MJCF ([`crate::sim::mujoco::describe`]) so
//! the two engines cannot drift apart.

use nalgebra::Vector3;

use super::physics::{Primitive, RobotLink, Visual};
use super::spec::SceneSpec;
use crate::geometry::Pose;
use crate::render::Lighting;

/// How a joint is driven.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Servo {
    /// A PD position servo: force = kp·(target − q) − kv·q̇, clamped to ±`force_limit`.
    Position {
        /// Stiffness, N·m/rad.
        kp: f64,
        /// Damping, N·m·s/rad.
        kv: f64,
        /// Force limit, N·m.
        force_limit: f64,
    },
    /// An integrated-velocity servo (the SDH's): the commanded velocity integrates into a
    /// position target inside the joint range, held by force = kp·(target − q), clamped.
    IntegratedVelocity {
        /// Stiffness, N·m/rad.
        kp: f64,
        /// Force limit, N·m.
        force_limit: f64,
    },
}

/// A joint's passive dynamics and its servo, by URDF joint name.
#[derive(Clone, Debug, PartialEq)]
pub struct JointDescription {
    /// URDF joint name.
    pub name: String,
    /// Rotor armature, kg·m².
    pub armature: f64,
    /// Viscous damping, N·m·s/rad.
    pub damping: f64,
    /// Dry friction, N·m.
    pub frictionloss: f64,
    /// Range, radians.
    pub range: [f64; 2],
    /// Its servo; `None` for a joint that follows another (the second knuckle).
    pub servo: Option<Servo>,
}

/// A frame fixed to a robot link.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkFrame {
    /// URDF link name.
    pub link: String,
    /// The frame in the link's frame.
    pub link_from_frame: Pose,
}

/// A tactile pad's box on its link.
#[derive(Clone, Debug, PartialEq)]
pub struct PadDescription {
    /// Where the box sits.
    pub frame: LinkFrame,
    /// Half sizes: thickness, width, length (metres).
    pub half_size: Vector3<f64>,
}

/// A collider fixed in the world (table top, floor, pedestal).
#[derive(Clone, Debug, PartialEq)]
pub struct FixedCollider {
    /// Name in the source model.
    pub name: String,
    /// Its shape; `None` for the floor's plane (its normal is the frame's z).
    pub shape: Option<Primitive>,
    /// World pose.
    pub pose: Pose,
    /// Sliding friction.
    pub friction: f64,
}

/// Where a drawable's pose comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum VisualAnchor {
    /// Fixed in the world.
    World(Pose),
    /// Fixed to a robot link.
    Link(LinkFrame),
    /// Object `i`'s model frame.
    Object(usize),
}

/// Everything an engine needs to build the testbed's world.
#[derive(Clone, Debug)]
pub struct SceneDescription {
    /// The scene (objects, cameras, timestep, pad friction).
    pub spec: SceneSpec,
    /// Arm and hand as URDF text ([`crate::sim::mujoco::urdf`]).
    pub urdf: String,
    /// World pose of the URDF's root link.
    pub robot_base: Pose,
    /// The actuated and coupled joints.
    pub joints: Vec<JointDescription>,
    /// Links whose weight the hand's own drives carry (MuJoCo's `gravcomp`).
    pub gravity_compensated: Vec<String>,
    /// The six pads, in [`crate::sim::spec::PADS`] order.
    pub pads: Vec<PadDescription>,
    /// The tool centre point.
    pub tcp: LinkFrame,
    /// The arm's flange.
    pub flange: LinkFrame,
    /// The world's fixed colliders.
    pub fixed: Vec<FixedCollider>,
    /// Sliding friction of each object's collision parts (scene order).
    pub object_friction: Vec<f64>,
    /// Contact margin of each object's collision parts, metres (scene order): MuJoCo's geom
    /// `margin`, within which a contact already pushes, so an object rests that far out.
    pub object_margin: Vec<f64>,
    /// The pads' soft contact as the MJCF states it: MuJoCo's `solref` (time constant s,
    /// damping ratio) and `solimp` (d0, dmax, width m, midpoint, power). Pads have contact
    /// priority, so these set every pad–object contact.
    pub pad_solref: [f64; 2],
    /// See [`Self::pad_solref`].
    pub pad_solimp: [f64; 5],
    /// Gravity, m/s², world frame.
    pub gravity: Vector3<f64>,
    /// What is drawn and where its pose comes from.
    pub visuals: Vec<(Visual, VisualAnchor)>,
    /// Segmentation labels, sorted by id.
    pub labels: Vec<(u16, String)>,
    /// The lights.
    pub lighting: Lighting,
    /// The robot's links for logging, with their URDF link names.
    pub robot_links: Vec<(RobotLink, String)>,
}

impl SceneDescription {
    /// The description of joint `name`, if the robot has one.
    pub fn joint(&self, name: &str) -> Option<&JointDescription> {
        self.joints.iter().find(|j| j.name == name)
    }
}
