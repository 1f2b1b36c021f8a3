//! Straight-line Cartesian motions of a site: the pose is interpolated (position lerp, rotation
//! slerp) under a quintic time scaling and IK is solved at every sample, seeded from the last.

use nalgebra::{UnitQuaternion, Vector3};

use super::ik::{IkSolver, IkTarget, SolveOptions};
use super::trajectory::{JointTrajectory, TrajectoryError, check_period};
use crate::geometry::Pose;
use crate::geometry::pose::pose_difference;

/// Peak of ds/dτ of the quintic 10τ³ − 15τ⁴ + 6τ⁵ (at τ = ½).
const QUINTIC_PEAK_RATE: f64 = 1.875;

/// Limits of a Cartesian line.
#[derive(Clone, Debug, PartialEq)]
pub struct LineLimits {
    /// Peak speed of the site, m/s.
    pub max_speed_m_s: f64,
    /// Peak angular speed of the site, rad/s.
    pub max_angular_speed_rad_s: f64,
    /// Largest change of any joint between samples, radians: a larger one means IK switched
    /// branch or passed a singularity.
    pub max_joint_step_rad: f64,
    /// Joint speed limits, rad/s.
    pub joint_velocity_limit: [f64; 7],
    /// How far the start configuration's site pose may be from the line's start, metres.
    pub start_tolerance_m: f64,
    /// The same for rotation, radians.
    pub start_tolerance_rad: f64,
}

impl LineLimits {
    /// Defaults for an IK solver's scene: the given linear speed, 0.5 rad/s angular speed,
    /// 0.05 rad per sample, the arm's velocity limits, 1 mm and 0.01 rad start tolerance.
    pub fn new(ik: &IkSolver, max_speed_m_s: f64) -> Self {
        LineLimits {
            max_speed_m_s,
            max_angular_speed_rad_s: 0.5,
            max_joint_step_rad: 0.05,
            joint_velocity_limit: ik.limits().velocity,
            start_tolerance_m: 1e-3,
            start_tolerance_rad: 1e-2,
        }
    }
}

/// A straight line of the IK solver's site from `from` to `to` (world frame), starting at arm
/// configuration `q_start`, at most `max_speed_m_s`, sampled every `dt`. See
/// [`cartesian_line_with`].
pub fn cartesian_line(
    ik: &mut IkSolver,
    from: &Pose,
    to: &Pose,
    q_start: &[f64; 7],
    max_speed_m_s: f64,
    dt: f64,
) -> Result<JointTrajectory, TrajectoryError> {
    let limits = LineLimits::new(ik, max_speed_m_s);
    cartesian_line_with(ik, from, to, q_start, &limits, dt)
}

/// A straight line of the IK solver's site with explicit limits.
///
/// `q_start` must put the site at `from` (within the start tolerance); the line starts from
/// where `q_start` actually puts it, so the first sample is exactly `q_start` and nothing
/// jumps. The duration makes the quintic's peak speeds meet the linear and angular limits and
/// is a whole number of periods; the site rests at both ends. Each sample's IK continues from
/// the previous one (no restarts, no posture pull) so the joint path is continuous; a failed
/// sample, a jump above `max_joint_step_rad` or a joint speed above its limit is an error.
pub fn cartesian_line_with(
    ik: &mut IkSolver,
    from: &Pose,
    to: &Pose,
    q_start: &[f64; 7],
    limits: &LineLimits,
    dt: f64,
) -> Result<JointTrajectory, TrajectoryError> {
    check_period(dt)?;
    for (name, v) in [("linear speed", limits.max_speed_m_s), ("angular speed", limits.max_angular_speed_rad_s)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(TrajectoryError::InvalidInput(format!("the {name} limit must be positive, not {v}")));
        }
    }
    if !q_start.iter().all(|v| v.is_finite()) {
        return Err(TrajectoryError::InvalidInput("the start configuration is not finite".into()));
    }
    let start = ik.forward_kinematics(q_start);
    let (position_error_m, rotation_error_rad) = pose_difference(&start, from);
    if !(position_error_m <= limits.start_tolerance_m && rotation_error_rad <= limits.start_tolerance_rad) {
        return Err(TrajectoryError::StartMismatch { position_error_m, rotation_error_rad });
    }
    let shift: Vector3<f64> = to.translation.vector - start.translation.vector;
    // Shortest rotation from start to goal, as a rotation vector in the start's frame.
    let turn = (start.rotation.inverse() * to.rotation).scaled_axis();
    if !shift.iter().chain(turn.iter()).all(|v| v.is_finite()) {
        return Err(TrajectoryError::InvalidInput("the goal pose is not finite".into()));
    }
    let duration =
        QUINTIC_PEAK_RATE * (shift.norm() / limits.max_speed_m_s).max(turn.norm() / limits.max_angular_speed_rad_s);
    let steps = (duration / dt - 1e-9).ceil().max(0.0) as usize;
    let mut positions = vec![*q_start];
    let opts = SolveOptions { restarts: 0, posture_gain: 0.0, min_iterations: 1 };
    for k in 1..=steps {
        let s = quintic(k as f64 / steps as f64);
        let pose = Pose::from_parts(
            (start.translation.vector + shift * s).into(),
            start.rotation * UnitQuaternion::from_scaled_axis(turn * s),
        );
        let prev = positions[k - 1];
        let sol = ik.solve_with(&IkTarget::Pose(pose), &prev, opts).map_err(|cause| TrajectoryError::Ik {
            sample: k,
            time_s: k as f64 * dt,
            cause,
        })?;
        for (joint, (&now, &before)) in sol.q.iter().zip(&prev).enumerate() {
            let step_rad = (now - before).abs();
            if step_rad > limits.max_joint_step_rad {
                return Err(TrajectoryError::JointJump {
                    sample: k,
                    joint,
                    step_rad,
                    threshold_rad: limits.max_joint_step_rad,
                });
            }
            let velocity = step_rad / dt;
            if velocity > limits.joint_velocity_limit[joint] {
                return Err(TrajectoryError::VelocityLimit {
                    joint,
                    time_s: (k as f64 - 0.5) * dt,
                    velocity,
                    limit: limits.joint_velocity_limit[joint],
                });
            }
        }
        positions.push(sol.q);
    }
    // Central differences inside, rest at both ends (the quintic's rates vanish there).
    let n = positions.len();
    let mut velocities = vec![[0.0; 7]; n];
    let mut accelerations = vec![[0.0; 7]; n];
    for k in 1..n.saturating_sub(1) {
        let (a, b, c) = (&positions[k - 1], &positions[k], &positions[k + 1]);
        velocities[k] = std::array::from_fn(|j| (c[j] - a[j]) / (2.0 * dt));
        accelerations[k] = std::array::from_fn(|j| (c[j] - 2.0 * b[j] + a[j]) / (dt * dt));
    }
    Ok(JointTrajectory { dt, positions, velocities, accelerations, duration: steps as f64 * dt })
}

/// Quintic time scaling on [0, 1]: zero velocity and acceleration at both ends.
fn quintic(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_rests_at_both_ends_and_peaks_at_the_middle() {
        assert_eq!(quintic(0.0), 0.0);
        assert_eq!(quintic(1.0), 1.0);
        let h = 1e-6;
        let rate = |t: f64| (quintic(t + h) - quintic(t - h)) / (2.0 * h);
        assert!(rate(h).abs() < 1e-6 && rate(1.0 - h).abs() < 1e-6);
        assert!((rate(0.5) - QUINTIC_PEAK_RATE).abs() < 1e-6);
    }
}
