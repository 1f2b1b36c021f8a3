//! Feed-forward for the arm's joint-impedance servos.
//!
//! The servos are PD position actuators (force = kp·(target − q) − kv·q̇). Commanding the
//! planned position alone makes each joint lag by about (kv + damping)/kp ≈ 45 ms of motion
//! and sag under the hand's weight (the hand has no gravity compensation). Adding the inverse
//! dynamics of the planned motion, divided by kp, to the target removes both.

use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::trajectory::JointTrajectory;
use crate::sim::Scene;

/// Turns planned joint states into servo targets that the arm actually follows.
pub struct ServoFeedforward {
    scene: Arc<Scene>,
    data: MjData<Arc<MjModel>>,
    kp: [f64; 7],
    kv: [f64; 7],
}

impl std::fmt::Debug for ServoFeedforward {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoFeedforward").field("kp", &self.kp).field("kv", &self.kv).finish()
    }
}

impl ServoFeedforward {
    /// Reads the servo gains from the scene; the scratch model's hand is open (zeros).
    pub fn new(scene: Arc<Scene>) -> Self {
        let m = &scene.model;
        let bias = m.actuator_biasprm();
        // Position actuators: biasprm = [0, −kp, −kv].
        let kp = scene.index.arm_actuator.map(|a| -bias[a][1]);
        let kv = scene.index.arm_actuator.map(|a| -bias[a][2]);
        let data = MjData::new(scene.model.clone());
        ServoFeedforward { scene, data, kp, kv }
    }

    /// Sets the hand configuration of the scratch model (actuator order, knuckle coupled); it
    /// shifts the hand's centre of mass slightly.
    pub fn set_hand_q(&mut self, hand_q: &[f64; 7]) {
        let idx = self.scene.index.hand_qpos;
        let qpos = self.data.qpos_mut();
        for i in 0..7 {
            qpos[idx[i]] = hand_q[i];
        }
        qpos[idx[7]] = hand_q[0];
    }

    /// Servo stiffness per joint, N·m/rad.
    pub fn kp(&self) -> [f64; 7] {
        self.kp
    }

    /// The servo target for planned position `q`, velocity `v` (rad/s) and acceleration `a`
    /// (rad/s²): `q + (τ + kv·v)/kp`, with τ the joint torque the motion needs (inertia, Coriolis,
    /// uncompensated gravity, joint damping). A held object's weight is not included.
    pub fn target(&mut self, q: &[f64; 7], v: &[f64; 7], a: &[f64; 7]) -> [f64; 7] {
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
            let tau = rne[d] + armature[d] * a[i] - passive[d];
            q[i] + (tau + self.kv[i] * v[i]) / self.kp[i]
        })
    }

    /// The servo target for sample `k` of a trajectory (its last sample past the end; `None`
    /// for an empty trajectory).
    pub fn command(&mut self, trajectory: &JointTrajectory, k: usize) -> Option<[f64; 7]> {
        let k = k.min(trajectory.len().checked_sub(1)?);
        Some(self.target(&trajectory.positions[k], &trajectory.velocities[k], &trajectory.accelerations[k]))
    }
}
