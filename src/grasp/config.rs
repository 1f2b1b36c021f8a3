//! Settings of one grasp trial.

use serde::{Deserialize, Serialize};

use super::hand::FingerSet;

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

/// Everything a grasp trial can be tuned by. SI units; the defaults are the tested ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraspConfig {
    /// How the hand's orientation is chosen.
    pub orientation: OrientationMode,
    /// Grasping fingers; annotations made for the other set are used only if none fits.
    pub fingers: FingerSet,
    /// The object counts as grasped once the total pressure over all pads (the sum of every
    /// taxel's pressure, Pa) exceeds this. A taxel reads force / cell area, i.e. 32 kPa per
    /// newton on a proximal cell and 41 kPa per newton on a distal one, so the default
    /// 4·10⁵ Pa is about 10 N of normal force summed over the distal pads, whose friction
    /// (the pad–object μ, 0.8 by default) then carries ~1.9× the weight of the heaviest paper
    /// object (the 0.44 kg plate). (The paper's "3" was in its sensor's own units.)
    pub grasp_pressure_pa: f64,
    /// The pressure must stay above the threshold this long before the grasp counts, seconds:
    /// the impact of a closing finger spikes the pressure for a few milliseconds before any
    /// grip has built up, and the force law keeps squeezing meanwhile.
    pub grasp_confirm_s: f64,
    /// Gain k of the force-feedback law v = k·(F_d − F_c), rad/s per newton.
    pub finger_gain_rad_s_per_n: f64,
    /// Desired contact force F_d per joint, newton. With no contact the joints close at
    /// k·F_d (clamped to the servos' 1.5 rad/s).
    pub desired_force_n: f64,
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
    /// Keep a per-step trace in the outcome.
    pub record: bool,
}

impl Default for GraspConfig {
    fn default() -> Self {
        GraspConfig {
            orientation: OrientationMode::Estimated,
            fingers: FingerSet::Two,
            grasp_pressure_pa: 4.0e5,
            grasp_confirm_s: 0.1,
            finger_gain_rad_s_per_n: 0.12,
            desired_force_n: 8.0,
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
            ("grasp_pressure_pa", self.grasp_pressure_pa),
            ("finger_gain_rad_s_per_n", self.finger_gain_rad_s_per_n),
            ("desired_force_n", self.desired_force_n),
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
        if self.symmetry_steps == 0 || self.max_ik_candidates == 0 {
            let key = if self.symmetry_steps == 0 { "symmetry_steps" } else { "max_ik_candidates" };
            return Err(ConfigError { key, reason: "symmetry_steps and max_ik_candidates must be at least 1".into() });
        }
        Ok(())
    }
}
