//! Pinhole cameras in the OpenCV convention, and the one projection function that the
//! renderer, the estimator and the dataset writer all use.

use nalgebra::{Matrix3, Point2, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::pose::Pose;

/// A distortion-free pinhole camera.
///
/// Pixel centres sit at integer coordinates (OpenCV, BOP): the top-left pixel's centre is (0, 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Name in the scene (`cam1`, `cam2`, ...).
    pub name: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Intrinsic matrix: `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    pub k: Matrix3<f64>,
    /// Extrinsics: maps world points (metres) into this camera's OpenCV frame.
    pub camera_from_world: Pose,
}

/// Rotation from an OpenCV camera frame (z forward, y down) to a MuJoCo/OpenGL camera
/// frame (looks along -z, y up): a half turn about x.
pub fn opengl_from_opencv() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

impl Camera {
    /// A camera as MuJoCo models it: square pixels, principal point at the image centre,
    /// vertical field of view `fovy` (radians), and the camera body's world pose with
    /// MuJoCo's axes (looks along -z, y up).
    pub fn from_mujoco(name: &str, width: u32, height: u32, fovy: f64, world_from_mjcam: &Pose) -> Self {
        let fy = 0.5 * height as f64 / (0.5 * fovy).tan();
        let k = Matrix3::new(fy, 0.0, 0.5 * width as f64 - 0.5, 0.0, fy, 0.5 * height as f64 - 0.5, 0.0, 0.0, 1.0);
        let world_from_cv = world_from_mjcam * Pose::from_parts(Default::default(), opengl_from_opencv());
        Camera { name: name.to_string(), width, height, k, camera_from_world: world_from_cv.inverse() }
    }

    /// Focal length in x, pixels.
    pub fn fx(&self) -> f64 {
        self.k[(0, 0)]
    }
    /// Focal length in y, pixels.
    pub fn fy(&self) -> f64 {
        self.k[(1, 1)]
    }
    /// Principal point x, pixels.
    pub fn cx(&self) -> f64 {
        self.k[(0, 2)]
    }
    /// Principal point y, pixels.
    pub fn cy(&self) -> f64 {
        self.k[(1, 2)]
    }

    /// The camera's pose in the world (OpenCV axes).
    pub fn world_from_camera(&self) -> Pose {
        self.camera_from_world.inverse()
    }

    /// Vertical field of view in radians.
    pub fn fovy(&self) -> f64 {
        2.0 * (0.5 * self.height as f64 / self.fy()).atan()
    }

    /// Projects a point given in this camera's frame; `None` behind the camera.
    #[inline]
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        (p.z > 0.0).then(|| project_with(&self.k, p))
    }

    /// Projects a world point.
    pub fn project_world(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        self.project(&(self.camera_from_world * p))
    }

    /// The unit viewing ray (camera frame) through pixel `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx()) / self.fx(), (v - self.cy()) / self.fy(), 1.0).normalize()
    }

    /// Back-projects a pixel at depth `z` (metres along the optical axis) into the camera frame.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx()) * z / self.fx(), (v - self.cy()) * z / self.fy(), z)
    }

    /// True when `(u, v)` lies within the image (pixel-centre coordinates).
    pub fn contains(&self, px: &Point2<f64>) -> bool {
        px.x >= -0.5 && px.y >= -0.5 && px.x < self.width as f64 - 0.5 && px.y < self.height as f64 - 0.5
    }

    /// Checks that K and the resolution describe a usable camera.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(CameraError::Resolution { name: self.name.clone(), width: self.width, height: self.height });
        }
        let k = &self.k;
        let finite = k.iter().all(|v| v.is_finite());
        if !finite
            || k[(0, 0)] <= 0.0
            || k[(1, 1)] <= 0.0
            || k[(2, 2)] != 1.0
            || k[(1, 0)] != 0.0
            || k[(2, 0)] != 0.0
            || k[(2, 1)] != 0.0
        {
            return Err(CameraError::Intrinsics { name: self.name.clone() });
        }
        Ok(())
    }
}

/// Why a camera is unusable.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CameraError {
    /// The image size is zero or absurd.
    #[error("camera '{name}': resolution {width}×{height} is outside 1..=16384")]
    Resolution {
        /// Camera name.
        name: String,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// K is not an upper-triangular pinhole matrix with positive, finite focal lengths.
    #[error("camera '{name}': K must be [[fx,s,cx],[0,fy,cy],[0,0,1]] with fx, fy > 0")]
    Intrinsics {
        /// Camera name.
        name: String,
    },
}

/// Pinhole projection `K · p / p.z`, the single definition used everywhere.
#[inline]
pub fn project_with(k: &Matrix3<f64>, p: &Point3<f64>) -> Point2<f64> {
    let inv_z = 1.0 / p.z;
    Point2::new(k[(0, 0)] * p.x * inv_z + k[(0, 1)] * p.y * inv_z + k[(0, 2)], k[(1, 1)] * p.y * inv_z + k[(1, 2)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_axis_hits_principal_point() {
        let world_from_cam = Pose::translation(0.0, 0.0, 1.0); // MuJoCo camera looking down -z
        let cam = Camera::from_mujoco("c", 640, 480, 1.0, &world_from_cam);
        let px = cam.project_world(&Point3::new(0.0, 0.0, 0.0)).unwrap();
        assert!((px.x - 319.5).abs() < 1e-9 && (px.y - 239.5).abs() < 1e-9);
        // World +y is image-up for a camera looking down with MuJoCo's y up.
        let up = cam.project_world(&Point3::new(0.0, 0.1, 0.0)).unwrap();
        assert!(up.y < px.y);
        assert!((cam.fovy() - 1.0).abs() < 1e-12);
    }
}
