//! Grasp planning and control: the arm's motion layer and grasp execution on top of it.
//!
//! Grasp execution (what a trial runner calls):
//! - [`execute_grasp`] / [`GraspExecutor`] ([`trial`]): one trial from a believed object pose —
//!   plan, reach, approach, close with force feedback, lift, hold, judge — returning a
//!   serialisable [`GraspOutcome`] (success or a [`FailureReason`]), optionally with a per-step
//!   trace and a live observer.
//! - [`GraspConfig`] ([`config`]): orientation mode, finger set, thresholds, gains, speeds.
//! - [`GraspAnnotation`] ([`annotation`]): candidate grasps in an object's model frame; the
//!   paper objects' are hand-made, any other object gets defaults from its point cloud.
//! - [`GraspPlanner`] ([`planner`]): candidates under the object's symmetries, the opening,
//!   table clearance, overlap checks, IK and trajectories; unreachable grasps are errors.
//! - [`fingers`]: the paper's force-feedback law v = k·(F_d − F_c); [`hand`]: preshapes and the
//!   hand's geometry measured from the model; [`contacts`]: collisions and pad contacts.
//!
//! The motion layer:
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
pub use ik::{IkConfig, IkError, IkSolution, IkSolver, IkTarget};
pub use planner::{GraspPlan, GraspPlanner, PlanError};
pub use servo::ServoFeedforward;
pub use trajectory::{
    DEFAULT_ACCELERATION, DEFAULT_JERK, JointLimits, JointTrajectory, TrajectoryError, point_to_point,
    point_to_point_from_velocity,
};
pub use trial::{FailureReason, GraspExecutor, GraspOutcome, TraceStep, execute_grasp};
