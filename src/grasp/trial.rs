//! One grasp trial: plan from the believed pose, reach, approach, close with force feedback,
//! lift, hold, judge. Every failure is an outcome with a reason; nothing panics.
//!
//! Phases, all tracked at the simulation rate with [`ServoFeedforward`]:
//! 1. `reach`: Ruckig joint motion from the start to the pre-grasp while the hand opens to its
//!    preshape;
//! 2. `approach`: the straight line to the grasp — any robot contact with the table or object
//!    so far is `collision_before_closing`;
//! 3. `close`: force feedback until the total pad pressure passes the threshold, then hold;
//! 4. `lift`: straight up (re-planned from where the arm is), then `hold` at the top.
//!
//! Success: the object ends at least `success_height_m` above where it rested and at least
//! `min_pads_in_contact` pads still touch it.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Translation3;
use serde::Serialize;

use super::annotation::{GraspAnnotation, annotations_for};
use super::cartesian::cartesian_line;
use super::config::GraspConfig;
use super::contacts::ContactClassifier;
use super::fingers::{ForceFeedback, posture_command};
use super::hand::{FingerSet, Preshape};
use super::planner::{GraspPlan, GraspPlanner, PlanError};
use super::servo::ServoFeedforward;
use super::trajectory::JointTrajectory;
use crate::geometry::Pose;
use crate::sim::{Scene, Sim, SimError};

/// Why a trial failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureReason {
    /// No candidate grasp could be planned (IK, trajectory, opening or table clearance).
    Unreachable,
    /// The robot touched the table or the object before the fingers closed.
    CollisionBeforeClosing,
    /// The fingers closed without holding the object (no pad touches it).
    ClosedOnNothing,
    /// The object is still touched but did not rise with the hand (slid or turned in the grip).
    Slipped,
    /// The object left the hand during lift or hold.
    Dropped,
    /// A phase did not finish in time (the hand never reached its preshape, or the grip
    /// never reached the pressure threshold).
    Timeout,
    /// MuJoCo reported an instability or a non-finite state.
    SimulationError,
    /// The request itself is unusable (no such object, non-finite believed pose).
    InvalidInput,
}

/// Phases of a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Joint motion to the pre-grasp, hand opening.
    Reach,
    /// Straight line to the grasp.
    Approach,
    /// Fingers closing under force feedback.
    Close,
    /// Straight lift.
    Lift,
    /// Holding at the top.
    Hold,
}

/// A pose as plain numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct PoseRecord {
    /// Position, metres.
    pub position: [f64; 3],
    /// Unit quaternion (w, x, y, z).
    pub quaternion_wxyz: [f64; 4],
}

impl From<&Pose> for PoseRecord {
    fn from(p: &Pose) -> Self {
        let t = p.translation.vector;
        let q = p.rotation;
        PoseRecord { position: [t.x, t.y, t.z], quaternion_wxyz: [q.w, q.i, q.j, q.k] }
    }
}

/// The grasp a trial chose.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct ChosenGrasp {
    /// Index of the annotation.
    pub annotation: usize,
    /// Its name.
    pub name: String,
    /// Index of the object symmetry applied (0: none).
    pub symmetry: usize,
    /// Turned half a turn about the approach.
    pub flipped: bool,
    /// Grasping fingers.
    pub fingers: FingerSet,
    /// The grasp frame in the world (z: approach, y: closing).
    pub world_from_grasp: PoseRecord,
    /// The TCP at the grasp.
    pub tcp: PoseRecord,
    /// Opening between the pads, metres.
    pub opening_m: f64,
    /// Raise applied to clear the table, metres.
    pub raised_m: f64,
    /// The preshape.
    pub preshape: Preshape,
    /// Candidates that were considered.
    pub candidates: usize,
}

/// Simulated duration of each phase, seconds (0 for phases not reached).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    /// Reach (including waiting for the preshape).
    pub reach: f64,
    /// Straight approach.
    pub approach: f64,
    /// Closing until grasped (plus the short settle after).
    pub close: f64,
    /// Lift.
    pub lift: f64,
    /// Hold.
    pub hold: f64,
}

/// Wall-clock seconds spent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct WallTimings {
    /// Planning (candidates, IK, trajectories).
    pub planning: f64,
    /// Executing (simulation and control).
    pub execution: f64,
    /// Both.
    pub total: f64,
}

/// One control step of a trial.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TraceStep {
    /// Simulation time after the step, seconds.
    pub time_s: f64,
    /// Phase.
    pub phase: Phase,
    /// Arm joints, radians.
    pub arm_q: [f64; 7],
    /// Arm servo targets commanded, radians.
    pub arm_target: [f64; 7],
    /// Hand joints (actuator order), radians.
    pub hand_q: [f64; 7],
    /// Hand velocity commands (actuator order), rad/s.
    pub finger_command: [f64; 7],
    /// Total pressure over all pads, Pa.
    pub total_pressure_pa: f64,
    /// Normal force per pad, newton.
    pub pad_force_n: [f64; 6],
    /// The object's true pose.
    pub object_pose: PoseRecord,
}

/// What a trial produced.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspOutcome {
    /// The object was lifted and held.
    pub success: bool,
    /// Why not (`None` on success).
    pub reason: Option<FailureReason>,
    /// A human-readable account of the failure.
    pub detail: Option<String>,
    /// The phase the failure happened in.
    pub failed_in: Option<Phase>,
    /// The chosen grasp (`None` when none could be planned).
    pub grasp: Option<ChosenGrasp>,
    /// Simulated duration of each phase.
    pub phase_s: PhaseTimes,
    /// Simulated time of the whole trial, seconds.
    pub sim_time_s: f64,
    /// Height of the object at the end above where it rested, metres.
    pub height_gain_m: f64,
    /// Pads touching the object at the end.
    pub pads_in_contact: usize,
    /// Total pad pressure when the grasp was declared, Pa.
    pub grasp_pressure_pa: Option<f64>,
    /// Wall-clock time.
    pub timings_s: WallTimings,
    /// Per-step trace, when [`GraspConfig::record`] is set.
    pub trace: Option<Vec<TraceStep>>,
}

impl GraspOutcome {
    fn failure(reason: FailureReason, detail: String, failed_in: Option<Phase>) -> Self {
        GraspOutcome {
            success: false,
            reason: Some(reason),
            detail: Some(detail),
            failed_in,
            grasp: None,
            phase_s: PhaseTimes::default(),
            sim_time_s: 0.0,
            height_gain_m: 0.0,
            pads_in_contact: 0,
            grasp_pressure_pa: None,
            timings_s: WallTimings::default(),
            trace: None,
        }
    }
}

/// Grasps object `object` of `sim`, believed at `believed_world_from_model`, with its
/// annotations ([`annotations_for`]). The object must already rest on the table; the arm
/// starts where it is (normally home). A convenience over [`GraspExecutor`], which keeps
/// the planner's scratch data across trials.
pub fn execute_grasp(
    sim: &mut Sim,
    object: usize,
    believed_world_from_model: &Pose,
    config: &GraspConfig,
) -> GraspOutcome {
    let mut exec = GraspExecutor::new(sim.scene().clone());
    exec.execute(sim, object, believed_world_from_model, config)
}

/// Runs grasp trials in one scene, reusing its planner and servo model.
pub struct GraspExecutor {
    scene: Arc<Scene>,
    planner: GraspPlanner,
    servo: ServoFeedforward,
}

impl std::fmt::Debug for GraspExecutor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraspExecutor").finish_non_exhaustive()
    }
}

/// Time the grip settles after the threshold before lifting, seconds.
const GRIP_SETTLE_S: f64 = 0.1;
/// Longest wait for the hand to reach its preshape after the reach, seconds.
const PRESHAPE_WAIT_S: f64 = 1.5;
/// The preshape counts as reached within this, radians.
const PRESHAPE_TOLERANCE: f64 = 0.02;
/// A closing joint this close to its upper limit counts as fully closed, radians.
const CLOSED_TOLERANCE: f64 = 0.02;
/// The object lagging the hand by this much during lift or hold counts as slipping, metres.
const SLIP_LAG_M: f64 = 0.02;

impl GraspExecutor {
    /// An executor for a scene.
    pub fn new(scene: Arc<Scene>) -> Self {
        GraspExecutor { planner: GraspPlanner::new(scene.clone()), servo: ServoFeedforward::new(scene.clone()), scene }
    }

    /// The planner.
    pub fn planner(&mut self) -> &mut GraspPlanner {
        &mut self.planner
    }

    /// [`execute_grasp`] with the object's own annotations.
    pub fn execute(&mut self, sim: &mut Sim, object: usize, believed: &Pose, config: &GraspConfig) -> GraspOutcome {
        let annotations = match self.scene.spec.objects.get(object) {
            Some((model, _)) => annotations_for(model),
            None => vec![],
        };
        self.execute_with(sim, object, believed, &annotations, config, &mut |_, _| {})
    }

    /// A trial with explicit annotations; `observer` sees every control step as it happens
    /// (for live visualisation), whether or not the trace is recorded.
    pub fn execute_with(
        &mut self,
        sim: &mut Sim,
        object: usize,
        believed: &Pose,
        annotations: &[GraspAnnotation],
        config: &GraspConfig,
        observer: &mut dyn FnMut(&Sim, &TraceStep),
    ) -> GraspOutcome {
        let t0 = Instant::now();
        if !Arc::ptr_eq(sim.scene(), &self.scene) {
            return GraspOutcome::failure(
                FailureReason::InvalidInput,
                "the simulation is not of the executor's scene".into(),
                None,
            );
        }
        if let Err(e) = config.validate() {
            return GraspOutcome::failure(FailureReason::InvalidInput, format!("configuration: {e}"), None);
        }
        let plan = self.planner.plan(sim, object, believed, annotations, config);
        let planning = t0.elapsed().as_secs_f64();
        let mut outcome = match plan {
            Err(PlanError::InvalidInput(d)) => GraspOutcome::failure(FailureReason::InvalidInput, d, None),
            Err(e @ PlanError::Unreachable { .. }) => {
                GraspOutcome::failure(FailureReason::Unreachable, e.to_string(), None)
            }
            Ok(plan) => {
                let t1 = Instant::now();
                let mut run = Run::new(sim, object, config, observer, &self.scene);
                let mut o = run.execute(&plan, &mut self.servo, &mut self.planner);
                o.grasp = Some(chosen(&plan));
                o.timings_s.execution = t1.elapsed().as_secs_f64();
                o
            }
        };
        outcome.timings_s.planning = planning;
        outcome.timings_s.total = t0.elapsed().as_secs_f64();
        outcome
    }
}

fn chosen(plan: &GraspPlan) -> ChosenGrasp {
    let c = &plan.candidate;
    ChosenGrasp {
        annotation: c.annotation,
        name: plan.name.clone(),
        symmetry: c.symmetry,
        flipped: c.flipped,
        fingers: c.fingers,
        world_from_grasp: PoseRecord::from(&c.world_from_grasp),
        tcp: PoseRecord::from(&plan.tcp[1]),
        opening_m: plan.opening_m,
        raised_m: plan.raised_m,
        preshape: plan.preshape,
        candidates: plan.candidates,
    }
}

/// Why a phase stopped early.
struct Stop {
    reason: FailureReason,
    detail: String,
}

impl From<SimError> for Stop {
    fn from(e: SimError) -> Self {
        Stop { reason: FailureReason::SimulationError, detail: e.to_string() }
    }
}

/// The state of one running trial.
struct Run<'a> {
    sim: &'a mut Sim,
    object: usize,
    config: &'a GraspConfig,
    observer: &'a mut dyn FnMut(&Sim, &TraceStep),
    contacts: ContactClassifier,
    trace: Option<Vec<TraceStep>>,
    phase: Phase,
    phase_s: PhaseTimes,
    /// While lifting: the TCP's and the object's starting heights.
    lift_reference: Option<(f64, f64)>,
    /// When the object first lagged the hand by [`SLIP_LAG_M`].
    slip: Option<(Phase, f64)>,
}

impl<'a> Run<'a> {
    fn new(
        sim: &'a mut Sim,
        object: usize,
        config: &'a GraspConfig,
        observer: &'a mut dyn FnMut(&Sim, &TraceStep),
        scene: &Scene,
    ) -> Self {
        Run {
            contacts: ContactClassifier::new(scene, object),
            sim,
            object,
            config,
            observer,
            trace: config.record.then(Vec::new),
            phase: Phase::Reach,
            phase_s: PhaseTimes::default(),
            lift_reference: None,
            slip: None,
        }
    }

    fn hand_q(&self) -> [f64; 7] {
        let q = self.sim.hand_q();
        std::array::from_fn(|i| q[i])
    }

    /// One control step: command, step, record.
    fn step(&mut self, arm_target: &[f64; 7], hand: &[f64; 7]) -> Result<(), SimError> {
        self.sim.set_arm_target(arm_target);
        self.sim.set_hand_velocity(hand);
        let r = self.sim.step(1);
        let tactile = self.sim.tactile();
        let step = TraceStep {
            time_s: self.sim.time(),
            phase: self.phase,
            arm_q: self.sim.arm_q(),
            arm_target: *arm_target,
            hand_q: self.hand_q(),
            finger_command: *hand,
            total_pressure_pa: tactile.total_pressure(),
            pad_force_n: tactile.pad_force,
            object_pose: PoseRecord::from(&self.sim.object_pose(self.object)),
        };
        (self.observer)(self.sim, &step);
        if let Some(t) = &mut self.trace {
            t.push(step);
        }
        let dt = self.sim.timestep();
        let slot = match self.phase {
            Phase::Reach => &mut self.phase_s.reach,
            Phase::Approach => &mut self.phase_s.approach,
            Phase::Close => &mut self.phase_s.close,
            Phase::Lift => &mut self.phase_s.lift,
            Phase::Hold => &mut self.phase_s.hold,
        };
        *slot += dt;
        if let (Some((tcp_z0, object_z0)), None) = (self.lift_reference, self.slip) {
            let hand_gain = self.sim.site_pose(self.sim.scene().index.tcp_site).translation.z - tcp_z0;
            let gain = self.sim.object_pose(self.object).translation.z - object_z0;
            if hand_gain - gain > SLIP_LAG_M {
                self.slip = Some((self.phase, self.sim.time()));
            }
        }
        r
    }

    fn collision_check(&self) -> Result<(), Stop> {
        match self.contacts.robot_collision(self.sim.data(), self.config.collision_n) {
            None => Ok(()),
            Some(c) => Err(Stop {
                reason: FailureReason::CollisionBeforeClosing,
                detail: format!("{} touched the {:?} with {:.2} N before closing", c.robot_body, c.obstacle, c.force_n)
                    .to_lowercase(),
            }),
        }
    }

    /// Follows a trajectory; `hand` gives the hand command from the hand joints.
    fn follow(
        &mut self,
        traj: &JointTrajectory,
        servo: &mut ServoFeedforward,
        check_collisions: bool,
        hand: &mut dyn FnMut(&Self) -> [f64; 7],
    ) -> Result<(), Stop> {
        for k in 0..traj.len().saturating_sub(1) {
            let target = servo.command(traj, k).unwrap_or_else(|| self.sim.arm_q());
            let cmd = hand(self);
            self.step(&target, &cmd)?;
            if check_collisions {
                self.collision_check()?;
            }
        }
        Ok(())
    }

    fn execute(&mut self, plan: &GraspPlan, servo: &mut ServoFeedforward, planner: &mut GraspPlanner) -> GraspOutcome {
        let start_time = self.sim.time();
        let rest_z = self.sim.object_pose(self.object).translation.z;
        let mut grasp_pressure = None;
        let result = self.run_phases(plan, servo, planner, &mut grasp_pressure);
        let gain = self.sim.object_pose(self.object).translation.z - rest_z;
        let pads = self.pads_touching();
        let slip = match self.slip {
            Some((phase, t)) => {
                format!("; it began to lag the hand in the {phase:?} phase at t = {t:.2} s").to_lowercase()
            }
            None => String::new(),
        };
        let (success, reason, detail, failed_in) = match result {
            Err(stop) => (false, Some(stop.reason), Some(stop.detail), Some(self.phase)),
            Ok(()) => {
                let lag_phase = self.slip.map(|s| s.0).or(Some(Phase::Hold));
                if gain >= self.config.success_height_m && pads >= self.config.min_pads_in_contact {
                    (true, None, None, None)
                } else if pads == 0 {
                    let d = format!("no pad touches the object at the end; it ends {gain:.3} m above its rest{slip}");
                    (false, Some(FailureReason::Dropped), Some(d), lag_phase)
                } else {
                    let d = format!(
                        "the object ends {gain:.3} m above its rest (needs {:.3}), touched by {pads} pads{slip}",
                        self.config.success_height_m
                    );
                    (false, Some(FailureReason::Slipped), Some(d), lag_phase)
                }
            }
        };
        GraspOutcome {
            success,
            reason,
            detail,
            failed_in,
            grasp: None,
            phase_s: self.phase_s,
            sim_time_s: self.sim.time() - start_time,
            height_gain_m: gain,
            pads_in_contact: pads,
            grasp_pressure_pa: grasp_pressure,
            timings_s: WallTimings::default(),
            trace: self.trace.take(),
        }
    }

    fn pads_touching(&self) -> usize {
        let f = self.contacts.pad_object_forces(self.sim.data());
        f.iter().filter(|&&v| v > self.config.pad_contact_n).count()
    }

    fn run_phases(
        &mut self,
        plan: &GraspPlan,
        servo: &mut ServoFeedforward,
        planner: &mut GraspPlanner,
        grasp_pressure: &mut Option<f64>,
    ) -> Result<(), Stop> {
        let cfg = self.config;
        let dt = self.sim.timestep();
        let pre = plan.preshape.joints();
        servo.set_hand_q(&pre);

        // 1. Reach, opening the hand on the way.
        self.phase = Phase::Reach;
        self.follow(&plan.reach, servo, true, &mut |r| posture_command(&r.hand_q(), &pre))?;
        let hold_pre = servo.command(&plan.reach, plan.reach.len()).unwrap_or(plan.q_pregrasp);
        let mut waited = 0.0;
        while (0..7).any(|i| (self.hand_q()[i] - pre[i]).abs() > PRESHAPE_TOLERANCE) {
            if waited > PRESHAPE_WAIT_S {
                return Err(Stop {
                    reason: FailureReason::Timeout,
                    detail: format!("the hand did not reach its preshape within {PRESHAPE_WAIT_S} s"),
                });
            }
            let cmd = posture_command(&self.hand_q(), &pre);
            self.step(&hold_pre, &cmd)?;
            self.collision_check()?;
            waited += dt;
        }

        // 2. Straight approach.
        self.phase = Phase::Approach;
        self.follow(&plan.approach, servo, true, &mut |r| posture_command(&r.hand_q(), &pre))?;
        let hold_grasp = servo.command(&plan.approach, plan.approach.len()).unwrap_or(plan.q_grasp);

        // 3. Close with force feedback until the pressure threshold.
        self.phase = Phase::Close;
        let law = ForceFeedback {
            gain_rad_s_per_n: cfg.finger_gain_rad_s_per_n,
            desired_force_n: cfg.desired_force_n,
            preshape: plan.preshape,
        };
        let closing = plan.preshape.closing_joints();
        let upper: [f64; 7] = {
            let m = &self.sim.scene().model;
            let idx = &self.sim.scene().index;
            let range = m.jnt_range();
            let jnt = m.actuator_trnid();
            std::array::from_fn(|i| range[jnt[idx.hand_actuator[i]][0] as usize][1])
        };
        let mut t_close = 0.0;
        let mut above_s = 0.0;
        loop {
            let tactile = self.sim.tactile();
            let total = tactile.total_pressure();
            above_s = if total > cfg.grasp_pressure_pa { above_s + dt } else { 0.0 };
            if above_s > 0.0 && above_s + 0.5 * dt >= cfg.grasp_confirm_s {
                *grasp_pressure = Some(total);
                break;
            }
            let q = self.hand_q();
            if (0..7).filter(|&i| closing[i]).all(|i| q[i] >= upper[i] - CLOSED_TOLERANCE) {
                return Err(Stop {
                    reason: FailureReason::ClosedOnNothing,
                    detail: "the fingers closed fully without reaching the pressure threshold".into(),
                });
            }
            if t_close > cfg.closing_timeout_s {
                let touching = self.pads_touching();
                return Err(if touching == 0 {
                    Stop {
                        reason: FailureReason::ClosedOnNothing,
                        detail: format!(
                            "no pad touches the object after {:.1} s of closing ({:.0} Pa in total)",
                            cfg.closing_timeout_s, total
                        ),
                    }
                } else {
                    Stop {
                        reason: FailureReason::Timeout,
                        detail: format!(
                            "{touching} pads touch the object but the pressure stayed at {total:.0} Pa < {:.0} Pa for {:.1} s",
                            cfg.grasp_pressure_pa, cfg.closing_timeout_s
                        ),
                    }
                });
            }
            let cmd = law.closing(&tactile, &q);
            self.step(&hold_grasp, &cmd)?;
            t_close += dt;
        }
        for _ in 0..(GRIP_SETTLE_S / dt).round() as usize {
            let cmd = law.holding(&self.hand_q());
            self.step(&hold_grasp, &cmd)?;
        }
        if self.pads_touching() == 0 {
            return Err(Stop {
                reason: FailureReason::ClosedOnNothing,
                detail: "the pads reached the pressure threshold without touching the object (on each other)".into(),
            });
        }

        // 4. Lift straight up from where the arm is, then hold.
        self.phase = Phase::Lift;
        let q_now = self.sim.arm_q();
        let from = planner.ik().forward_kinematics(&q_now);
        let to = Translation3::new(0.0, 0.0, cfg.lift_m) * from;
        let lift = cartesian_line(planner.ik(), &from, &to, &q_now, cfg.lift_speed_m_s, dt)
            .map_err(|e| Stop { reason: FailureReason::Unreachable, detail: format!("lift from the grasp: {e}") })?;
        self.lift_reference = Some((from.translation.z, self.sim.object_pose(self.object).translation.z));
        self.follow(&lift, servo, false, &mut |r| law.holding(&r.hand_q()))?;
        self.phase = Phase::Hold;
        let top = servo.command(&lift, lift.len()).unwrap_or(q_now);
        for _ in 0..(cfg.hold_s.max(0.0) / dt).round() as usize {
            let cmd = law.holding(&self.hand_q());
            self.step(&top, &cmd)?;
        }
        Ok(())
    }
}
