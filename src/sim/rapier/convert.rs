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
