//! Time-optimal, jerk-limited joint trajectories (the official Ruckig), sampled at a control
//! period, and the joint limits they respect.

use crate::sim::physics::ArmLimits;

use super::ik::IkError;

/// Default joint accelerations, rad/s². KUKA publishes no acceleration limits for the LWR 4+;
/// these are the conservative values commonly used with it (about a third of what its motors
/// reach). Joint 1 then needs ~0.65 s to reach full speed, and the inertial torque
/// (≤ ~12 N·m for the stretched arm) stays far below the 176 N·m limit, so the joint servos
/// track within a few milliradians.
pub const DEFAULT_ACCELERATION: [f64; 7] = [3.0, 3.0, 3.5, 3.5, 4.0, 4.0, 4.0];

/// Default joint jerks, rad/s³: acceleration ramps of ~0.2 s, several times slower than the
/// ~4 Hz joint servos, so commanded trajectories do not excite them.
pub const DEFAULT_JERK: [f64; 7] = [15.0, 15.0, 17.5, 17.5, 20.0, 20.0, 20.0];

/// Why a trajectory could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// A parameter is out of its domain (non-positive period, limit or speed; non-finite value).
    #[error("invalid trajectory input: {0}")]
    InvalidInput(String),
    /// The start or goal lies outside a joint's range.
    #[error("{which} of joint {joint} is {value:.4} rad, outside its range [{lo:.4}, {hi:.4}] rad", joint = .joint + 1)]
    OutOfRange {
        /// "start" or "goal".
        which: &'static str,
        /// Joint index (0-based; shown 1-based).
        joint: usize,
        /// Offending value, radians.
        value: f64,
        /// Lower limit, radians.
        lo: f64,
        /// Upper limit, radians.
        hi: f64,
    },
    /// Ruckig refused the input.
    #[error("Ruckig failed: {0}")]
    Ruckig(String),
    /// The start configuration does not put the site at the line's start pose.
    #[error(
        "the start configuration is {position_error_m:.3e} m and {rotation_error_rad:.3e} rad off the line's start"
    )]
    StartMismatch {
        /// Position offset, metres.
        position_error_m: f64,
        /// Rotation offset, radians.
        rotation_error_rad: f64,
    },
    /// IK failed at one sample of a Cartesian path.
    #[error("IK failed at sample {sample} (t = {time_s:.3} s) of the Cartesian path: {cause}")]
    Ik {
        /// Sample index.
        sample: usize,
        /// Time of the sample, seconds.
        time_s: f64,
        /// Cause.
        cause: IkError,
    },
    /// IK jumped between samples (a branch switch or a singularity).
    #[error(
        "joint {joint} jumps {step_rad:.4} rad between samples {from} and {to} (threshold {threshold_rad:.4} rad)",
        joint = .joint + 1, to = .sample, from = .sample - 1
    )]
    JointJump {
        /// Index of the sample after the jump.
        sample: usize,
        /// Joint index (0-based; shown 1-based).
        joint: usize,
        /// Size of the jump, radians.
        step_rad: f64,
        /// Allowed step, radians.
        threshold_rad: f64,
    },
    /// The path asks for more joint speed than allowed.
    #[error(
        "joint {joint} needs {velocity:.3} rad/s at t = {time_s:.3} s, above its limit {limit:.3} rad/s",
        joint = .joint + 1
    )]
    VelocityLimit {
        /// Joint index (0-based; shown 1-based).
        joint: usize,
        /// Time, seconds.
        time_s: f64,
        /// Required speed, rad/s.
        velocity: f64,
        /// Limit, rad/s.
        limit: f64,
    },
}

/// Kinematic limits of the arm joints.
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimits {
    /// Position range per joint, radians.
    pub position: [[f64; 2]; 7],
    /// Speed limit per joint, rad/s.
    pub velocity: [f64; 7],
    /// Acceleration limit per joint, rad/s².
    pub acceleration: [f64; 7],
    /// Jerk limit per joint, rad/s³.
    pub jerk: [f64; 7],
}

impl JointLimits {
    /// The LWR 4+ limits of a robot: its joint ranges and velocity limits, with
    /// [`DEFAULT_ACCELERATION`] and [`DEFAULT_JERK`].
    pub fn lwr4(arm: &ArmLimits) -> Self {
        JointLimits {
            position: arm.range,
            velocity: arm.velocity,
            acceleration: DEFAULT_ACCELERATION,
            jerk: DEFAULT_JERK,
        }
    }

    /// The same limits with every speed limit scaled by `fraction` (in (0, 1] to go slower).
    pub fn with_speed_fraction(mut self, fraction: f64) -> Self {
        self.velocity = self.velocity.map(|v| v * fraction);
        self
    }

    /// The same limits with acceleration and jerk scaled by `fraction`.
    pub fn with_acceleration_fraction(mut self, fraction: f64) -> Self {
        self.acceleration = self.acceleration.map(|a| a * fraction);
        self.jerk = self.jerk.map(|j| j * fraction);
        self
    }

    fn check(&self) -> Result<(), TrajectoryError> {
        let positive = |name: &str, v: &[f64; 7]| {
            if v.iter().all(|x| x.is_finite() && *x > 0.0) {
                Ok(())
            } else {
                Err(TrajectoryError::InvalidInput(format!("{name} limits must be positive and finite: {v:?}")))
            }
        };
        positive("velocity", &self.velocity)?;
        positive("acceleration", &self.acceleration)?;
        positive("jerk", &self.jerk)?;
        if !self.position.iter().all(|[lo, hi]| lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(TrajectoryError::InvalidInput(format!(
                "joint ranges must be finite and ordered: {:?}",
                self.position
            )));
        }
        Ok(())
    }

    fn check_within(&self, which: &'static str, q: &[f64; 7]) -> Result<(), TrajectoryError> {
        for (joint, (&value, &[lo, hi])) in q.iter().zip(&self.position).enumerate() {
            if !value.is_finite() {
                return Err(TrajectoryError::InvalidInput(format!("{which} of joint {} is not finite", joint + 1)));
            }
            if value < lo || value > hi {
                return Err(TrajectoryError::OutOfRange { which, joint, value, lo, hi });
            }
        }
        Ok(())
    }
}

/// A joint trajectory sampled every `dt`: sample `k` is the state at time `k·dt`.
#[derive(Clone, Debug, PartialEq)]
pub struct JointTrajectory {
    /// Sampling period, seconds.
    pub dt: f64,
    /// Joint positions per sample, radians.
    pub positions: Vec<[f64; 7]>,
    /// Joint velocities per sample, rad/s.
    pub velocities: Vec<[f64; 7]>,
    /// Joint accelerations per sample, rad/s² (for feed-forward, see [`super::servo`]).
    pub accelerations: Vec<[f64; 7]>,
    /// Motion time, seconds; the last sample (at `(len − 1)·dt ≥ duration`) is the goal, at rest.
    pub duration: f64,
}

impl JointTrajectory {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no samples (never for a planned trajectory).
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Time of sample `k`, seconds.
    pub fn time(&self, k: usize) -> f64 {
        k as f64 * self.dt
    }

    /// The last position (the goal).
    pub fn last_position(&self) -> Option<&[f64; 7]> {
        self.positions.last()
    }

    /// Largest |velocity| of each joint over all samples, rad/s.
    pub fn peak_velocity(&self) -> [f64; 7] {
        let mut peak = [0.0f64; 7];
        for v in &self.velocities {
            for i in 0..7 {
                peak[i] = peak[i].max(v[i].abs());
            }
        }
        peak
    }
}

/// Time-optimal jerk-limited motion from rest at `start` to rest at `goal`, sampled every `dt`.
/// All joints are synchronised to finish together.
pub fn point_to_point(
    start: &[f64; 7],
    goal: &[f64; 7],
    limits: &JointLimits,
    dt: f64,
) -> Result<JointTrajectory, TrajectoryError> {
    point_to_point_from_velocity(start, &[0.0; 7], goal, limits, dt)
}

/// As [`point_to_point`], starting with joint velocities `start_velocity` (rad/s, within the
/// limits), ending at rest.
pub fn point_to_point_from_velocity(
    start: &[f64; 7],
    start_velocity: &[f64; 7],
    goal: &[f64; 7],
    limits: &JointLimits,
    dt: f64,
) -> Result<JointTrajectory, TrajectoryError> {
    check_period(dt)?;
    limits.check()?;
    limits.check_within("start", start)?;
    limits.check_within("goal", goal)?;
    for (i, (&v, &vmax)) in start_velocity.iter().zip(&limits.velocity).enumerate() {
        if !v.is_finite() || v.abs() > vmax {
            return Err(TrajectoryError::InvalidInput(format!(
                "start velocity of joint {} is {v} rad/s, beyond its limit {vmax} rad/s",
                i + 1
            )));
        }
    }
    let mut input = ruckig::InputParameter::new(7);
    input.current_position = start.to_vec();
    input.current_velocity = start_velocity.to_vec();
    input.current_acceleration = vec![0.0; 7];
    input.target_position = goal.to_vec();
    input.target_velocity = vec![0.0; 7];
    input.target_acceleration = vec![0.0; 7];
    input.max_velocity = limits.velocity.to_vec();
    input.max_acceleration = limits.acceleration.to_vec();
    input.max_jerk = limits.jerk.to_vec();
    input.min_position = limits.position.iter().map(|r| r[0]).collect();
    input.max_position = limits.position.iter().map(|r| r[1]).collect();
    let mut ruckig = ruckig::Ruckig::new_direct_and_offline(7);
    let mut trajectory = ruckig::Trajectory::new_direct(7);
    match ruckig.calculate(&mut input, &mut trajectory) {
        ruckig::Result::Working | ruckig::Result::Finished => {}
        other => return Err(TrajectoryError::Ruckig(format!("{other:?}"))),
    }
    let duration = trajectory.get_duration();
    if !duration.is_finite() {
        return Err(TrajectoryError::Ruckig(format!("non-finite duration {duration}")));
    }
    // Uniform grid; the last sample lands on or just after the end, where Ruckig holds the goal.
    let steps = (duration / dt - 1e-9).ceil().max(0.0) as usize;
    let mut positions = Vec::with_capacity(steps + 1);
    let mut velocities = Vec::with_capacity(steps + 1);
    let mut accelerations = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let t = (k as f64 * dt).min(duration);
        let (p, v, a) = trajectory.at_time(t);
        positions.push(to_array(&p));
        velocities.push(to_array(&v));
        accelerations.push(to_array(&a));
    }
    // Exactly the requested end points; Ruckig matches them to rounding.
    let miss = (0..7).map(|i| (positions[0][i] - start[i]).abs().max((positions[steps][i] - goal[i]).abs()));
    let miss = miss.fold(0.0, f64::max);
    if miss > 1e-9 {
        return Err(TrajectoryError::Ruckig(format!("the trajectory misses its end points by {miss:.3e} rad")));
    }
    positions[0] = *start;
    velocities[0] = *start_velocity;
    positions[steps] = *goal;
    velocities[steps] = [0.0; 7];
    accelerations[steps] = [0.0; 7];
    Ok(JointTrajectory { dt, positions, velocities, accelerations, duration })
}

pub(crate) fn check_period(dt: f64) -> Result<(), TrajectoryError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(TrajectoryError::InvalidInput(format!("the sampling period must be positive and finite, not {dt}")))
    }
}

fn to_array(v: &[f64]) -> [f64; 7] {
    std::array::from_fn(|i| v[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> JointLimits {
        JointLimits {
            position: [[-2.0, 2.0]; 7],
            velocity: [1.0; 7],
            acceleration: DEFAULT_ACCELERATION,
            jerk: DEFAULT_JERK,
        }
    }

    #[test]
    fn synchronised_motion_ends_together_at_rest() {
        let (a, b) = ([0.0; 7], [1.0, -0.5, 0.2, 0.0, 0.3, -1.0, 0.05]);
        let t = point_to_point(&a, &b, &limits(), 0.001).unwrap();
        assert_eq!(t.positions.len(), t.velocities.len());
        assert_eq!(t.positions.len(), t.accelerations.len());
        assert_eq!(*t.last_position().unwrap(), b);
        // Synchronised: every joint still moves just before the end.
        let before = &t.velocities[t.len() - 20];
        assert!((0..7).filter(|&i| b[i] != a[i]).all(|i| before[i].abs() > 0.0));
        assert!(t.peak_velocity().iter().all(|&v| v <= 1.0 + 1e-9));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let l = limits();
        assert!(matches!(point_to_point(&[0.0; 7], &[3.0; 7], &l, 0.002), Err(TrajectoryError::OutOfRange { .. })));
        assert!(matches!(point_to_point(&[0.0; 7], &[1.0; 7], &l, 0.0), Err(TrajectoryError::InvalidInput(_))));
        let zero = l.clone().with_speed_fraction(0.0);
        assert!(matches!(point_to_point(&[0.0; 7], &[1.0; 7], &zero, 0.002), Err(TrajectoryError::InvalidInput(_))));
        let moving = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0];
        assert!(point_to_point_from_velocity(&[0.0; 7], &moving, &[1.0; 7], &l, 0.002).is_err());
    }
}
