//! Pose errors between an estimated and a ground-truth pose, following the BOP toolkit
//! (`bop_toolkit_lib/pose_error.py`).
//!
//! Every pose maps the model frame to the camera (or world) frame. Distances are in metres,
//! MSPD in pixels, rotation errors in radians. Point metrics return `NaN` for an empty point
//! set, so that a degenerate model never counts as a success (`NaN < threshold` is false).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Point3};
use rayon::prelude::*;

use crate::geometry::Pose;
use crate::geometry::camera::project_with;

/// Average Distance of model points (ADD; Hinterstoisser et al., "Model based training,
/// detection and pose estimation of texture-less 3D objects in heavily cluttered scenes",
/// ACCV 2012; BOP `add`).
///
/// `points` are model points (model frame, metres), `est` and `gt` the estimated and
/// ground-truth model-to-camera poses. Returns the mean of `‖est·x − gt·x‖`, metres.
pub fn add(points: &[Point3<f64>], est: &Pose, gt: &Pose) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    // Sequential sum: results are bit-reproducible run to run.
    points.iter().map(|x| (est * x - gt * x).norm()).sum::<f64>() / points.len() as f64
}

/// A k-d tree over an object's model points, built once per model for [`adds`].
pub struct NearestNeighbours {
    tree: ImmutableKdTree<f64, 3>,
    points: Vec<Point3<f64>>,
}

impl NearestNeighbours {
    /// Builds the tree from model points (model frame, metres).
    pub fn new(points: &[Point3<f64>]) -> Self {
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        NearestNeighbours { tree: ImmutableKdTree::new_from_slice(&coords), points: points.to_vec() }
    }

    /// Number of model points in the tree.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the tree holds no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Distance (metres) from `query` (model frame) to the nearest model point; `NaN` if empty.
    pub fn distance(&self, query: &Point3<f64>) -> f64 {
        if self.is_empty() {
            return f64::NAN;
        }
        let nn = self.tree.nearest_one::<SquaredEuclidean>(&[query.x, query.y, query.z]);
        // Recompute from the found point rather than sqrt of the tree's value: same formula as the brute force.
        (query - self.points[nn.item as usize]).norm()
    }
}

/// Average Distance of model points for indistinguishable views (ADD-S, a.k.a. ADI;
/// Hinterstoisser et al., ACCV 2012; BOP `adi`).
///
/// `nn` is the tree over the model points, `points` the model points to average over
/// (usually the same set), `est` and `gt` the estimated and ground-truth model-to-camera
/// poses. Returns the mean over the ground-truth points `gt·x1` of the distance to the nearest
/// estimated point, `min over x2 of ‖gt·x1 − est·x2‖`, metres: BOP's direction (`adi` builds
/// its tree on the estimate and queries it with the ground truth).
///
/// Since `est` is an isometry this equals the distance from `est⁻¹·gt·x1` to the nearest
/// model point, so one tree in the model frame serves every pose pair.
pub fn adds(nn: &NearestNeighbours, points: &[Point3<f64>], est: &Pose, gt: &Pose) -> f64 {
    if points.is_empty() || nn.is_empty() {
        return f64::NAN;
    }
    let est_from_gt = est.inverse() * gt;
    points.iter().map(|x| nn.distance(&(est_from_gt * x))).sum::<f64>() / points.len() as f64
}

/// ADD-S by exhaustive search, O(n²): the literal definition, kept as a reference for
/// checking [`adds`]. Parameters as in [`adds`], with `points` serving as both point sets.
pub fn adds_brute(points: &[Point3<f64>], est: &Pose, gt: &Pose) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    let est_pts: Vec<Point3<f64>> = points.iter().map(|x| est * x).collect();
    let total: f64 = points
        .iter()
        .map(|x1| {
            let g = gt * x1;
            est_pts.iter().map(|e| (g - e).norm()).fold(f64::INFINITY, f64::min)
        })
        .sum();
    total / points.len() as f64
}

/// Maximum Symmetry-aware Surface Distance (MSSD; Hodaň et al., "BOP Challenge 2020 on 6D
/// object localization", ECCV Workshops 2020; BOP `mssd`).
///
/// `points` are model points (model frame, metres), `est` and `gt` model-to-camera poses,
/// `symmetry_transforms` the model-frame symmetries including the identity (see
/// [`Symmetries::transforms`](crate::models::Symmetries::transforms)); an empty slice means no
/// symmetry. Returns `min over S of max over x of ‖est·x − gt·S·x‖`, metres.
pub fn mssd(points: &[Point3<f64>], est: &Pose, gt: &Pose, symmetry_transforms: &[Pose]) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    let est_pts: Vec<Point3<f64>> = points.iter().map(|x| est * x).collect();
    min_over_symmetries(symmetry_transforms, |s| {
        let gt_sym = gt * s;
        points.iter().zip(&est_pts).map(|(x, e)| (e - gt_sym * x).norm()).fold(0.0, f64::max)
    })
}

/// Maximum Symmetry-aware Projection Distance (MSPD; Hodaň et al., ECCV Workshops 2020;
/// BOP `mspd`).
///
/// `points` are model points (model frame, metres), `est` and `gt` model-to-camera poses (all
/// points assumed in front of the camera), `symmetry_transforms` as in [`mssd`], `k` the camera
/// intrinsics. Returns `min over S of max over x of ‖π(est·x) − π(gt·S·x)‖`, pixels.
pub fn mspd(points: &[Point3<f64>], est: &Pose, gt: &Pose, symmetry_transforms: &[Pose], k: &Matrix3<f64>) -> f64 {
    if points.is_empty() {
        return f64::NAN;
    }
    let est_px: Vec<_> = points.iter().map(|x| project_with(k, &(est * x))).collect();
    min_over_symmetries(symmetry_transforms, |s| {
        let gt_sym = gt * s;
        points.iter().zip(&est_px).map(|(x, e)| (e - project_with(k, &(gt_sym * x))).norm()).fold(0.0, f64::max)
    })
}

/// Minimum of `err(S)` over the symmetries (identity alone if none are given).
fn min_over_symmetries(symmetry_transforms: &[Pose], err: impl Fn(&Pose) -> f64 + Sync) -> f64 {
    if symmetry_transforms.is_empty() {
        return err(&Pose::identity());
    }
    // min/max are exact in any order, so parallelism keeps results reproducible.
    symmetry_transforms.par_iter().map(&err).reduce(|| f64::INFINITY, f64::min)
}

/// BOP's VSD misalignment tolerances τ, fractions of the diameter: 0.05, 0.10, …, 0.50.
pub const BOP_VSD_TAUS: [f64; 10] = [0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50];
/// BOP's VSD visibility tolerance δ for every dataset but ITODD: 15 mm, in metres.
pub const BOP_VSD_DELTA_M: f64 = 0.015;

/// A window of a depth image: z along the optical axis in metres, row-major, at image pixels
/// `x0..x0 + width`, `y0..y0 + height`. Zero (or any value that is not positive and finite)
/// means no depth, and so does every pixel outside the window, as in BOP's depth images.
#[derive(Clone, Copy, Debug)]
pub struct DepthWindow<'a> {
    /// Left column, image pixels.
    pub x0: i32,
    /// Top row, image pixels.
    pub y0: i32,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Depths, `width × height`.
    pub depth: &'a [f32],
}

impl DepthWindow<'_> {
    /// Depth at image pixel (x, y), metres; 0 where there is none.
    pub fn at(&self, x: i32, y: i32) -> f64 {
        let (cx, cy) = (x - self.x0, y - self.y0);
        if cx < 0 || cy < 0 || cx as usize >= self.width || cy as usize >= self.height {
            return 0.0;
        }
        let d = self.depth[cy as usize * self.width + cx as usize] as f64;
        if d.is_finite() && d > 0.0 { d } else { 0.0 }
    }
}

/// Visible Surface Discrepancy with the step cost (VSD; Hodaň et al., "On evaluation of 6D
/// object pose estimation", ECCV Workshops 2016; BOP `vsd`, visibility as BOP 2019).
///
/// `test` is the test image's depth, `est` and `gt` the model's depth rendered at the
/// estimated and ground-truth poses, all in the camera of intrinsics `k`. Depths become
/// distances from the optical centre (BOP's `depth_im_to_dist_im`); a model pixel is visible
/// where it is at most `delta` (metres) behind the test surface or the test has no depth, and
/// an estimate pixel is also visible wherever the ground truth is. Returns, per τ in `taus`
/// (fractions of `diameter`), the share of the visible union whose distances differ by τ·D or
/// more, or that only one pose covers; 1 when neither covers a pixel.
pub fn vsd(
    test: &DepthWindow,
    est: &DepthWindow,
    gt: &DepthWindow,
    k: &Matrix3<f64>,
    delta: f64,
    taus: &[f64],
    diameter: f64,
) -> Vec<f64> {
    let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
    // Only pixels some model pose covers can be in the union.
    let x0 = est.x0.min(gt.x0);
    let y0 = est.y0.min(gt.y0);
    let x1 = (est.x0 + est.width as i32).max(gt.x0 + gt.width as i32);
    let y1 = (est.y0 + est.height as i32).max(gt.y0 + gt.height as i32);
    let (mut union, mut only_one) = (0usize, 0usize);
    let mut differences = Vec::new();
    for y in y0..y1 {
        let ry = (y as f64 - cy) / fy;
        for x in x0..x1 {
            let (d_est, d_gt) = (est.at(x, y), gt.at(x, y));
            if d_est == 0.0 && d_gt == 0.0 {
                continue;
            }
            let rx = (x as f64 - cx) / fx;
            let to_distance = (rx * rx + ry * ry + 1.0).sqrt();
            let (d_est, d_gt, d_test) = (d_est * to_distance, d_gt * to_distance, test.at(x, y) * to_distance);
            let visible = |d_model: f64| d_model > 0.0 && (d_test == 0.0 || d_model - d_test <= delta);
            let visib_gt = visible(d_gt);
            let visib_est = visible(d_est) || (visib_gt && d_est > 0.0);
            match (visib_gt, visib_est) {
                (true, true) => {
                    union += 1;
                    differences.push((d_gt - d_est).abs() / diameter);
                }
                (false, false) => {}
                _ => {
                    union += 1;
                    only_one += 1;
                }
            }
        }
    }
    if union == 0 {
        return vec![1.0; taus.len()];
    }
    taus.iter()
        .map(|&tau| {
            let costs = differences.iter().filter(|&&d| d >= tau).count();
            (costs + only_one) as f64 / union as f64
        })
        .collect()
}

/// Translation error `‖t_est − t_gt‖` (BOP `te`), metres. `est` and `gt` are model-to-camera poses.
pub fn translation_error(est: &Pose, gt: &Pose) -> f64 {
    (est.translation.vector - gt.translation.vector).norm()
}

/// Rotation error: the angle of `R_est·R_gtᵀ` (BOP `re`), radians in `[0, π]`. `est` and `gt`
/// are model-to-camera poses.
///
/// BOP uses `acos((tr − 1)/2)` clipped to `[−1, 1]`; `atan2(sin, cos)` gives the same angle
/// without that clipping and stays accurate near 0 and π, where `acos` loses half the digits.
pub fn rotation_error(est: &Pose, gt: &Pose) -> f64 {
    let r = est.rotation.to_rotation_matrix().into_inner() * gt.rotation.to_rotation_matrix().into_inner().transpose();
    let cos = 0.5 * (r.trace() - 1.0);
    // ‖vee(R − Rᵀ)‖ = 2 sin θ.
    let sin = 0.5 * nalgebra::Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]).norm();
    sin.atan2(cos)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::Symmetries;
    use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    fn random_cloud(rng: &mut ChaCha8Rng, n: usize, half_extent: f64) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-half_extent..half_extent),
                    rng.random_range(-half_extent..half_extent),
                    rng.random_range(-half_extent..half_extent),
                )
            })
            .collect()
    }

    fn random_pose(rng: &mut ChaCha8Rng) -> Pose {
        let t = Vector3::new(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2), rng.random_range(0.3..1.0));
        let axis = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        Pose::new(t, axis.normalize() * rng.random_range(0.0..PI))
    }

    /// Lateral surface and caps of a cylinder about z: radius `r`, height `h`, centred at the origin.
    fn cylinder(r: f64, h: f64) -> Vec<Point3<f64>> {
        let (n_angle, n_ring) = (72, 9);
        let mut pts = Vec::new();
        for a in 0..n_angle {
            let phi = TAU * a as f64 / n_angle as f64;
            for k in 0..n_ring {
                pts.push(Point3::new(r * phi.cos(), r * phi.sin(), h * (k as f64 / (n_ring - 1) as f64 - 0.5)));
            }
            for cap_r in [0.25 * r, 0.5 * r, 0.75 * r] {
                for z in [-0.5 * h, 0.5 * h] {
                    pts.push(Point3::new(cap_r * phi.cos(), cap_r * phi.sin(), z));
                }
            }
        }
        pts
    }

    #[test]
    fn add_of_identical_poses_is_zero() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let pts = random_cloud(&mut rng, 200, 0.05);
        let p = random_pose(&mut rng);
        assert_eq!(add(&pts, &p, &p), 0.0);
        // gt⁻¹·est is the identity only up to rounding.
        assert!(adds(&NearestNeighbours::new(&pts), &pts, &p, &p) < 1e-15);
        assert_eq!(mssd(&pts, &p, &p, &[]), 0.0);
    }

    #[test]
    fn add_of_translation_offset_is_its_length() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let pts = random_cloud(&mut rng, 200, 0.05);
        let gt = random_pose(&mut rng);
        let t = Vector3::new(0.003, -0.004, 0.012); // |t| = 0.013
        let est = Translation3::from(t) * gt;
        assert!((add(&pts, &est, &gt) - 0.013).abs() < 1e-12);
        assert!((translation_error(&est, &gt) - 0.013).abs() < 1e-12);
        assert!(rotation_error(&est, &gt) < 1e-12);
    }

    #[test]
    fn adds_never_exceeds_add_and_mssd_bounds_add() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts = random_cloud(&mut rng, 300, 0.05);
        let nn = NearestNeighbours::new(&pts);
        for _ in 0..50 {
            let (est, gt) = (random_pose(&mut rng), random_pose(&mut rng));
            let (a, s) = (add(&pts, &est, &gt), adds(&nn, &pts, &est, &gt));
            assert!(s <= a + 1e-15, "ADD-S {s} > ADD {a}");
            // Mean ≤ max for the identity symmetry alone.
            assert!(a <= mssd(&pts, &est, &gt, &[Pose::identity()]) + 1e-15);
        }
    }

    #[test]
    fn adds_tree_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let pts = random_cloud(&mut rng, 500, 0.08);
        let nn = NearestNeighbours::new(&pts);
        assert_eq!(nn.len(), 500);
        for _ in 0..10 {
            let gt = random_pose(&mut rng);
            // Near poses (the regime metrics care about) and arbitrary ones.
            let near = Pose::new(Vector3::new(0.004, -0.002, 0.006), Vector3::new(0.05, 0.02, -0.08)) * gt;
            for est in [near, random_pose(&mut rng)] {
                let (tree, brute) = (adds(&nn, &pts, &est, &gt), adds_brute(&pts, &est, &gt));
                assert!((tree - brute).abs() < 1e-12, "tree {tree} vs brute {brute}");
            }
        }
        // A cloud smaller than one k-d leaf.
        let few = &pts[..5];
        let (est, gt) = (random_pose(&mut rng), random_pose(&mut rng));
        let d = adds(&NearestNeighbours::new(few), few, &est, &gt) - adds_brute(few, &est, &gt);
        assert!(d.abs() < 1e-12);
    }

    #[test]
    fn adds_averages_over_the_ground_truth_as_bop_does() {
        // A dense cluster and one far point: moving the estimate so that the far point lands
        // near the cluster makes the two directions differ.
        let mut pts: Vec<Point3<f64>> =
            (0..50).map(|i| Point3::new(0.0, 0.001 * (i % 7) as f64, 0.001 * (i / 7) as f64)).collect();
        pts.push(Point3::new(0.1, 0.0, 0.0));
        let gt = Pose::identity();
        let est = Pose::from_parts(Translation3::new(-0.1, 0.0, 0.0), UnitQuaternion::identity());
        let nearest =
            |q: Point3<f64>, cloud: &[Point3<f64>]| cloud.iter().map(|c| (q - c).norm()).fold(f64::INFINITY, f64::min);
        let (gt_pts, est_pts): (Vec<_>, Vec<_>) = pts.iter().map(|x| (gt * x, est * x)).unzip();
        let bop = gt_pts.iter().map(|g| nearest(*g, &est_pts)).sum::<f64>() / pts.len() as f64;
        let other = est_pts.iter().map(|e| nearest(*e, &gt_pts)).sum::<f64>() / pts.len() as f64;
        assert!((bop - other).abs() > 0.01, "the case must tell the directions apart: {bop} vs {other}");
        assert!((adds(&NearestNeighbours::new(&pts), &pts, &est, &gt) - bop).abs() < 1e-12);
        assert!((adds_brute(&pts, &est, &gt) - bop).abs() < 1e-12);
    }

    #[test]
    fn rotation_about_symmetry_axis_is_forgiven() {
        let (r, h) = (0.05, 0.1);
        let pts = cylinder(r, h);
        let nn = NearestNeighbours::new(&pts);
        let gt = Pose::new(Vector3::new(0.05, -0.03, 0.6), Vector3::new(0.4, -0.9, 0.2));
        let est =
            gt * Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0));

        // Bounded by half the 5° angular sampling: r·(5° in rad)/2 ≈ 0.044 r.
        let s = adds(&nn, &pts, &est, &gt);
        assert!(s < 0.05 * r, "ADD-S {s}");
        assert!(add(&pts, &est, &gt) > 0.5 * r);

        // With 1° steps the best symmetry is within 0.5°: MSSD ≤ r·0.0087.
        let syms = Symmetries::revolution_z(Point3::origin()).transforms(360);
        let with = mssd(&pts, &est, &gt, &syms);
        assert!(with < 0.01 * r, "MSSD with symmetries {with}");
        // Without: the rim moves by the chord 2r·sin(0.5).
        let without = mssd(&pts, &est, &gt, &[Pose::identity()]);
        assert!((without - 2.0 * r * 0.5f64.sin()).abs() < 1e-12, "MSSD without symmetries {without}");
        assert_eq!(without, mssd(&pts, &est, &gt, &[]));
    }

    #[test]
    fn mspd_of_lateral_shift_is_fx_dx_over_z() {
        let (fx, fy, dx, z) = (600.0, 610.0, 0.01, 0.8);
        let k = Matrix3::new(fx, 0.0, 320.0, 0.0, fy, 240.0, 0.0, 0.0, 1.0);
        // A planar cloud at constant depth: every point moves by the same number of pixels.
        let pts: Vec<_> =
            (0..100).map(|i| Point3::new(0.01 * (i % 10) as f64 - 0.05, 0.01 * (i / 10) as f64, 0.0)).collect();
        let gt = Pose::translation(0.02, -0.01, z);
        let est = Pose::translation(dx, 0.0, 0.0) * gt;
        let e = mspd(&pts, &est, &gt, &[Pose::identity()], &k);
        assert!((e - fx * dx / z).abs() < 1e-9, "MSPD {e} px");
        assert!((e - 7.5).abs() < 1e-9);
    }

    #[test]
    fn mspd_uses_symmetries() {
        let k = Matrix3::new(600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0);
        let pts = cylinder(0.05, 0.1);
        let gt = Pose::new(Vector3::new(0.0, 0.0, 0.7), Vector3::new(0.3, 0.1, 0.0));
        let est = gt * Pose::rotation(Vector3::new(0.0, 0.0, FRAC_PI_2));
        let syms = Symmetries::revolution_z(Point3::origin()).transforms(4);
        assert!(mspd(&pts, &est, &gt, &syms, &k) < 1e-9);
        assert!(mspd(&pts, &est, &gt, &[], &k) > 10.0);
    }

    #[test]
    fn rotation_error_recovers_angle() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for angle in [0.7, 1e-9, 2.5, PI - 1e-7, PI] {
            let axis = Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
            let gt = random_pose(&mut rng);
            let delta = Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&axis, angle));
            let est = delta * gt;
            let e = rotation_error(&est, &gt);
            assert!((e - angle).abs() < 1e-12 + 1e-9 * angle, "angle {angle}: got {e}");
            assert!((rotation_error(&gt, &est) - e).abs() < 1e-12);
        }
    }

    /// A `w × h` window at (x0, y0) of constant depth `z`.
    fn flat(x0: i32, y0: i32, w: usize, h: usize, z: f32) -> (i32, i32, usize, usize, Vec<f32>) {
        (x0, y0, w, h, vec![z; w * h])
    }

    fn view(d: &(i32, i32, usize, usize, Vec<f32>)) -> DepthWindow<'_> {
        DepthWindow { x0: d.0, y0: d.1, width: d.2, height: d.3, depth: &d.4 }
    }

    #[test]
    fn vsd_follows_bop_on_known_cases() {
        // Principal point at the window's centre: distances equal depths within 0.01 %.
        let k = Matrix3::new(1000.0, 0.0, 320.0, 0.0, 1000.0, 240.0, 0.0, 0.0, 1.0);
        let (d, delta) = (0.1, 0.015);
        let gt = flat(310, 230, 20, 20, 1.0);
        let test = flat(300, 220, 40, 40, 1.0);
        // A perfect estimate.
        assert!(vsd(&view(&test), &view(&gt), &view(&gt), &k, delta, &BOP_VSD_TAUS, d).iter().all(|&e| e == 0.0));
        // 23 mm too far (0.23 D, beyond δ): still visible where the ground truth is, and wrong
        // by 0.23 D, so an error of 1 at τ ≤ 0.2 and 0 above.
        let far = flat(310, 230, 20, 20, 1.023);
        let e = vsd(&view(&test), &view(&far), &view(&gt), &k, delta, &BOP_VSD_TAUS, d);
        assert_eq!(e, vec![1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        // Shifted by half its width at the right depth: union 600 px, 400 of them covered by
        // one pose only: 2/3 at every τ.
        let shifted = flat(320, 230, 20, 20, 1.0);
        let e = vsd(&view(&test), &view(&shifted), &view(&gt), &k, delta, &BOP_VSD_TAUS, d);
        assert!(e.iter().all(|&e| (e - 2.0 / 3.0).abs() < 1e-12), "{e:?}");
        // An occluder 0.1 m nearer over the left half hides both poses there: not counted.
        let mut occluded = test.clone();
        for y in 0..40 {
            for x in 0..20 {
                occluded.4[y * 40 + x] = 0.9;
            }
        }
        let e = vsd(&view(&occluded), &view(&far), &view(&gt), &k, delta, &BOP_VSD_TAUS, d);
        assert_eq!(e[0], 1.0, "the visible half is still 0.23 D off");
        let e = vsd(&view(&occluded), &view(&shifted), &view(&gt), &k, delta, &BOP_VSD_TAUS, d);
        // Visible: gt's right half (x 320..330) and the shifted window (x 320..340); the
        // overlap 320..330 agrees, 330..340 is the estimate's alone: 200 of 400.
        assert!(e.iter().all(|&e| (e - 0.5).abs() < 1e-12), "{e:?}");
        // No test depth counts as visible; nothing rendered is a total miss.
        let none = flat(0, 0, 0, 0, 0.0);
        assert!(vsd(&view(&none), &view(&gt), &view(&gt), &k, delta, &BOP_VSD_TAUS, d).iter().all(|&e| e == 0.0));
        assert!(vsd(&view(&test), &view(&none), &view(&none), &k, delta, &[0.1], d) == vec![1.0]);
        // Off-axis pixels compare distances, not depths: the same 20 mm in depth is more.
        let k_off = Matrix3::new(1000.0, 0.0, -700.0, 0.0, 1000.0, 240.0, 0.0, 0.0, 1.0);
        let e = vsd(&view(&test), &view(&far), &view(&gt), &k_off, delta, &[0.3, 0.32], d);
        // At x ≈ 320, (x − cx)/fx ≈ 1.02: distance = depth × 1.43, so 0.23 D in depth is 0.33 D.
        assert_eq!(e, vec![1.0, 1.0]);
    }

    #[test]
    fn empty_point_sets_are_nan() {
        let p = Pose::identity();
        assert!(add(&[], &p, &p).is_nan());
        assert!(adds(&NearestNeighbours::new(&[]), &[], &p, &p).is_nan());
        assert!(mssd(&[], &p, &p, &[]).is_nan());
        assert!(mspd(&[], &p, &p, &[], &Matrix3::identity()).is_nan());
    }
}
