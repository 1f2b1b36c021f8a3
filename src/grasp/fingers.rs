//! Force-feedback finger control, as the paper: the flexion joints of the grasping fingers run
//! in velocity mode with v_i = k·(F_d − F_c,i), clamped to the servos' speed range.
//!
//! F_c,i is the normal force (newton; the sum of the taxel forces, i.e. `Tactile::pad_force`)
//! on the pads that joint i moves: a distal joint reads its distal pad, a proximal joint the
//! proximal and distal pads of its finger, since a force on the distal link loads the proximal
//! joint too. So a fingertip pinch stops the whole finger at F_d rather than letting the
//! proximal joint wind up against it. Forces, not pressures, because a pressure depends on
//! which cell a contact lands in (proximal and distal cells differ in area).
//!
//! The grasp itself is decided on the total pressure (see
//! [`super::config::GraspConfig::grasp_pressure_pa`]); then every joint is commanded zero
//! velocity and the hand's integrated-velocity servos hold where they are, keeping the grip.

use super::hand::{DISTAL, KNUCKLE, MAX_JOINT_SPEED, PROXIMAL, Preshape};
use crate::sim::tactile::Tactile;

/// Gain of the position loop that drives the hand into a posture, 1/s.
pub const POSTURE_GAIN: f64 = 10.0;

/// F_c per hand actuator (actuator order; the knuckle reads 0), newton.
pub fn joint_contact_forces(tactile: &Tactile) -> [f64; 7] {
    let f = &tactile.pad_force;
    let mut out = [0.0; 7];
    for finger in 0..3 {
        let (proximal_pad, distal_pad) = (2 * finger, 2 * finger + 1);
        out[PROXIMAL[finger]] = f[proximal_pad] + f[distal_pad];
        out[DISTAL[finger]] = f[distal_pad];
    }
    out[KNUCKLE] = 0.0;
    out
}

/// Velocities (actuator order) that drive the hand joints `q` to `target`, rad/s.
pub fn posture_command(q: &[f64; 7], target: &[f64; 7]) -> [f64; 7] {
    std::array::from_fn(|i| (POSTURE_GAIN * (target[i] - q[i])).clamp(-MAX_JOINT_SPEED, MAX_JOINT_SPEED))
}

/// The paper's force-feedback closing law for one preshape.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceFeedback {
    /// Gain k, rad/s per newton.
    pub gain_rad_s_per_n: f64,
    /// Desired force F_d, newton.
    pub desired_force_n: f64,
    /// The preshape the hand closes from (its other joints are held there).
    pub preshape: Preshape,
}

impl ForceFeedback {
    /// Velocity commands while closing: the force law on the grasping fingers' flexion joints,
    /// the preshape held on the others (knuckle, parked thumb).
    pub fn closing(&self, tactile: &Tactile, q: &[f64; 7]) -> [f64; 7] {
        let closing = self.preshape.closing_joints();
        let forces = joint_contact_forces(tactile);
        let hold = posture_command(q, &self.preshape.joints());
        std::array::from_fn(|i| {
            if closing[i] {
                (self.gain_rad_s_per_n * (self.desired_force_n - forces[i])).clamp(-MAX_JOINT_SPEED, MAX_JOINT_SPEED)
            } else {
                hold[i]
            }
        })
    }

    /// Velocity commands once grasped: zero on the grasping joints (their servos hold), the
    /// preshape held on the others.
    pub fn holding(&self, q: &[f64; 7]) -> [f64; 7] {
        let closing = self.preshape.closing_joints();
        let hold = posture_command(q, &self.preshape.joints());
        std::array::from_fn(|i| if closing[i] { 0.0 } else { hold[i] })
    }
}
