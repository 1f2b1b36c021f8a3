//! Sampling object poses: on the table (a trial's start) or free in both cameras' view
//! (the paper's synthetic evaluation).

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

use super::scenario::{Placement, RestMode};
use crate::geometry::{Camera, Pose};
use crate::models::ObjectModel;

/// Gap left under an object before it settles, metres.
const DROP_GAP: f64 = 0.003;

/// A uniformly random rotation (Shoemake's method).
pub fn random_rotation(rng: &mut impl Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (t2, t3) = (std::f64::consts::TAU * u2, std::f64::consts::TAU * u3);
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(b * t3.cos(), a * t2.sin(), a * t2.cos(), b * t3.sin()))
}

/// A pose above the table from the placement distribution, before physics settles it: the
/// lowest point of the object `DROP_GAP` above the table top.
pub fn table_pose(object: &ObjectModel, placement: &Placement, rng: &mut impl Rng) -> Pose {
    let x = rng.random_range(placement.x[0]..=placement.x[1]);
    let y = rng.random_range(placement.y[0]..=placement.y[1]);
    let yaw = rng.random_range(placement.yaw[0]..=placement.yaw[1]);
    let tilt = match placement.rest {
        RestMode::Upright => UnitQuaternion::identity(),
        RestMode::Stable => random_rotation(rng),
    };
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * tilt;
    let min_z = object.mesh.vertices.iter().map(|v| (rotation * v).z).fold(f64::INFINITY, f64::min);
    Pose::from_parts(Vector3::new(x, y, -min_z + DROP_GAP).into(), rotation)
}

/// Most attempts [`free_pose`] makes before giving up.
pub const FREE_POSE_ATTEMPTS: usize = 10_000;

/// A pose with a uniformly random orientation, fully inside every camera's image with a
/// `margin_px` border, clear of the table top, as in the paper's synthetic data. `None` if no
/// such pose was found.
pub fn free_pose(object: &ObjectModel, cameras: &[Camera], margin_px: f64, rng: &mut impl Rng) -> Option<Pose> {
    let hull = object.mesh.convex_hull_vertices();
    for _ in 0..FREE_POSE_ATTEMPTS {
        let rotation = random_rotation(rng);
        let t =
            Vector3::new(rng.random_range(-0.25..0.15), rng.random_range(-0.22..0.22), rng.random_range(0.02..0.40));
        let pose = Pose::from_parts(t.into(), rotation);
        let above_table = hull.iter().all(|v| (pose * v).z > 0.005);
        let in_view = cameras.iter().all(|c| {
            hull.iter().all(|v| {
                let p = c.camera_from_world * (pose * v);
                c.project(&p).is_some_and(|px| {
                    px.x >= margin_px
                        && px.y >= margin_px
                        && px.x <= c.width as f64 - 1.0 - margin_px
                        && px.y <= c.height as f64 - 1.0 - margin_px
                })
            })
        });
        if above_table && in_view {
            return Some(pose);
        }
    }
    None
}

/// Attempts at a non-overlapping spot before an object is left where the last draw put it.
const SEPARATION_ATTEMPTS: usize = 200;

/// Table poses for several objects at once, kept apart: each is redrawn until its footprint
/// circle (half its diameter, at most 12.5 cm) overlaps none placed before it.
pub fn separated_table_poses(objects: &[&ObjectModel], placement: &Placement, rng: &mut impl Rng) -> Vec<Pose> {
    let mut placed: Vec<(f64, f64, f64)> = Vec::new();
    let mut poses = Vec::with_capacity(objects.len());
    for obj in objects {
        let radius = 0.5 * obj.diameter.min(0.25);
        let mut pose = table_pose(obj, placement, rng);
        for _ in 0..SEPARATION_ATTEMPTS {
            let t = pose.translation.vector;
            if placed.iter().all(|&(x, y, r)| ((t.x - x).powi(2) + (t.y - y).powi(2)).sqrt() > r + radius) {
                break;
            }
            pose = table_pose(obj, placement, rng);
        }
        placed.push((pose.translation.x, pose.translation.y, radius));
        poses.push(pose);
    }
    poses
}
