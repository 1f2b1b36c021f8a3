//! URDF export of the arm and hand (urdf-rs), read from the compiled MuJoCo model so both
//! descriptions cannot drift apart.

use mujoco_rs::prelude::*;
use nalgebra::{Quaternion, UnitQuaternion};

use super::scene::Scene;

/// Hand joint velocity limit, rad/s (the SDH servos' `ctrlrange`).
pub const HAND_VELOCITY_LIMIT: f64 = 1.5;

fn urdf_pose(pos: [f64; 3], quat: [f64; 4]) -> urdf_rs::Pose {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(quat[0], quat[1], quat[2], quat[3]));
    let (r, p, y) = q.euler_angles();
    urdf_rs::Pose { xyz: urdf_rs::Vec3(pos), rpy: urdf_rs::Vec3([r, p, y]) }
}

fn name_of(model: &MjModel, kind: MjtObjBase, id: usize) -> String {
    model.id_to_name(kind, id).unwrap_or("").to_string()
}

/// Builds the URDF robot: every body from the arm base down, one link each; hinge joints
/// become revolute joints (limits, velocity, effort), bodies without a joint fixed joints.
pub fn robot(scene: &Scene) -> urdf_rs::Robot {
    let m = &scene.model;
    let root = scene.index.arm_base_body;
    let parent = m.body_parentid();
    let nbody = m.ffi().nbody as usize;
    let mut in_robot = vec![false; nbody];
    in_robot[root] = true;
    for b in root + 1..nbody {
        in_robot[b] = in_robot[parent[b] as usize];
    }
    let geom_body = m.geom_bodyid();
    let (gtype, gsize, gpos, gquat, ggroup, grgba) =
        (m.geom_type(), m.geom_size(), m.geom_pos(), m.geom_quat(), m.geom_group(), m.geom_rgba());
    let (jbody, jaxis, jrange, jfrc, jtype) =
        (m.jnt_bodyid(), m.jnt_axis(), m.jnt_range(), m.jnt_actfrcrange(), m.jnt_type());
    let mut links = Vec::new();
    let mut joints = Vec::new();
    for b in (0..nbody).filter(|&b| in_robot[b]) {
        let link_name = name_of(m, MjtObjBase::mjOBJ_BODY, b);
        let mut visual = Vec::new();
        let mut collision = Vec::new();
        for g in (0..m.ffi().ngeom as usize).filter(|&g| geom_body[g] as usize == b) {
            let s = gsize[g];
            let geometry = match gtype[g] {
                MjtGeomBase::mjGEOM_BOX => {
                    urdf_rs::Geometry::Box { size: urdf_rs::Vec3([2.0 * s[0], 2.0 * s[1], 2.0 * s[2]]) }
                }
                MjtGeomBase::mjGEOM_SPHERE => urdf_rs::Geometry::Sphere { radius: s[0] },
                // URDF 1.0 has no capsule; its cylinder core keeps ROS tools happy.
                MjtGeomBase::mjGEOM_CYLINDER | MjtGeomBase::mjGEOM_CAPSULE => {
                    urdf_rs::Geometry::Cylinder { radius: s[0], length: 2.0 * s[1] }
                }
                _ => continue,
            };
            let origin = urdf_pose(gpos[g], gquat[g]);
            let c = grgba[g];
            if ggroup[g] == 2 {
                let material = urdf_rs::Material {
                    name: format!("{link_name}_{g}"),
                    color: Some(urdf_rs::Color {
                        rgba: urdf_rs::Vec4([c[0] as f64, c[1] as f64, c[2] as f64, c[3] as f64]),
                    }),
                    texture: None,
                };
                visual.push(urdf_rs::Visual { name: None, origin, geometry, material: Some(material) });
            } else if ggroup[g] == 3 {
                collision.push(urdf_rs::Collision { name: None, origin, geometry });
            }
        }
        let inertia = m.body_inertia()[b];
        links.push(urdf_rs::Link {
            name: link_name.clone(),
            inertial: urdf_rs::Inertial {
                origin: urdf_pose(m.body_ipos()[b], m.body_iquat()[b]),
                mass: urdf_rs::Mass { value: m.body_mass()[b] },
                inertia: urdf_rs::Inertia {
                    ixx: inertia[0],
                    iyy: inertia[1],
                    izz: inertia[2],
                    ixy: 0.0,
                    ixz: 0.0,
                    iyz: 0.0,
                },
            },
            visual,
            collision,
        });
        if b == root {
            continue;
        }
        let origin = urdf_pose(m.body_pos()[b], m.body_quat()[b]);
        let parent_link = urdf_rs::LinkName { link: name_of(m, MjtObjBase::mjOBJ_BODY, parent[b] as usize) };
        let hinge = (0..m.ffi().njnt as usize).find(|&j| jbody[j] as usize == b && jtype[j] == MjtJoint::mjJNT_HINGE);
        let joint = match hinge {
            Some(j) => {
                let jname = name_of(m, MjtObjBase::mjOBJ_JOINT, j);
                let arm_slot = scene.index.arm_qpos.iter().position(|&a| a == m.jnt_qposadr()[j] as usize);
                let velocity = arm_slot.map(|i| scene.index.arm_velocity_limit[i]).unwrap_or(HAND_VELOCITY_LIMIT);
                let mimic_of = jname.ends_with("f2_knuckle").then(|| jname.replace("f2_knuckle", "f1_knuckle"));
                let driven = mimic_of.as_deref().and_then(|n| m.name_to_id(MjtObjBase::mjOBJ_JOINT, n)).unwrap_or(j);
                let effort = if jfrc[j][1] > 0.0 { jfrc[j][1] } else { actuator_effort(m, driven) };
                let mimic = jname.ends_with("f2_knuckle").then(|| urdf_rs::Mimic {
                    joint: jname.replace("f2_knuckle", "f1_knuckle"),
                    multiplier: Some(1.0),
                    offset: None,
                });
                urdf_rs::Joint {
                    name: jname,
                    joint_type: urdf_rs::JointType::Revolute,
                    origin,
                    parent: parent_link,
                    child: urdf_rs::LinkName { link: link_name },
                    axis: urdf_rs::Axis { xyz: urdf_rs::Vec3(jaxis[j]) },
                    limit: urdf_rs::JointLimit {
                        lower: jrange[j][0],
                        upper: jrange[j][1],
                        effort,
                        velocity,
                        ..Default::default()
                    },
                    calibration: None,
                    dynamics: Some(urdf_rs::Dynamics {
                        damping: m.dof_damping()[m.jnt_dofadr()[j] as usize],
                        friction: 0.0,
                    }),
                    mimic,
                    safety_controller: None,
                }
            }
            None => urdf_rs::Joint {
                name: format!("{link_name}_fixed"),
                joint_type: urdf_rs::JointType::Fixed,
                origin,
                parent: parent_link,
                child: urdf_rs::LinkName { link: link_name },
                axis: urdf_rs::Axis::default(),
                limit: urdf_rs::JointLimit::default(),
                calibration: None,
                dynamics: None,
                mimic: None,
                safety_controller: None,
            },
        };
        joints.push(joint);
    }
    urdf_rs::Robot { name: "kuka_lwr4_sdh".into(), version: None, links, joints, materials: vec![] }
}

/// Force limit of the actuator driving joint `j` (hand joints), or 0.
fn actuator_effort(m: &MjModel, j: usize) -> f64 {
    let trn = m.actuator_trnid();
    let range = m.actuator_forcerange();
    (0..m.ffi().nu as usize).find(|&a| trn[a][0] as usize == j).map(|a| range[a][1]).unwrap_or(0.0)
}

/// The URDF could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// urdf-rs could not serialise the robot.
    #[error("cannot write the robot as URDF: {0}")]
    Serialize(#[from] urdf_rs::UrdfError),
    /// The file could not be written.
    #[error("{}: cannot write: {cause}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
}

/// Writes the URDF text.
pub fn write(scene: &Scene, path: &std::path::Path) -> Result<(), UrdfError> {
    let text = urdf_rs::write_to_string(&robot(scene))?;
    std::fs::write(path, text).map_err(|cause| UrdfError::Io { path: path.to_path_buf(), cause })
}
