//! Between the testbed's f64 nalgebra types and rapier's f32 glam types.

use nalgebra::{Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose as RPose, Rotation, Vector};

use crate::geometry::Pose;

/// A vector in rapier's type.
pub fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A point as a rapier vector.
pub fn point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

/// Back from rapier's vector.
pub fn vector3(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// A pose in rapier's type.
pub fn pose(p: &Pose) -> RPose {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    RPose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// Back from rapier's pose.
pub fn from_pose(p: &RPose) -> Pose {
    let (t, q) = (p.translation, p.rotation);
    Pose::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w as f64, q.x as f64, q.y as f64, q.z as f64)),
    )
}

/// Rapier's contact softness (natural frequency in Hz, damping ratio) that sinks under a load
/// as far as a MuJoCo soft contact does, from its `solref` (time constant τ s, damping ratio ζ)
/// and `solimp` (d0, dmax, ...); `None` for the direct (negative) `solref` form or an
/// impedance outside (0, 1).
///
/// MuJoCo's contact obeys a₁ + d·(b·v + k·r) = (1 − d)·a₀, with b = 2/(dmax·τ) and
/// k = d/(dmax²·τ²·ζ²) (MuJoCo's documentation, "Solver parameters"): per unit mass, the
/// applied (1 − d)·a₀ against a spring d·k and a damper d·b. Rapier's soft contact is a
/// spring ω² and a damper 2ζ'ω per unit mass against the whole load
/// (`SpringCoefficients::cfm_coeff`). Dividing MuJoCo's by (1 − d) gives the same load:
/// ω = d / (dmax·τ·ζ·√(1 − d)) and ζ' = ζ / √(1 − d). d is taken at zero penetration (d0):
/// a pad sinks far less than `solimp`'s width.
pub fn contact_softness(solref: [f64; 2], solimp: [f64; 5]) -> Option<(f64, f64)> {
    let ([tau, zeta], d, dmax) = (solref, solimp[0], solimp[1]);
    let valid = tau > 0.0 && zeta > 0.0 && d > 0.0 && d < 1.0 && (d..1.0).contains(&dmax);
    if !valid {
        return None;
    }
    let omega = d / (dmax * tau * zeta * (1.0 - d).sqrt());
    Some((omega / std::f64::consts::TAU, zeta / (1.0 - d).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pads_softness_sinks_as_far_as_mujocos_under_the_same_load() {
        let (solref, solimp) = ([0.004, 1.0], [0.95, 0.99, 0.001, 0.5, 2.0]);
        let (hz, zeta) = contact_softness(solref, solimp).unwrap();
        // Hand-computed: ω = 0.95 / (0.99 · 0.004 · √0.05) = 1072.9 rad/s; ζ' = 1 / √0.05.
        assert!((hz - 170.76).abs() < 0.01, "{hz} Hz");
        assert!((zeta - 4.4721).abs() < 1e-4, "{zeta}");
        // Rest under a load a₀ per unit mass: MuJoCo's (1 − d)·a₀ = d·k·r, rapier's a₀ = ω²·r.
        let (tau, z, d, dmax) = (solref[0], solref[1], solimp[0], solimp[1]);
        let k = d / (dmax * dmax * tau * tau * z * z);
        let a0 = 9.81;
        let omega = hz * std::f64::consts::TAU;
        let (r_mujoco, r_rapier) = ((1.0 - d) * a0 / (d * k), a0 / (omega * omega));
        assert!((r_mujoco - r_rapier).abs() < 1e-12 * r_mujoco.max(1e-12), "{r_mujoco} against {r_rapier}");
        // ...and both dampers take the same force per unit speed: d·b/(1 − d) = 2·ζ'·ω.
        let b = 2.0 / (dmax * tau);
        assert!((d * b / (1.0 - d) - 2.0 * zeta * omega).abs() < 1e-9 * (2.0 * zeta * omega));
    }

    #[test]
    fn direct_or_out_of_range_contact_parameters_have_no_softness() {
        let imp = [0.9, 0.95, 0.001, 0.5, 2.0];
        assert!(contact_softness([-1000.0, -10.0], imp).is_none());
        assert!(contact_softness([0.02, 0.0], imp).is_none());
        assert!(contact_softness([0.02, 1.0], [1.0, 1.0, 0.001, 0.5, 2.0]).is_none());
        assert!(contact_softness([0.02, 1.0], [0.95, 0.9, 0.001, 0.5, 2.0]).is_none());
        assert!(contact_softness([0.02, 1.0], imp).is_some());
    }
}
