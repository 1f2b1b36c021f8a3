//! Settings of one grasp trial.

use serde::{Deserialize, Serialize};

use super::hand::FingerChoice;

/// How the hand's orientation is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrientationMode {
    /// The paper's: the hand keeps its home orientation (palm parallel to the table, fingers
    /// down); only the grasp point's 3D position comes from the pose.
    Fixed,
    /// The grasp frame follows the estimated orientation too.
    #[default]
    Estimated,
}

crate::names::named_enum!(OrientationMode, "orientation", {
    OrientationMode::Fixed => "fixed",
    OrientationMode::Estimated => "estimated",
});

/// Where a trial's candidate grasps come from ([`super::strategy`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerKind {
    /// Synthesised from the model at the believed pose, for any object ([`super::synthesis`]).
    #[default]
    Synthesis,
    /// The paper objects' hand-made annotations (principal axes for any other object).
    Annotated,
    /// Principal axes of the point cloud, for every object.
    PrincipalAxes,
}

crate::names::named_enum!(PlannerKind, "grasp planner", {
    PlannerKind::Synthesis => "synthesis",
    PlannerKind::Annotated => "annotated",
    PlannerKind::PrincipalAxes => "principal_axes",
});

/// Everything a grasp trial can be tuned by. SI units; the defaults are the tested ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraspConfig {
    /// Where candidate grasps come from (a planner given to the executor overrides it).
    pub planner: PlannerKind,
    /// How the hand's orientation is chosen.
    pub orientation: OrientationMode,
    /// Fingers a grasp may close. Synthesis keeps only candidates of the chosen set; annotations
    /// made for another set are used only if none fits (`auto`: the two-finger pinch's).
    pub fingers: FingerChoice,
    /// The grip counts once every grasping finger has been within this fraction of its force
    /// target for [`Self::grasp_confirm_s`].
    pub grip_tolerance: f64,
    /// Time on target before the grip counts, seconds: a closing finger's impact spikes the
    /// force for a few milliseconds before any grip has built up.
    pub grasp_confirm_s: f64,
    /// Gain k of the force law v = k·(F − F_c), rad/s per newton (the paper's law; a force
    /// error of 8 N moves a joint at ~1 rad/s).
    pub finger_gain_rad_s_per_n: f64,
    /// Gain k_c of the grip's centring, 1/s: once the grip is declared, each regulated joint
    /// also runs −k_c·(its motion − the mean motion of the same joints over the touching
    /// fingers), so the fingers' common motion decays in 1/k_c. The force law alone leaves it
    /// free: an object pinched on a curved rim rolls between the fingers ([`super::grip`]).
    /// 0 turns it off, the paper's law alone.
    pub centring_gain_per_s: f64,
    /// Joint speed of a closing finger until its pads touch, rad/s (the servos allow 1.5).
    pub closing_speed_rad_s: f64,
    /// Safety factor s of the grip target s·m·g/(μ·n) per finger ([`super::grip`]).
    pub grip_safety_factor: f64,
    /// The pad–object friction μ the grip target assumes (the pads' nominal 0.8; the
    /// simulated one is the scenario's `physics.friction`).
    pub grip_friction: f64,
    /// Smallest per-finger grip target, newton: enough for steady contact on any object.
    pub min_grip_force_n: f64,
    /// Largest per-finger grip target, newton (a slip raises the target up to this).
    pub max_grip_force_n: f64,
    /// Factor a detected slip raises the grip target by.
    pub slip_gain: f64,
    /// Drift of a pad's centre of pressure that counts as slip, metres (half a taxel pitch).
    pub slip_threshold_m: f64,
    /// Longest time the fingers may close before the trial times out, seconds.
    pub closing_timeout_s: f64,
    /// Lift height, metres.
    pub lift_m: f64,
    /// Hold time at the top, seconds.
    pub hold_s: f64,
    /// Height the object must end above its resting height, metres.
    pub success_height_m: f64,
    /// Pads that must still touch the object at the end.
    pub min_pads_in_contact: usize,
    /// Force above which a pad counts as touching the object, newton.
    pub pad_contact_n: f64,
    /// Fraction of the arm's joint speed limits used from home to the pre-grasp.
    pub reach_speed_fraction: f64,
    /// Peak TCP speed of the final straight approach, m/s.
    pub approach_speed_m_s: f64,
    /// Peak TCP speed of the lift, m/s.
    pub lift_speed_m_s: f64,
    /// Length of the final straight approach, metres.
    pub approach_m: f64,
    /// Gap the open fingers keep from the object along their whole length, metres (the
    /// tolerance to pose error before a finger lands on or brushes the object).
    pub opening_clearance_m: f64,
    /// Fingertips stay at least this far above the table at the grasp pose, metres (the hand
    /// is raised if the annotation reaches lower).
    pub table_clearance_m: f64,
    /// A contact force between the robot and the table or object above this before the
    /// fingers close is a collision, newton. The default 0.5 N is less than what slides the
    /// lightest paper object (the 62 g spoon) on the table, so a graze that cannot have moved
    /// anything does not count.
    pub collision_n: f64,
    /// Steps a continuous symmetry is tried in (a bottle grasp turned every 360°/steps).
    pub symmetry_steps: usize,
    /// Largest angle between the approach and straight down, radians.
    pub max_tilt_rad: f64,
    /// Most candidate grasps tried with IK before giving up.
    pub max_ik_candidates: usize,
    /// When no grasp of the object where it lies is reachable, slide it to an edge of the
    /// table and pinch the part that overhangs ([`super::slide`]), where it has a floor and a
    /// wall for the fingers to push.
    pub slide_to_edge: bool,
    /// Keep a per-step trace in the outcome.
    pub record: bool,
}

impl Default for GraspConfig {
    fn default() -> Self {
        GraspConfig {
            planner: PlannerKind::Synthesis,
            orientation: OrientationMode::Estimated,
            fingers: FingerChoice::Auto,
            grip_tolerance: 0.1,
            grasp_confirm_s: 0.1,
            finger_gain_rad_s_per_n: 0.12,
            centring_gain_per_s: 5.0,
            closing_speed_rad_s: 1.0,
            grip_safety_factor: 2.0,
            grip_friction: 0.8,
            min_grip_force_n: 1.0,
            max_grip_force_n: 20.0,
            slip_gain: 1.5,
            slip_threshold_m: 0.0017,
            closing_timeout_s: 2.5,
            lift_m: 0.15,
            hold_s: 3.0,
            success_height_m: 0.10,
            min_pads_in_contact: 2,
            pad_contact_n: 0.05,
            reach_speed_fraction: 0.6,
            approach_speed_m_s: 0.12,
            lift_speed_m_s: 0.12,
            approach_m: 0.08,
            opening_clearance_m: 0.015,
            table_clearance_m: 0.003,
            collision_n: 0.5,
            symmetry_steps: 24,
            max_tilt_rad: 1.05,
            max_ik_candidates: 8,
            slide_to_edge: true,
            record: false,
        }
    }
}

/// A grasp setting that cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct ConfigError {
    /// The setting.
    pub key: &'static str,
    /// Why not, naming it and its value.
    pub reason: String,
}

impl GraspConfig {
    /// Checks that every setting is usable; the error names the first that is not.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("grip_tolerance", self.grip_tolerance),
            ("finger_gain_rad_s_per_n", self.finger_gain_rad_s_per_n),
            ("closing_speed_rad_s", self.closing_speed_rad_s),
            ("grip_safety_factor", self.grip_safety_factor),
            ("grip_friction", self.grip_friction),
            ("min_grip_force_n", self.min_grip_force_n),
            ("max_grip_force_n", self.max_grip_force_n),
            ("slip_gain", self.slip_gain),
            ("slip_threshold_m", self.slip_threshold_m),
            ("closing_timeout_s", self.closing_timeout_s),
            ("reach_speed_fraction", self.reach_speed_fraction),
            ("approach_speed_m_s", self.approach_speed_m_s),
            ("lift_speed_m_s", self.lift_speed_m_s),
            ("max_tilt_rad", self.max_tilt_rad),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError { key: name, reason: format!("{name} = {v} must be positive") });
            }
        }
        let non_negative = [
            ("centring_gain_per_s", self.centring_gain_per_s),
            ("grasp_confirm_s", self.grasp_confirm_s),
            ("lift_m", self.lift_m),
            ("hold_s", self.hold_s),
            ("success_height_m", self.success_height_m),
            ("pad_contact_n", self.pad_contact_n),
            ("approach_m", self.approach_m),
            ("opening_clearance_m", self.opening_clearance_m),
            ("table_clearance_m", self.table_clearance_m),
            ("collision_n", self.collision_n),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError { key: name, reason: format!("{name} = {v} must be zero or positive") });
            }
        }
        if self.reach_speed_fraction > 1.0 {
            return Err(ConfigError {
                key: "reach_speed_fraction",
                reason: format!("reach_speed_fraction = {} must be at most 1", self.reach_speed_fraction),
            });
        }
        if self.min_grip_force_n > self.max_grip_force_n {
            return Err(ConfigError {
                key: "min_grip_force_n",
                reason: format!(
                    "min_grip_force_n = {} must not exceed max_grip_force_n = {}",
                    self.min_grip_force_n, self.max_grip_force_n
                ),
            });
        }
        if self.symmetry_steps == 0 || self.max_ik_candidates == 0 {
            let key = if self.symmetry_steps == 0 { "symmetry_steps" } else { "max_ik_candidates" };
            return Err(ConfigError { key, reason: "symmetry_steps and max_ik_candidates must be at least 1".into() });
        }
        Ok(())
    }
}
