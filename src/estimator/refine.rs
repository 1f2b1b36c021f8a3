//! Beyond the paper: several hypotheses (the best template views, each also turned half a
//! turn about the model's principal axes), scored by silhouette agreement in every camera,
//! the best refined in all six degrees of freedom by Gauss–Newton on silhouette contours.
//!
//! The contour residual pairs each rendered boundary pixel (back-projected to the model
//! surface through the rendered depth) with the nearest observed boundary pixel, and each
//! observed boundary pixel with the nearest rendered one; Huber weights keep outliers
//! (segmentation noise, occluders) from dominating.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix2x3, Matrix3, Matrix6, Point3, Translation3, UnitQuaternion, Vector2, Vector3, Vector6};
use rayon::prelude::*;

use super::location::ray_pose;
use super::matching::match_templates;
use super::observe::{Observation, boundary_pixels};
use super::{Candidate, Estimator};
use crate::geometry::{Camera, Pose};
use crate::render::silhouette::{Silhouette, silhouette};

/// Huber threshold of contour residuals, pixels.
const HUBER_PX: f64 = 2.0;
/// Weight of the r(φ)-spread log-ratio when ranking template views.
const SPREAD_WEIGHT: f64 = 0.5;
/// Spread below which shapes count as round (pixel noise).
const SPREAD_FLOOR: f64 = 0.05;
/// Most boundary pixels used per camera and direction (every k-th, spread over the outline).
const MAX_RESIDUALS: usize = 160;

/// IoU of a rendered silhouette with an observation.
pub fn iou(sil: &Silhouette, obs: &Observation) -> f64 {
    let mut inter = 0usize;
    let mut area = 0usize;
    for y in 0..sil.height {
        for x in 0..sil.width {
            if sil.inside[y * sil.width + x] {
                area += 1;
                if obs.contains(x as i32 + sil.x0, y as i32 + sil.y0) {
                    inter += 1;
                }
            }
        }
    }
    let union = area + obs.shape.area as usize - inter;
    if union == 0 { 0.0 } else { inter as f64 / union as f64 }
}

/// 1 − mean IoU over the cameras: the hypothesis cost (0 is a perfect fit).
pub fn silhouette_cost(est: &Estimator, cams: &[&Camera], obs: &[Observation], world_from_model: &Pose) -> f64 {
    let total: f64 = cams
        .iter()
        .zip(obs)
        .map(|(cam, o)| {
            let sil = silhouette(cam, &est.model.mesh, &(cam.camera_from_world * world_from_model), false, 1);
            iou(&sil, o)
        })
        .sum();
    1.0 - total / cams.len() as f64
}

/// Moves a pose along camera 1's line of sight so its silhouette's area and centroid match
/// the observation (two fixed-point steps).
fn align_to_observation(est: &Estimator, cam: &Camera, obs: &Observation, world_from_model: Pose) -> Pose {
    let mut cam_from_model = cam.camera_from_world * world_from_model;
    for _ in 0..1 {
        let sil = silhouette(cam, &est.model.mesh, &cam_from_model, false, 1);
        let area = sil.area() as f64;
        if area < 1.0 {
            break;
        }
        let (mut sx, mut sy) = (0.0, 0.0);
        for y in 0..sil.height {
            for x in 0..sil.width {
                if sil.inside[y * sil.width + x] {
                    sx += (x as i32 + sil.x0) as f64;
                    sy += (y as i32 + sil.y0) as f64;
                }
            }
        }
        let (rx, ry) = (sx / area, sy / area);
        let centre = cam_from_model * est.model.center;
        let scale = (area / obs.shape.area).sqrt();
        let z = centre.z * scale;
        let (ox, oy) = obs.shape.centroid;
        // Shift the centre's pixel by the centroid error, then set the depth from the area.
        let px = (
            centre.x / centre.z * cam.fx() + cam.cx() + (ox - rx),
            centre.y / centre.z * cam.fy() + cam.cy() + (oy - ry),
        );
        let new_centre = Vector3::new((px.0 - cam.cx()) / cam.fx() * z, (px.1 - cam.cy()) / cam.fy() * z, z);
        let r = cam_from_model.rotation;
        cam_from_model = Pose::from_parts(Translation3::from(new_centre - r * est.model.center.coords), r);
    }
    cam.world_from_camera() * cam_from_model
}

/// Rotations by half a turn about each principal axis, skipping those the declared
/// symmetries already cover.
fn flips(est: &Estimator) -> Vec<UnitQuaternion<f64>> {
    let sym = est.model.symmetries.transforms(36);
    let mut out = vec![UnitQuaternion::identity()];
    for k in 0..3 {
        let axis = nalgebra::Unit::new_normalize(est.model.principal_axes.column(k).into_owned());
        let q = UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI);
        if !sym.iter().any(|s| s.rotation.angle_to(&q) < 0.05) {
            out.push(q);
        }
    }
    out
}

/// Turns a pose by `q` about the model centre (in the model frame).
fn turned(est: &Estimator, world_from_model: &Pose, q: &UnitQuaternion<f64>) -> Pose {
    let c = est.model.center.coords;
    let about_centre = Pose::from_parts(Translation3::from(c - q * c), *q);
    world_from_model * about_centre
}

/// Hypotheses from the best template views in each camera whose intrinsics match the
/// templates' (camera 1 always), each with its flips; scored in all cameras, best first.
pub fn hypotheses(est: &Estimator, cams: &[&Camera], obs: &[Observation]) -> Vec<Candidate> {
    let set = &est.templates;
    let flips = flips(est);
    let mut seeds: Vec<(usize, usize, f64, UnitQuaternion<f64>)> = Vec::new();
    for (c, (cam, o)) in cams.iter().zip(obs).enumerate() {
        if c > 0 && (cam.k != set.k || cam.width != set.width || cam.height != set.height) {
            continue;
        }
        let mut matches = match_templates(&o.shape.signature, set);
        // The correlation is blind to how much r(φ) varies (a disc's signature is pure pixel
        // noise); rank views by shape agreement including the spread of r(φ).
        let rank = |m: &crate::estimator::matching::SignatureMatch| {
            let ratio = (set.templates[m.template].spread + SPREAD_FLOOR) / (o.shape.spread + SPREAD_FLOOR);
            m.cost() + SPREAD_WEIGHT * ratio.ln().abs()
        };
        matches.sort_by(|a, b| rank(a).total_cmp(&rank(b)).then(a.template.cmp(&b.template)));
        for m in matches.iter().take(est.config.top_views) {
            seeds.extend(flips.iter().map(|f| (c, m.template, m.theta3, *f)));
        }
    }
    let mut out: Vec<Candidate> = seeds
        .par_iter()
        .map(|&(c, template, theta3, flip)| {
            let (cam, o) = (cams[c], &obs[c]);
            let t = &set.templates[template];
            let cam_from_model = ray_pose(&est.model, cam, &set.params, t, theta3, o.shape.area, o.shape.centroid);
            let world = turned(est, &(cam.world_from_camera() * cam_from_model), &flip);
            let world = align_to_observation(est, cam, o, world);
            Candidate { template, theta3, world_from_model: world, cost: silhouette_cost(est, cams, obs, &world) }
        })
        .collect();
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.template.cmp(&b.template)));
    out
}

/// One camera's contour residuals and their Jacobians for the pose perturbation
/// ξ = (ω, v): x_w ↦ R(ω)(x_w − c_w) + c_w + v, applied in the world frame.
fn contour_terms(
    est: &Estimator,
    cam: &Camera,
    obs: &Observation,
    world_from_model: &Pose,
    h: &mut Matrix6<f64>,
    g: &mut Vector6<f64>,
) -> Option<(f64, f64)> {
    let cam_from_model = cam.camera_from_world * world_from_model;
    let sil = silhouette(cam, &est.model.mesh, &cam_from_model, true, 2);
    let overlap = iou(&sil, obs);
    let depth = sil.depth.as_ref()?;
    let boundary = boundary_pixels(&sil.inside, sil.width, sil.height, sil.x0, sil.y0);
    if boundary.len() < 3 {
        return None;
    }
    // Model-frame surface point behind each rendered boundary pixel.
    let model_from_cam = cam_from_model.inverse();
    let surface: Vec<Point3<f64>> = boundary
        .iter()
        .map(|b| {
            let i = (b[1] as i32 - sil.y0) as usize * sil.width + (b[0] as i32 - sil.x0) as usize;
            model_from_cam * cam.unproject(b[0], b[1], depth[i] as f64)
        })
        .collect();
    let centre_w = world_from_model * est.model.center;
    let r_cam: Matrix3<f64> = cam.camera_from_world.rotation.to_rotation_matrix().into_inner();
    let mut cost = 0.0;
    let mut count = 0usize;
    let mut add = |x_m: &Point3<f64>, target: [f64; 2]| {
        let x_w = world_from_model * x_m;
        let x_c = cam.camera_from_world * x_w;
        if x_c.z <= 1e-6 {
            return;
        }
        let u = Vector2::new(cam.fx() * x_c.x / x_c.z + cam.cx(), cam.fy() * x_c.y / x_c.z + cam.cy());
        let r = u - Vector2::new(target[0], target[1]);
        let j_proj = Matrix2x3::new(
            cam.fx() / x_c.z,
            0.0,
            -cam.fx() * x_c.x / (x_c.z * x_c.z),
            0.0,
            cam.fy() / x_c.z,
            -cam.fy() * x_c.y / (x_c.z * x_c.z),
        );
        let d = x_w - centre_w;
        // d x_w / d ω = −[d]×, d x_w / d v = I.
        let skew = Matrix3::new(0.0, -d.z, d.y, d.z, 0.0, -d.x, -d.y, d.x, 0.0);
        let jr = j_proj * r_cam * (-skew);
        let jt = j_proj * r_cam;
        let mut j = nalgebra::Matrix2x6::zeros();
        j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jr);
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&jt);
        let n = r.norm();
        let w = if n <= HUBER_PX { 1.0 } else { HUBER_PX / n };
        cost += if n <= HUBER_PX { 0.5 * n * n } else { HUBER_PX * (n - 0.5 * HUBER_PX) };
        count += 1;
        *h += w * j.transpose() * j;
        *g += w * j.transpose() * r;
    };
    let step = boundary.len().div_ceil(MAX_RESIDUALS).max(1);
    for (b, x_m) in boundary.iter().zip(&surface).step_by(step) {
        add(x_m, obs.nearest_boundary(*b));
    }
    let tree = ImmutableKdTree::<f64, 2>::new_from_slice(&boundary);
    let step = obs.boundary.len().div_ceil(MAX_RESIDUALS).max(1);
    for q in obs.boundary.iter().step_by(step) {
        let nn = tree.nearest_one::<SquaredEuclidean>(q);
        add(&surface[nn.item as usize], *q);
    }
    Some((cost / count.max(1) as f64, overlap))
}

/// Applies ξ = (ω, v) about the model centre in the world frame.
fn perturb(est: &Estimator, world_from_model: &Pose, xi: &Vector6<f64>) -> Pose {
    let c = (world_from_model * est.model.center).coords;
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(xi[0], xi[1], xi[2]));
    let v = Vector3::new(xi[3], xi[4], xi[5]);
    let delta = Pose::from_parts(Translation3::from(c + v - rot * c), rot);
    delta * world_from_model
}

/// The residuals of every camera linearised at one pose.
struct Linearisation {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    /// Mean robust contour cost per residual.
    contour: f64,
    /// 1 − mean IoU.
    cost: f64,
}

fn linearise(est: &Estimator, cams: &[&Camera], obs: &[Observation], pose: &Pose) -> Option<Linearisation> {
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let (mut contour, mut overlap, mut used) = (0.0, 0.0, 0);
    for (cam, o) in cams.iter().zip(obs) {
        if let Some((c, i)) = contour_terms(est, cam, o, pose, &mut h, &mut g) {
            contour += c;
            overlap += i;
            used += 1;
        }
    }
    (used > 0).then(|| Linearisation { h, g, contour, cost: 1.0 - overlap / cams.len() as f64 })
}

/// Levenberg–Marquardt on the contour residuals of every camera: a step is kept only if it
/// lowers the contour cost (else the damping grows). Each trial pose is rendered once, and
/// those renders also measure its silhouette cost; the pose with the lowest one is returned.
pub fn refine(est: &Estimator, cams: &[&Camera], obs: &[Observation], start: &Candidate) -> Candidate {
    let mut best = start.clone();
    let mut pose = start.world_from_model;
    let Some(mut lin) = linearise(est, cams, obs, &pose) else { return best };
    if lin.cost < best.cost {
        best = Candidate { world_from_model: pose, cost: lin.cost, ..best };
    }
    let mut lambda: f64 = 1e-2;
    for _ in 0..est.config.refine_iterations {
        let mut damped = lin.h;
        for i in 0..6 {
            damped[(i, i)] += lambda * (lin.h[(i, i)] + 1e-9);
        }
        let Some(mut step) = damped.cholesky().map(|c| c.solve(&(-lin.g))) else { break };
        // Trust region: a step never turns more than 0.3 rad or moves more than a fifth of
        // the object's size; far-off steps on few residuals would leave the basin.
        let (rot, trans) = (step.fixed_rows::<3>(0).norm(), step.fixed_rows::<3>(3).norm());
        let limit = (0.3 / rot.max(1e-12)).min(0.2 * est.model.diameter / trans.max(1e-12)).min(1.0);
        step *= limit;
        let trial = perturb(est, &pose, &step);
        match linearise(est, cams, obs, &trial) {
            Some(next) if next.contour < lin.contour && next.cost < lin.cost + 0.05 => {
                pose = trial;
                lin = next;
                lambda = (lambda / 3.0).max(1e-7);
                if lin.cost < best.cost {
                    best = Candidate { world_from_model: pose, cost: lin.cost, ..best };
                }
                if step.fixed_rows::<3>(0).norm() < 2e-4 && step.fixed_rows::<3>(3).norm() < 2e-5 {
                    break;
                }
            }
            _ => {
                lambda *= 5.0;
                if lambda > 1e4 {
                    break;
                }
            }
        }
    }
    best
}
