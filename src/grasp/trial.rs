//! One grasp trial: plan from the believed pose, reach, approach, close with force feedback,
//! lift, hold, judge. Every failure is an outcome with a reason; nothing panics.
//!
//! The phases are data: a list of [`TrialPhase`]s that runs in order ([`default_phases`]), and
//! that a protocol extends with its own ([`GraspExecutor::phases_mut`]). The default ones,
//! all tracked at the simulation rate with [`ServoFeedforward`]:
//! 1. `reach`: Ruckig joint motion from the start to the pre-grasp while the hand opens to its
//!    preshape;
//! 2. `approach`: the straight line to the grasp — any robot contact with the table or object
//!    so far is `collision_before_closing`;
//! 3. `close`: at the closing speed until contact, then the regulated grip ([`super::grip`])
//!    until every grasping finger is on its force target; the grip stays regulated from then on;
//! 4. `lift`: straight up (re-planned from where the arm is), then `hold` at the top.
//!
//! Candidates come from a [`GraspPlanner`] (the one `grasp.planner` names by default).
//!
//! Success: at the end of every protocol stage (lift, hold and what a [`Protocol`] adds) the
//! object is at least `success_height_m` above where it rested and at least
//! `min_pads_in_contact` pads touch it; the first stage where it is not is `failed_in`.
//!
//! [`Protocol`]: super::protocol::Protocol

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Translation3, Vector3};
use serde::Serialize;

use super::cartesian::cartesian_line;
use super::config::GraspConfig;
use super::fingers::posture_command;
use super::grip::{GripRegulator, SlipEvent, capped_target_n, edge_pinch_need_n, grip_target_n};
use super::hand::{FingerSet, Preshape};
use super::planner::{GraspPlan, MotionPlanner, PlanError};
use super::protocol::Stage;
use super::servo::ServoFeedforward;
use super::slide::{SlidePlan, SlideRecord, plan_slide};
use super::strategy::{ConfiguredPlanner, GraspPlanner, GraspRequest, RankedGrasps};
use super::synthesis::{GraspMode, GraspQuality};
use super::trajectory::JointTrajectory;
use crate::geometry::Pose;
use crate::sim::physics::{Physics, SimError};
use crate::sim::tactile::Tactile;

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
    /// never reached its force target).
    Timeout,
    /// MuJoCo reported an instability or a non-finite state.
    SimulationError,
    /// The request itself is unusable (no such object, non-finite believed pose).
    InvalidInput,
}

/// A phase of a trial, by name (`reach`, `approach`, `close`, `lift`, `hold`, or a
/// protocol's own). Serialises as its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Phase(pub &'static str);

impl Phase {
    /// A slide of the object to the table's edge before the grasp ([`super::slide`]).
    pub const SLIDE: Phase = Phase("slide");
    /// Joint motion to the pre-grasp, hand opening.
    pub const REACH: Phase = Phase("reach");
    /// Straight line to the grasp.
    pub const APPROACH: Phase = Phase("approach");
    /// Fingers closing under force feedback.
    pub const CLOSE: Phase = Phase("close");
    /// Straight lift.
    pub const LIFT: Phase = Phase("lift");
    /// Holding at the top.
    pub const HOLD: Phase = Phase("hold");
    /// Sideways and back ([`crate::grasp::protocol::Transport`]).
    pub const TRANSPORT: Phase = Phase("transport");
    /// Pushes on the object ([`crate::grasp::protocol::Disturbance`]).
    pub const DISTURBANCE: Phase = Phase("disturbance");
    /// A wrist shake ([`crate::grasp::protocol::Shake`]).
    pub const SHAKE: Phase = Phase("shake");
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

impl Serialize for Phase {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0)
    }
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
    /// The planner that proposed it (`synthesis`, `annotated`, ...).
    #[serde(default)]
    pub planner: String,
    /// Its mode for a synthesised grasp (`pinch`, `tripod`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<GraspMode>,
    /// Its quality for a synthesised grasp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<GraspQuality>,
    /// The contacts it was planned for, model frame, metres (synthesised grasps).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub planned_contacts: Vec<[f64; 3]>,
    /// Candidates left after each of the planner's filters, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub filters: Vec<(String, usize)>,
    /// Candidates the motion planner rejected before this one, by filter.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub rejected: BTreeMap<String, usize>,
    /// The slide to the table's edge that came before it, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slide: Option<SlideRecord>,
}

/// Simulated duration of each phase, seconds (0 for phases not reached).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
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
    /// Phases a protocol added, by name.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub extra: BTreeMap<String, f64>,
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
    /// The grip's per-finger force target, newton (0 before closing).
    pub grip_target_n: f64,
    /// Mean normal force over the grasping fingers, newton.
    pub grip_measured_n: f64,
    /// The object's true pose.
    pub object_pose: PoseRecord,
}

/// One tactile pad's reading.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct PadReading {
    /// Normal force, newton.
    pub force_n: f64,
    /// Taxels with any pressure.
    pub active_taxels: usize,
    /// Highest taxel pressure, pascal.
    pub peak_pa: f64,
}

impl PadReading {
    /// Every pad of a tactile reading.
    pub fn of(t: &Tactile) -> Vec<PadReading> {
        (0..t.pad_force.len())
            .map(|p| PadReading {
                force_n: t.pad_force[p],
                active_taxels: t.active_taxels(p),
                peak_pa: t.pressure[p].iter().flatten().fold(0.0, |m, &v| f64::max(m, v)),
            })
            .collect()
    }
}

/// The object's motion in the hand (the TCP frame) over the hold.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct HandDrift {
    /// Translation of the object's origin, metres.
    pub translation_m: f64,
    /// Rotation angle, radians.
    pub rotation_rad: f64,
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
    /// The protocol stages survived, in order (lift, hold, …): each ended with the object
    /// held ([`crate::grasp::protocol`]).
    pub stages_passed: Vec<Phase>,
    /// Mean total pad normal force per phase, newton: the grip over the stages.
    pub grip_force_n: BTreeMap<String, f64>,
    /// Mean per-finger grip target per phase, newton (what the regulator commanded).
    pub grip_target_n: BTreeMap<String, f64>,
    /// Mean per-finger normal force per phase, newton (what the pads measured).
    pub grip_measured_n: BTreeMap<String, f64>,
    /// The grip target first set from the believed mass, newton per finger.
    pub grip_initial_target_n: Option<f64>,
    /// Slips the pressure images showed, each answered by a higher target.
    pub slips: Vec<SlipEvent>,
    /// Slips that could not raise the grip (at its maximum, or a slip gain of 1).
    pub slips_unanswered: usize,
    /// Each pad at the end of the hold (`None` if the hold was not reached).
    pub pads_at_hold: Option<Vec<PadReading>>,
    /// How far the object moved in the hand from the grip's declaration to the end of the hold
    /// (`None` if the hold was not reached).
    pub hold_drift: Option<HandDrift>,
    /// Where each grasping finger touched the object when the grip was declared, object
    /// model frame at its true pose, metres (the force-weighted mean over the finger's pads).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub achieved_contacts: Vec<[f64; 3]>,
    /// For each planned contact of a synthesised grasp, the distance to the nearest achieved
    /// one, metres.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub contact_error_m: Vec<f64>,
    /// How far a slide before the grasp moved the object, world frame, metres (against the
    /// slide's planned displacement in `grasp.slide`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slid_m: Option<[f64; 3]>,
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
            stages_passed: Vec::new(),
            grip_force_n: BTreeMap::new(),
            grip_target_n: BTreeMap::new(),
            grip_measured_n: BTreeMap::new(),
            grip_initial_target_n: None,
            slips: Vec::new(),
            slips_unanswered: 0,
            pads_at_hold: None,
            hold_drift: None,
            achieved_contacts: Vec::new(),
            contact_error_m: Vec::new(),
            slid_m: None,
            timings_s: WallTimings::default(),
            trace: None,
        }
    }
}

/// Grasps object `object` of `world`, believed at `believed_world_from_model`, with the
/// planner `config.planner` names ([`ConfiguredPlanner`]). The object must already rest on the table; the arm
/// starts where it is (normally home). A convenience over [`GraspExecutor`], which keeps
/// the planner's scratch data across trials.
pub fn execute_grasp(
    world: &mut dyn Physics,
    object: usize,
    believed_world_from_model: &Pose,
    config: &GraspConfig,
) -> GraspOutcome {
    let mut exec = GraspExecutor::new(world);
    exec.execute(world, object, believed_world_from_model, config)
}

/// Runs grasp trials in one world, reusing its planners and servo model.
pub struct GraspExecutor {
    planner: Box<dyn GraspPlanner>,
    motion: MotionPlanner,
    servo: ServoFeedforward,
    phases: Vec<Box<dyn TrialPhase>>,
}

impl std::fmt::Debug for GraspExecutor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let phases: Vec<&str> = self.phases.iter().map(|p| p.phase().0).collect();
        f.debug_struct("GraspExecutor").field("planner", &self.planner.name()).field("phases", &phases).finish()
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
/// Longest the slide's end is held for the hand to catch up with it, seconds.
const SLIDE_SETTLE_S: f64 = 2.0;
/// The slide has ended when the hand is this close to where it was planned to, metres.
const SLIDE_END_TOLERANCE_M: f64 = 0.001;
/// Integral gain on the joint error at the slide's end, per second.
const SLIDE_INTEGRAL_GAIN_PER_S: f64 = 4.0;
/// The object lagging the hand by this much during lift or hold counts as slipping, metres.
const SLIP_LAG_M: f64 = 0.02;

impl GraspExecutor {
    /// An executor for a world's robot, with the configured planner ([`ConfiguredPlanner`])
    /// and [`default_phases`].
    pub fn new(world: &dyn Physics) -> Self {
        GraspExecutor {
            planner: Box::new(ConfiguredPlanner::default()),
            motion: MotionPlanner::new(world),
            servo: ServoFeedforward::new(world.robot_model()),
            phases: default_phases(),
        }
    }

    /// The same executor with another source of candidate grasps.
    pub fn with_planner(mut self, planner: Box<dyn GraspPlanner>) -> Self {
        self.planner = planner;
        self
    }

    /// The candidate source.
    pub fn grasp_planner(&self) -> &dyn GraspPlanner {
        self.planner.as_ref()
    }

    /// The motion planner (IK, openings, trajectories).
    pub fn planner(&mut self) -> &mut MotionPlanner {
        &mut self.motion
    }

    /// The phases, in the order they run: push, insert or replace to change the protocol.
    pub fn phases_mut(&mut self) -> &mut Vec<Box<dyn TrialPhase>> {
        &mut self.phases
    }

    /// A trial with the executor's planner and no observer.
    pub fn execute(
        &mut self,
        world: &mut dyn Physics,
        object: usize,
        believed: &Pose,
        config: &GraspConfig,
    ) -> GraspOutcome {
        self.execute_with(world, object, believed, config, &mut |_, _| {})
    }

    /// A trial; `observer` sees every control step as it happens (for live visualisation),
    /// whether or not the trace is recorded.
    pub fn execute_with(
        &mut self,
        world: &mut dyn Physics,
        object: usize,
        believed: &Pose,
        config: &GraspConfig,
        observer: &mut dyn FnMut(&dyn Physics, &TraceStep),
    ) -> GraspOutcome {
        let t0 = Instant::now();
        if let Err(e) = config.validate() {
            return GraspOutcome::failure(FailureReason::InvalidInput, format!("configuration: {e}"), None);
        }
        let mut ranked = RankedGrasps::default();
        let plan = match world.spec().objects.get(object) {
            None => Err(PlanError::InvalidInput(format!(
                "object {object} does not exist (the scene has {})",
                world.object_count()
            ))),
            Some((model, _)) => {
                let request = GraspRequest {
                    model,
                    world_from_model: believed,
                    table_top_z: world.table_top_z(),
                    home_palm: self.motion.home_palm(),
                    config,
                };
                ranked = self.planner.plan(&request);
                self.motion.plan_ranked(&*world, object, believed, &ranked, config)
            }
        };
        // Nothing reachable where it lies: slide it to the table's edge and pinch the overhang.
        let mut slide: Option<SlidePlan> = None;
        let plan = match plan {
            Err(PlanError::Unreachable { candidates, reason }) if config.slide_to_edge => {
                match plan_slide(&mut self.motion, &*world, object, believed, config) {
                    Ok((s, p, r)) => {
                        slide = Some(s);
                        ranked = RankedGrasps { planner: Some("slide".into()), ..r };
                        Ok(p)
                    }
                    Err(e) => Err(PlanError::Unreachable { candidates, reason: format!("{reason}; {e}") }),
                }
            }
            other => other,
        };
        let planner_name = ranked.planner.clone().unwrap_or_else(|| self.planner.name_for(config));
        let planning = t0.elapsed().as_secs_f64();
        let mut outcome = match plan {
            Err(PlanError::InvalidInput(d)) => GraspOutcome::failure(FailureReason::InvalidInput, d, None),
            Err(e @ PlanError::Unreachable { .. }) => {
                GraspOutcome::failure(FailureReason::Unreachable, e.to_string(), None)
            }
            Ok(plan) => {
                let t1 = Instant::now();
                let record = slide.as_ref().map(|s| s.record.clone());
                let slid = slide.is_some();
                if let Some(s) = slide {
                    self.phases.insert(0, Box::new(Slide { plan: s }));
                }
                let mut run = PhaseRun::new(world, object, config, observer, &plan, &mut self.servo, &mut self.motion);
                let mut o = run.execute(&mut self.phases);
                if slid {
                    self.phases.remove(0);
                }
                let mut grasp = chosen(&plan, &ranked, planner_name);
                grasp.slide = record;
                o.contact_error_m = grasp
                    .planned_contacts
                    .iter()
                    .filter(|_| !o.achieved_contacts.is_empty())
                    .map(|p| {
                        let p = Point3::from(*p);
                        o.achieved_contacts.iter().map(|a| (Point3::from(*a) - p).norm()).fold(f64::INFINITY, f64::min)
                    })
                    .collect();
                o.grasp = Some(grasp);
                o.timings_s.execution = t1.elapsed().as_secs_f64();
                o
            }
        };
        outcome.timings_s.planning = planning;
        outcome.timings_s.total = t0.elapsed().as_secs_f64();
        outcome
    }
}

fn chosen(plan: &GraspPlan, ranked: &RankedGrasps, planner: String) -> ChosenGrasp {
    let c = &plan.candidate;
    let synthesized = ranked.synthesized.get(c.annotation);
    ChosenGrasp {
        planner,
        mode: synthesized.map(|g| g.mode),
        quality: synthesized.map(|g| g.quality),
        planned_contacts: synthesized.map(|g| g.contacts.clone()).unwrap_or_default(),
        filters: ranked.filters.stages.clone(),
        rejected: plan.rejected.clone(),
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
        slide: None,
    }
}

/// Why a phase stopped the trial early.
#[derive(Clone, Debug, PartialEq)]
pub struct Stop {
    /// The failure.
    pub reason: FailureReason,
    /// What happened, for people.
    pub detail: String,
}

impl From<SimError> for Stop {
    fn from(e: SimError) -> Self {
        Stop { reason: FailureReason::SimulationError, detail: e.to_string() }
    }
}

/// One stage of a trial's execution.
pub trait TrialPhase: Send {
    /// The phase's name, as recorded in traces and failures.
    fn phase(&self) -> Phase;
    /// Runs the phase to its end; an error ends the trial with its reason.
    fn run(&mut self, run: &mut PhaseRun<'_>) -> Result<(), Stop>;
}

/// The default phases: reach, approach, close, lift, hold.
pub fn default_phases() -> Vec<Box<dyn TrialPhase>> {
    super::protocol::Protocol::paper().phases()
}

/// The state of one running trial, as the phases see it.
pub struct PhaseRun<'a> {
    world: &'a mut dyn Physics,
    object: usize,
    config: &'a GraspConfig,
    observer: &'a mut dyn FnMut(&dyn Physics, &TraceStep),
    plan: &'a GraspPlan,
    /// The servo feed-forward (its scratch hand follows the preshape).
    pub servo: &'a mut ServoFeedforward,
    /// The motion planner (IK for re-planned motions).
    pub motion: &'a mut MotionPlanner,
    trace: Option<Vec<TraceStep>>,
    phase: Phase,
    phase_s: PhaseTimes,
    /// While lifting: the TCP's and the object's starting heights.
    lift_reference: Option<(f64, f64)>,
    /// When the object first lagged the hand by [`SLIP_LAG_M`].
    slip: Option<(Phase, f64)>,
    /// The object's height when the trial began (what "held" is measured from).
    rest_z: f64,
    /// Per phase: the summed total pad force, grip target and per-finger force, and the steps.
    grip_sums: BTreeMap<&'static str, ([f64; 3], usize)>,
    /// The regulated grip.
    pub grip: GripRegulator,
    initial_target: f64,
    /// The grip is declared (slip watching and the target are live).
    gripped: bool,
    /// The pads as the last step left them (read once per step: the images are not free).
    tactile: Tactile,
    /// The arm's servo target where the last motion ended (the next phase holds it).
    pub arm_hold: [f64; 7],
    /// Total pad pressure when the grasp was declared, Pa.
    pub grasp_pressure: Option<f64>,
    /// Each grasping finger's contact when the grip was declared, model frame.
    achieved_contacts: Vec<[f64; 3]>,
    /// The object in the TCP frame when the grip was declared.
    tcp_from_object_at_grip: Option<Pose>,
    /// How far a slide before the grasp moved the object, world frame.
    slid: Option<Vector3<f64>>,
}

impl<'a> PhaseRun<'a> {
    fn new(
        world: &'a mut dyn Physics,
        object: usize,
        config: &'a GraspConfig,
        observer: &'a mut dyn FnMut(&dyn Physics, &TraceStep),
        plan: &'a GraspPlan,
        servo: &'a mut ServoFeedforward,
        motion: &'a mut MotionPlanner,
    ) -> Self {
        let arm_hold = world.arm_q();
        let rest_z = world.object_pose(object).translation.z;
        // The believed mass: the model's, not the simulated (scaled) one.
        let believed_mass = world.spec().objects.get(object).map_or(0.0, |(m, _)| m.mass);
        let fingers = plan.preshape.fingers;
        let target = match plan.edge_patch_m {
            Some(patch) => {
                capped_target_n(config, fingers, edge_pinch_need_n(config, believed_mass, plan.weight_lever_m, patch))
            }
            None => grip_target_n(config, believed_mass, fingers, plan.weight_lever_m),
        };
        let grip = GripRegulator::new(config, plan.preshape, target);
        let tactile = world.tactile();
        PhaseRun {
            world,
            object,
            config,
            observer,
            plan,
            servo,
            motion,
            trace: config.record.then(Vec::new),
            phase: Phase::REACH,
            phase_s: PhaseTimes::default(),
            lift_reference: None,
            slip: None,
            rest_z,
            grip_sums: BTreeMap::new(),
            grip,
            initial_target: target,
            gripped: false,
            tactile,
            arm_hold,
            grasp_pressure: None,
            achieved_contacts: Vec::new(),
            tcp_from_object_at_grip: None,
            slid: None,
        }
    }

    /// The world.
    pub fn world(&self) -> &dyn Physics {
        &*self.world
    }

    /// The world, to change (a disturbance protocol pushes the object).
    pub fn world_mut(&mut self) -> &mut dyn Physics {
        &mut *self.world
    }

    /// The object grasped.
    pub fn object(&self) -> usize {
        self.object
    }

    /// The trial's configuration.
    pub fn config(&self) -> &GraspConfig {
        self.config
    }

    /// The planned grasp.
    pub fn plan(&self) -> &GraspPlan {
        self.plan
    }

    /// The regulated grip's hand command for this step; once the grip is declared, a slip
    /// the pressure images show raises its target first.
    pub fn grip_command(&mut self) -> [f64; 7] {
        if self.gripped {
            let (phase, time) = (self.phase.0, self.world.time());
            self.grip.watch(&self.tactile, phase, time);
        }
        self.grip.command(&self.tactile, &self.hand_q())
    }

    /// The pads' reading after the last step.
    pub fn tactile(&self) -> &Tactile {
        &self.tactile
    }

    /// Declares the grip: from now on slips are watched against the current pressure images.
    pub fn declare_grip(&mut self) {
        self.grip.reference(&self.tactile);
        let q = self.hand_q();
        self.grip.hold_centre_at(&q);
        self.gripped = true;
        let points = self.world.pad_object_contacts(self.object);
        let forces = self.world.pad_object_forces(self.object);
        let model_from_world = self.world.object_pose(self.object).inverse();
        self.tcp_from_object_at_grip = Some(self.world.tcp_pose().inverse() * self.world.object_pose(self.object));
        let closing = self.plan.preshape.fingers.closing();
        self.achieved_contacts = (0..3)
            .filter(|&f| closing[f])
            .filter_map(|f| {
                let (mut sum, mut total) = (Vector3::zeros(), 0.0);
                for pad in [2 * f, 2 * f + 1] {
                    if let Some(p) = points[pad] {
                        sum += p.coords * forces[pad];
                        total += forces[pad];
                    }
                }
                (total > 0.0).then(|| {
                    let p = model_from_world * Point3::from(sum / total);
                    [p.x, p.y, p.z]
                })
            })
            .collect();
    }

    /// Hand joints in actuator order.
    pub fn hand_q(&self) -> [f64; 7] {
        let q = self.world.hand_q();
        std::array::from_fn(|i| q[i])
    }

    /// One control step: command, step, record.
    pub fn step(&mut self, arm_target: &[f64; 7], hand: &[f64; 7]) -> Result<(), SimError> {
        self.world.set_arm_target(arm_target);
        self.world.set_hand_velocity(hand);
        let r = self.world.step(1);
        self.tactile = self.world.tactile();
        let tactile = &self.tactile;
        let step = TraceStep {
            time_s: self.world.time(),
            phase: self.phase,
            arm_q: self.world.arm_q(),
            arm_target: *arm_target,
            hand_q: self.hand_q(),
            finger_command: *hand,
            total_pressure_pa: tactile.total_pressure(),
            pad_force_n: tactile.pad_force,
            grip_target_n: if self.phase == Phase::REACH || self.phase == Phase::APPROACH {
                0.0
            } else {
                self.grip.target_n
            },
            grip_measured_n: self.grip.measured_n(tactile),
            object_pose: PoseRecord::from(&self.world.object_pose(self.object)),
        };
        let sums = self.grip_sums.entry(self.phase.0).or_default();
        sums.0[0] += tactile.pad_force.iter().sum::<f64>();
        sums.0[1] += step.grip_target_n;
        sums.0[2] += step.grip_measured_n;
        sums.1 += 1;
        (self.observer)(&*self.world, &step);
        if let Some(t) = &mut self.trace {
            t.push(step);
        }
        let dt = self.world.timestep();
        let slot = match self.phase {
            Phase::REACH => &mut self.phase_s.reach,
            Phase::APPROACH => &mut self.phase_s.approach,
            Phase::CLOSE => &mut self.phase_s.close,
            Phase::LIFT => &mut self.phase_s.lift,
            Phase::HOLD => &mut self.phase_s.hold,
            Phase(other) => self.phase_s.extra.entry(other.to_string()).or_default(),
        };
        *slot += dt;
        if let (Some((tcp_z0, object_z0)), None) = (self.lift_reference, self.slip) {
            let hand_gain = self.world.tcp_pose().translation.z - tcp_z0;
            let gain = self.world.object_pose(self.object).translation.z - object_z0;
            if hand_gain - gain > SLIP_LAG_M {
                self.slip = Some((self.phase, self.world.time()));
            }
        }
        r
    }

    /// A failure if the robot touches the table or the object harder than the configured force.
    pub fn collision_check(&self) -> Result<(), Stop> {
        match self.world.robot_collision(self.object, self.config.collision_n) {
            None => Ok(()),
            Some(c) => Err(Stop {
                reason: FailureReason::CollisionBeforeClosing,
                detail: format!("{} touched the {:?} with {:.2} N before closing", c.robot_body, c.obstacle, c.force_n)
                    .to_lowercase(),
            }),
        }
    }

    /// Follows a trajectory; `hand` gives the hand command from the run.
    pub fn follow(
        &mut self,
        traj: &JointTrajectory,
        check_collisions: bool,
        hand: &mut dyn FnMut(&mut Self) -> [f64; 7],
    ) -> Result<(), Stop> {
        for k in 0..traj.len().saturating_sub(1) {
            let target = self.servo.command(traj, k).unwrap_or_else(|| self.world.arm_q());
            let cmd = hand(self);
            self.step(&target, &cmd)?;
            if check_collisions {
                self.collision_check()?;
            }
        }
        Ok(())
    }

    /// Holds the arm at `target` and the grip regulated for `seconds` (rounded to steps).
    pub fn hold_still(&mut self, target: &[f64; 7], seconds: f64) -> Result<(), SimError> {
        for _ in 0..(seconds.max(0.0) / self.world.timestep()).round() as usize {
            let cmd = self.grip_command();
            self.step(target, &cmd)?;
        }
        Ok(())
    }

    /// Starts watching for the object lagging the hand (from now on).
    pub fn watch_slip(&mut self, tcp_z: f64) {
        self.lift_reference = Some((tcp_z, self.world.object_pose(self.object).translation.z));
    }

    /// Pads touching the object harder than the configured contact force.
    pub fn pads_touching(&self) -> usize {
        let f = self.world.pad_object_forces(self.object);
        f.iter().filter(|&&v| v > self.config.pad_contact_n).count()
    }

    /// Whether the object is held: at least `success_height_m` above where it rested and
    /// touched by at least `min_pads_in_contact` pads; otherwise the failure, `Dropped` when no
    /// pad touches it and `Slipped` when some still do.
    pub fn held(&self) -> Result<(), Stop> {
        let gain = self.world.object_pose(self.object).translation.z - self.rest_z;
        let pads = self.pads_touching();
        if gain >= self.config.success_height_m && pads >= self.config.min_pads_in_contact {
            return Ok(());
        }
        let slip = match self.slip {
            Some((phase, t)) => {
                format!("; it began to lag the hand in the {phase} phase at t = {t:.2} s").to_lowercase()
            }
            None => String::new(),
        };
        Err(if pads == 0 {
            Stop {
                reason: FailureReason::Dropped,
                detail: format!("no pad touches the object; it is {gain:.3} m above its rest{slip}"),
            }
        } else {
            Stop {
                reason: FailureReason::Slipped,
                detail: format!(
                    "the object is {gain:.3} m above its rest (needs {:.3}), touched by {pads} pads{slip}",
                    self.config.success_height_m
                ),
            }
        })
    }

    /// How far the object has moved in the hand since the grip was declared.
    fn drift_in_hand(&self) -> Option<HandDrift> {
        let at_grip = self.tcp_from_object_at_grip?;
        let now = self.world.tcp_pose().inverse() * self.world.object_pose(self.object);
        let d = at_grip.inverse() * now;
        Some(HandDrift {
            translation_m: (now.translation.vector - at_grip.translation.vector).norm(),
            rotation_rad: d.rotation.angle(),
        })
    }

    /// Per phase, the mean of grip sum `k` (0 total pad force, 1 target, 2 per-finger force).
    fn phase_means(&self, k: usize) -> BTreeMap<String, f64> {
        self.grip_sums.iter().map(|(p, (sums, n))| (p.to_string(), sums[k] / (*n).max(1) as f64)).collect()
    }

    fn execute(&mut self, phases: &mut [Box<dyn TrialPhase>]) -> GraspOutcome {
        let start_time = self.world.time();
        let rest_z = self.rest_z;
        let mut result = Ok(());
        let mut stages_passed = Vec::new();
        let mut pads_at_hold = None;
        let mut hold_drift = None;
        for phase in phases.iter_mut() {
            self.phase = phase.phase();
            // A protocol stage counts only if the object is still held at its end.
            result = phase.run(self).and_then(|()| match Stage::of_phase(self.phase) {
                Some(_) => self.held(),
                None => Ok(()),
            });
            if self.phase == Phase::HOLD {
                pads_at_hold = Some(PadReading::of(&self.tactile));
                hold_drift = self.drift_in_hand();
            }
            if result.is_err() {
                break;
            }
            if Stage::of_phase(self.phase).is_some() {
                stages_passed.push(self.phase);
            }
        }
        // Phase lists without a protocol stage are judged once, at the end (as after hold).
        if result.is_ok() && stages_passed.is_empty() {
            result = self.held();
            if result.is_err() {
                self.phase = self.slip.map_or(Phase::HOLD, |s| s.0);
            }
        }
        let gain = self.world.object_pose(self.object).translation.z - rest_z;
        let pads = self.pads_touching();
        let (success, reason, detail, failed_in) = match result {
            Err(stop) => (false, Some(stop.reason), Some(stop.detail), Some(self.phase)),
            Ok(()) => (true, None, None, None),
        };
        GraspOutcome {
            success,
            reason,
            detail,
            failed_in,
            grasp: None,
            phase_s: self.phase_s.clone(),
            sim_time_s: self.world.time() - start_time,
            height_gain_m: gain,
            pads_in_contact: pads,
            grasp_pressure_pa: self.grasp_pressure,
            stages_passed,
            grip_force_n: self.phase_means(0),
            grip_target_n: self.phase_means(1),
            grip_measured_n: self.phase_means(2),
            grip_initial_target_n: Some(self.initial_target),
            slips: self.grip.slips.clone(),
            slips_unanswered: self.grip.slips_unanswered,
            pads_at_hold,
            hold_drift,
            achieved_contacts: self.achieved_contacts.clone(),
            contact_error_m: Vec::new(),
            slid_m: self.slid.map(|v| [v.x, v.y, v.z]),
            timings_s: WallTimings::default(),
            trace: self.trace.take(),
        }
    }
}

/// Joint motion to the pre-grasp while the hand opens, then waiting for the preshape.
#[derive(Clone, Copy, Debug, Default)]
pub struct Reach;

impl TrialPhase for Reach {
    fn phase(&self) -> Phase {
        Phase::REACH
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let plan = r.plan;
        let pre = plan.preshape.joints();
        r.servo.set_hand_q(&pre);
        r.follow(&plan.reach, true, &mut |r| posture_command(&r.hand_q(), &pre))?;
        let hold_pre = r.servo.command(&plan.reach, plan.reach.len()).unwrap_or(plan.q_pregrasp);
        r.arm_hold = hold_pre;
        wait_for_preshape(r, &hold_pre, &pre)
    }
}

/// Waits, the arm held at `hold`, until the hand reaches `pre` (a timeout after
/// [`PRESHAPE_WAIT_S`]).
fn wait_for_preshape(r: &mut PhaseRun<'_>, hold: &[f64; 7], pre: &[f64; 7]) -> Result<(), Stop> {
    let dt = r.world.timestep();
    let mut waited = 0.0;
    while (0..7).any(|i| (r.hand_q()[i] - pre[i]).abs() > PRESHAPE_TOLERANCE) {
        if waited > PRESHAPE_WAIT_S {
            let q = r.hand_q();
            let off: Vec<String> = (0..7)
                .filter(|&i| (q[i] - pre[i]).abs() > PRESHAPE_TOLERANCE)
                .map(|i| format!("{} at {:.2} for {:.2} rad", crate::sim::spec::HAND_ACTUATORS[i], q[i], pre[i]))
                .collect();
            return Err(Stop {
                reason: FailureReason::Timeout,
                detail: format!("the hand did not reach its preshape within {PRESHAPE_WAIT_S} s ({})", off.join(", ")),
            });
        }
        let cmd = posture_command(&r.hand_q(), pre);
        r.step(hold, &cmd)?;
        r.collision_check()?;
        waited += dt;
    }
    Ok(())
}

/// The slide to the table's edge ([`super::slide`]): down behind the object, the push, and
/// up; the grasp's own phases follow.
pub struct Slide {
    /// The planned slide.
    pub plan: SlidePlan,
}

impl TrialPhase for Slide {
    fn phase(&self) -> Phase {
        Phase::SLIDE
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let s = &self.plan;
        let start = r.world.object_pose(r.object).translation.vector;
        r.servo.set_hand_q(&s.hand);
        let keep_hand = |r: &mut PhaseRun<'_>| posture_command(&r.hand_q(), &s.hand);
        r.follow(&s.reach, true, &mut |r| keep_hand(r))?;
        let above = r.servo.command(&s.reach, s.reach.len()).unwrap_or_else(|| r.world.arm_q());
        wait_for_preshape(r, &above, &s.hand)?;
        // From here the fingers touch the object on purpose: no collision checks.
        r.follow(&s.descend, false, &mut |r| keep_hand(r))?;
        r.follow(&s.push, false, &mut |r| keep_hand(r))?;
        // The servos yield to the object's friction (their stiffness times the lag is what it
        // takes to slide it), so the hand stops short; integrating the joint error carries it,
        // and the object, to where the slide was planned to end, which the regrasp counts on.
        let goal = *s.push.last_position().unwrap_or(&r.world.arm_q());
        let end = r.motion.ik().forward_kinematics(&goal).translation.vector;
        let mut target = r.servo.command(&s.push, s.push.len()).unwrap_or(goal);
        let dt = r.world.timestep();
        for _ in 0..(SLIDE_SETTLE_S / dt).round() as usize {
            let q = r.world.arm_q();
            let at = r.motion.ik().forward_kinematics(&q).translation.vector;
            if (end - at).norm() < SLIDE_END_TOLERANCE_M {
                break;
            }
            for i in 0..7 {
                target[i] += SLIDE_INTEGRAL_GAIN_PER_S * (goal[i] - q[i]) * dt;
            }
            let cmd = keep_hand(r);
            r.step(&target, &cmd)?;
        }
        r.follow(&s.rise, false, &mut |r| keep_hand(r))?;
        r.arm_hold = r.servo.command(&s.rise, s.rise.len()).unwrap_or_else(|| r.world.arm_q());
        r.slid = Some(r.world.object_pose(r.object).translation.vector - start);
        Ok(())
    }
}

/// The straight approach from the pre-grasp to the grasp.
#[derive(Clone, Copy, Debug, Default)]
pub struct Approach;

impl TrialPhase for Approach {
    fn phase(&self) -> Phase {
        Phase::APPROACH
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let plan = r.plan;
        let pre = plan.preshape.joints();
        r.follow(&plan.approach, true, &mut |r| posture_command(&r.hand_q(), &pre))?;
        r.arm_hold = r.servo.command(&plan.approach, plan.approach.len()).unwrap_or(plan.q_grasp);
        Ok(())
    }
}

/// Closing at the closing speed until contact, then on the regulated grip until every grasping
/// finger holds its force target, then a short settle.
#[derive(Clone, Copy, Debug, Default)]
pub struct Close;

impl TrialPhase for Close {
    fn phase(&self) -> Phase {
        Phase::CLOSE
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let cfg = r.config;
        let dt = r.world.timestep();
        let hold_grasp = r.arm_hold;
        let closing = r.plan.preshape.closing_joints();
        let upper = r.world.hand_upper_limits();
        let mut t_close = 0.0;
        let mut on_target_s = 0.0;
        loop {
            on_target_s = if r.grip.on_target(&r.tactile, cfg.grip_tolerance) { on_target_s + dt } else { 0.0 };
            if on_target_s > 0.0 && on_target_s + 0.5 * dt >= cfg.grasp_confirm_s {
                r.grasp_pressure = Some(r.tactile.total_pressure());
                break;
            }
            let q = r.hand_q();
            if (0..7).filter(|&i| closing[i]).all(|i| q[i] >= upper[i] - CLOSED_TOLERANCE) {
                return Err(Stop {
                    reason: FailureReason::ClosedOnNothing,
                    detail: "the fingers closed fully without reaching the grip force target".into(),
                });
            }
            if t_close > cfg.closing_timeout_s {
                let touching = r.pads_touching();
                let forces: Vec<String> = r.grip.finger_forces(&r.tactile).iter().map(|f| format!("{f:.2}")).collect();
                return Err(if touching == 0 {
                    Stop {
                        reason: FailureReason::ClosedOnNothing,
                        detail: format!("no pad touches the object after {:.1} s of closing", cfg.closing_timeout_s),
                    }
                } else {
                    let joints: Vec<String> =
                        (0..7).filter(|&i| closing[i]).map(|i| format!("{:.2}/{:.2}", q[i], upper[i])).collect();
                    Stop {
                        reason: FailureReason::Timeout,
                        detail: format!(
                            "{touching} pads touch the object but the fingers' forces [{}] N stayed off the {:.2} N target (±{:.0} %) for {:.1} s; closing joints at [{}] rad of their limits",
                            forces.join(", "),
                            r.grip.target_n,
                            100.0 * cfg.grip_tolerance,
                            cfg.closing_timeout_s,
                            joints.join(", ")
                        ),
                    }
                });
            }
            let cmd = r.grip.command(&r.tactile, &q);
            r.step(&hold_grasp, &cmd)?;
            t_close += dt;
        }
        r.declare_grip();
        r.hold_still(&hold_grasp, GRIP_SETTLE_S)?;
        if r.pads_touching() == 0 {
            return Err(Stop {
                reason: FailureReason::ClosedOnNothing,
                detail: "the fingers reached their force target without touching the object (on each other)".into(),
            });
        }
        Ok(())
    }
}

/// Straight up from where the arm is (re-planned), holding the grip.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lift;

impl TrialPhase for Lift {
    fn phase(&self) -> Phase {
        Phase::LIFT
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let cfg = r.config;
        let dt = r.world.timestep();
        let q_now = r.world.arm_q();
        let from = r.motion.ik().forward_kinematics(&q_now);
        let to = Translation3::new(0.0, 0.0, cfg.lift_m) * from;
        let lift = cartesian_line(r.motion.ik(), &from, &to, &q_now, cfg.lift_speed_m_s, dt)
            .map_err(|e| Stop { reason: FailureReason::Unreachable, detail: format!("lift from the grasp: {e}") })?;
        r.watch_slip(from.translation.z);
        r.follow(&lift, false, &mut |r| r.grip_command())?;
        r.arm_hold = r.servo.command(&lift, lift.len()).unwrap_or(q_now);
        Ok(())
    }
}

/// Holding still at the top for `hold_s`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Hold;

impl TrialPhase for Hold {
    fn phase(&self) -> Phase {
        Phase::HOLD
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let top = r.arm_hold;
        r.hold_still(&top, r.config.hold_s)?;
        Ok(())
    }
}
