//! Beyond the paper: several hypotheses (the best template views, each also turned half a
//! turn about the model's principal axes), scored by silhouette agreement in every camera,
//! the best refined in all six degrees of freedom by Gauss–Newton on silhouette contours.
//!
//! The contour residual pairs each rendered boundary pixel (back-projected to the model
//! surface through the rendered depth) with the nearest observed boundary pixel, and each
//! observed boundary pixel with the nearest rendered one; Huber weights keep outliers
//! (segmentation noise, occluders) from dominating.
//!
//! Speed: silhouettes come from the model's contour edges ([`OutlineMesh`]) into per-thread
//! buffers, depth is found only at the boundary pixels a residual uses, nearest boundary
//! pixels come from row indices ([`BoundaryIndex`]), and hypotheses that cannot be among
//! the best are dropped after their first camera.
//!
//! [`OutlineMesh`]: crate::render::silhouette::OutlineMesh

use std::cell::RefCell;

use nalgebra::{Matrix3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;

use super::location::ray_pose;
use super::matching::match_templates;
use super::model::Detail;
use super::observe::{BoundaryIndex, Observation, boundary_points, bytemuck_bools};
use super::{Candidate, Estimator};
use crate::geometry::{Camera, Pose};
use crate::render::silhouette::{OutlineScratch, Silhouette};

/// Huber threshold of contour residuals, pixels.
const HUBER_PX: f64 = 2.0;
/// Weight of the r(φ)-spread log-ratio when ranking template views.
const SPREAD_WEIGHT: f64 = 0.5;
/// Spread below which shapes count as round (pixel noise).
const SPREAD_FLOOR: f64 = 0.05;
/// Most boundary pixels used per camera and direction (every k-th, spread over the outline).
const MAX_RESIDUALS: usize = 160;
/// Consecutive rejected steps after which the refinement counts as converged.
const MAX_REJECTIONS: usize = 2;

/// Buffers reused by every silhouette of one thread (no allocation per render).
#[derive(Default)]
struct Scratch {
    outline: OutlineScratch,
    sil: Silhouette,
    /// Rendered boundary pixels, by row.
    boundary: Vec<[i32; 2]>,
    index: BoundaryIndex,
    /// Per rendered boundary pixel: its slot in `wanted` (`u32::MAX`: no residual uses it).
    slot: Vec<u32>,
    /// Rendered boundary pixels some residual uses, and their depths.
    wanted: Vec<[i32; 2]>,
    depth: Vec<f32>,
    /// The rendered boundary pixels nearest to each sampled observed one: those of sample
    /// k are `nearest[ends[k − 1]..ends[k]]`.
    nearest: Vec<u32>,
    ends: Vec<u32>,
    /// Equally near pixels of one query.
    ties: Vec<u32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Set pixels of a 0/1 byte slice, eight at a time.
fn count_set(bytes: &[u8]) -> usize {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let words = bytes.chunks_exact(8);
    let tail: usize = words.remainder().iter().map(|&b| b as usize).sum();
    // Multiplying by ONES sums the eight bytes into the top one (at most 8: no carry).
    words.map(|w| (u64::from_le_bytes(w.try_into().expect("8 bytes")).wrapping_mul(ONES) >> 56) as usize).sum::<usize>()
        + tail
}

/// Pixels set in both of two 0/1 byte slices of equal length, eight at a time.
fn count_both(a: &[u8], b: &[u8]) -> usize {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let (wa, wb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: usize = wa.remainder().iter().zip(wb.remainder()).map(|(&x, &y)| (x & y) as usize).sum();
    let word = |w: &[u8]| u64::from_le_bytes(w.try_into().expect("8 bytes"));
    wa.zip(wb).map(|(x, y)| ((word(x) & word(y)).wrapping_mul(ONES) >> 56) as usize).sum::<usize>() + tail
}

/// IoU of a rendered silhouette with an observation.
pub fn iou(sil: &Silhouette, obs: &Observation) -> f64 {
    let inside = bytemuck_bools(&sil.inside);
    let area = count_set(inside);
    // The intersection lives where the two windows overlap.
    let (w, ow) = (sil.width as i32, obs.window.width as i32);
    let (xa, xb) = (sil.x0.max(obs.origin.0), (sil.x0 + w).min(obs.origin.0 + ow));
    let (ya, yb) =
        (sil.y0.max(obs.origin.1), (sil.y0 + sil.height as i32).min(obs.origin.1 + obs.window.height as i32));
    let mut inter = 0;
    if xa < xb {
        let observed = bytemuck_bools(&obs.window.data);
        for y in ya..yb {
            let s = ((y - sil.y0) * w + xa - sil.x0) as usize;
            let o = ((y - obs.origin.1) * ow + xa - obs.origin.0) as usize;
            let n = (xb - xa) as usize;
            inter += count_both(&inside[s..s + n], &observed[o..o + n]);
        }
    }
    let union = area + obs.shape.area as usize - inter;
    if union == 0 { 0.0 } else { inter as f64 / union as f64 }
}

/// IoU of the model at `world_from_model` with one camera's observation.
fn camera_iou(est: &Estimator, detail: Detail, cam: &Camera, obs: &Observation, world_from_model: &Pose) -> f64 {
    SCRATCH.with_borrow_mut(|s| {
        est.model.outline(detail).render(
            &mut s.outline,
            &mut s.sil,
            cam,
            &(cam.camera_from_world * world_from_model),
            1,
        );
        iou(&s.sil, obs)
    })
}

/// 1 − mean IoU over the cameras: the hypothesis cost (0 is a perfect fit), with the
/// model's silhouette mesh of that `detail`.
pub fn silhouette_cost(
    est: &Estimator,
    detail: Detail,
    cams: &[&Camera],
    obs: &[Observation],
    world_from_model: &Pose,
) -> f64 {
    let total: f64 = cams.iter().zip(obs).map(|(cam, o)| camera_iou(est, detail, cam, o, world_from_model)).sum();
    1.0 - total / cams.len() as f64
}

/// Covered pixel count and centroid (image pixels) of a silhouette.
fn area_centroid(sil: &Silhouette) -> (f64, f64, f64) {
    let (mut n, mut sx, mut sy) = (0usize, 0usize, 0usize);
    for (y, row) in bytemuck_bools(&sil.inside).chunks_exact(sil.width.max(1)).enumerate() {
        let (c, x) = row.iter().enumerate().fold((0, 0), |(c, s), (x, &b)| (c + b as usize, s + x * b as usize));
        n += c;
        sx += x;
        sy += y * c;
    }
    let n_f = n as f64;
    (n_f, sil.x0 as f64 + sx as f64 / n_f, sil.y0 as f64 + sy as f64 / n_f)
}

/// Moves a pose along camera 1's line of sight so its silhouette's area and centroid match
/// the observation (two fixed-point steps).
fn align_to_observation(est: &Estimator, cam: &Camera, obs: &Observation, world_from_model: Pose) -> Pose {
    let mut cam_from_model = cam.camera_from_world * world_from_model;
    for _ in 0..1 {
        let (area, rx, ry) = SCRATCH.with_borrow_mut(|s| {
            est.model.outline(Detail::Search).render(&mut s.outline, &mut s.sil, cam, &cam_from_model, 1);
            area_centroid(&s.sil)
        });
        if area < 1.0 {
            break;
        }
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

/// `c` turned half a turn about each principal axis the symmetries do not cover, each refined:
/// the twins an upright prior weighs against `c`.
pub fn refined_twins(
    est: &Estimator,
    detail: Detail,
    cams: &[&Camera],
    obs: &[Observation],
    c: &Candidate,
) -> Vec<Candidate> {
    flips(est)
        .iter()
        .skip(1)
        .map(|q| {
            // Unscored: refinement keeps only what beats the start's cost.
            let twin = Candidate { world_from_model: turned(est, &c.world_from_model, q), cost: f64::INFINITY, ..*c };
            refine(est, detail, cams, obs, &twin)
        })
        .collect()
}

/// Turns a pose by `q` about the model centre (in the model frame).
fn turned(est: &Estimator, world_from_model: &Pose, q: &UnitQuaternion<f64>) -> Pose {
    let c = est.model.center.coords;
    let about_centre = Pose::from_parts(Translation3::from(c - q * c), *q);
    world_from_model * about_centre
}

/// Hypotheses from the best template views in each camera whose intrinsics match the
/// templates' (camera 1 always), each with its flips; scored in all cameras, best first.
///
/// Only the best `est.config.refine_hypotheses` matter, so each hypothesis is first scored in
/// the camera it came from: its cost is at least what that camera alone implies (the others
/// at best agree perfectly), and hypotheses whose bound is worse than the k-th best full cost
/// so far are dropped unscored. The best k are exactly those of scoring every hypothesis.
pub fn hypotheses(est: &Estimator, cams: &[&Camera], obs: &[Observation]) -> Vec<Candidate> {
    let seeds = seeds(est, cams, obs);
    let set = &est.templates;
    // Pose and source-camera IoU of every seed.
    let first: Vec<(Pose, f64)> = seeds
        .par_iter()
        .map(|&(c, template, theta3, flip)| {
            let (cam, o) = (cams[c], &obs[c]);
            let t = &set.templates[template];
            let cam_from_model = ray_pose(&est.model, cam, &set.params, t, theta3, o.shape.area, o.shape.centroid);
            let world = turned(est, &(cam.world_from_camera() * cam_from_model), &flip);
            let world = align_to_observation(est, cam, o, world);
            (world, camera_iou(est, Detail::Search, cam, o, &world))
        })
        .collect();
    let n = cams.len() as f64;
    let bound = |i: usize| 1.0 - (first[i].1 + (n - 1.0)) / n;
    let mut order: Vec<usize> = (0..seeds.len()).collect();
    order.sort_by(|&a, &b| bound(a).total_cmp(&bound(b)).then(a.cmp(&b)));
    let keep = est.config.refine_hypotheses.max(1);
    // (cost, template, seed) of the scored hypotheses, and the k-th best cost among them.
    let mut scored: Vec<(f64, usize, usize)> = Vec::new();
    let mut kth = f64::INFINITY;
    for &i in &order {
        // In bound order: once one cannot make the best k, none after it can.
        if bound(i) > kth {
            break;
        }
        let (c, template, ..) = seeds[i];
        // The same sum, in camera order, as `silhouette_cost`.
        let total: f64 = cams
            .iter()
            .zip(obs)
            .enumerate()
            .map(|(k, (cam, o))| if k == c { first[i].1 } else { camera_iou(est, Detail::Search, cam, o, &first[i].0) })
            .sum();
        scored.push((1.0 - total / n, template, i));
        if scored.len() >= keep {
            let mut costs: Vec<f64> = scored.iter().map(|s| s.0).collect();
            costs.select_nth_unstable_by(keep - 1, f64::total_cmp);
            kth = costs[keep - 1];
        }
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    scored
        .into_iter()
        .map(|(cost, template, i)| Candidate { template, theta3: seeds[i].2, world_from_model: first[i].0, cost })
        .collect()
}

/// (camera, template, θ3, flip) of every hypothesis: the best template views in each camera
/// whose intrinsics match the templates', each with its flips.
fn seeds(est: &Estimator, cams: &[&Camera], obs: &[Observation]) -> Vec<(usize, usize, f64, UnitQuaternion<f64>)> {
    let set = &est.templates;
    let flips = flips(est);
    let mut seeds = Vec::new();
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
    seeds
}

/// One camera's contour residuals and their Jacobians for the pose perturbation
/// ξ = (ω, v): x_w ↦ R(ω)(x_w − c_w) + c_w + v, applied in the world frame, added to `h`
/// and `g`. Returns the mean robust cost per residual and the IoU, or `None` when the
/// silhouette is (nearly) empty.
fn contour_terms(
    est: &Estimator,
    detail: Detail,
    cam: &Camera,
    obs: &Observation,
    world_from_model: &Pose,
    h: &mut Matrix6<f64>,
    g: &mut Vector6<f64>,
) -> Option<(f64, f64)> {
    SCRATCH.with_borrow_mut(|s| {
        let cam_from_model = cam.camera_from_world * world_from_model;
        let mesh = est.model.outline(detail);
        mesh.render(&mut s.outline, &mut s.sil, cam, &cam_from_model, 2);
        if s.sil.inside.is_empty() {
            return None;
        }
        let overlap = iou(&s.sil, obs);
        boundary_points(&s.sil.inside, s.sil.width, s.sil.height, s.sil.x0, s.sil.y0, &mut s.boundary);
        if s.boundary.len() < 3 {
            return None;
        }
        let (forward, backward) = select_residuals(s, obs);
        let Scratch { outline, sil, boundary, wanted, depth, slot, nearest, ends, ties, .. } = s;
        mesh.depth_at(outline, sil, wanted, depth);
        // Rendered boundary pixel i on the model surface, in the camera frame.
        let surface = |i: usize| {
            let z = depth[slot[i] as usize] as f64;
            z.is_finite().then(|| cam.unproject(boundary[i][0] as f64, boundary[i][1] as f64, z))
        };
        let mut acc = Normal::new(cam, cam_from_model * est.model.center);
        for i in (0..boundary.len()).step_by(forward) {
            if let Some(x_c) = surface(i) {
                let (target, normal) = obs.nearest_with_normal(boundary[i], ties);
                acc.add(&x_c, target, normal);
            }
        }
        let mut start = 0;
        for ((q, n), &end) in obs.boundary.iter().zip(&obs.normals).step_by(backward).zip(ends.iter()) {
            // The mean surface point of the equally near rendered pixels.
            let points = nearest[start..end as usize].iter().filter_map(|&i| surface(i as usize));
            let (sum, count) = points.fold((Vector3::zeros(), 0), |(s, n), p| (s + p.coords, n + 1));
            if count > 0 {
                acc.add(&Point3::from(sum / count as f64), *q, *n);
            }
            start = end as usize;
        }
        let cost = acc.cost / acc.count.max(1) as f64;
        acc.add_to(cam, h, g);
        Some((cost, overlap))
    })
}

/// Picks the residuals of one camera: every k-th rendered boundary pixel (to its nearest
/// observed one) and every k-th observed one (to its nearest rendered one), at most
/// [`MAX_RESIDUALS`] each; lists in `s.wanted` the rendered pixels whose depth they need.
/// Returns the two strides.
fn select_residuals(s: &mut Scratch, obs: &Observation) -> (usize, usize) {
    let forward = s.boundary.len().div_ceil(MAX_RESIDUALS).max(1);
    let backward = obs.boundary.len().div_ceil(MAX_RESIDUALS).max(1);
    s.index.rebuild(&s.boundary);
    s.slot.clear();
    s.slot.resize(s.boundary.len(), u32::MAX);
    for i in (0..s.boundary.len()).step_by(forward) {
        s.slot[i] = 0;
    }
    s.nearest.clear();
    s.ends.clear();
    for q in obs.boundary.iter().step_by(backward) {
        s.index.nearest_all([q[0] as i32, q[1] as i32], &mut s.ties);
        for &i in &s.ties {
            s.slot[i as usize] = 0;
        }
        s.nearest.extend_from_slice(&s.ties);
        s.ends.push(s.nearest.len() as u32);
    }
    // Number the wanted pixels in boundary order, which keeps them sorted by row.
    s.wanted.clear();
    for (slot, p) in s.slot.iter_mut().zip(&s.boundary) {
        if *slot != u32::MAX {
            *slot = s.wanted.len() as u32;
            s.wanted.push(*p);
        }
    }
    (forward, backward)
}

/// Gauss–Newton normal equations of one camera's residuals, in the camera frame: the
/// Jacobian of pixel u(x_c) for the perturbation (ω_c, v_c) about the model centre c_c has
/// rows (d × a_i, a_i), with d = x_c − c_c and a_i the rows of ∂u/∂x_c.
struct Normal {
    /// Intrinsics (skew ignored, as everywhere in the refinement).
    k: [f64; 4],
    centre: Point3<f64>,
    /// Upper triangle of JᵀWJ.
    h: Matrix6<f64>,
    g: Vector6<f64>,
    cost: f64,
    count: usize,
}

impl Normal {
    fn new(cam: &Camera, centre: Point3<f64>) -> Normal {
        let k = [cam.fx(), cam.fy(), cam.cx(), cam.cy()];
        Normal { k, centre, h: Matrix6::zeros(), g: Vector6::zeros(), cost: 0.0, count: 0 }
    }

    /// Adds the Huber-weighted residual of surface point `x_c` against `target`: its
    /// distance along the observed outline's `normal` (point to line), or the full
    /// offset where the normal is undefined (zero).
    fn add(&mut self, x_c: &Point3<f64>, target: [f64; 2], normal: [f64; 2]) {
        if x_c.z <= 1e-6 {
            return;
        }
        let [fx, fy, cx, cy] = self.k;
        let iz = 1.0 / x_c.z;
        let (xn, yn) = (x_c.x * iz, x_c.y * iz);
        let r = [fx * xn + cx - target[0], fy * yn + cy - target[1]];
        let d = x_c - self.centre;
        let a1 = Vector3::new(fx * iz, 0.0, -fx * xn * iz);
        let a2 = Vector3::new(0.0, fy * iz, -fy * yn * iz);
        let (w1, w2) = (d.cross(&a1), d.cross(&a2));
        let j1 = [w1.x, w1.y, w1.z, a1.x, a1.y, a1.z];
        let j2 = [w2.x, w2.y, w2.z, a2.x, a2.y, a2.z];
        if normal == [0.0, 0.0] {
            self.push(&j1, r[0], &j2, r[1], r[0].hypot(r[1]));
        } else {
            let j: [f64; 6] = std::array::from_fn(|k| normal[0] * j1[k] + normal[1] * j2[k]);
            let rn = normal[0] * r[0] + normal[1] * r[1];
            self.push(&j, rn, &[0.0; 6], 0.0, rn.abs());
        }
    }

    /// Adds two Jacobian rows and residuals whose joint norm is `n`, Huber-weighted.
    fn push(&mut self, j1: &[f64; 6], r1: f64, j2: &[f64; 6], r2: f64, n: f64) {
        let w = if n <= HUBER_PX { 1.0 } else { HUBER_PX / n };
        self.cost += if n <= HUBER_PX { 0.5 * n * n } else { HUBER_PX * (n - 0.5 * HUBER_PX) };
        self.count += 1;
        for c in 0..6 {
            for row in 0..=c {
                self.h[(row, c)] += w * (j1[row] * j1[c] + j2[row] * j2[c]);
            }
            self.g[c] += w * (j1[c] * r1 + j2[c] * r2);
        }
    }

    /// Adds the equations to the world-frame `h`, `g`: ω_c = R ω and v_c = R v, with R the
    /// camera's rotation, so J = J_c · diag(R, R).
    fn add_to(&self, cam: &Camera, h: &mut Matrix6<f64>, g: &mut Vector6<f64>) {
        let mut hc = self.h;
        hc.fill_lower_triangle_with_upper_triangle();
        let r: Matrix3<f64> = cam.camera_from_world.rotation.to_rotation_matrix().into_inner();
        let mut t = Matrix6::zeros();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        t.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        *h += t.transpose() * hc * t;
        *g += t.transpose() * self.g;
    }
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

fn linearise(
    est: &Estimator,
    detail: Detail,
    cams: &[&Camera],
    obs: &[Observation],
    pose: &Pose,
) -> Option<Linearisation> {
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let (mut contour, mut overlap, mut used) = (0.0, 0.0, 0);
    for (cam, o) in cams.iter().zip(obs) {
        if let Some((c, i)) = contour_terms(est, detail, cam, o, pose, &mut h, &mut g) {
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
/// Costs are those of the model's silhouette mesh of that `detail`, as `start`'s must be.
pub fn refine(est: &Estimator, detail: Detail, cams: &[&Camera], obs: &[Observation], start: &Candidate) -> Candidate {
    refine_on(est, detail, cams, obs, start, None)
}

/// [`refine`], on a plane with upward normal `up` when one is given: only the turn about
/// `up` (through the model centre) and shifts along the plane are free, which keep a pose
/// resting on the plane at rest on it.
pub fn refine_on(
    est: &Estimator,
    detail: Detail,
    cams: &[&Camera],
    obs: &[Observation],
    start: &Candidate,
    up: Option<&nalgebra::Unit<Vector3<f64>>>,
) -> Candidate {
    // The free directions of ξ = (ω, v), as columns.
    let basis: nalgebra::DMatrix<f64> = match up {
        None => nalgebra::DMatrix::identity(6, 6),
        Some(up) => {
            let (e1, e2) = crate::geometry::rest::plane_basis(up);
            let mut b = nalgebra::DMatrix::zeros(6, 3);
            b.fixed_view_mut::<3, 1>(0, 0).copy_from(up);
            b.fixed_view_mut::<3, 1>(3, 1).copy_from(&e1);
            b.fixed_view_mut::<3, 1>(3, 2).copy_from(&e2);
            b
        }
    };
    let mut best = start.clone();
    let mut pose = start.world_from_model;
    let Some(mut lin) = linearise(est, detail, cams, obs, &pose) else { return best };
    if lin.cost < best.cost {
        best = Candidate { world_from_model: pose, cost: lin.cost, ..best };
    }
    let mut lambda: f64 = 1e-2;
    let mut rejected = 0;
    let iterations = match detail {
        Detail::Search => est.config.refine_iterations,
        Detail::Exact => est.config.polish_iterations,
    };
    for _ in 0..iterations {
        let h = basis.transpose() * lin.h * &basis;
        let mut damped = h.clone();
        for i in 0..h.nrows() {
            damped[(i, i)] += lambda * (h[(i, i)] + 1e-9);
        }
        let Some(reduced) = damped.cholesky().map(|c| c.solve(&(-(basis.transpose() * lin.g)))) else { break };
        let mut step = Vector6::from_iterator((&basis * reduced).iter().copied());
        // Trust region: a step never turns more than 0.3 rad or moves more than a fifth of
        // the object's size; far-off steps on few residuals would leave the basin.
        let (rot, trans) = (step.fixed_rows::<3>(0).norm(), step.fixed_rows::<3>(3).norm());
        let limit = (0.3 / rot.max(1e-12)).min(0.2 * est.model.diameter / trans.max(1e-12)).min(1.0);
        step *= limit;
        let trial = perturb(est, &pose, &step);
        match linearise(est, detail, cams, obs, &trial) {
            Some(next) if next.contour < lin.contour && next.cost < lin.cost + 0.05 => {
                pose = trial;
                lin = next;
                rejected = 0;
                lambda = (lambda / 3.0).max(1e-7);
                if lin.cost < best.cost {
                    best = Candidate { world_from_model: pose, cost: lin.cost, ..best };
                }
                if step.fixed_rows::<3>(0).norm() < 2e-4 && step.fixed_rows::<3>(3).norm() < 2e-5 {
                    break;
                }
            }
            _ => {
                // At the noise floor every step fails; more damping only costs renders.
                rejected += 1;
                lambda *= 5.0;
                if lambda > 1e4 || rejected >= MAX_REJECTIONS {
                    break;
                }
            }
        }
    }
    best
}
