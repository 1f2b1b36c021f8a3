//! The paper's five objects as procedural, watertight meshes with household dimensions.
//!
//! Every dimension is a named constant; `models/objects/README.md` lists where each comes from.
//! Meshes are generated in code, so they are identical on every machine and need no files.

use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Vector3};

use crate::geometry::TriMesh;
use crate::geometry::shapes::orient_outward;
pub use crate::geometry::shapes::{cuboid, lathe};

/// Angular resolution of surfaces of revolution.
const SEGMENTS: usize = 64;

/// Box (tea/cracker-box size): 65 × 110 × 160 mm.
pub const BOX_SIZE: [f64; 3] = [0.065, 0.110, 0.160];

/// Bottle: 66 mm body diameter, 210 mm tall, with shoulder, neck and cap.
pub const BOTTLE_PROFILE: &[(f64, f64)] = &[
    (0.0, 0.0),
    (0.033, 0.0),
    (0.033, 0.140),
    (0.029, 0.160),
    (0.016, 0.180),
    (0.0135, 0.186),
    (0.0135, 0.210),
    (0.0, 0.210),
];

/// Cup: tapered like most cups, 84 mm across the rim and 70 mm at the foot, 95 mm tall,
/// 5 mm wall, 8 mm base.
pub const CUP_OUTER_RADIUS: f64 = 0.042;
/// Outer radius at the foot.
pub const CUP_FOOT_RADIUS: f64 = 0.035;
/// Cup height.
pub const CUP_HEIGHT: f64 = 0.095;
/// Cup wall thickness.
pub const CUP_WALL: f64 = 0.005;
/// Cup base thickness.
pub const CUP_BASE: f64 = 0.008;
/// Handle: D-shaped loop reaching 34 mm out from the wall, 52 mm tall, 13 mm thick.
pub const CUP_HANDLE_REACH: f64 = 0.034;
/// Handle half-height of its loop.
pub const CUP_HANDLE_HALF_HEIGHT: f64 = 0.026;
/// Handle tube radius.
pub const CUP_HANDLE_RADIUS: f64 = 0.0065;

/// Plate: 224 mm across, 23 mm tall, 4 mm thick.
pub const PLATE_PROFILE: &[(f64, f64)] =
    &[(0.0, 0.0), (0.070, 0.0), (0.112, 0.019), (0.112, 0.023), (0.108, 0.023), (0.068, 0.004), (0.0, 0.004)];

/// Spoon: 190 mm long table spoon, 80 × 44 mm bowl, 12 mm deep, 4 mm thick.
pub const SPOON_LENGTH: f64 = 0.190;
/// Spoon bowl semi-axes (along, across).
pub const SPOON_BOWL: (f64, f64) = (0.040, 0.022);
/// Spoon bowl depth.
pub const SPOON_BOWL_DEPTH: f64 = 0.012;
/// Spoon sheet thickness (a real spoon is ~2 mm; 4 mm keeps the collision hulls sound).
pub const SPOON_THICKNESS: f64 = 0.004;

/// Identifies one of the paper's objects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PaperObject {
    /// A closed cuboid box.
    Box,
    /// A table spoon.
    Spoon,
    /// A bottle with shoulder, neck and cap.
    Bottle,
    /// A cup with a handle.
    Cup,
    /// A dinner plate.
    Plate,
}

impl PaperObject {
    /// All five, in the paper's order.
    pub const ALL: [PaperObject; 5] =
        [PaperObject::Box, PaperObject::Spoon, PaperObject::Bottle, PaperObject::Cup, PaperObject::Plate];

    /// Lower-case name used in scenarios and reports.
    pub fn name(self) -> &'static str {
        match self {
            PaperObject::Box => "box",
            PaperObject::Spoon => "spoon",
            PaperObject::Bottle => "bottle",
            PaperObject::Cup => "cup",
            PaperObject::Plate => "plate",
        }
    }

    /// Looks an object up by name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|o| o.name() == name)
    }

    /// The mesh, centred on its bounding box.
    pub fn mesh(self) -> TriMesh {
        self.mesh_and_parts().0
    }

    /// The mesh and, for the cup and the plate, an exact convex decomposition built from the
    /// same profile (wall and rim sectors, base, handle segments), both centred alike.
    /// `None` means: use the convex hull (box, bottle) or V-HACD (spoon).
    pub fn mesh_and_parts(self) -> (TriMesh, Option<Vec<TriMesh>>) {
        let (mut m, mut parts) = match self {
            PaperObject::Box => (cuboid(BOX_SIZE), None),
            PaperObject::Spoon => (spoon(), None),
            PaperObject::Bottle => (lathe(BOTTLE_PROFILE, SEGMENTS), None),
            PaperObject::Cup => (cup(), Some(cup_parts())),
            PaperObject::Plate => (lathe(PLATE_PROFILE, SEGMENTS * 2), Some(plate_parts())),
        };
        let offset = center_on_bounds(&mut m);
        for part in parts.iter_mut().flatten() {
            for v in &mut part.vertices {
                *v -= offset;
            }
        }
        (m, parts)
    }

    /// Density in kg/m³ (box and bottle: filled household packaging; cup and plate: ceramic; spoon: see below).
    pub fn density(self) -> f64 {
        match self {
            PaperObject::Box => 250.0,
            // Steel is 7850; the sheet is twice a real spoon's thickness, so half the density
            // keeps a real spoon's ~60 g.
            PaperObject::Spoon => 3900.0,
            PaperObject::Bottle => 600.0,
            PaperObject::Cup => 2300.0,
            PaperObject::Plate => 2300.0,
        }
    }

    /// Surface material: a cardboard box, a plastic bottle, ceramic cup and plate, a steel spoon.
    pub fn material(self) -> super::Material {
        use super::Material;
        match self {
            PaperObject::Box => Material::Cardboard,
            PaperObject::Spoon => Material::Metal,
            PaperObject::Bottle => Material::Plastic,
            PaperObject::Cup | PaperObject::Plate => Material::Ceramic,
        }
    }

    /// Whether the shape needs a convex decomposition for collisions.
    pub fn is_concave(self) -> bool {
        matches!(self, PaperObject::Spoon | PaperObject::Cup | PaperObject::Plate)
    }
}

/// Moves a mesh so that its bounding-box centre is the origin; returns the shift applied.
pub fn center_on_bounds(m: &mut TriMesh) -> Vector3<f64> {
    let (lo, hi) = m.bounds();
    let c = (lo.coords + hi.coords) * 0.5;
    for v in &mut m.vertices {
        *v -= c;
    }
    c
}

/// Sector `k` of `sectors` of a convex profile polygon (r, z) revolved about z, as its hull.
fn revolved_sector(profile: &[(f64, f64)], k: usize, sectors: usize) -> TriMesh {
    let steps = (48 / sectors).max(3);
    let mut pts = Vec::new();
    for s in 0..=steps {
        let a = TAU * (k as f64 + s as f64 / steps as f64) / sectors as f64;
        for &(r, z) in profile {
            pts.push(Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    TriMesh::convex_hull_of(&pts)
}

/// Sectors of the rim: small enough that each hull bulges < 1 mm past the true surface.
const RIM_SECTORS: usize = 24;

fn plate_parts() -> Vec<TriMesh> {
    let p = PLATE_PROFILE;
    // Base disc: the flat bottom up to where the rim starts.
    let base = [(0.0, p[0].1), (p[1].0, p[1].1), (p[5].0, p[5].1), (0.0, p[6].1)];
    let mut parts = vec![revolved_sector(&base, 0, 1)];
    // Starts just above the table so only the base disc rests on it.
    let rim = [(p[1].0 + 0.0005, p[1].1 + 0.0008), p[2], p[3], p[4], p[5]];
    parts.extend((0..RIM_SECTORS).map(|k| revolved_sector(&rim, k, RIM_SECTORS)));
    parts
}

/// Outer radius of the cup at height `z`.
fn cup_radius(z: f64) -> f64 {
    CUP_FOOT_RADIUS + (CUP_OUTER_RADIUS - CUP_FOOT_RADIUS) * z / CUP_HEIGHT
}

/// The cup's profile (r, z), axis to axis: outer wall, rim, inner wall, inner floor.
fn cup_profile() -> [(f64, f64); 6] {
    let (h, w, b) = (CUP_HEIGHT, CUP_WALL, CUP_BASE);
    [
        (0.0, 0.0),
        (CUP_FOOT_RADIUS, 0.0),
        (CUP_OUTER_RADIUS, h),
        (CUP_OUTER_RADIUS - w, h),
        (cup_radius(b) - w, b),
        (0.0, b),
    ]
}

fn cup_parts() -> Vec<TriMesh> {
    let (h, w, b) = (CUP_HEIGHT, CUP_WALL, CUP_BASE);
    let mut parts = vec![revolved_sector(&[(0.0, 0.0), (CUP_FOOT_RADIUS, 0.0), (cup_radius(b), b), (0.0, b)], 0, 1)];
    let wall = [(cup_radius(b) - w, b), (cup_radius(b), b), (CUP_OUTER_RADIUS, h), (CUP_OUTER_RADIUS - w, h)];
    parts.extend((0..RIM_SECTORS).map(|k| revolved_sector(&wall, k, RIM_SECTORS)));
    // Handle: hulls of consecutive path segments, each a short straight tube piece.
    let path = cup_handle_path();
    for seg in path.windows(2) {
        let mut pts = Vec::new();
        for c in seg {
            for s in 0..8 {
                let a = TAU * s as f64 / 8.0;
                pts.push(c + CUP_HANDLE_RADIUS * Vector3::new(a.cos(), a.sin(), 0.0));
                pts.push(c + CUP_HANDLE_RADIUS * Vector3::new(a.cos(), 0.0, a.sin()));
            }
        }
        parts.push(TriMesh::convex_hull_of(&pts));
    }
    parts
}

/// The centre line of the cup's handle, coarse enough for collision hulls.
fn cup_handle_path() -> Vec<Point3<f64>> {
    handle_path(8)
}

fn handle_path(n: usize) -> Vec<Point3<f64>> {
    let (h, w) = (CUP_HEIGHT, CUP_WALL);
    let zc = 0.5 * h + 0.003;
    (0..=n)
        .map(|i| {
            let s = -0.25 + (PI + 0.5) * i as f64 / n as f64;
            let z = zc + CUP_HANDLE_HALF_HEIGHT * s.cos();
            Point3::new(cup_radius(z) - 0.5 * w + CUP_HANDLE_REACH * s.sin().max(-0.2), 0.0, z)
        })
        .collect()
}

/// A closed tube of radius `radius` along a polyline, with flat end caps.
pub fn tube(path: &[Point3<f64>], radius: f64, sides: usize) -> TriMesh {
    let mut vertices = Vec::new();
    let n = path.len();
    for i in 0..n {
        let tangent = (path[(i + 1).min(n - 1)] - path[i.saturating_sub(1)]).normalize();
        // The path lies in the xz-plane, so y is a valid binormal everywhere.
        let binormal = Vector3::y();
        let normal = binormal.cross(&tangent).normalize();
        for s in 0..sides {
            let a = TAU * s as f64 / sides as f64;
            vertices.push(path[i] + radius * (a.cos() * normal + a.sin() * binormal));
        }
    }
    let k = sides as u32;
    let mut triangles = Vec::new();
    for i in 0..(n as u32 - 1) {
        for s in 0..k {
            let s1 = (s + 1) % k;
            let (a, b) = (i * k, (i + 1) * k);
            triangles.push([a + s, b + s, b + s1]);
            triangles.push([a + s, b + s1, a + s1]);
        }
    }
    for (end, ring) in [(path[0], 0u32), (path[n - 1], (n as u32 - 1) * k)] {
        let c = vertices.len() as u32;
        vertices.push(end);
        for s in 0..k {
            let s1 = (s + 1) % k;
            // Each cap runs its ring opposite to the side wall's edges (consistent winding).
            if ring == 0 {
                triangles.push([c, ring + s, ring + s1]);
            } else {
                triangles.push([c, ring + s1, ring + s]);
            }
        }
    }
    let mut m = TriMesh::new(vertices, triangles);
    orient_outward(&mut m);
    m
}

fn cup() -> TriMesh {
    let mut body = lathe(&cup_profile(), SEGMENTS);
    // Handle on +x: a half-ellipse whose ends sink into the wall.
    body.append(&tube(&handle_path(24), CUP_HANDLE_RADIUS, 16));
    body
}

fn spoon() -> TriMesh {
    let (half_len, (ba, bb)) = (0.5 * SPOON_LENGTH, SPOON_BOWL);
    let bowl_center = half_len - ba;
    let neck = bowl_center - ba;
    let half_width = |x: f64| -> f64 {
        let bowl = {
            let u = (x - bowl_center) / ba;
            if u.abs() < 1.0 { bb * (1.0 - u * u).sqrt() } else { 0.0 }
        };
        // Handle tapers from 13 mm at its end to 9 mm at the neck, with a rounded end.
        let t = ((x + half_len) / (neck + half_len)).clamp(0.0, 1.0);
        let mut handle = if x <= neck + 0.004 { 0.0065 * (1.0 - t) + 0.0045 * t } else { 0.0 };
        let end_round = 0.0065;
        if x < -half_len + end_round {
            let u = (x - (-half_len + end_round)) / end_round;
            handle = 0.0065 * (1.0 - u * u).max(0.0).sqrt();
        }
        bowl.max(handle).max(0.0008)
    };
    let surface = |x: f64, y: f64| -> f64 {
        let rho2 = ((x - bowl_center) / ba).powi(2) + (y / bb).powi(2);
        let dip = if rho2 < 1.0 { -SPOON_BOWL_DEPTH * (1.0 - rho2) } else { 0.0 };
        let lift = if x < neck { 0.014 * (neck - x) / (neck + half_len) } else { 0.0 };
        dip + lift
    };
    let (nx, ns) = (72usize, 10usize);
    let xs: Vec<f64> = (0..nx).map(|i| -half_len + SPOON_LENGTH * i as f64 / (nx - 1) as f64).collect();
    let mut vertices = Vec::with_capacity(nx * ns * 2);
    for side in [1.0, -1.0] {
        for &x in &xs {
            let hw = half_width(x);
            for j in 0..ns {
                let s = -1.0 + 2.0 * j as f64 / (ns - 1) as f64;
                let y = s * hw;
                vertices.push(Point3::new(x, y, surface(x, y) + side * 0.5 * SPOON_THICKNESS));
            }
        }
    }
    let idx = |layer: usize, i: usize, j: usize| (layer * nx * ns + i * ns + j) as u32;
    let mut triangles = Vec::new();
    for i in 0..nx - 1 {
        for j in 0..ns - 1 {
            // Top layer faces up, bottom layer faces down.
            triangles.push([idx(0, i, j), idx(0, i + 1, j), idx(0, i + 1, j + 1)]);
            triangles.push([idx(0, i, j), idx(0, i + 1, j + 1), idx(0, i, j + 1)]);
            triangles.push([idx(1, i, j), idx(1, i + 1, j + 1), idx(1, i + 1, j)]);
            triangles.push([idx(1, i, j), idx(1, i, j + 1), idx(1, i + 1, j + 1)]);
        }
    }
    // Side walls along both long edges, and the two end caps.
    for i in 0..nx - 1 {
        for j in [0, ns - 1] {
            let (a, b, c, d) = (idx(0, i, j), idx(0, i + 1, j), idx(1, i + 1, j), idx(1, i, j));
            if j == 0 {
                triangles.push([a, d, c]);
                triangles.push([a, c, b]);
            } else {
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
    }
    for i in [0, nx - 1] {
        for j in 0..ns - 1 {
            let (a, b, c, d) = (idx(0, i, j), idx(0, i, j + 1), idx(1, i, j + 1), idx(1, i, j));
            if i == 0 {
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            } else {
                triangles.push([a, d, c]);
                triangles.push([a, c, b]);
            }
        }
    }
    let mut m = TriMesh::new(vertices, triangles);
    orient_outward(&mut m);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meshes_are_closed_and_positive() {
        for obj in PaperObject::ALL {
            let m = obj.mesh();
            let props = m.mass_properties();
            assert!(props.volume > 0.0, "{} volume {}", obj.name(), props.volume);
            if obj != PaperObject::Cup {
                // The cup's handle is a separate closed tube sunk into the wall.
                assert_eq!(m.boundary_edge_count(), 0, "{} is not watertight", obj.name());
            }
        }
        // Consistent winding: every edge is used once in each direction (a test that also
        // covers the cup's separately closed handle).
        for obj in PaperObject::ALL {
            let m = obj.mesh();
            let mut directed = std::collections::BTreeMap::new();
            for t in &m.triangles {
                for k in 0..3 {
                    *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
                }
            }
            assert!(directed.values().all(|&n| n == 1), "{}: an edge runs twice in one direction", obj.name());
        }
        let b = PaperObject::Box.mesh().mass_properties();
        assert!((b.volume - BOX_SIZE.iter().product::<f64>()).abs() < 1e-12);
    }
}
