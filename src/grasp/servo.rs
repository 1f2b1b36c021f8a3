//! Feed-forward for the arm's joint-impedance servos.
//!
//! The servos are PD position actuators (force = kp·(target − q) − kv·q̇). Commanding the
//! planned position alone makes each joint lag by about (kv + damping)/kp ≈ 45 ms of motion
//! and sag under the hand's weight (the hand has no gravity compensation). Adding the inverse
//! dynamics of the planned motion, divided by kp, to the target removes both.

use super::trajectory::JointTrajectory;
use crate::sim::physics::RobotModel;

/// Turns planned joint states into servo targets that the arm actually follows.
pub struct ServoFeedforward {
    robot: Box<dyn RobotModel>,
    kp: [f64; 7],
    kv: [f64; 7],
}

impl std::fmt::Debug for ServoFeedforward {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoFeedforward").field("kp", &self.kp).field("kv", &self.kv).finish()
    }
}

impl ServoFeedforward {
    /// Reads the servo gains from `robot`, whose scratch state it takes; the hand starts
    /// at its scratch configuration (open: zeros).
    pub fn new(robot: Box<dyn RobotModel>) -> Self {
        let (kp, kv) = robot.servo_gains();
        ServoFeedforward { robot, kp, kv }
    }

    /// Sets the hand configuration of the scratch model (actuator order, knuckle coupled); it
    /// shifts the hand's centre of mass slightly.
    pub fn set_hand_q(&mut self, hand_q: &[f64; 7]) {
        self.robot.set_hand_q(hand_q);
    }

    /// Servo stiffness per joint, N·m/rad.
    pub fn kp(&self) -> [f64; 7] {
        self.kp
    }

    /// The servo target for planned position `q`, velocity `v` (rad/s) and acceleration `a`
    /// (rad/s²): `q + (τ + kv·v)/kp`, with τ the joint torque the motion needs (inertia, Coriolis,
    /// uncompensated gravity, joint damping). A held object's weight is not included.
    pub fn target(&mut self, q: &[f64; 7], v: &[f64; 7], a: &[f64; 7]) -> [f64; 7] {
        let tau = self.robot.inverse_dynamics(q, v, a);
        std::array::from_fn(|i| q[i] + (tau[i] + self.kv[i] * v[i]) / self.kp[i])
    }

    /// The servo target for sample `k` of a trajectory (its last sample past the end; `None`
    /// for an empty trajectory).
    pub fn command(&mut self, trajectory: &JointTrajectory, k: usize) -> Option<[f64; 7]> {
        let k = k.min(trajectory.len().checked_sub(1)?);
        Some(self.target(&trajectory.positions[k], &trajectory.velocities[k], &trajectory.accelerations[k]))
    }
}
