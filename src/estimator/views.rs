//! The view sphere: template viewpoints around the object (the paper's 200 views).

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// One template viewpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewSample {
    /// Polar angle of the viewing direction (from the model's +z), radians.
    pub theta1: f64,
    /// Azimuth of the viewing direction (about the model's z), radians.
    pub theta2: f64,
    /// R_s: rotation from the model frame to the template camera's frame (OpenCV axes),
    /// for a camera on this viewpoint looking at the object.
    pub rotation: UnitQuaternion<f64>,
}

/// `n` viewpoints spread evenly over the sphere (Fibonacci lattice).
pub fn fibonacci_views(n: usize) -> Vec<ViewSample> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            let towards_camera = Vector3::new(r * phi.cos(), r * phi.sin(), z);
            view_from_direction(towards_camera)
        })
        .collect()
}

/// The template camera looking at the model centre from direction `towards_camera` (model frame).
pub fn view_from_direction(towards_camera: Vector3<f64>) -> ViewSample {
    let d = towards_camera.normalize();
    let forward = -d;
    // Image "up" follows the model's z where possible, else its x.
    let helper = if forward.z.abs() < 0.99 { Vector3::z() } else { Vector3::x() };
    let right = forward.cross(&helper).normalize();
    let down = forward.cross(&right);
    // Rows are the camera axes in model coordinates: model → camera.
    let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
        right.transpose(),
        down.transpose(),
        forward.transpose(),
    ]));
    ViewSample {
        theta1: d.z.clamp(-1.0, 1.0).acos(),
        theta2: d.y.atan2(d.x),
        rotation: UnitQuaternion::from_rotation_matrix(&r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_look_at_the_centre() {
        for v in fibonacci_views(50) {
            let d = Vector3::new(v.theta1.sin() * v.theta2.cos(), v.theta1.sin() * v.theta2.sin(), v.theta1.cos());
            // The direction towards the camera maps to the camera's -z.
            let c = v.rotation * d;
            assert!((c - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        }
    }
}
