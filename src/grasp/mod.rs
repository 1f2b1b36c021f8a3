//! Grasp planning and control: the arm's motion layer and grasp execution on top of it.
//!
//! Grasp execution (what a trial runner calls):
//! - [`execute_grasp`] / [`GraspExecutor`] ([`trial`]): one trial from a believed object pose —
//!   plan, reach, approach, close with force feedback, lift, hold, judge — returning a
//!   serialisable [`GraspOutcome`] (success or a [`FailureReason`]), optionally with a per-step
//!   trace and a live observer.
//! - [`GraspConfig`] ([`config`]): orientation mode, finger set, thresholds, gains, speeds.
//! - [`GraspPlanner`] ([`strategy`]): the plug-in point for candidate grasps, given the model at
//!   the believed pose, the table and the hand; [`SynthesizedGrasps`] ([`synthesis`], the
//!   default, scored by [`quality`]), [`AnnotatedGrasps`] and [`PrincipalAxesGrasps`] ship,
//!   picked by `grasp.planner` through [`ConfiguredPlanner`].
//! - [`GraspAnnotation`] ([`annotation`]): candidate grasps in an object's model frame; the
//!   paper objects' are hand-made, any other object gets defaults from its point cloud.
//! - [`MotionPlanner`] ([`planner`]): candidates under the object's symmetries, the opening,
//!   table clearance, overlap checks, IK and trajectories; unreachable grasps are errors.
//! - [`TrialPhase`] ([`trial`]): the phases as data; a protocol adds its own.
//! - [`Protocol`] ([`protocol`]): the stages a grasp must survive (`paper`: lift and hold;
//!   `full`: also transport and disturbance), each judged at its end.
//! - [`fingers`]: the paper's force-feedback law v = k·(F_d − F_c); [`hand`]: preshapes and the
//!   hand's geometry measured from the robot model.
//!
//! The motion layer:
//! - [`IkSolver`] ([`ik`]): inverse kinematics of the 7 arm joints for one frame (TCP or
//!   flange) on the engine's Jacobians — [`IkSolver::solve`] for a 6D pose,
//!   [`IkSolver::solve_approach`] for a position plus approach axis, with joint limits, a
//!   rest-posture null-space term and deterministic restarts, on a scratch robot model of its own.
//! - [`point_to_point`] ([`trajectory`]): time-optimal, jerk-limited, synchronised joint
//!   motion (Ruckig) within [`JointLimits`], sampled every control period into a
//!   [`JointTrajectory`] whose samples can be fed to [`crate::sim::Physics::set_arm_target`].
//! - [`cartesian_line`] ([`cartesian`]): a straight-line site motion (lerp + slerp, quintic
//!   timing) turned into a [`JointTrajectory`] by IK continuation, checked for jumps and joint
//!   speed limits.
//! - [`ServoFeedforward`] ([`servo`]): servo targets with the planned motion's inverse dynamics
//!   folded in, so the PD joint servos follow a trajectory without lag or gravity sag.

pub mod annotation;
pub mod cartesian;
pub mod collision;
pub mod config;
pub mod fingers;
pub mod grip;
pub mod hand;
pub mod ik;
pub mod planner;
pub mod protocol;
pub mod quality;
pub mod servo;
pub mod slide;
pub mod strategy;
pub mod synthesis;
pub mod trajectory;
pub mod trial;

pub use annotation::{ApproachPath, GraspAnnotation, annotations_for};
pub use cartesian::{LineLimits, cartesian_line, cartesian_line_with};
pub use config::{GraspConfig, OrientationMode, PlannerKind};
pub use hand::{FingerChoice, FingerSet, Preshape};
pub use ik::{IkConfig, IkError, IkSolution, IkSolver, IkTarget};
pub use planner::{GraspPlan, MotionPlanner, PlanError};
pub use protocol::{Protocol, Stage};
pub use servo::ServoFeedforward;
pub use strategy::{AnnotatedGrasps, ConfiguredPlanner, GraspPlanner, GraspRequest, PrincipalAxesGrasps, RankedGrasps};
pub use synthesis::{GraspMode, GraspQuality, SynthesizedGrasps};
pub use trajectory::{
    DEFAULT_ACCELERATION, DEFAULT_JERK, JointLimits, JointTrajectory, TrajectoryError, point_to_point,
    point_to_point_from_velocity,
};
pub use trial::{
    FailureReason, GraspExecutor, GraspOutcome, Phase, PhaseRun, Stop, TraceStep, TrialPhase, default_phases,
    execute_grasp,
};
