//! Grasp planning and control: the arm's motion layer.
//!
//! Entry points:
//! - [`IkSolver`] ([`ik`]): inverse kinematics of the 7 arm joints for one site (TCP or
//!   flange) on MuJoCo's Jacobians — [`IkSolver::solve`] for a 6D pose,
//!   [`IkSolver::solve_approach`] for a position plus approach axis, with joint limits, a
//!   rest-posture null-space term and deterministic restarts. It uses its own scratch `MjData`.
//! - [`point_to_point`] ([`trajectory`]): time-optimal, jerk-limited, synchronised joint
//!   motion (Ruckig) within [`JointLimits`], sampled every control period into a
//!   [`JointTrajectory`] whose samples can be fed to [`crate::sim::Sim::set_arm_target`].
//! - [`cartesian_line`] ([`cartesian`]): a straight-line site motion (lerp + slerp, quintic
//!   timing) turned into a [`JointTrajectory`] by IK continuation, checked for jumps and joint
//!   speed limits.
//! - [`ServoFeedforward`] ([`servo`]): servo targets with the planned motion's inverse dynamics
//!   folded in, so the PD joint servos follow a trajectory without lag or gravity sag.

pub mod annotation;
pub mod cartesian;
pub mod config;
pub mod contacts;
pub mod fingers;
pub mod hand;
pub mod ik;
pub mod planner;
pub mod servo;
pub mod trajectory;
pub mod trial;

pub use annotation::{ApproachPath, GraspAnnotation, annotations_for};
pub use cartesian::{LineLimits, cartesian_line, cartesian_line_with};
pub use config::{GraspConfig, OrientationMode};
pub use hand::{FingerSet, Preshape};
pub use planner::{GraspPlan, GraspPlanner, PlanError};
pub use trial::{FailureReason, GraspExecutor, GraspOutcome, TraceStep, execute_grasp};
pub use ik::{IkConfig, IkError, IkSolution, IkSolver, IkTarget};
pub use servo::ServoFeedforward;
pub use trajectory::{
    DEFAULT_ACCELERATION, DEFAULT_JERK, JointLimits, JointTrajectory, TrajectoryError, point_to_point,
    point_to_point_from_velocity,
};
