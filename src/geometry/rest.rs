//! The stable rests of a rigid object on a plane: the faces of its convex hull over which its
//! centre of mass stands (the quasi-static rule of Goldberg et al., "Part pose statistics:
//! estimators and experiments", IEEE T-RA 1999).
//!
//! An object at rest on a table lies on one of its hull's faces, with the centre of mass
//! projecting inside that face; any other contact set tips over. A scanned bottom is not one
//! plane but many nearly coplanar hull triangles, so triangles whose normals and planes agree
//! within [`FACET_ANGLE_RAD`] and [`FACET_OFFSET`] form one face.

use nalgebra::{Point2, Point3, Unit, Vector3};

use super::mesh::{from_parry, to_parry};

/// Hull triangles within this angle of a face's normal belong to it, radians: a scanned flat
/// bottom's hull triangles agree to a few hundredths of a degree, a curved bottom's
/// neighbours differ by more, and the face's normal is the object's tilt at rest.
pub const FACET_ANGLE_RAD: f64 = 0.005;
/// ... and within this fraction of the object's size of its plane.
pub const FACET_OFFSET: f64 = 0.001;

/// One way the object can rest on a plane.
#[derive(Clone, Debug, PartialEq)]
pub struct Rest {
    /// The model-frame direction that points into the plane (the face's outward normal).
    pub down: Unit<Vector3<f64>>,
    /// The face's offset along `down`: the model's points satisfy `p · down ≤ support`.
    pub support: f64,
    /// How far inside the face the centre of mass projects, metres (its stability margin).
    pub margin_m: f64,
}

/// The stable rests of a body whose surface holds `points` and whose centre of mass is
/// `center_of_mass`, widest margin first. Empty for degenerate (flat or too few) points.
pub fn stable_rests(points: &[Point3<f64>], center_of_mass: &Point3<f64>) -> Vec<Rest> {
    let pts: Vec<_> = points.iter().map(to_parry).collect();
    if pts.len() < 4 {
        return vec![];
    }
    let (hull, triangles) = parry3d::transformation::convex_hull(&pts);
    let hull: Vec<Point3<f64>> = hull.iter().map(from_parry).collect();
    let (lo, hi) =
        hull.iter().fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), p| {
            (lo.inf(&p.coords), hi.sup(&p.coords))
        });
    let size = (hi - lo).norm().max(1e-9);
    // Hull triangles, largest first, so each face's normal is set by its largest part.
    let mut tris: Vec<(Vector3<f64>, f64, [u32; 3])> = triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| hull[i as usize]);
            let n = (b - a).cross(&(c - a));
            let area = 0.5 * n.norm();
            n.try_normalize(1e-18).map(|n| (n, area, *t))
        })
        .collect();
    tris.sort_by(|a, b| b.1.total_cmp(&a.1));
    let cos_limit = FACET_ANGLE_RAD.cos();
    let support_of = |n: &Vector3<f64>| hull.iter().map(|p| p.coords.dot(n)).fold(f64::NEG_INFINITY, f64::max);
    // Faces: the normal and plane offset of their largest triangle, and their vertices.
    let mut faces: Vec<(Vector3<f64>, f64, Vec<u32>)> = Vec::new();
    for (n, _, t) in tris {
        let offset = hull[t[0] as usize].coords.dot(&n);
        let home = faces
            .iter_mut()
            .find(|(first, plane, _)| first.dot(&n) >= cos_limit && (offset - plane).abs() <= FACET_OFFSET * size);
        match home {
            Some((_, _, vertices)) => vertices.extend(t),
            None => faces.push((n, offset, t.to_vec())),
        }
    }
    let mut rests: Vec<Rest> = faces
        .into_iter()
        .filter_map(|(normal, _, vertices)| {
            let down = Unit::new_normalize(normal);
            let (u, v) = plane_basis(&down);
            let flat = |p: &Point3<f64>| Point2::new(p.coords.dot(&u), p.coords.dot(&v));
            let polygon = convex_polygon(vertices.iter().map(|&i| flat(&hull[i as usize])).collect());
            let margin_m = inside_margin(&polygon, &flat(center_of_mass))?;
            (margin_m > 0.0).then(|| Rest { down, support: support_of(&down), margin_m })
        })
        .collect();
    rests.sort_by(|a, b| b.margin_m.total_cmp(&a.margin_m));
    rests
}

/// Two unit vectors u, v spanning the plane orthogonal to the unit `n`, (u, v, n) right-handed.
pub fn plane_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = n.cross(&helper).normalize();
    (u, n.cross(&u))
}

/// The convex hull of 2-D points, counter-clockwise (Andrew's monotone chain).
fn convex_polygon(mut p: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in [p.clone(), p.into_iter().rev().collect()] {
        let start = hull.len();
        for q in pass {
            while hull.len() >= start + 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], &q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The distance from `q` to the nearest edge of the counter-clockwise convex `polygon`,
/// negative outside; `None` for a polygon of fewer than three corners.
fn inside_margin(polygon: &[Point2<f64>], q: &Point2<f64>) -> Option<f64> {
    if polygon.len() < 3 {
        return None;
    }
    let mut margin = f64::INFINITY;
    for (i, a) in polygon.iter().enumerate() {
        let b = &polygon[(i + 1) % polygon.len()];
        let edge = b - a;
        let length = edge.norm();
        if length <= 1e-15 {
            continue;
        }
        margin = margin.min(edge.perp(&(q - a)) / length);
    }
    margin.is_finite().then_some(margin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shapes::cuboid;

    #[test]
    fn a_box_rests_on_each_of_its_six_faces() {
        let mesh = cuboid([0.2, 0.1, 0.05]);
        let rests = stable_rests(&mesh.vertices, &Point3::origin());
        assert_eq!(rests.len(), 6, "{rests:?}");
        // The widest margin is half the smaller side of the largest faces: 0.05 m.
        assert!((rests[0].margin_m - 0.05).abs() < 1e-6, "{rests:?}");
        for r in &rests {
            let axis = r.down.iter().map(|c| c.abs()).fold(0.0, f64::max);
            assert!((axis - 1.0).abs() < 1e-6, "{r:?}");
            let half = [0.1, 0.05, 0.025].iter().zip(r.down.iter()).map(|(h, d)| h * d.abs()).sum::<f64>();
            assert!((r.support - half).abs() < 1e-6, "{r:?}");
        }
    }

    #[test]
    fn a_face_the_centre_of_mass_projects_beyond_is_no_rest() {
        // A box leaning so far that its top lies wholly beside its foot: it cannot stand on
        // its 2 × 10 cm foot (or its top), only on its long slanted sides or its ends.
        let mut vertices = Vec::new();
        for (z, shift) in [(0.0, 0.0), (0.1, 0.2)] {
            for (x, y) in [(0.0, 0.0), (0.02, 0.0), (0.0, 0.1), (0.02, 0.1)] {
                vertices.push(Point3::new(x + shift, y, z));
            }
        }
        let centroid = Point3::from(vertices.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 8.0);
        let rests = stable_rests(&vertices, &centroid);
        assert!(!rests.is_empty());
        assert!(rests.iter().all(|r| r.down.z.abs() < 0.9), "{rests:?}");
        assert!(rests.iter().any(|r| (r.down.y.abs() - 1.0).abs() < 1e-9), "{rests:?}");
    }
}
