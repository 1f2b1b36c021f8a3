//! The regulated grip: close until contact, then hold each grasping finger's normal force at a
//! target computed from the believed mass, raised when the pressure images show slip.
//!
//! Target per grasping finger (Coulomb, with n fingers sharing the load through friction):
//! `F = max(F_min, s · m · g / (μ · n))`, with the believed mass m (the model's, not the
//! simulated one), the believed pad friction μ and the safety factor s, capped at `F_max`.
//! In a cylindrical grasp the thumb opposes two fingers and holds 2F, so n counts it twice.
//! A two-finger pinch must also hold the weight's moment m·g·d about its axis (d: the centre
//! of mass's lever across it) with the pads' torsion μ_t alone. Under the elliptic friction
//! limit of each pad, (f/μN)² + (τ/μ_t·N)² ≤ 1 (MuJoCo's elliptic cone), with f = m·g/2 and
//! τ = m·g·d/2 per pad, the target is `F = s · (m · g / 2) · √(1/μ² + (d/μ_t)²)`.
//! The fingers' flexion joints run the paper's velocity law `v = k·(F − F_c)` on that target
//! from first contact on, through lift, hold and the protocol's stages.
//!
//! Centring: the force law holds each finger's force, not where the fingers are, so fingers
//! and object can move together freely: an object pinched on a curved rim (a spoon's bowl)
//! rolls between the pads, and the fingers follow it out of the hand. Once the grip is
//! declared each regulated joint also runs `−k_c·(Δq_i − mean Δq)` over the touching fingers'
//! same joints, a stiffness on that common motion alone: a squeeze moves every finger alike
//! and is left to the force law.
//!
//! Slip: each pad's centre of pressure is remembered when the grip is declared; when one moves
//! by more than the threshold against the pad, the target rises by the slip gain (up to
//! `F_max`) and the references are taken again.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::config::GraspConfig;
use super::fingers::{joint_contact_forces, posture_command};
use super::hand::{CYLINDRICAL_FINGER_OFFSET_M, DISTAL, FingerSet, MAX_JOINT_SPEED, PROXIMAL, Preshape};
use crate::sim::spec::{STANDARD_GRAVITY, pad_torsional_friction};
use crate::sim::tactile::{PAD_COUNT, Tactile};

/// A slip the pressure images showed, and the grip's answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlipEvent {
    /// The phase it happened in.
    pub phase: String,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// The pad whose centre of pressure moved ([`crate::sim::spec::PADS`] order).
    pub pad: usize,
    /// How far it moved, metres.
    pub drift_m: f64,
    /// The per-finger target after the raise, newton.
    pub target_n: f64,
}

/// The per-finger grip force target for a believed mass and finger set, newton;
/// `weight_lever_m` is the believed weight's lever about the grasp's closing line (a pinch's
/// or a cylindrical grasp's; a tripod has none). Capped so that no finger is asked for more
/// than `max_grip_force_n`.
pub fn grip_target_n(config: &GraspConfig, believed_mass_kg: f64, fingers: FingerSet, weight_lever_m: f64) -> f64 {
    capped_target_n(config, fingers, grip_need_n(config, believed_mass_kg, fingers, weight_lever_m))
}

/// A per-finger force need turned into a target: no finger asked for more than
/// `max_grip_force_n`, none for less than `min_grip_force_n`.
pub fn capped_target_n(config: &GraspConfig, fingers: FingerSet, need_n: f64) -> f64 {
    need_n.min(largest_target_n(config, fingers)).max(config.min_grip_force_n)
}

/// The highest per-finger target of a finger set, newton: the hand's largest finger force
/// over the largest share (a cylindrical grasp's thumb carries two).
pub fn largest_target_n(config: &GraspConfig, fingers: FingerSet) -> f64 {
    config.max_grip_force_n / fingers.largest_share().max(1.0)
}

/// The per-finger normal force the weight needs, newton, before the floor and the cap of
/// [`grip_target_n`]. The weight's moment about the closing line (`weight_lever_m` times the
/// weight) is held by a pinch's pads in torsion, and by a cylindrical grasp's two fingers as
/// a couple of their friction forces: the thumb between them takes none of it, so with
/// f₁ − f₂ = M / offset, f₁ + f₂ + f_thumb = W and every friction within μN (the thumb's
/// within 2μN), N ≥ (W + M / offset) / 4μ and N ≥ M / (2μ · offset).
pub fn grip_need_n(config: &GraspConfig, believed_mass_kg: f64, fingers: FingerSet, weight_lever_m: f64) -> f64 {
    let n = fingers.grip_units().max(1) as f64;
    let mu = config.grip_friction.max(1e-6);
    let weight = config.grip_safety_factor * believed_mass_kg * STANDARD_GRAVITY;
    let share = weight / n;
    let lever = weight_lever_m.max(0.0);
    match fingers {
        _ if lever == 0.0 => share / mu,
        FingerSet::Two => share * (1.0 / (mu * mu) + (lever / pad_torsional_friction(mu)).powi(2)).sqrt(),
        FingerSet::Cylindrical => {
            let couple = weight * lever / CYLINDRICAL_FINGER_OFFSET_M;
            ((weight + couple) / n).max(couple / 2.0) / mu
        }
        FingerSet::Three => share / mu,
    }
}

/// The per-finger normal force a two-finger pinch of an edge needs, newton, before the floor
/// and cap of [`grip_target_n`]: the friction that carries the weight (as a pinch without a
/// lever) and the moment of the weight at `weight_lever_m` about the pads, which bear on the
/// object over `patch_m` along the approach. Each pad's pressure may shift off its centre by a
/// sixth of that length before the patch begins to lift at one end (the middle-third rule of a
/// rigid footing on an elastic bed), so the two pads, pressing from either side, hold a moment
/// of N · patch / 3: N ≥ 3 M / patch.
pub fn edge_pinch_need_n(config: &GraspConfig, believed_mass_kg: f64, weight_lever_m: f64, patch_m: f64) -> f64 {
    let weight = config.grip_safety_factor * believed_mass_kg * STANDARD_GRAVITY;
    let shear = weight / (2.0 * config.grip_friction.max(1e-6));
    let moment = 3.0 * weight * weight_lever_m.max(0.0) / patch_m.max(1e-3);
    shear.max(moment)
}

/// The grip controller's state through one trial.
#[derive(Clone, Debug, PartialEq)]
pub struct GripRegulator {
    /// Current per-finger target, newton.
    pub target_n: f64,
    /// The preshape (which joints close, where the others are held).
    pub preshape: Preshape,
    /// Gain k of `v = k·(F − F_c)`, rad/s per newton.
    pub gain_rad_s_per_n: f64,
    /// Joint speed until a finger touches, rad/s.
    pub closing_speed_rad_s: f64,
    /// Force above which a joint's pads count as touching, newton.
    pub contact_n: f64,
    /// Highest target, newton.
    pub max_n: f64,
    /// Factor a slip raises the target by.
    pub slip_gain: f64,
    /// Centre-of-pressure drift that counts as slip, metres.
    pub slip_threshold_m: f64,
    references: [Option<Vector2<f64>>; PAD_COUNT],
    /// The slips that raised the target, in order.
    pub slips: Vec<SlipEvent>,
    /// Slips that could not raise the target (at its maximum, or a slip gain of 1).
    pub slips_unanswered: usize,
    /// Gain k_c of the centring on the fingers' common motion, 1/s.
    pub centring_gain_per_s: f64,
    /// The hand's posture when the grip was declared.
    centre: Option<[f64; 7]>,
}

impl GripRegulator {
    /// A regulator for `preshape` with target `target_n`, the rest from `config`.
    pub fn new(config: &GraspConfig, preshape: Preshape, target_n: f64) -> Self {
        GripRegulator {
            target_n,
            preshape,
            gain_rad_s_per_n: config.finger_gain_rad_s_per_n,
            closing_speed_rad_s: config.closing_speed_rad_s.min(MAX_JOINT_SPEED),
            contact_n: config.pad_contact_n,
            max_n: largest_target_n(config, preshape.fingers),
            slip_gain: config.slip_gain,
            slip_threshold_m: config.slip_threshold_m,
            references: [None; PAD_COUNT],
            slips: Vec::new(),
            slips_unanswered: 0,
            centring_gain_per_s: config.centring_gain_per_s,
            centre: None,
        }
    }

    /// Velocity commands (actuator order): each closing joint at the closing speed until its
    /// pads touch, then on the force law plus the centring once the grip is declared; the
    /// preshape held on the others. A closing joint whose force reading is not finite (a
    /// diverging contact) gets zero, so its servo holds position instead of taking NaN.
    pub fn command(&self, tactile: &Tactile, q: &[f64; 7]) -> [f64; 7] {
        let closing = self.preshape.closing_joints();
        let forces = joint_contact_forces(tactile);
        let hold = posture_command(q, &self.preshape.joints());
        let shares = self.preshape.fingers.force_shares();
        let touching: [bool; 7] = std::array::from_fn(|j| closing[j] && forces[j] > self.contact_n);
        std::array::from_fn(|i| {
            if !closing[i] {
                hold[i]
            } else if !forces[i].is_finite() {
                0.0
            } else if forces[i] <= self.contact_n {
                self.closing_speed_rad_s
            } else {
                // Flexion actuators come in (proximal, distal) pairs per finger after the knuckle.
                let target = self.target_n * shares[(i - 1) / 2];
                (self.gain_rad_s_per_n * (target - forces[i]) + self.centring(i, q, &touching))
                    .clamp(-MAX_JOINT_SPEED, MAX_JOINT_SPEED)
            }
        })
    }

    /// Velocity commands that hold the grip where it is, unregulated: zero on the closing
    /// joints (their servos hold position), the preshape held on the others.
    pub fn holding(&self, q: &[f64; 7]) -> [f64; 7] {
        let closing = self.preshape.closing_joints();
        let hold = posture_command(q, &self.preshape.joints());
        std::array::from_fn(|i| if closing[i] { 0.0 } else { hold[i] })
    }

    /// Normal force per grasping finger as its regulated joint reads it, divided by the
    /// finger's share of the grip (so comparable with the target), newton: the proximal and
    /// distal pads where the proximal joint closes, the distal pad where only the distal joint
    /// does.
    pub fn finger_forces(&self, tactile: &Tactile) -> Vec<f64> {
        let forces = joint_contact_forces(tactile);
        let closing = self.preshape.closing_joints();
        let shares = self.preshape.fingers.force_shares();
        (0..3)
            .filter_map(|f| match (closing[PROXIMAL[f]], closing[DISTAL[f]]) {
                (true, _) => Some(forces[PROXIMAL[f]] / shares[f]),
                (false, true) => Some(forces[DISTAL[f]] / shares[f]),
                (false, false) => None,
            })
            .collect()
    }

    /// Mean normal force over the grasping fingers per share of the grip, newton.
    pub fn measured_n(&self, tactile: &Tactile) -> f64 {
        let f = self.finger_forces(tactile);
        f.iter().sum::<f64>() / f.len().max(1) as f64
    }

    /// Whether every grasping finger is within `tolerance` (a fraction) of its target.
    pub fn on_target(&self, tactile: &Tactile, tolerance: f64) -> bool {
        let f = self.finger_forces(tactile);
        !f.is_empty() && f.iter().all(|&v| (v - self.target_n).abs() <= tolerance * self.target_n)
    }

    /// Takes `q` as the posture whose common mode the centring holds (the grip's declaration).
    pub fn hold_centre_at(&mut self, q: &[f64; 7]) {
        self.centre = Some(*q);
    }

    /// The centring term of joint `i`, rad/s: −k_c times how far the joint has moved since the
    /// grip was declared beyond the mean motion of the same joints (proximal or distal) over the
    /// touching fingers. Only the fingers' common motion, the object carried sideways or rolled
    /// between them, feels it; squeezing moves every finger alike and does not.
    fn centring(&self, i: usize, q: &[f64; 7], touching: &[bool; 7]) -> f64 {
        let Some(centre) = self.centre else { return 0.0 };
        let same = if PROXIMAL.contains(&i) { PROXIMAL } else { DISTAL };
        let (sum, count) =
            same.iter().filter(|&&j| touching[j]).fold((0.0, 0), |(s, n), &j| (s + q[j] - centre[j], n + 1));
        if count < 2 || !touching[i] {
            return 0.0;
        }
        -self.centring_gain_per_s * ((q[i] - centre[i]) - sum / count as f64)
    }

    /// Takes the current centres of pressure as the slip references.
    pub fn reference(&mut self, tactile: &Tactile) {
        self.references = std::array::from_fn(|p| tactile.centre_of_pressure(p));
    }

    /// Compares the pads' centres of pressure with their references; on slip, raises the
    /// target and books the event (or counts it, when the target cannot rise), and takes new
    /// references.
    /// Returns whether it slipped.
    pub fn watch(&mut self, tactile: &Tactile, phase: &str, time_s: f64) -> bool {
        let mut worst: Option<(usize, f64)> = None;
        for p in 0..PAD_COUNT {
            let now = tactile.centre_of_pressure(p);
            match (self.references[p], now) {
                (Some(r), Some(n)) => {
                    let d = (n - r).norm();
                    if d > self.slip_threshold_m && worst.is_none_or(|w| d > w.1) {
                        worst = Some((p, d));
                    }
                }
                (None, Some(_)) => self.references[p] = now,
                _ => {}
            }
        }
        let Some((pad, drift_m)) = worst else { return false };
        let raised = (self.target_n * self.slip_gain).min(self.max_n);
        if raised <= self.target_n {
            self.slips_unanswered += 1;
        } else {
            self.target_n = raised;
            self.slips.push(SlipEvent { phase: phase.to_string(), time_s, pad, drift_m, target_n: self.target_n });
        }
        self.reference(tactile);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_follows_coulomb_with_the_safety_factor() {
        let c = GraspConfig::default();
        let t = grip_target_n(&c, 0.44, FingerSet::Two, 0.0);
        let expected = c.grip_safety_factor * 0.44 * STANDARD_GRAVITY / (c.grip_friction * 2.0);
        assert!((t - expected).abs() < 1e-12, "{t} vs {expected}");
        assert!(grip_target_n(&c, 0.44, FingerSet::Three, 0.0) < t, "three fingers share the load");
        assert_eq!(grip_target_n(&c, 0.013, FingerSet::Two, 0.0), c.min_grip_force_n, "a 13 g cup gets the floor");
        assert_eq!(grip_target_n(&c, 50.0, FingerSet::Two, 0.0), c.max_grip_force_n, "capped at the hand's force");
        // A cylindrical grasp's thumb gives twice the target: the target stops at half the cap.
        assert_eq!(grip_target_n(&c, 50.0, FingerSet::Cylindrical, 0.0), c.max_grip_force_n / 2.0);
    }

    #[test]
    fn a_pinch_off_the_centre_of_mass_needs_the_moment_in_its_grip() {
        // 50 g held 3 cm off the pinch axis: per pad f = m·g/2 and τ = f·d; on the elliptic limit
        // (f/μN)² + (τ/μ_t·N)² = 1/s² exactly.
        let c = GraspConfig::default();
        let (m, d) = (0.05, 0.03);
        let n = grip_need_n(&c, m, FingerSet::Two, d);
        let (f, mu_t) = (m * STANDARD_GRAVITY / 2.0, pad_torsional_friction(c.grip_friction));
        let used = (f / (c.grip_friction * n)).powi(2) + (f * d / (mu_t * n)).powi(2);
        assert!((used - 1.0 / c.grip_safety_factor.powi(2)).abs() < 1e-12, "{used}");
        assert!(n > 8.0 * grip_need_n(&c, m, FingerSet::Two, 0.0), "a 3 cm lever dominates: {n} N");
    }

    #[test]
    fn a_cylindrical_grasp_off_the_centre_of_mass_holds_the_moment_with_its_fingers_friction() {
        // 0.4 kg held off the thumb's line. At the need the weight and its moment are carried
        // by frictions within their cones (fingers μN, thumb 2μN), one of them at its limit.
        let c = GraspConfig::default();
        let (m, mu, o) = (0.4, c.grip_friction, CYLINDRICAL_FINGER_OFFSET_M);
        let weight = c.grip_safety_factor * m * STANDARD_GRAVITY;
        for lever in [0.01, 0.02, 0.05, 0.08] {
            let n = grip_need_n(&c, m, FingerSet::Cylindrical, lever);
            let couple = weight * lever / o;
            // f₁ − f₂ = couple; the thumb takes what the fingers leave, within its cone.
            let f1 = (mu * n).min((weight + couple) / 2.0);
            let f2 = f1 - couple;
            let thumb = weight - f1 - f2;
            let eps = 1e-9;
            assert!(f2 >= -mu * n - eps && thumb <= 2.0 * mu * n + eps, "lever {lever}: {f1} {f2} {thumb} at {n} N");
            let tight = (f2 + mu * n).abs() < eps || (thumb - 2.0 * mu * n).abs() < eps;
            assert!(tight, "lever {lever}: {n} N is more than the least that holds");
        }
        let centred = grip_need_n(&c, m, FingerSet::Cylindrical, 0.0);
        assert!((centred - weight / (4.0 * mu)).abs() < 1e-12);
        assert!(grip_need_n(&c, m, FingerSet::Cylindrical, 0.05) > 2.0 * centred, "a 5 cm lever more than doubles it");
    }

    #[test]
    fn an_edge_pinch_holds_the_tipping_moment_within_the_pads_middle_thirds() {
        // 0.3 kg pinched 8 cm from its centre of mass, the pads bearing 6 cm: by hand,
        // M = 2 · 0.3 · 9.81 · 0.08 = 0.471 N·m and N = 3 M / 0.06 = 23.5 N; centred, only the
        // friction: 2 · 0.3 · g / (2 · 0.8) = 3.68 N.
        let c = GraspConfig::default();
        let n = edge_pinch_need_n(&c, 0.3, 0.08, 0.06);
        let moment = c.grip_safety_factor * 0.3 * STANDARD_GRAVITY * 0.08;
        assert!((n - 3.0 * moment / 0.06).abs() < 1e-9 && (n - 23.544).abs() < 1e-3, "{n}");
        let centred = edge_pinch_need_n(&c, 0.3, 0.0, 0.06);
        assert!((centred - c.grip_safety_factor * 0.3 * STANDARD_GRAVITY / (2.0 * c.grip_friction)).abs() < 1e-12);
        assert!(edge_pinch_need_n(&c, 0.3, 0.08, 0.03) > 1.99 * n, "half the bearing, twice the force");
    }

    #[test]
    fn centring_resists_the_fingers_common_motion_and_not_the_squeeze() {
        let c = GraspConfig::default();
        let mut g = GripRegulator::new(&c, Preshape::straight(FingerSet::Two), 4.0);
        let mut t = Tactile::default();
        for pad in [1, 3] {
            t.pad_force[pad] = 4.0; // both distal pads on target
        }
        let start = [1.57, -0.1, 0.2, -0.1, 0.2, -1.45, 0.0];
        g.hold_centre_at(&start);
        let v0 = g.command(&t, &start);
        let mut squeezed = start;
        squeezed[2] += 0.05;
        squeezed[4] += 0.05;
        let v = g.command(&t, &squeezed);
        assert!((v[2] - v0[2]).abs() < 1e-12 && (v[4] - v0[4]).abs() < 1e-12, "a squeeze is the force law's");
        let mut carried = start;
        carried[2] += 0.05;
        carried[4] -= 0.05;
        let v = g.command(&t, &carried);
        let k = c.centring_gain_per_s * 0.05;
        assert!((v[2] - v0[2] + k).abs() < 1e-12 && (v[4] - v0[4] - k).abs() < 1e-12, "{v:?}");
        g.centring_gain_per_s = 0.0;
        assert_eq!(g.command(&t, &carried), v0, "k_c = 0 is the paper's law alone");
    }

    #[test]
    fn a_non_finite_force_reading_holds_its_joint_and_leaves_the_others_alone() {
        let c = GraspConfig::default();
        let g = GripRegulator::new(&c, Preshape::straight(FingerSet::Two), 4.0);
        let q = [1.57, -0.1, 0.2, -0.1, 0.2, -1.45, 0.0];
        let mut t = Tactile::default();
        t.pad_force[1] = 3.0;
        let finite = g.command(&t, &q);
        for bad in [f64::NAN, f64::INFINITY] {
            t.pad_force[3] = bad;
            let v = g.command(&t, &q);
            assert!(v.iter().all(|x| x.is_finite()), "{v:?}");
            // Pad 3 is finger 1's distal pad, read by both of its joints.
            assert_eq!((v[PROXIMAL[1]], v[DISTAL[1]]), (0.0, 0.0), "held: {v:?}");
            assert_eq!(v[DISTAL[0]], finite[DISTAL[0]], "the other finger's law is unchanged");
            assert_ne!(finite[DISTAL[0]], 0.0);
        }
    }

    #[test]
    fn slip_raises_the_target_once_per_drift() {
        let c = GraspConfig::default();
        let mut g = GripRegulator::new(&c, Preshape::straight(FingerSet::Two), 4.0);
        let mut t = Tactile::default();
        t.pressure[1][2][6] = 1000.0;
        g.reference(&t);
        assert!(!g.watch(&t, "lift", 0.0));
        t.pressure[1][2][6] = 0.0;
        t.pressure[1][2][7] = 1000.0; // one pitch, 3.4 mm, along the pad
        assert!(g.watch(&t, "lift", 0.1));
        assert!((g.target_n - 4.0 * c.slip_gain).abs() < 1e-12);
        assert!(!g.watch(&t, "lift", 0.2), "the new position is the new reference");
        assert_eq!(g.slips.len(), 1);
        assert_eq!(g.slips[0].pad, 1);
    }
}
