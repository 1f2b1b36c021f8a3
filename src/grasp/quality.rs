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
//! The hull is an incremental (beneath-beyond) hull in six dimensions over twenty to forty
//! points. Facets know their neighbours, so a new point's horizon is found by looking across
//! the visible facets' ridges, and each new facet's normal is a combination of the two at its
//! horizon ridge (as in quickhull). The points are joggled by a few parts in 10⁸ first, as
//! qhull's `QJ` does, so every facet is a simplex; ε moves by as much.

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
    let tolerance = 1e-12 * scale;
    let mut hull = Hull { pts: &pts, interior, scale, facets: Vec::with_capacity(128), free: Vec::new() };
    for skip in 0..7 {
        let mut v = [0u16; 6];
        let mut k = 0;
        for (j, &i) in simplex.iter().enumerate() {
            if j != skip {
                v[k] = i as u16;
                k += 1;
            }
        }
        v.sort_unstable();
        let mut facet = HullFacet::new(v, &pts, &interior)?;
        // Across the ridge without vertex u lies the facet that skips u.
        for (k, &u) in v.iter().enumerate() {
            facet.neighbours[k] = simplex.iter().position(|&s| s == u as usize)? as u32;
        }
        hull.facets.push(facet);
    }
    let mut visible: Vec<usize> = Vec::new();
    let mut is_visible: Vec<bool> = Vec::new();
    let mut horizon: Vec<HorizonRidge> = Vec::new();
    // (the four vertices besides the new point, new facet slot × 6 + ridge slot)
    let mut open_ridges: Vec<(u64, u32)> = Vec::new();
    let mut table: Vec<(u64, u32)> = Vec::new();
    // Farthest from the interior first: those are the likeliest hull vertices, so fewer
    // facets are made only to be removed, and points inside the hull are met when it is
    // already large enough to hold them.
    let mut order: Vec<(f64, usize)> =
        (0..pts.len()).filter(|i| !simplex.contains(i)).map(|i| ((pts[i] - interior).norm_squared(), i)).collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (_, i) in order {
        let p = &pts[i];
        visible.clear();
        visible.extend((0..hull.facets.len()).filter(|&f| {
            let facet = &hull.facets[f];
            facet.alive && facet.normal.dot(p) - facet.offset > tolerance
        }));
        if visible.is_empty() {
            continue;
        }
        is_visible.clear();
        is_visible.resize(hull.facets.len(), false);
        for &f in &visible {
            is_visible[f] = true;
        }
        // The horizon: ridges between a visible facet and a hidden one (simplicial facets).
        horizon.clear();
        for &f in &visible {
            let facet = &hull.facets[f];
            for (slot, &g) in facet.neighbours.iter().enumerate() {
                if !is_visible[g as usize] {
                    let hidden = &hull.facets[g as usize];
                    let slot_in_hidden = hidden.vertices.iter().position(|u| !facet.vertices.contains(u))?;
                    horizon.push(HorizonRidge { visible: f, slot, hidden: g as usize, slot_in_hidden });
                }
            }
        }
        // New facets go into slots freed before this point, so the visible ones stay readable.
        open_ridges.clear();
        let new_point = i as u16;
        for h in &horizon {
            let facet = hull.cone_facet(h, new_point)?;
            let at_point = facet.vertices.iter().position(|&u| u == new_point)?;
            let slot = hull.place(facet);
            let facet = &mut hull.facets[slot];
            facet.neighbours[at_point] = h.hidden as u32;
            for k in (0..6).filter(|&k| k != at_point) {
                let others = facet.vertices.iter().enumerate().filter(|&(j, &u)| j != k && u != new_point);
                let key = others.fold(0u64, |acc, (_, &u)| (acc << 16) | u as u64);
                open_ridges.push((key, (slot * 6 + k) as u32));
            }
            hull.facets[h.hidden].neighbours[h.slot_in_hidden] = slot as u32;
        }
        for &f in &visible {
            hull.facets[f].alive = false;
            hull.free.push(f);
        }
        // The new facets meet each other across their ridges through the new point, in pairs
        // (an open-addressing table: sorting them was the hull's largest cost).
        let bits = (2 * open_ridges.len()).next_power_of_two().trailing_zeros().max(4);
        table.clear();
        table.resize(1 << bits, (EMPTY_KEY, 0));
        let mut matched = 0;
        for &(key, ridge) in &open_ridges {
            let mut at = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize;
            loop {
                let (k, other) = table[at];
                if k == EMPTY_KEY {
                    table[at] = (key, ridge);
                    break;
                }
                if k == key {
                    let (a, b) = (ridge as usize, other as usize);
                    hull.facets[a / 6].neighbours[a % 6] = (b / 6) as u32;
                    hull.facets[b / 6].neighbours[b % 6] = (a / 6) as u32;
                    table[at].0 = MATCHED_KEY;
                    matched += 2;
                    break;
                }
                at = (at + 1) & ((1 << bits) - 1);
            }
        }
        if matched != open_ridges.len() {
            return None;
        }
    }
    Some(hull.facets.into_iter().filter(|f| f.alive).map(|f| Facet { normal: f.normal, offset: f.offset }).collect())
}

/// Most points [`hull_facets`] takes: vertex indices are 16 bits (a new facet's ridge through
/// the new point is then one `u64` key, which its neighbour across it shares).
pub const MAX_HULL_POINTS: usize = u16::MAX as usize;

/// Keys no ridge has (four 16-bit indices below `u16::MAX`): a free table entry, and one
/// whose pair was found (kept, so later probes pass over it).
const EMPTY_KEY: u64 = u64::MAX;
const MATCHED_KEY: u64 = u64::MAX - 1;

/// A ridge of the horizon: `slot` of the `visible` facet, `slot_in_hidden` of the `hidden` one.
#[derive(Clone, Copy)]
struct HorizonRidge {
    visible: usize,
    slot: usize,
    hidden: usize,
    slot_in_hidden: usize,
}

/// A hull under construction: facets with their neighbours, removed ones kept for reuse.
struct Hull<'a> {
    pts: &'a [Wrench],
    interior: Wrench,
    scale: f64,
    facets: Vec<HullFacet>,
    free: Vec<usize>,
}

impl Hull<'_> {
    /// The facet through horizon ridge `h` and point `i`. Its normal lies in the plane of the
    /// two normals at the ridge, so it comes from them without an elimination (as quickhull
    /// does), unless they are too near opposite or the result misses a vertex.
    fn cone_facet(&self, h: &HorizonRidge, i: u16) -> Option<HullFacet> {
        let seen = &self.facets[h.visible];
        let hidden = &self.facets[h.hidden];
        let mut vertices = seen.vertices;
        vertices[h.slot] = i;
        vertices.sort_unstable();
        let on_ridge = seen.vertices[(h.slot + 1) % 6] as usize;
        let d = self.pts[i as usize] - self.pts[on_ridge];
        let (a, b) = (seen.normal.dot(&d), hidden.normal.dot(&d));
        let n = hidden.normal * a - seen.normal * b;
        let norm = n.norm();
        if norm > 1e-3 * (a.abs() + b.abs()) {
            let normal = n / norm;
            let offset = normal.dot(&self.pts[vertices[0] as usize]);
            let off_plane =
                vertices.iter().map(|&u| (normal.dot(&self.pts[u as usize]) - offset).abs()).fold(0.0, f64::max);
            if off_plane <= 1e-13 * self.scale && normal.dot(&self.interior) < offset {
                return Some(HullFacet { vertices, normal, offset, neighbours: [u32::MAX; 6], alive: true });
            }
        }
        HullFacet::new(vertices, self.pts, &self.interior)
    }

    /// Stores `facet` in a free slot, or a new one.
    fn place(&mut self, facet: HullFacet) -> usize {
        match self.free.pop() {
            Some(slot) => {
                self.facets[slot] = facet;
                slot
            }
            None => {
                self.facets.push(facet);
                self.facets.len() - 1
            }
        }
    }
}

/// A simplicial facet under construction.
struct HullFacet {
    /// Sorted vertex indices.
    vertices: [u16; 6],
    normal: Wrench,
    offset: f64,
    /// The facet across each ridge: `neighbours[k]` shares every vertex but `vertices[k]`.
    neighbours: [u32; 6],
    /// False once removed (its slot is then free).
    alive: bool,
}

impl HullFacet {
    /// The facet through `vertices`, oriented away from `interior`; `None` if they are flat.
    fn new(vertices: [u16; 6], pts: &[Wrench], interior: &Wrench) -> Option<Self> {
        let p0 = pts[vertices[0] as usize];
        let mut rows = [[0.0; 6]; 5];
        for (row, &i) in rows.iter_mut().zip(&vertices[1..]) {
            let d = pts[i as usize] - p0;
            row.copy_from_slice(d.as_slice());
        }
        let mut normal = null_direction(rows)?;
        let mut offset = normal.dot(&p0);
        if normal.dot(interior) > offset {
            normal = -normal;
            offset = -offset;
        }
        Some(HullFacet { vertices, normal, offset, neighbours: [u32::MAX; 6], alive: true })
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
    fn regular_polytopes_have_their_hand_computed_facets_and_inradius() {
        let holds_every_point = |facets: &[Facet], pts: &[Wrench]| {
            facets.iter().all(|f| pts.iter().all(|p| f.normal.dot(p) <= f.offset + 1e-6))
        };
        // The cross-polytope ±e_k: 2⁶ simplicial facets x·s = 1 (s a sign vector), each
        // 1/√6 from the origin.
        let cross: Vec<Wrench> =
            (0..12).map(|k| Wrench::from_fn(|r, _| if r == k / 2 { [1.0, -1.0][k % 2] } else { 0.0 })).collect();
        let facets = hull_facets(&cross).expect("full-dimensional");
        assert_eq!(facets.len(), 64);
        assert!(holds_every_point(&facets, &cross));
        for f in &facets {
            assert!((f.offset - 1.0 / 6f64.sqrt()).abs() < 1e-6, "offset {}", f.offset);
        }
        // The cube's 64 vertices ±1: the joggle triangulates its 12 faces (5! simplices or
        // more each) and bends slivers over its edges; its inradius stays 1.
        let cube: Vec<Wrench> =
            (0..64).map(|m: usize| Wrench::from_fn(|r, _| if m >> r & 1 == 1 { 1.0 } else { -1.0 })).collect();
        let facets = hull_facets(&cube).expect("full-dimensional");
        assert!(facets.len() >= 12 * 120, "{} facets", facets.len());
        assert!(holds_every_point(&facets, &cube));
        assert!((ball_radius(&cube) - 1.0).abs() < 1e-6);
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
                let Some(f) = HullFacet::new(v.map(|i| i as u16), &pts, &interior) else { return };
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
