//! Rigid transforms. A `Pose` named `a_from_b` maps points in frame `b` to frame `a`.

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A rigid transform in metres (rotation + translation).
pub type Pose = Isometry3<f64>;

/// Builds a pose from a row-major 3×3 rotation and a translation.
pub fn pose_from_rt(r: &Matrix3<f64>, t: &Vector3<f64>) -> Pose {
    // Shepperd's quaternion is exact for an orthonormal matrix (MuJoCo's); one refinement
    // step from it projects a slightly skewed one (a rotation read from text) onto SO(3).
    // Starting the iteration at the identity instead costs many steps for a large turn.
    let guess = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let rot =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_eps(r, 1e-12, 8, guess.to_rotation_matrix()));
    Isometry3::from_parts(Translation3::from(*t), rot)
}

/// Builds a pose from MuJoCo's `xpos` and row-major `xmat`.
pub fn pose_from_mujoco(pos: &[f64; 3], mat: &[f64; 9]) -> Pose {
    let r = Matrix3::from_row_slice(mat);
    pose_from_rt(&r, &Vector3::new(pos[0], pos[1], pos[2]))
}

/// The 4×4 homogeneous matrix of a pose, as rows.
pub fn pose_to_rows(pose: &Pose) -> [[f64; 4]; 4] {
    let m: Matrix4<f64> = pose.to_homogeneous();
    let mut rows = [[0.0; 4]; 4];
    for (r, row) in rows.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    rows
}

/// Inverse of [`pose_to_rows`]; the rotation block is re-orthonormalised.
pub fn pose_from_rows(rows: &[[f64; 4]; 4]) -> Pose {
    let r = Matrix3::from_fn(|i, j| rows[i][j]);
    pose_from_rt(&r, &Vector3::new(rows[0][3], rows[1][3], rows[2][3]))
}

/// A rotation from Blender's XYZ Euler angles (extrinsic X, then Y, then Z).
pub fn rotation_from_blender_euler_xyz(rx: f64, ry: f64, rz: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rz)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ry)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rx)
}

/// Translation distance and rotation angle (radians) between two poses.
pub fn pose_difference(a: &Pose, b: &Pose) -> (f64, f64) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    (dt, dr)
}

/// Applies a pose to a slice of points.
pub fn transform_points(pose: &Pose, points: &[Point3<f64>]) -> Vec<Point3<f64>> {
    points.iter().map(|p| pose * p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip() {
        let p = Pose::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.3, 0.2, -0.1));
        let q = pose_from_rows(&pose_to_rows(&p));
        let (dt, dr) = pose_difference(&p, &q);
        assert!(dt < 1e-12 && dr < 1e-9);
    }
}
