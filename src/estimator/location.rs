//! From a template match to a pose: depth from the area ratio, position from the centroid
//! through the intrinsics, the in-plane rotation R_i and the perspective correction R_c.

use nalgebra::{Translation3, UnitQuaternion, Vector3};

use super::model::EstimatorModel;
use super::templates::{Template, TemplateParams};
use crate::geometry::{Camera, Pose};

/// f_s = sqrt(N_s / N_m): the observed silhouette's linear scale relative to the template.
pub fn scale_factor(observed_area: f64, template_area: f64) -> f64 {
    (observed_area / template_area).sqrt()
}

/// z = z_m / f_s: the paper's depth from the area ratio.
pub fn depth_from_area(observed_area: f64, template_area: f64, template_distance: f64) -> f64 {
    template_distance / scale_factor(observed_area, template_area)
}

/// R_i: rotation by θ3 about the optical axis (x towards y in the image).
pub fn in_plane_rotation(theta3: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta3)
}

/// R_c: an object off the optical axis is seen along its viewing ray; the rotation that
/// takes the optical axis onto that ray (about the axis perpendicular to both, by the angle
/// between them) turns the on-axis template view into the off-axis one.
pub fn perspective_correction(ray: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::z(), &ray.normalize()).unwrap_or_else(UnitQuaternion::identity)
}

/// P = T · R_c · R_i · R_s, around the model centre: the camera-from-model pose with the
/// model centre at `t`.
pub fn assemble(
    model: &EstimatorModel,
    t: Vector3<f64>,
    rc: UnitQuaternion<f64>,
    ri: UnitQuaternion<f64>,
    rs: UnitQuaternion<f64>,
) -> Pose {
    let r = rc * ri * rs;
    Pose::from_parts(Translation3::from(t - r * model.center.coords), r)
}

/// The paper's location: z from the area ratio, (x, y) = (p^I − c) · z / f from the segment's
/// centroid; then R_c for the ray through that point.
pub fn paper_pose(
    model: &EstimatorModel,
    camera: &Camera,
    params: &TemplateParams,
    template: &Template,
    theta3: f64,
    area: f64,
    centroid: (f64, f64),
) -> Pose {
    let z = depth_from_area(area, template.area, params.distance);
    let t = Vector3::new((centroid.0 - camera.cx()) * z / camera.fx(), (centroid.1 - camera.cy()) * z / camera.fy(), z);
    assemble(model, t, perspective_correction(&t), in_plane_rotation(theta3), template.view.rotation)
}

/// A geometrically exact first guess: the template's centroid offset (rotated by θ3 and
/// scaled) locates the model centre's pixel, and the distance is measured along its ray.
pub fn ray_pose(
    model: &EstimatorModel,
    camera: &Camera,
    params: &TemplateParams,
    template: &Template,
    theta3: f64,
    area: f64,
    centroid: (f64, f64),
) -> Pose {
    let fs = scale_factor(area, template.area);
    let (s, c) = theta3.sin_cos();
    let (ox, oy) = template.centroid_offset;
    let centre_px = (centroid.0 - fs * (c * ox - s * oy), centroid.1 - fs * (s * ox + c * oy));
    let ray = camera.ray(centre_px.0, centre_px.1);
    let t = ray * (params.distance / fs);
    assemble(model, t, perspective_correction(&ray), in_plane_rotation(theta3), template.view.rotation)
}
