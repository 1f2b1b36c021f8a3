//! [`RapierWorld`]: the testbed's scene in rapier, rapier's [`Physics`].
//!
//! The arm and hand are one multibody loaded from the URDF text with rapier3d-urdf (reduced
//! coordinates, fixed root at the robot base), with the second knuckle coupled to the first
//! by a DoF coupling (the URDF's mimic). Joint motors reproduce MuJoCo's actuators: the arm's
//! PD position servos, the fingers' integrated-velocity servos (the target integrates the
//! commanded velocity inside the joint range). Objects are dynamic bodies with one convex
//! collider per part of the same decomposition and the scene's mass and inertia.

use std::collections::HashMap;
use std::sync::Arc;

use ::nalgebra::{Point3, Vector3};
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use super::convert;
use super::hull::WideFaceHull;
use crate::geometry::{Camera, Pose};
use crate::render::Lighting;
use crate::sim::description::{LinkFrame, SceneDescription, Servo, VisualAnchor};
use crate::sim::physics::{
    Obstacle, Physics, Primitive, RobotContact, RobotLink, RobotModel, SimError, TableTop, Visual,
};
use crate::sim::spec::{ARM_HOME, ARM_JOINTS, ARM_PREFIX, HAND_JOINTS, HAND_PREFIX, SceneSpec};
use crate::sim::tactile::{PAD_COUNT, PadContact, Tactile, fill_pad};

/// Makes the planner's robot model (the nominal kinematics and dynamics a controller holds,
/// independent of the engine that simulates the world).
pub type RobotModelFactory = Arc<dyn Fn() -> Box<dyn RobotModel> + Send + Sync>;

/// Rapier's length unit, metres: it scales the solver's allowed penetration (0.005 units) and
/// contact prediction distance (0.02 units) to 0.5 mm and 2 mm, the scale of a hand, not of a
/// game world.
pub const LENGTH_UNIT_M: f32 = 0.1;

/// Smallest volume of an object's collision part, m³ (a 1 mm cube): below it the part is flat.
pub const MIN_PART_VOLUME_M3: f32 = 1e-9;

/// The rapier scene could not be built.
#[derive(Debug, thiserror::Error)]
pub enum RapierError {
    /// rapier3d-urdf rejected the URDF.
    #[error("rapier cannot load the robot's URDF: {0}")]
    Urdf(String),
    /// Something the description names is missing from the URDF.
    #[error("the robot's URDF has no {kind} named '{name}'")]
    Missing {
        /// Link or joint.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// An object part has no usable convex hull.
    #[error("object '{object}': collision part {part} has no convex hull (degenerate or flat)")]
    Hull {
        /// The object.
        object: String,
        /// The part.
        part: usize,
    },
    /// The pads' MuJoCo contact parameters have no rapier equivalent.
    #[error(
        "the pads' solref {solref:?} / solimp {solimp:?} have no rapier softness: a positive time constant and damping ratio and 0 < d0 < 1 are needed"
    )]
    Softness {
        /// MuJoCo's solref.
        solref: [f64; 2],
        /// MuJoCo's solimp.
        solimp: [f64; 5],
    },
}

/// What a collider belongs to.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Part {
    /// A robot link (index into `RapierWorld::links`), possibly a pad.
    Robot { link: usize, pad: Option<usize> },
    /// Object `i`.
    Object(usize),
    /// A fixed collider (index into the description's `fixed`).
    Fixed(usize),
}

/// A joint's place in the multibody: its link and its generalized coordinate.
#[derive(Clone, Copy, Debug)]
struct JointSlot {
    link: usize,
    dof: usize,
}

/// Pads take their friction from the trial, as MuJoCo's contact priority gives them.
struct PadFriction {
    pads: [ColliderHandle; PAD_COUNT],
    mu: f32,
}

impl PhysicsHooks for PadFriction {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let pad = self.pads.contains(&context.collider1) || self.pads.contains(&context.collider2);
        if let (true, Some(m)) = (pad, context.rigid_mut()) {
            *m.friction = self.mu;
        }
    }
}

/// What one pad presses on one object with: the sums over its contact points.
struct PadLoad {
    pad: usize,
    object: usize,
    force_n: f64,
    /// Σ force × point (world).
    point_sum: Vector3<f64>,
    /// Σ force × normal, from the pad into the object.
    normal_sum: Vector3<f64>,
}

/// One contact point between two classified colliders.
#[derive(Clone, Copy, Debug)]
struct ContactPoint {
    a: Part,
    b: Part,
    a_collider: ColliderHandle,
    b_collider: ColliderHandle,
    world: Vector,
    /// The manifold's normal (world), from `a` into `b`.
    normal: Vector,
    force_n: f64,
}

/// Everything rapier keeps between steps, as built: [`Physics::reset`] restores it whole, so a
/// trial never inherits the last one's contact caches, islands or warm-start impulses (and a
/// worker's results do not depend on which trials it ran before).
#[derive(Clone)]
struct Snapshot {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd_solver: CCDSolver,
}

impl Snapshot {
    fn take(w: &PhysicsWorld) -> Self {
        Snapshot {
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            impulse_joints: w.impulse_joints.clone(),
            multibody_joints: w.multibody_joints.clone(),
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
            ccd_solver: w.ccd_solver.clone(),
        }
    }

    fn restore(&self, w: &mut PhysicsWorld) {
        let s = self.clone();
        (w.bodies, w.colliders, w.impulse_joints, w.multibody_joints) =
            (s.bodies, s.colliders, s.impulse_joints, s.multibody_joints);
        (w.islands, w.broad_phase, w.narrow_phase, w.ccd_solver) =
            (s.islands, s.broad_phase, s.narrow_phase, s.ccd_solver);
        w.physics_pipeline = PhysicsPipeline::new();
    }
}

/// The robot as rapier built it, for checks against the MJCF.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotInventory {
    /// Each link's name and mass, kg.
    pub links: Vec<(String, f64)>,
    /// Each movable joint's name and range, radians.
    pub joints: Vec<(String, [f64; 2])>,
    /// Generalized coordinates of the multibody.
    pub dofs: usize,
}

/// The testbed's scene in rapier: rapier's [`Physics`].
pub struct RapierWorld {
    joint_slots: Vec<(String, JointSlot)>,
    built: Snapshot,
    desc: Arc<SceneDescription>,
    robot_model: RobotModelFactory,
    world: PhysicsWorld,
    hooks: PadFriction,
    multibody: MultibodyJointHandle,
    links: Vec<(String, RigidBodyHandle)>,
    arm: [JointSlot; 7],
    hand: [JointSlot; 8],
    arm_servo: [Servo; 7],
    hand_servo: [Servo; 7],
    hand_range: [[f64; 2]; 7],
    parts: HashMap<ColliderHandle, Part>,
    objects: Vec<RigidBodyHandle>,
    nominal_mass: Vec<MassProperties>,
    /// Each object's mass as last set (rapier folds new mass properties in at the next step).
    object_mass: Vec<f64>,
    object_force: Vec<Vector3<f64>>,
    arm_target: [f64; 7],
    hand_target: [f64; 7],
    hand_velocity: [f64; 7],
    table: usize,
    time: f64,
    /// The pads' torsion joints: (pad, object, joint).
    torsion: Vec<(usize, usize, ImpulseJointHandle)>,
}

fn shape_of(p: &Primitive) -> SharedShape {
    match *p {
        Primitive::Box(h) => SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
        // MuJoCo's cylinders and capsules run along z, parry's along y.
        Primitive::Cylinder(r, h) => SharedShape::cylinder(h as f32, r as f32),
        Primitive::Capsule(r, h) => SharedShape::capsule_z(h as f32, r as f32),
        Primitive::Sphere(r) => SharedShape::ball(r as f32),
    }
}

/// The cylinder's turn from parry's y axis to MuJoCo's z axis.
fn shape_frame(p: &Primitive) -> Pose {
    match p {
        Primitive::Cylinder(..) => Pose::from_parts(
            ::nalgebra::Translation3::identity(),
            ::nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        ),
        _ => Pose::identity(),
    }
}

impl RapierWorld {
    /// Builds the world from a description; `robot_model` makes the planner's robot model.
    ///
    /// # Errors
    /// The URDF does not load, names in the description are not in it, or an object part has
    /// no convex hull.
    pub fn new(desc: Arc<SceneDescription>, robot_model: RobotModelFactory) -> Result<Self, RapierError> {
        let mut world = PhysicsWorld::new();
        world.gravity = convert::vector(&desc.gravity);
        world.integration_parameters.dt = desc.spec.timestep as f32;
        world.integration_parameters.length_unit = LENGTH_UNIT_M;
        world.integration_parameters.num_solver_iterations = desc.spec.rapier_substeps.max(1) as usize;
        // Every contact between moving bodies that matters here is a pad's (objects meet the
        // table through the static softness, which stays rapier's).
        let (hz, zeta) = convert::contact_softness(desc.pad_solref, desc.pad_solimp)
            .ok_or(RapierError::Softness { solref: desc.pad_solref, solimp: desc.pad_solimp })?;
        world.integration_parameters.contact_softness = SpringCoefficients::new(hz as f32, zeta as f32);
        // Read impulses from the plain manifolds: every collider here is one convex shape.
        world.integration_parameters.contact_clustering = false;

        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            squeeze_empty_fixed_links: false,
            shift: convert::pose(&desc.robot_base),
            // A sleeping multibody ignores its motors' new targets.
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..Default::default()
        };
        let (robot, urdf) = UrdfRobot::from_str(&desc.urdf, options, std::path::Path::new("."))
            .map_err(|e| RapierError::Urdf(format!("{e:#}")))?;
        let link_names: Vec<String> = robot.links.iter().map(|l| urdf.links[l.urdf_link_index].name.clone()).collect();
        let joint_names: Vec<String> =
            robot.joints.iter().map(|j| urdf.joints[j.urdf_joint_index].name.clone()).collect();
        let handles = robot.insert_using_multibody_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let links: Vec<(String, RigidBodyHandle)> =
            link_names.iter().cloned().zip(handles.links.iter().map(|l| l.body)).collect();
        let link_index = |name: &str| {
            links.iter().position(|(n, _)| n == name).ok_or(RapierError::Missing { kind: "link", name: name.into() })
        };
        let multibody = handles
            .joints
            .iter()
            .find_map(|j| j.joint)
            .ok_or(RapierError::Missing { kind: "joint", name: "any movable joint".into() })?;

        // Classify colliders: robot links, pads among them.
        let mut parts = HashMap::new();
        let mut pads = [ColliderHandle::invalid(); PAD_COUNT];
        for (li, link) in handles.links.iter().enumerate() {
            for c in &link.colliders {
                let pad = desc.pads.iter().position(|p| {
                    let local = world.colliders[c.handle]
                        .position_wrt_parent()
                        .copied()
                        .unwrap_or(rapier3d::math::Pose::IDENTITY);
                    p.frame.link == links[li].0
                        && (convert::from_pose(&local).translation.vector - p.frame.link_from_frame.translation.vector)
                            .norm()
                            < 1e-5
                        && world.colliders[c.handle]
                            .shape()
                            .as_cuboid()
                            .is_some_and(|b| (convert::vector3(b.half_extents) - p.half_size).norm() < 1e-5)
                });
                if let Some(k) = pad {
                    pads[k] = c.handle;
                    world.colliders[c.handle].set_active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
                }
                parts.insert(c.handle, Part::Robot { link: li, pad });
            }
        }
        if let Some(k) = pads.iter().position(|h| *h == ColliderHandle::invalid()) {
            return Err(RapierError::Missing { kind: "pad collider", name: desc.pads[k].frame.link.clone() });
        }
        for name in &desc.gravity_compensated {
            let (_, body) = links[link_index(name)?];
            world.bodies[body].set_gravity_scale(0.0, false);
        }

        // The root's six free DoFs go once the multibody sees its root is fixed; the slots
        // below are offsets in the reduced coordinates that remain.
        if let Some((mb, _)) = world.multibody_joints.get_mut(multibody) {
            mb.forward_kinematics(&world.bodies, true);
        }
        // Joint slots, passive dynamics.
        let slot = |world: &PhysicsWorld, name: &str| -> Result<JointSlot, RapierError> {
            let k = joint_names
                .iter()
                .position(|n| n == name)
                .ok_or(RapierError::Missing { kind: "joint", name: name.into() })?;
            let h =
                handles.joints[k].joint.ok_or(RapierError::Missing { kind: "multibody joint", name: name.into() })?;
            let (mb, link) = world
                .multibody_joints
                .get(h)
                .ok_or(RapierError::Missing { kind: "multibody joint", name: name.into() })?;
            Ok(JointSlot { link, dof: mb.link(link).map_or(0, |l| l.assembly_id()) })
        };
        let arm: [JointSlot; 7] = {
            let v =
                ARM_JOINTS.iter().map(|n| slot(&world, &format!("{ARM_PREFIX}{n}"))).collect::<Result<Vec<_>, _>>()?;
            v.try_into().expect("seven arm joints")
        };
        let hand: [JointSlot; 8] = {
            let v = HAND_JOINTS
                .iter()
                .map(|n| slot(&world, &format!("{HAND_PREFIX}{n}")))
                .collect::<Result<Vec<_>, _>>()?;
            v.try_into().expect("eight hand joints")
        };
        // `slot` fails for fixed joints (no multibody joint), so this keeps the movable ones.
        let joint_slots = joint_names
            .iter()
            .filter_map(|n| slot(&world, n).ok().map(|s| (n.clone(), s)))
            .filter(|(_, s)| {
                world
                    .multibody_joints
                    .get(multibody)
                    .is_some_and(|(mb, _)| mb.link(s.link).is_some_and(|l| l.joint().ndofs() == 1))
            })
            .collect();
        let joint =
            |name: String| desc.joint(&name).cloned().ok_or(RapierError::Missing { kind: "joint description", name });
        let mut arm_servo = [Servo::IntegratedVelocity { kp: 0.0, force_limit: 0.0 }; 7];
        let mut hand_servo = arm_servo;
        let mut hand_range = [[0.0; 2]; 7];
        {
            let (mb, _) = world.multibody_joints.get_mut(multibody).expect("the robot's multibody");
            for (i, n) in ARM_JOINTS.iter().enumerate() {
                let j = joint(format!("{ARM_PREFIX}{n}"))?;
                arm_servo[i] = j.servo.ok_or(RapierError::Missing { kind: "servo of joint", name: j.name.clone() })?;
                mb.armature_mut()[arm[i].dof] = j.armature as f32;
                mb.damping_mut()[arm[i].dof] = j.damping as f32;
                mb.frictions_mut()[arm[i].dof] = j.frictionloss as f32;
            }
            for (i, n) in HAND_JOINTS.iter().enumerate() {
                let j = joint(format!("{HAND_PREFIX}{n}"))?;
                mb.armature_mut()[hand[i].dof] = j.armature as f32;
                mb.damping_mut()[hand[i].dof] = j.damping as f32;
                mb.frictions_mut()[hand[i].dof] = j.frictionloss as f32;
                if i < 7 {
                    hand_servo[i] =
                        j.servo.ok_or(RapierError::Missing { kind: "servo of joint", name: j.name.clone() })?;
                    hand_range[i] = j.range;
                }
            }
            // The second knuckle mirrors the first (URDF mimic, multiplier 1).
            mb.add_dof_coupling(MultibodyDofCoupling {
                link1: hand[0].link,
                dof1: 0,
                axis1: 3,
                link2: hand[7].link,
                dof2: 0,
                axis2: 3,
                coeff: 1.0,
                offset: 0.0,
            });
        }

        // Fixed colliders: only the table top meets the robot (the arm's base stands on the
        // pedestal; MuJoCo's scene has no arm–pedestal or arm–floor contact that matters).
        let robot_group = Group::GROUP_1;
        let object_group = Group::GROUP_2;
        let (table_group, other_fixed) = (Group::GROUP_3, Group::GROUP_4);
        let mut table = None;
        let object_margin = desc.object_margin.iter().copied().fold(0.0, f64::max) as f32;
        for (k, f) in desc.fixed.iter().enumerate() {
            let is_table = f.name == "table_top";
            let builder = match &f.shape {
                Some(p) => ColliderBuilder::new(shape_of(p)).position(convert::pose(&(f.pose * shape_frame(p)))),
                None => ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
                    .position(convert::pose(&f.pose)),
            };
            // The objects' margin is the fixed world's contact skin against objects: they rest
            // as far out as in MuJoCo. The robot meets the table without it, as in MuJoCo (its
            // geoms and the table's have no margin), so the table is two colliders. The skin is
            // not on the objects, where it would also act at the pads and lets a pinched box
            // slip (README, issue 17).
            let sides = if is_table {
                vec![(table_group, object_group, object_margin), (table_group, robot_group, 0.0)]
            } else {
                vec![(other_fixed, object_group, object_margin)]
            };
            for (member, filter, skin) in sides {
                let h = world.colliders.insert(
                    builder
                        .clone()
                        .contact_skin(skin)
                        .friction(f.friction as f32)
                        .friction_combine_rule(CoefficientCombineRule::Max)
                        .collision_groups(InteractionGroups::new(member, filter, InteractionTestMode::And))
                        .build(),
                );
                parts.insert(h, Part::Fixed(k));
            }
            if is_table {
                table = Some(k);
            }
        }
        let table = table.ok_or(RapierError::Missing { kind: "fixed collider", name: "table_top".into() })?;
        let robot_groups = InteractionGroups::new(robot_group, table_group | object_group, InteractionTestMode::And);
        for &(_, body) in &links {
            let colliders: Vec<ColliderHandle> = world.bodies[body].colliders().to_vec();
            for c in colliders {
                world.colliders[c].set_collision_groups(robot_groups);
            }
        }

        // Objects.
        let mut objects = Vec::new();
        let mut nominal_mass = Vec::new();
        let object_groups = InteractionGroups::new(
            object_group,
            robot_group | table_group | other_fixed | object_group,
            InteractionTestMode::And,
        );
        for (i, (obj, pose)) in desc.spec.objects.iter().enumerate() {
            let i_com = &obj.inertia;
            let m3 = Matrix::from_cols_array(&[
                i_com[(0, 0)] as f32,
                i_com[(1, 0)] as f32,
                i_com[(2, 0)] as f32,
                i_com[(0, 1)] as f32,
                i_com[(1, 1)] as f32,
                i_com[(2, 1)] as f32,
                i_com[(0, 2)] as f32,
                i_com[(1, 2)] as f32,
                i_com[(2, 2)] as f32,
            ]);
            let mprops = MassProperties::with_inertia_matrix(convert::point(&obj.center_of_mass), obj.mass as f32, m3);
            let body = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(convert::pose(pose))
                    .additional_mass_properties(mprops)
                    .can_sleep(false)
                    .build(),
            );
            let friction = desc.object_friction.get(i).copied().unwrap_or(0.5) as f32;
            for (k, part) in obj.collision.iter().enumerate() {
                let pts: Vec<Vector> = part.vertices.iter().map(convert::point).collect();
                let c = ConvexPolyhedron::from_convex_hull(&pts)
                    // A flat part gives a hull of no volume, which no contact can push out of.
                    .filter(|h| h.mass_properties(1.0).mass() > MIN_PART_VOLUME_M3)
                    .map(|h| ColliderBuilder::new(SharedShape::new(WideFaceHull(h))))
                    .ok_or(RapierError::Hull { object: obj.name.clone(), part: k })?
                    .density(0.0)
                    .friction(friction)
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .collision_groups(object_groups)
                    .build();
                let h = world.colliders.insert_with_parent(c, body, &mut world.bodies);
                parts.insert(h, Part::Object(i));
            }
            objects.push(body);
            nominal_mass.push(mprops);
        }

        let n = objects.len();
        let hand_friction = PadFriction { pads, mu: desc.spec.pad_friction as f32 };
        let mut w = RapierWorld {
            joint_slots,
            built: Snapshot::take(&world),
            robot_model,
            world,
            hooks: hand_friction,
            torsion: Vec::new(),
            multibody,
            links,
            arm,
            hand,
            arm_servo,
            hand_servo,
            hand_range,
            parts,
            objects,
            object_mass: nominal_mass.iter().map(|m| m.mass() as f64).collect(),
            nominal_mass,
            object_force: vec![Vector3::zeros(); n],
            arm_target: ARM_HOME,
            hand_target: [0.0; 7],
            hand_velocity: [0.0; 7],
            table,
            time: 0.0,
            desc,
        };
        w.reset();
        Ok(w)
    }

    /// The robot as rapier holds it.
    pub fn robot_inventory(&self) -> RobotInventory {
        let mb = self.multibody();
        RobotInventory {
            links: self.links.iter().map(|(n, b)| (n.clone(), self.world.bodies[*b].mass() as f64)).collect(),
            joints: self
                .joint_slots
                .iter()
                .map(|(n, s)| {
                    let l = mb.link(s.link).and_then(|l| l.joint().data.limits(JointAxis::AngX).copied());
                    (n.clone(), l.map_or([f64::NEG_INFINITY, f64::INFINITY], |l| [l.min as f64, l.max as f64]))
                })
                .collect(),
            dofs: mb.ndofs(),
        }
    }

    fn multibody(&self) -> &Multibody {
        self.world.multibody_joints.get(self.multibody).expect("the robot's multibody").0
    }

    fn joint_q(&self, s: JointSlot) -> f64 {
        self.multibody().link(s.link).map_or(0.0, |l| l.joint().coords()[3] as f64)
    }

    fn joint_qd(&self, s: JointSlot) -> f64 {
        self.multibody().generalized_velocity()[s.dof] as f64
    }

    /// Teleports joints to `targets` (slot, angle), zero velocity, and updates the links.
    fn set_joints(&mut self, targets: &[(JointSlot, f64)]) {
        let current: Vec<f64> = targets.iter().map(|(s, _)| self.joint_q(*s)).collect();
        let (mb, _) = self.world.multibody_joints.get_mut(self.multibody).expect("the robot's multibody");
        let mut disp = vec![0.0f32; mb.ndofs()];
        for ((s, q), q0) in targets.iter().zip(current) {
            disp[s.dof] = (q - q0) as f32;
        }
        mb.apply_displacements(&disp);
        for (s, _) in targets {
            mb.generalized_velocity_mut()[s.dof] = 0.0;
        }
        mb.forward_kinematics(&self.world.bodies, false);
        mb.update_rigid_bodies(&mut self.world.bodies, false);
    }

    /// Sets every joint motor for the next step. Rapier's motor is an implicit spring: in each
    /// of the step's n substeps its force is kp·(target − q at the end of that substep) − kv·v,
    /// so over the step the spring sees q on average (n + 1)/(2n)·v·dt ahead of the step's
    /// start. MuJoCo (`implicitfast`) takes the spring at the start of the step and only the
    /// damping implicitly, so each target is moved on by that much: the spring force then
    /// equals MuJoCo's, up to kp·dt²·q̈. (A whole v·dt, the end of the step, over-leads: the arm
    /// then tracks 2.3× worse than MuJoCo, against 1.0×.)
    fn apply_motors(&mut self) {
        let (arm, hand, arm_servo, hand_servo) = (self.arm, self.hand, self.arm_servo, self.hand_servo);
        let params = &self.world.integration_parameters;
        let n = params.num_solver_iterations.max(1) as f64;
        let lead = params.dt as f64 * (n + 1.0) / (2.0 * n);
        let qd = self.multibody().generalized_velocity();
        let arm_target: [f64; 7] = std::array::from_fn(|i| self.arm_target[i] + lead * qd[arm[i].dof] as f64);
        let hand_target: [f64; 7] = std::array::from_fn(|i| self.hand_target[i] + lead * qd[hand[i].dof] as f64);
        let (mb, _) = self.world.multibody_joints.get_mut(self.multibody).expect("the robot's multibody");
        let motor = |mb: &mut Multibody, s: JointSlot, servo: Servo, target: f64| {
            let (kp, kv, limit) = match servo {
                Servo::Position { kp, kv, force_limit } => (kp, kv, force_limit),
                Servo::IntegratedVelocity { kp, force_limit } => (kp, 0.0, force_limit),
            };
            if let Some(link) = mb.link_mut(s.link) {
                link.joint
                    .data
                    .set_motor_model(JointAxis::AngX, MotorModel::ForceBased)
                    .set_motor_position(JointAxis::AngX, target as f32, kp as f32, kv as f32)
                    .set_motor_max_force(JointAxis::AngX, limit as f32);
            }
        };
        for i in 0..7 {
            motor(mb, arm[i], arm_servo[i], arm_target[i]);
            motor(mb, hand[i], hand_servo[i], hand_target[i]);
        }
    }

    /// MuJoCo's `condim="4"` at the pads, which rapier's contacts lack (a multibody's contacts
    /// take no twist constraint): each pad pressing on an object resists twisting about the
    /// contact normal up to [`crate::sim::spec::pad_torsional_friction`] times its normal force
    /// (the last step's), through a joint whose only constraint is a velocity motor about the
    /// normal. Joints come and go with the contacts.
    fn update_torsion(&mut self) {
        let mu_t = crate::sim::spec::pad_torsional_friction(self.hooks.mu as f64);
        let acc = self.pad_loads();
        let keep: Vec<(usize, usize)> = acc.iter().map(|e| (e.pad, e.object)).collect();
        for (pad, object, h) in std::mem::take(&mut self.torsion) {
            if keep.contains(&(pad, object)) {
                self.torsion.push((pad, object, h));
            } else {
                self.world.impulse_joints.remove(h, true);
            }
        }
        for PadLoad { pad, object, force_n: f, point_sum, normal_sum } in acc {
            let (Some(n), point) = (normal_sum.try_normalize(1e-9), point_sum / f) else { continue };
            let frame = rapier3d::math::Pose::from_parts(
                convert::vector(&point),
                rapier3d::math::Rotation::from_rotation_arc(Vector::X, convert::vector(&n)),
            );
            let pad_body = self.world.colliders[self.hooks.pads[pad]].parent().expect("a pad on a link");
            let object_body = self.objects[object];
            let f1 = self.world.bodies[pad_body].position().inverse() * frame;
            let f2 = self.world.bodies[object_body].position().inverse() * frame;
            let limit = (mu_t * f) as f32;
            match self.torsion.iter().find(|t| t.0 == pad && t.1 == object) {
                Some(&(_, _, h)) => {
                    if let Some(j) = self.world.impulse_joints.get_mut(h, true) {
                        j.data.set_local_frame1(f1).set_local_frame2(f2).set_motor_max_force(JointAxis::AngX, limit);
                    }
                }
                None => {
                    let joint = GenericJointBuilder::new(JointAxesMask::empty())
                        .local_frame1(f1)
                        .local_frame2(f2)
                        .motor_velocity(JointAxis::AngX, 0.0, 1.0e6)
                        .motor_max_force(JointAxis::AngX, limit)
                        .build();
                    let h = self.world.impulse_joints.insert(pad_body, object_body, joint, true);
                    self.torsion.push((pad, object, h));
                }
            }
        }
    }

    /// Every contact point between classified colliders with a positive normal force.
    fn contacts(&self) -> Vec<ContactPoint> {
        let dt = self.world.integration_parameters.dt as f64;
        let mut out = Vec::new();
        for pair in self.world.narrow_phase.contact_pairs() {
            let (Some(&a), Some(&b)) = (self.parts.get(&pair.collider1), self.parts.get(&pair.collider2)) else {
                continue;
            };
            let c1 = &self.world.colliders[pair.collider1];
            for m in pair.manifolds() {
                for p in &m.points {
                    let force_n = p.data.impulse as f64 / dt;
                    if force_n > 0.0 {
                        let local = m.subshape_pos1().map_or(p.local_p1, |s| s.transform_point(p.local_p1));
                        out.push(ContactPoint {
                            a,
                            b,
                            a_collider: pair.collider1,
                            b_collider: pair.collider2,
                            world: c1.position().transform_point(local),
                            normal: m.data.normal,
                            force_n,
                        });
                    }
                }
            }
        }
        out
    }

    /// Each pad's contact points with what they touch: (pad, pad collider, other part, point, force).
    fn pad_contacts(&self) -> Vec<(usize, ColliderHandle, Part, Vector, f64)> {
        self.contacts()
            .into_iter()
            .filter_map(|c| match (c.a, c.b) {
                (Part::Robot { pad: Some(k), .. }, other) => Some((k, c.a_collider, other, c.world, c.force_n)),
                (other, Part::Robot { pad: Some(k), .. }) => Some((k, c.b_collider, other, c.world, c.force_n)),
                _ => None,
            })
            .collect()
    }

    /// What each pad presses on each object with, in the order the pairs first appear.
    fn pad_loads(&self) -> Vec<PadLoad> {
        let mut acc: Vec<PadLoad> = Vec::new();
        for c in self.contacts() {
            let (pad, object, sign) = match (c.a, c.b) {
                (Part::Robot { pad: Some(k), .. }, Part::Object(i)) => (k, i, 1.0),
                (Part::Object(i), Part::Robot { pad: Some(k), .. }) => (k, i, -1.0),
                _ => continue,
            };
            let (f, w, n) = (c.force_n, convert::vector3(c.world), convert::vector3(c.normal) * sign);
            match acc.iter_mut().find(|e| (e.pad, e.object) == (pad, object)) {
                Some(e) => {
                    e.force_n += f;
                    e.point_sum += w * f;
                    e.normal_sum += n * f;
                }
                None => acc.push(PadLoad { pad, object, force_n: f, point_sum: w * f, normal_sum: n * f }),
            }
        }
        acc
    }

    /// Per pad, the force-weighted sum of its contact points with object `object` (world) and
    /// their total normal force.
    fn pad_object_sums(&self, object: usize) -> [(Vector3<f64>, f64); PAD_COUNT] {
        let mut sum = [(Vector3::zeros(), 0.0); PAD_COUNT];
        for load in self.pad_loads().into_iter().filter(|l| l.object == object) {
            sum[load.pad] = (load.point_sum, load.force_n);
        }
        sum
    }

    fn frame_pose(&self, frame: &LinkFrame) -> Pose {
        let body = self.links.iter().find(|(n, _)| *n == frame.link).map(|(_, b)| *b);
        body.map_or(Pose::identity(), |b| convert::from_pose(self.world.bodies[b].position()) * frame.link_from_frame)
    }

    fn link_pose(&self, link: usize) -> Pose {
        convert::from_pose(self.world.bodies[self.links[link].1].position())
    }
}

impl Physics for RapierWorld {
    fn engine(&self) -> &'static str {
        "rapier"
    }

    fn spec(&self) -> &SceneSpec {
        &self.desc.spec
    }

    fn robot_model(&self) -> Box<dyn RobotModel> {
        (self.robot_model)()
    }

    fn reset(&mut self) {
        self.built.restore(&mut self.world);
        self.torsion.clear();
        self.time = 0.0;
        for f in &mut self.object_force {
            *f = Vector3::zeros();
        }
        let objects: Vec<Pose> = self.desc.spec.objects.iter().map(|(_, p)| *p).collect();
        for (i, p) in objects.iter().enumerate() {
            self.set_object_pose(i, p);
        }
        self.set_arm_q(&ARM_HOME);
        self.set_arm_target(&ARM_HOME);
        self.set_hand_q(&[0.0; 7]);
        self.hooks.mu = self.desc.spec.pad_friction as f32;
        self.object_mass = self.nominal_mass.iter().map(|m| m.mass() as f64).collect();
    }

    /// Poses are current after every teleport already. Contacts follow at the next step:
    /// rapier's collision pipeline run outside a step consumes the bodies' change flags that
    /// the island manager needs, and the robot then never wakes.
    fn forward(&mut self) {}

    fn step(&mut self, n: usize) -> Result<(), SimError> {
        let dt = self.world.integration_parameters.dt as f64;
        for _ in 0..n {
            for i in 0..7 {
                let [lo, hi] = self.hand_range[i];
                self.hand_target[i] = (self.hand_target[i] + self.hand_velocity[i] * dt).clamp(lo, hi);
            }
            self.apply_motors();
            for (i, &b) in self.objects.iter().enumerate() {
                let rb = &mut self.world.bodies[b];
                rb.reset_forces(false);
                if self.object_force[i] != Vector3::zeros() {
                    rb.add_force(convert::vector(&self.object_force[i]), true);
                }
            }
            self.update_torsion();
            self.world.step_with_events(&self.hooks, &());
            self.time += dt;
            let finite = self.links.iter().map(|(_, b)| *b).chain(self.objects.iter().copied()).all(|b| {
                let rb = &self.world.bodies[b];
                rb.translation().is_finite() && rb.linvel().is_finite() && rb.angvel().is_finite()
            });
            // Rapier quarantines a body whose state went non-finite and steps on without it.
            if !finite || !self.world.quarantine().is_empty() {
                return Err(SimError::NonFinite { time: self.time });
            }
        }
        Ok(())
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn timestep(&self) -> f64 {
        self.world.integration_parameters.dt as f64
    }

    fn arm_q(&self) -> [f64; 7] {
        self.arm.map(|s| self.joint_q(s))
    }

    fn arm_qd(&self) -> [f64; 7] {
        self.arm.map(|s| self.joint_qd(s))
    }

    fn set_arm_q(&mut self, q: &[f64; 7]) {
        let targets: Vec<(JointSlot, f64)> = self.arm.iter().copied().zip(q.iter().copied()).collect();
        self.set_joints(&targets);
    }

    fn set_arm_target(&mut self, q: &[f64; 7]) {
        self.arm_target = *q;
    }

    fn hand_q(&self) -> [f64; 8] {
        self.hand.map(|s| self.joint_q(s))
    }

    fn set_hand_velocity(&mut self, v: &[f64; 7]) {
        self.hand_velocity = *v;
    }

    fn set_hand_q(&mut self, q: &[f64; 7]) {
        let mut targets: Vec<(JointSlot, f64)> = self.hand[..7].iter().copied().zip(q.iter().copied()).collect();
        targets.push((self.hand[7], q[0]));
        self.set_joints(&targets);
        self.hand_target = *q;
        self.hand_velocity = [0.0; 7];
    }

    fn hand_upper_limits(&self) -> [f64; 7] {
        self.hand_range.map(|r| r[1])
    }

    fn tcp_pose(&self) -> Pose {
        self.frame_pose(&self.desc.tcp)
    }

    fn flange_pose(&self) -> Pose {
        self.frame_pose(&self.desc.flange)
    }

    fn object_pose(&self, i: usize) -> Pose {
        convert::from_pose(self.world.bodies[self.objects[i]].position())
    }

    fn object_speed(&self, i: usize) -> (f64, f64) {
        let rb = &self.world.bodies[self.objects[i]];
        (rb.linvel().length() as f64, rb.angvel().length() as f64)
    }

    fn set_object_pose(&mut self, i: usize, pose: &Pose) {
        let rb = &mut self.world.bodies[self.objects[i]];
        rb.set_position(convert::pose(pose), true);
        rb.set_linvel(Vector::ZERO, true);
        rb.set_angvel(Vector::ZERO, true);
    }

    fn set_object_physics(&mut self, i: usize, friction: f64, mass_scale: f64) {
        self.hooks.mu = friction as f32;
        let m = self.nominal_mass[i];
        let s = mass_scale as f32;
        let scaled = MassProperties::with_inertia_matrix(m.local_com, m.mass() * s, m.reconstruct_inertia_matrix() * s);
        self.world.bodies[self.objects[i]].set_additional_mass_properties(scaled, true);
        self.object_mass[i] = scaled.mass() as f64;
    }

    fn object_mass(&self, i: usize) -> f64 {
        self.object_mass[i]
    }

    fn set_object_force(&mut self, i: usize, force: &Vector3<f64>) {
        self.object_force[i] = *force;
    }

    fn table_top_z(&self) -> f64 {
        let t = &self.desc.fixed[self.table];
        match t.shape {
            Some(Primitive::Box(h)) => t.pose.translation.vector.z + h.z,
            _ => t.pose.translation.vector.z,
        }
    }

    fn table_top(&self) -> TableTop {
        let t = &self.desc.fixed[self.table];
        let c = t.pose.translation.vector;
        match t.shape {
            Some(Primitive::Box(h)) => TableTop { centre: Point3::new(c.x, c.y, c.z + h.z), half_extent: [h.x, h.y] },
            _ => TableTop::unbounded(c.z),
        }
    }

    fn tactile(&self) -> Tactile {
        let mut t = Tactile::default();
        let mut per_pad: [Vec<PadContact>; PAD_COUNT] = Default::default();
        for (k, pad, other, world, force_n) in self.pad_contacts() {
            let inv = self.world.colliders[pad].position().inverse();
            let local = convert::vector3(inv.transform_point(world));
            let other = match other {
                Part::Object(i) => i as i64,
                Part::Fixed(f) => -1 - f as i64,
                Part::Robot { link, .. } => -1000 - link as i64,
            };
            per_pad[k].push(PadContact { local, force_n, other });
        }
        for (k, contacts) in per_pad.iter().enumerate() {
            if !contacts.is_empty() {
                let h = self.desc.pads[k].half_size;
                fill_pad(&mut t, k, &[h.x, h.y, h.z], contacts);
            }
        }
        t
    }

    fn pad_touch(&self) -> [f64; PAD_COUNT] {
        let mut out = [0.0; PAD_COUNT];
        for (k, _, _, _, f) in self.pad_contacts() {
            out[k] += f;
        }
        out
    }

    fn robot_collision(&self, object: usize, min_force_n: f64) -> Option<RobotContact> {
        let mut worst: Option<RobotContact> = None;
        for c in self.contacts() {
            let (link, other) = match (c.a, c.b) {
                (Part::Robot { link, .. }, o) | (o, Part::Robot { link, .. }) => (link, o),
                _ => continue,
            };
            let obstacle = match other {
                Part::Fixed(f) if f == self.table => Obstacle::Table,
                Part::Object(i) if i == object => Obstacle::Object,
                _ => continue,
            };
            if c.force_n > min_force_n && worst.as_ref().is_none_or(|w| c.force_n > w.force_n) {
                worst = Some(RobotContact { robot_body: self.links[link].0.clone(), obstacle, force_n: c.force_n });
            }
        }
        worst
    }

    fn pad_object_forces(&self, object: usize) -> [f64; PAD_COUNT] {
        self.pad_object_sums(object).map(|(_, f)| f)
    }

    fn robot_object_force(&self, object: usize) -> f64 {
        self.contacts()
            .iter()
            .filter(|c| {
                matches!((c.a, c.b), (Part::Robot { .. }, Part::Object(i)) | (Part::Object(i), Part::Robot { .. }) if i == object)
            })
            .map(|c| c.force_n)
            .sum()
    }

    fn pad_object_contacts(&self, object: usize) -> [Option<Point3<f64>>; PAD_COUNT] {
        self.pad_object_sums(object).map(|(p, f)| (f > 0.0).then(|| Point3::from(p / f)))
    }

    fn camera(&self, i: usize) -> Camera {
        self.desc.spec.cameras[i].camera()
    }

    fn visuals(&self) -> Vec<Visual> {
        self.desc.visuals.iter().map(|(v, _)| v.clone()).collect()
    }

    fn labels(&self) -> Vec<(u16, String)> {
        self.desc.labels.clone()
    }

    fn visual_poses(&self) -> Vec<Pose> {
        self.desc
            .visuals
            .iter()
            .map(|(_, anchor)| match anchor {
                VisualAnchor::World(p) => *p,
                VisualAnchor::Link(f) => self.frame_pose(f),
                VisualAnchor::Object(i) => self.object_pose(*i),
            })
            .collect()
    }

    fn lighting(&self) -> Lighting {
        self.desc.lighting.clone()
    }

    fn robot_links(&self) -> Vec<RobotLink> {
        self.desc.robot_links.iter().map(|(l, _)| l.clone()).collect()
    }

    fn robot_link_poses(&self) -> Vec<Pose> {
        self.desc
            .robot_links
            .iter()
            .map(|(_, name)| {
                self.links.iter().position(|(n, _)| n == name).map_or(Pose::identity(), |l| self.link_pose(l))
            })
            .collect()
    }
}
