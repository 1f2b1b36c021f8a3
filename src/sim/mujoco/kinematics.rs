//! MuJoCo's [`RobotModel`]: the robot's kinematics and dynamics on a scratch `MjData` of its
//! own (site Jacobians from `mj_jacSite`, inverse dynamics from `mj_rne`).

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::Vector3;

use super::scene::Scene;
use crate::geometry::Pose;
use crate::geometry::pose::pose_from_mujoco;
use crate::sim::physics::{ArmJacobian, ArmLimits, HandGeomInfo, Primitive, RobotFrame, RobotModel};

/// The robot of a MuJoCo scene on scratch data.
pub struct MujocoRobot {
    scene: Arc<Scene>,
    data: MjData<Arc<MjModel>>,
    hand_geoms: Vec<HandGeomInfo>,
}

impl std::fmt::Debug for MujocoRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoRobot").field("hand_geoms", &self.hand_geoms.len()).finish()
    }
}

impl MujocoRobot {
    /// A robot model of `scene` with fresh scratch data (all joints at zero).
    pub fn new(scene: Arc<Scene>) -> Self {
        let data = MjData::new(scene.model.clone());
        let hand_geoms = hand_geoms(&scene);
        MujocoRobot { scene, data, hand_geoms }
    }

    fn site_of(&self, frame: RobotFrame) -> Option<usize> {
        match frame {
            RobotFrame::Tcp => Some(self.scene.index.tcp_site),
            RobotFrame::Flange => Some(self.scene.index.flange_site),
            _ => None,
        }
    }
}

/// The collision geoms of the palm and its descendants, with the finger whose links carry them.
fn hand_geoms(scene: &Scene) -> Vec<HandGeomInfo> {
    use mujoco_rs::mujoco_c::_mjtGeomBase::*;
    let m = &scene.model;
    let palm = scene.index.palm_body;
    let parent = m.body_parentid();
    let in_hand = |mut b: usize| loop {
        if b == palm {
            return true;
        }
        if b == 0 {
            return false;
        }
        b = parent[b] as usize;
    };
    let (types, sizes, bodies) = (m.geom_type(), m.geom_size(), m.geom_bodyid());
    let (contype, conaff) = (m.geom_contype(), m.geom_conaffinity());
    let link_of = |p: usize| bodies[scene.index.pad_geom[p]] as usize;
    let mut geoms = Vec::new();
    for g in 0..m.ffi().ngeom as usize {
        if !in_hand(bodies[g] as usize) || (contype[g] == 0 && conaff[g] == 0) {
            continue;
        }
        let s = sizes[g];
        let shape = match types[g] {
            mjGEOM_BOX => Primitive::Box(Vector3::new(s[0], s[1], s[2])),
            mjGEOM_CYLINDER => Primitive::Cylinder(s[0], s[1]),
            mjGEOM_CAPSULE => Primitive::Capsule(s[0], s[1]),
            mjGEOM_SPHERE => Primitive::Sphere(s[0]),
            // Not used by the SDH model; a sphere of the bounding radius is conservative.
            _ => Primitive::Sphere(m.geom_rbound()[g]),
        };
        let b = bodies[g] as usize;
        let finger = (0..3).find(|&f| b == link_of(2 * f) || b == link_of(2 * f + 1));
        let distal = (0..3).any(|f| b == link_of(2 * f + 1));
        geoms.push(HandGeomInfo { id: g, shape, finger, distal });
    }
    geoms
}

impl RobotModel for MujocoRobot {
    fn set_arm_q(&mut self, q: &[f64; 7]) {
        let idx = self.scene.index.arm_qpos;
        let qpos = self.data.qpos_mut();
        for i in 0..7 {
            qpos[idx[i]] = q[i];
        }
    }

    fn set_hand_q(&mut self, q: &[f64; 7]) {
        let idx = self.scene.index.hand_qpos;
        let qpos = self.data.qpos_mut();
        for i in 0..7 {
            qpos[idx[i]] = q[i];
        }
        qpos[idx[7]] = q[0];
    }

    fn kinematics(&mut self) {
        self.data.kinematics();
    }

    fn frame_pose(&self, frame: RobotFrame) -> Pose {
        let d = &self.data;
        let geom = |g: usize| pose_from_mujoco(&d.geom_xpos()[g], &d.geom_xmat()[g]);
        match frame {
            RobotFrame::Tcp | RobotFrame::Flange => {
                let s = self.site_of(frame).unwrap_or_default();
                pose_from_mujoco(&d.site_xpos()[s], &d.site_xmat()[s])
            }
            RobotFrame::Palm => {
                let b = self.scene.index.palm_body;
                pose_from_mujoco(&d.xpos()[b], &d.xmat()[b])
            }
            RobotFrame::Pad(p) => geom(self.scene.index.pad_geom[p]),
            RobotFrame::HandGeom(k) => geom(self.hand_geoms[k].id),
        }
    }

    fn jacobian(&mut self, frame: RobotFrame) -> ArmJacobian {
        // mj_jacSite needs cdof and subtree_com, which mj_comPos computes.
        self.data.com_pos();
        let nv = self.scene.model.ffi().nv as usize;
        let (jacp, jacr) = match self.site_of(frame) {
            Some(site) => self.data.jac_site(true, true, site),
            None => {
                let body = match frame {
                    RobotFrame::Palm => self.scene.index.palm_body,
                    RobotFrame::Pad(p) => self.scene.model.geom_bodyid()[self.scene.index.pad_geom[p]] as usize,
                    RobotFrame::HandGeom(k) => self.scene.model.geom_bodyid()[self.hand_geoms[k].id] as usize,
                    RobotFrame::Tcp | RobotFrame::Flange => unreachable!("sites are handled above"),
                };
                self.data.jac_body(true, true, body)
            }
        };
        let mut jac = ArmJacobian::zeros();
        for (c, &d) in self.scene.index.arm_dof.iter().enumerate() {
            for r in 0..3 {
                jac[(r, c)] = jacp[r * nv + d];
                jac[(r + 3, c)] = jacr[r * nv + d];
            }
        }
        jac
    }

    fn inverse_dynamics(&mut self, q: &[f64; 7], v: &[f64; 7], a: &[f64; 7]) -> [f64; 7] {
        let idx = self.scene.index.clone();
        for i in 0..7 {
            self.data.qpos_mut()[idx.arm_qpos[i]] = q[i];
            self.data.qvel_mut()[idx.arm_dof[i]] = v[i];
            self.data.qacc_mut()[idx.arm_dof[i]] = a[i];
        }
        // The smooth-dynamics pipeline up to what mj_rne and mj_passive read.
        self.data.kinematics();
        self.data.com_pos();
        self.data.com_vel();
        self.data.passive();
        let rne = self.data.rne(true);
        let passive = self.data.qfrc_passive();
        let armature = self.scene.model.dof_armature();
        std::array::from_fn(|i| {
            let d = idx.arm_dof[i];
            // mj_rne leaves out the rotor inertia (armature), which the mass matrix has.
            rne[d] + armature[d] * a[i] - passive[d]
        })
    }

    fn servo_gains(&self) -> ([f64; 7], [f64; 7]) {
        let bias = self.scene.model.actuator_biasprm();
        // Position actuators: biasprm = [0, −kp, −kv].
        let kp = self.scene.index.arm_actuator.map(|a| -bias[a][1]);
        let kv = self.scene.index.arm_actuator.map(|a| -bias[a][2]);
        (kp, kv)
    }

    fn arm_limits(&self) -> ArmLimits {
        let i = &self.scene.index;
        ArmLimits { range: i.arm_range, velocity: i.arm_velocity_limit, torque: i.arm_torque_limit }
    }

    fn hand_geoms(&self) -> &[HandGeomInfo] {
        &self.hand_geoms
    }

    fn pad_half_size(&self, pad: usize) -> Vector3<f64> {
        Vector3::from(self.scene.model.geom_size()[self.scene.index.pad_geom[pad]])
    }
}
