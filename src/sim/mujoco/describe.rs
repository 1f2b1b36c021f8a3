//! The compiled MJCF as a [`SceneDescription`] for another engine: URDF text from
//! [`super::urdf`], then servos, armature, gravity compensation, pads, sites, fixed colliders
//! and visuals read from the same model.

use mujoco_rs::prelude::*;
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};

use super::scene::Scene;
use super::visuals::{self, Anchor};
use super::{Sim, urdf};
use crate::geometry::Pose;
use crate::geometry::pose::pose_from_mujoco;
use crate::sim::description::{
    FixedCollider, JointDescription, LinkFrame, PadDescription, SceneDescription, Servo, VisualAnchor,
};
use crate::sim::physics::Primitive;

fn local_pose(pos: [f64; 3], quat: [f64; 4]) -> Pose {
    Pose::from_parts(
        Translation3::new(pos[0], pos[1], pos[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(quat[0], quat[1], quat[2], quat[3])),
    )
}

fn body_name(m: &MjModel, b: usize) -> String {
    m.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap_or("").to_string()
}

/// Describes `scene` for another engine.
///
/// # Errors
/// The URDF text cannot be written.
pub fn describe(scene: &Scene) -> Result<SceneDescription, urdf::UrdfError> {
    let m = &scene.model;
    let sim = Sim::new(std::sync::Arc::new(scene.clone()));
    let data = sim.data();
    let idx = &scene.index;
    let in_robot = |b: usize| idx.robot_bodies.contains(&b);
    let text = urdf_rs::write_to_string(&urdf::robot(scene))?;

    let (jbody, jtype, jdof, jrange, jfrc) =
        (m.jnt_bodyid(), m.jnt_type(), m.jnt_dofadr(), m.jnt_range(), m.jnt_actfrcrange());
    let (trn, dyntype, gain, bias, frange) =
        (m.actuator_trnid(), m.actuator_dyntype(), m.actuator_gainprm(), m.actuator_biasprm(), m.actuator_forcerange());
    let mut joints = Vec::new();
    for j in 0..m.ffi().njnt as usize {
        if jtype[j] != MjtJoint::mjJNT_HINGE || !in_robot(jbody[j] as usize) {
            continue;
        }
        let d = jdof[j] as usize;
        let servo = (0..m.ffi().nu as usize).find(|&a| trn[a][0] as usize == j).map(|a| {
            let force_limit = if frange[a][1] > 0.0 { frange[a][1] } else { jfrc[j][1] };
            if dyntype[a] == MjtDyn::mjDYN_INTEGRATOR {
                Servo::IntegratedVelocity { kp: gain[a][0], force_limit }
            } else {
                Servo::Position { kp: gain[a][0], kv: -bias[a][2], force_limit }
            }
        });
        joints.push(JointDescription {
            name: m.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap_or("").to_string(),
            armature: m.dof_armature()[d],
            damping: m.dof_damping()[d],
            frictionloss: m.dof_frictionloss()[d],
            range: jrange[j],
            servo,
        });
    }

    let (gbody, gpos, gquat, gsize, gtype) =
        (m.geom_bodyid(), m.geom_pos(), m.geom_quat(), m.geom_size(), m.geom_type());
    let pads = idx
        .pad_geom
        .iter()
        .map(|&g| PadDescription {
            frame: LinkFrame { link: body_name(m, gbody[g] as usize), link_from_frame: local_pose(gpos[g], gquat[g]) },
            half_size: Vector3::from(gsize[g]),
        })
        .collect();
    let site = |s: usize| LinkFrame {
        link: body_name(m, m.site_bodyid()[s] as usize),
        link_from_frame: local_pose(m.site_pos()[s], m.site_quat()[s]),
    };

    let (contype, conaff, friction) = (m.geom_contype(), m.geom_conaffinity(), m.geom_friction());
    let mut fixed = Vec::new();
    for g in 0..m.ffi().ngeom as usize {
        let b = gbody[g] as usize;
        if contype[g] == 0 && conaff[g] == 0 || in_robot(b) || idx.object_body.contains(&b) {
            continue;
        }
        let s = gsize[g];
        let shape = match gtype[g] {
            MjtGeomBase::mjGEOM_PLANE => None,
            MjtGeomBase::mjGEOM_BOX => Some(Primitive::Box(Vector3::from(s))),
            MjtGeomBase::mjGEOM_CYLINDER => Some(Primitive::Cylinder(s[0], s[1])),
            MjtGeomBase::mjGEOM_CAPSULE => Some(Primitive::Capsule(s[0], s[1])),
            MjtGeomBase::mjGEOM_SPHERE => Some(Primitive::Sphere(s[0])),
            _ => continue,
        };
        fixed.push(FixedCollider {
            name: m.id_to_name(MjtObjBase::mjOBJ_GEOM, g).unwrap_or("").to_string(),
            shape,
            pose: pose_from_mujoco(&data.geom_xpos()[g], &data.geom_xmat()[g]),
            friction: friction[g][0],
        });
    }

    let visuals = scene
        .visuals
        .items
        .iter()
        .map(|(v, anchor)| {
            let anchor = match *anchor {
                Anchor::Body(b) => match idx.object_body.iter().position(|&o| o == b) {
                    Some(i) => VisualAnchor::Object(i),
                    None => VisualAnchor::World(sim.body_pose(b)),
                },
                Anchor::Geom(g) if in_robot(gbody[g] as usize) => VisualAnchor::Link(LinkFrame {
                    link: body_name(m, gbody[g] as usize),
                    link_from_frame: local_pose(gpos[g], gquat[g]),
                }),
                Anchor::Geom(g) => VisualAnchor::World(pose_from_mujoco(&data.geom_xpos()[g], &data.geom_xmat()[g])),
            };
            (v.clone(), anchor)
        })
        .collect();
    let robot_links =
        visuals::robot_links(scene).into_iter().zip(idx.robot_bodies.iter().map(|&b| body_name(m, b))).collect();

    Ok(SceneDescription {
        spec: scene.spec.clone(),
        urdf: text,
        robot_base: sim.body_pose(idx.arm_base_body),
        joints,
        gravity_compensated: idx
            .robot_bodies
            .iter()
            .filter(|&&b| m.body_gravcomp()[b] > 0.0)
            .map(|&b| body_name(m, b))
            .collect(),
        pads,
        tcp: site(idx.tcp_site),
        flange: site(idx.flange_site),
        fixed,
        object_friction: scene.spec.objects.iter().map(|(o, _)| o.material.table_friction()).collect(),
        object_margin: (0..idx.object_body.len()).map(|k| scene.object_margin(k)).collect(),
        pad_solref: idx.pad_geom.first().map_or([0.02, 1.0], |&g| m.geom_solref()[g]),
        pad_solimp: idx.pad_geom.first().map_or([0.9, 0.95, 0.001, 0.5, 2.0], |&g| m.geom_solimp()[g]),
        gravity: Vector3::from(m.opt().gravity),
        visuals,
        labels: scene.visuals.labels.clone(),
        lighting: visuals::lighting(m, data),
        robot_links,
    })
}
