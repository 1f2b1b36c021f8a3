//! Grasp quality: the Ferrari–Canny ε of the grasp wrench space.
//!
//! Each contact's friction cone is linearised into [`ContactModel::cone_edges`] unit-normal
//! forces, and its torsional friction (a soft finger) into two pure moments about the normal.
//! Moments are divided by a torque scale ρ (the object's radius about its centre of mass), so
//! forces and moments share units. ε is the radius of the largest ball about the origin inside
//! the convex hull of all these primitive wrenches: the smallest wrench, in the worst
//! direction, that the grasp resists when the contacts' normal forces sum to one (the L1
//! metric of Ferrari & Canny, "Planning optimal grasps", ICRA 1992, as GraspIt computes it).
//! A grasp without force closure has ε = 0.
//!
//! The same hull gives the *force radius*: the largest force through the centre of mass, in
//! its worst direction, that the grasp resists per newton of total normal force (the section
//! of the wrench space at zero moment, a task wrench space of pure forces as in Borst, Fischer
//! & Hirzinger, "Grasp planning: how to choose a suitable task wrench space", ICRA 2004). A
//! weight or a push acts there; a pinch far from the centre of mass resists it only through
//! moments its pads barely give, which ε, the worst wrench of every kind, does not single out.
//! It does not depend on the torque scale.
//!
//! The hull is an incremental (beneath-beyond) hull in six dimensions: twenty to forty
//! points, so brute force over the facets is quick. The points are joggled by a few parts in
//! 10⁸ first, as qhull's `QJ` does, so every facet is a simplex; ε moves by as much.

use nalgebra::{Point3, SVector, Unit, Vector3};

/// A wrench (force, moment / ρ).
pub type Wrench = SVector<f64, 6>;

/// How a contact transmits force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactModel {
    /// Coulomb friction coefficient μ.
    pub friction: f64,
    /// Edges of the linearised friction cone (even: the polygon is then symmetric).
    pub cone_edges: usize,
    /// Torsional friction: the largest moment about the normal per newton of normal force,
    /// metres (0 for a point contact).
    pub torsion_m: f64,
}

/// A contact on the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Where, object frame, metres.
    pub point: Point3<f64>,
    /// The direction the finger pushes: into the object (the inward surface normal).
    pub normal: Unit<Vector3<f64>>,
}

/// The primitive wrenches of `contacts` about `centre`, moments divided by `torque_scale_m`.
pub fn primitive_wrenches(
    contacts: &[Contact],
    centre: &Point3<f64>,
    torque_scale_m: f64,
    model: &ContactModel,
) -> Vec<Wrench> {
    let rho = torque_scale_m.max(1e-9);
    let edges = model.cone_edges.max(3);
    let mut out = Vec::with_capacity(contacts.len() * (edges + 2));
    for c in contacts {
        let n = c.normal.into_inner();
        let t1 = perpendicular(&n);
        let t2 = n.cross(&t1);
        let r = c.point - centre;
        let wrench = |f: Vector3<f64>, extra_moment: Vector3<f64>| {
            let m = (r.cross(&f) + extra_moment) / rho;
            Wrench::from_column_slice(&[f.x, f.y, f.z, m.x, m.y, m.z])
        };
        for j in 0..edges {
            let phi = std::f64::consts::TAU * j as f64 / edges as f64;
            let f = n + model.friction * (phi.cos() * t1 + phi.sin() * t2);
            out.push(wrench(f, Vector3::zeros()));
        }
        if model.torsion_m > 0.0 {
            for s in [1.0, -1.0] {
                out.push(wrench(n, n * (s * model.torsion_m)));
            }
        }
    }
    out
}

/// A unit vector perpendicular to `n` (unit), the same for the same `n`: the first axis of a
/// tangent frame.
pub fn perpendicular(n: &Vector3<f64>) -> Vector3<f64> {
    n.cross(&if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize()
}

/// The Ferrari–Canny ε of `contacts` on an object whose centre of mass is `centre`, moments
/// scaled by `torque_scale_m`; 0 without force closure.
pub fn epsilon(contacts: &[Contact], centre: &Point3<f64>, torque_scale_m: f64, model: &ContactModel) -> f64 {
    wrench_space_quality(contacts, centre, torque_scale_m, model).epsilon
}

/// The radius of the largest ball about the origin inside the convex hull of `points`; 0 when
/// the origin is not inside or the hull is flat (thinner than a few joggles).
pub fn ball_radius(points: &[Wrench]) -> f64 {
    wrench_space_radii(points).epsilon
}

/// ε and the force radius of a grasp (see the module docs), per newton of total normal force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WrenchSpaceRadii {
    /// The largest ball about the origin inside the hull: the Ferrari–Canny ε.
    pub epsilon: f64,
    /// The largest pure force through the centre of mass resisted in every direction.
    pub force_radius: f64,
}

/// ε and the force radius of `contacts` about `centre` (moments scaled by `torque_scale_m`,
/// which only ε depends on); both 0 without force closure.
pub fn wrench_space_quality(
    contacts: &[Contact],
    centre: &Point3<f64>,
    torque_scale_m: f64,
    model: &ContactModel,
) -> WrenchSpaceRadii {
    wrench_space_radii(&primitive_wrenches(contacts, centre, torque_scale_m, model))
}

/// Both radii of the hull of `points`. Along a pure force u (|u| = 1) a facet (n, b) is met at
/// b / (n_F · u), n_F the normal's force part, so the least over all u is the least b / |n_F|.
pub fn wrench_space_radii(points: &[Wrench]) -> WrenchSpaceRadii {
    let scale = points.iter().map(|p| p.amax()).fold(0.0, f64::max);
    let Some(facets) = hull_facets(points) else { return WrenchSpaceRadii::default() };
    let epsilon = facets.iter().map(|f| f.offset).fold(f64::INFINITY, f64::min).max(0.0);
    if epsilon < 30.0 * JOGGLE * scale {
        return WrenchSpaceRadii::default();
    }
    let force_radius = facets
        .iter()
        .filter_map(|f| {
            let force_part = f.normal.fixed_rows::<3>(0).norm();
            (force_part > 1e-12).then(|| f.offset / force_part)
        })
        .fold(f64::INFINITY, f64::min);
    WrenchSpaceRadii { epsilon, force_radius }
}

/// A facet of a hull: the points x with `normal · x = offset`, the hull on the side below.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Facet {
    /// Outward unit normal.
    pub normal: Wrench,
    /// Signed distance of the facet's plane from the origin.
    pub offset: f64,
}

/// Relative size of the joggle.
const JOGGLE: f64 = 3e-8;

/// The facets of the convex hull of `points` in six dimensions, `None` when the points span
/// less than the whole space (or number more than [`MAX_HULL_POINTS`]).
pub fn hull_facets(points: &[Wrench]) -> Option<Vec<Facet>> {
    let scale = points.iter().map(|p| p.amax()).fold(0.0, f64::max);
    if !(7..=MAX_HULL_POINTS).contains(&points.len()) || !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    // Deterministic joggle (a fixed linear congruential sequence).
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let pts: Vec<Wrench> = points.iter().map(|p| p + Wrench::from_fn(|_, _| next() * JOGGLE * scale)).collect();
    let simplex = initial_simplex(&pts, scale)?;
    let interior = simplex.iter().fold(Wrench::zeros(), |a, &i| a + pts[i]) / 7.0;
    let mut facets: Vec<HullFacet> = Vec::new();
    for skip in 0..7 {
        let mut v = [0usize; 6];
        let mut k = 0;
        for (j, &i) in simplex.iter().enumerate() {
            if j != skip {
                v[k] = i;
                k += 1;
            }
        }
        v.sort_unstable();
        facets.push(HullFacet::new(v, &pts, &interior)?);
    }
    let tolerance = 1e-12 * scale;
    let mut ridges: Vec<u128> = Vec::new();
    let mut horizon: Vec<[usize; 5]> = Vec::new();
    // Farthest from the interior first: those are the likeliest hull vertices, so fewer
    // facets are made only to be removed, and points inside the hull are met when it is
    // already large enough to hold them.
    let mut order: Vec<usize> = (0..pts.len()).filter(|i| !simplex.contains(i)).collect();
    order.sort_by(|&a, &b| (pts[b] - interior).norm_squared().total_cmp(&(pts[a] - interior).norm_squared()));
    for i in order {
        let p = &pts[i];
        let visible: Vec<usize> =
            (0..facets.len()).filter(|&f| facets[f].normal.dot(p) - facets[f].offset > tolerance).collect();
        if visible.is_empty() {
            continue;
        }
        // A ridge of exactly one visible facet is on the horizon (simplicial facets): sorted,
        // it is a run of length one.
        ridges.clear();
        for &f in &visible {
            ridges.extend(facets[f].ridges().map(pack_ridge));
        }
        ridges.sort_unstable();
        horizon.clear();
        let mut k = 0;
        while k < ridges.len() {
            let run = ridges[k..].iter().take_while(|r| **r == ridges[k]).count();
            if run == 1 {
                horizon.push(unpack_ridge(ridges[k]));
            }
            k += run;
        }
        for &f in visible.iter().rev() {
            facets.swap_remove(f);
        }
        for &r in &horizon {
            let mut v = [0usize; 6];
            v[..5].copy_from_slice(&r);
            v[5] = i;
            v.sort_unstable();
            facets.push(HullFacet::new(v, &pts, &interior)?);
        }
    }
    Some(facets.into_iter().map(|f| Facet { normal: f.normal, offset: f.offset }).collect())
}

/// Most points [`hull_facets`] takes: a ridge's five vertex indices are packed into one
/// `u128`, 24 bits each (sorting the ridges as arrays was over a third of the hull's time in
/// a profile).
pub const MAX_HULL_POINTS: usize = 1 << RIDGE_INDEX_BITS;
const RIDGE_INDEX_BITS: u32 = 24;

/// A sorted ridge as one integer whose order is the arrays' lexicographic order.
fn pack_ridge(r: [usize; 5]) -> u128 {
    r.iter().fold(0u128, |acc, &v| (acc << RIDGE_INDEX_BITS) | v as u128)
}

fn unpack_ridge(packed: u128) -> [usize; 5] {
    let mask = (1u128 << RIDGE_INDEX_BITS) - 1;
    std::array::from_fn(|k| ((packed >> (RIDGE_INDEX_BITS * (4 - k as u32))) & mask) as usize)
}

/// A simplicial facet under construction.
struct HullFacet {
    vertices: [usize; 6],
    normal: Wrench,
    offset: f64,
}

impl HullFacet {
    /// The facet through `vertices`, oriented away from `interior`; `None` if they are flat.
    fn new(vertices: [usize; 6], pts: &[Wrench], interior: &Wrench) -> Option<Self> {
        let p0 = pts[vertices[0]];
        let mut rows = [[0.0; 6]; 5];
        for (row, &i) in rows.iter_mut().zip(&vertices[1..]) {
            let d = pts[i] - p0;
            row.copy_from_slice(d.as_slice());
        }
        let mut normal = null_direction(rows)?;
        let mut offset = normal.dot(&p0);
        if normal.dot(interior) > offset {
            normal = -normal;
            offset = -offset;
        }
        Some(HullFacet { vertices, normal, offset })
    }

    /// Its six ridges, each a sorted set of five vertices.
    fn ridges(&self) -> impl Iterator<Item = [usize; 5]> + '_ {
        (0..6).map(move |skip| {
            let mut r = [0usize; 5];
            let mut k = 0;
            for (j, &v) in self.vertices.iter().enumerate() {
                if j != skip {
                    r[k] = v;
                    k += 1;
                }
            }
            r
        })
    }
}

/// The unit direction orthogonal to five vectors in six dimensions (their null space), by
/// Gaussian elimination with full pivoting; `None` if they are dependent. (One elimination
/// instead of the six 5 × 5 cofactor determinants, which dominated planning time.)
fn null_direction(mut a: [[f64; 6]; 5]) -> Option<Wrench> {
    let mut cols = [0usize, 1, 2, 3, 4, 5];
    for k in 0..5 {
        let (mut pivot_row, mut pivot_col, mut best) = (k, k, 0.0);
        for (r, row) in a.iter().enumerate().skip(k) {
            for c in k..6 {
                let v = row[cols[c]].abs();
                if v > best {
                    (pivot_row, pivot_col, best) = (r, c, v);
                }
            }
        }
        if !(best > 0.0) || !best.is_finite() {
            return None;
        }
        a.swap(k, pivot_row);
        cols.swap(k, pivot_col);
        let pivot = a[k][cols[k]];
        for r in k + 1..5 {
            let f = a[r][cols[k]] / pivot;
            if f != 0.0 {
                for c in k..6 {
                    a[r][cols[c]] -= f * a[k][cols[c]];
                }
            }
        }
    }
    // The free coordinate is 1; back-substitute the pivots.
    let mut n = Wrench::zeros();
    n[cols[5]] = 1.0;
    for k in (0..5).rev() {
        let s: f64 = (k + 1..6).map(|c| a[k][cols[c]] * n[cols[c]]).sum();
        n[cols[k]] = -s / a[k][cols[k]];
    }
    let norm = n.norm();
    (norm > 0.0 && norm.is_finite()).then(|| n / norm)
}

/// Seven affinely independent points, greedily far apart; `None` if the points span less.
fn initial_simplex(pts: &[Wrench], scale: f64) -> Option<[usize; 7]> {
    let centroid = pts.iter().fold(Wrench::zeros(), |a, p| a + p) / pts.len() as f64;
    let first = (0..pts.len()).max_by(|&a, &b| (pts[a] - centroid).norm().total_cmp(&(pts[b] - centroid).norm()))?;
    let mut chosen = vec![first];
    let mut basis: Vec<Wrench> = Vec::new();
    while chosen.len() < 7 {
        let residual = |p: &Wrench| {
            let mut d = p - pts[first];
            for b in &basis {
                d -= b * b.dot(&d);
            }
            d
        };
        let best = (0..pts.len()).max_by(|&a, &b| residual(&pts[a]).norm().total_cmp(&residual(&pts[b]).norm()))?;
        let r = residual(&pts[best]);
        if r.norm() < 1e-9 * scale {
            return None;
        }
        basis.push(r.normalize());
        chosen.push(best);
    }
    let mut out = [0usize; 7];
    out.copy_from_slice(&chosen);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_ridges_sort_as_their_vertex_lists() {
        let ridges = [[0, 1, 2, 3, 4], [0, 1, 2, 3, 9], [0, 1, 2, 40, 41], [5, 6, 7, 8, 9], [7, 8, 9, 10, 16_777_215]];
        for pair in ridges.windows(2) {
            assert!(pack_ridge(pair[0]) < pack_ridge(pair[1]), "{pair:?}");
        }
        for r in ridges {
            assert_eq!(unpack_ridge(pack_ridge(r)), r);
        }
    }

    fn contact(p: [f64; 3], n: [f64; 3]) -> Contact {
        Contact { point: Point3::from(p), normal: Unit::new_normalize(Vector3::from(n)) }
    }

    /// ε of a symmetric two-contact pinch through the centre at ±a, derived by hand: with
    /// λ = a/ρ, L = max(1, 1/λ²), S = min(1, 1/λ²), the effective friction μ' = μ·cos(π/m)
    /// of an m-edge cone and κ = γ/ρ,
    /// ε = 1 / √max(1/κ² + L/μ'², 1 + (L + S)/μ'²).
    fn pinch_epsilon(mu: f64, edges: usize, gamma: f64, a: f64, rho: f64) -> f64 {
        let lambda = a / rho;
        let (l, s) = ((1.0f64).max(lambda.powi(-2)), (1.0f64).min(lambda.powi(-2)));
        let mu_e = mu * (std::f64::consts::PI / edges as f64).cos();
        let kappa = gamma / rho;
        1.0 / (1.0 / kappa.powi(2) + l / mu_e.powi(2)).max(1.0 + (l + s) / mu_e.powi(2)).sqrt()
    }

    #[test]
    fn the_null_direction_is_orthogonal_to_its_five_vectors() {
        let rows: [[f64; 6]; 5] = std::array::from_fn(|r| std::array::from_fn(|c| ((r * 7 + c * 3) % 11) as f64 - 5.0));
        let n = null_direction(rows).expect("independent rows");
        assert!((n.norm() - 1.0).abs() < 1e-12);
        for row in &rows {
            let dot: f64 = row.iter().zip(n.iter()).map(|(a, b)| a * b).sum();
            assert!(dot.abs() < 1e-12, "{dot}");
        }
        let mut zero = rows;
        zero[3] = [0.0; 6];
        assert!(null_direction(zero).is_none(), "a zero vector leaves no unique direction");
    }

    #[test]
    fn a_box_pinched_at_opposite_face_centres_matches_the_hand_computed_epsilon() {
        // A 60 × 40 × 100 mm box pinched across its 60 mm side, ρ its half diagonal.
        let half: [f64; 3] = [0.03, 0.02, 0.05];
        let rho = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt();
        for (mu, gamma) in [(0.8, 0.0024), (0.5, 0.0015), (0.3, 0.02)] {
            let model = ContactModel { friction: mu, cone_edges: 8, torsion_m: gamma };
            let contacts = [contact([0.03, 0.0, 0.0], [-1.0, 0.0, 0.0]), contact([-0.03, 0.0, 0.0], [1.0, 0.0, 0.0])];
            let eps = epsilon(&contacts, &Point3::origin(), rho, &model);
            let expected = pinch_epsilon(mu, 8, gamma, 0.03, rho);
            assert!((eps - expected).abs() < 1e-5 * expected.max(1e-3), "μ {mu}: ε {eps} vs {expected}");
        }
    }

    #[test]
    fn a_box_pinched_at_two_opposite_edges_matches_the_hand_computed_epsilon() {
        // The same box pinched across the diagonal of its 60 × 40 section at two vertical
        // edges, the fingers pushing along the diagonal: a pinch at ±a with a the half diagonal.
        let half: [f64; 3] = [0.03, 0.02, 0.05];
        let rho = (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt();
        let d = Vector3::new(half[0], half[1], 0.0);
        let a = d.norm();
        let model = ContactModel { friction: 0.8, cone_edges: 8, torsion_m: 0.0024 };
        let contacts = [
            Contact { point: Point3::from(d), normal: Unit::new_normalize(-d) },
            Contact { point: Point3::from(-d), normal: Unit::new_normalize(d) },
        ];
        let eps = epsilon(&contacts, &Point3::origin(), rho, &model);
        let expected = pinch_epsilon(0.8, 8, 0.0024, a, rho);
        assert!((eps - expected).abs() < 1e-5 * expected, "ε {eps} vs {expected}");
        // The edges lie farther out than the face centres: a longer lever for the tangential
        // forces against the same torsion, so the edge pinch is not worse here.
        let faces = pinch_epsilon(0.8, 8, 0.0024, half[0], rho);
        assert!(expected >= faces - 1e-12);
    }

    #[test]
    fn the_force_radius_of_a_centred_pinch_matches_the_hand_computed_value() {
        // Through the centre, the moments cancel only if both pads give the same tangential
        // force t, so |t| ≤ μ'·min(w₁, w₂) with normal forces w₁ + w₂ = 1 and μ' = μ·cos(π/m)
        // the cone's inscribed friction (between two of its m edges). A force λ at angle θ to
        // the closing line needs w₂ − w₁ = λ·cos θ and 2t = λ·sin θ, so
        // λ = μ' / (sin θ + μ'·|cos θ|), least at tan θ = 1/μ': λ = μ' / √(1 + μ'²).
        let contacts = [contact([0.03, 0.0, 0.0], [-1.0, 0.0, 0.0]), contact([-0.03, 0.0, 0.0], [1.0, 0.0, 0.0])];
        for (mu, rho) in [(0.8, 0.06), (0.5, 0.06), (0.3, 0.2)] {
            let model = ContactModel { friction: mu, cone_edges: 8, torsion_m: 0.0024 };
            let r = wrench_space_quality(&contacts, &Point3::origin(), rho, &model);
            let inscribed = mu * (std::f64::consts::PI / 8.0).cos();
            let expected = inscribed / (1.0 + inscribed * inscribed).sqrt();
            assert!((r.force_radius - expected).abs() < 1e-5, "μ {mu}: {} vs {expected}", r.force_radius);
            assert!(r.force_radius >= r.epsilon - 1e-12, "a section of the hull holds its ball");
        }
        let model = ContactModel { friction: 0.8, cone_edges: 8, torsion_m: 0.0024 };
        let a = wrench_space_quality(&contacts, &Point3::origin(), 0.06, &model).force_radius;
        let b = wrench_space_quality(&contacts, &Point3::origin(), 0.3, &model).force_radius;
        assert!((a - b).abs() < 1e-6, "no torque scale in it: {a} vs {b}");
    }

    #[test]
    fn a_pinch_far_from_the_centre_of_mass_resists_little_force_there() {
        // A spoon-like handle pinch: 6 mm across, 50 mm along the handle from the centre of
        // mass. A sideways force through the centre turns it about the vertical, against a
        // couple only 6 mm wide: the force radius falls far below the centred pinch's, by
        // about the ratio of the couple's width to the lever.
        let model = ContactModel { friction: 0.8, cone_edges: 8, torsion_m: 0.0024 };
        let at = |y: f64| {
            let c = [contact([0.003, y, 0.0], [-1.0, 0.0, 0.0]), contact([-0.003, y, 0.0], [1.0, 0.0, 0.0])];
            wrench_space_quality(&c, &Point3::origin(), 0.1, &model).force_radius
        };
        let (centred, off) = (at(0.0), at(0.05));
        assert!(off < 0.2 * centred, "centred {centred}, 50 mm off {off}");
        assert!(at(0.02) > off && at(0.02) < centred, "it falls with the lever");
    }

    #[test]
    fn without_friction_or_off_centre_closure_is_lost_or_weaker() {
        let model = ContactModel { friction: 0.8, cone_edges: 8, torsion_m: 0.0024 };
        let pinch = |z: f64| [contact([0.03, 0.0, z], [-1.0, 0.0, 0.0]), contact([-0.03, 0.0, z], [1.0, 0.0, 0.0])];
        let centred = epsilon(&pinch(0.0), &Point3::origin(), 0.06, &model);
        let high = epsilon(&pinch(0.04), &Point3::origin(), 0.06, &model);
        assert!(centred > 0.0 && high < centred, "centred {centred}, 40 mm above the centre {high}");
        // Frictionless point contacts cannot resist a tangential force.
        let frictionless = ContactModel { friction: 0.0, cone_edges: 8, torsion_m: 0.0 };
        assert_eq!(epsilon(&pinch(0.0), &Point3::origin(), 0.06, &frictionless), 0.0);
        // Two contacts pushing the same way do not close.
        let same_side = [contact([0.03, 0.0, 0.0], [-1.0, 0.0, 0.0]), contact([0.03, 0.01, 0.0], [-1.0, 0.0, 0.0])];
        assert_eq!(epsilon(&same_side, &Point3::origin(), 0.06, &model), 0.0);
    }

    #[test]
    fn the_hull_agrees_with_brute_force_on_random_points() {
        // Brute force: the ball radius is the least distance from the origin to a plane
        // through six points with every point on one side.
        let mut state = 12345u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for trial in 0..4 {
            // Around the origin (inside) for most, shifted off it (outside) for the last.
            let shift = if trial == 3 { 2.0 } else { 0.0 };
            let mut pts: Vec<Wrench> = (0..6)
                .flat_map(|i| {
                    [1.0, -1.0].map(|s| {
                        Wrench::from_fn(|r, _| if r == i { s * (0.5 + 0.4 * rnd().abs()) } else { 0.2 * rnd() })
                    })
                })
                .collect();
            pts.extend((0..4).map(|_| Wrench::from_fn(|_, _| rnd())));
            for p in &mut pts {
                p[0] += shift;
            }
            let mut best = f64::INFINITY;
            let n = pts.len();
            let mut idx = [0usize; 6];
            fn combos(start: usize, k: usize, n: usize, idx: &mut [usize; 6], f: &mut dyn FnMut(&[usize; 6])) {
                if k == 6 {
                    f(idx);
                    return;
                }
                for i in start..n {
                    idx[k] = i;
                    combos(i + 1, k + 1, n, idx, f);
                }
            }
            let interior = pts.iter().fold(Wrench::zeros(), |a, p| a + p) / n as f64;
            combos(0, 0, n, &mut idx, &mut |v| {
                let Some(f) = HullFacet::new(*v, &pts, &interior) else { return };
                if pts.iter().all(|p| f.normal.dot(p) <= f.offset + 1e-9) {
                    best = best.min(f.offset);
                }
            });
            let expected = best.max(0.0);
            let got = ball_radius(&pts);
            assert!((got - expected).abs() < 1e-6, "hull {got} vs brute force {expected}");
        }
    }
}
