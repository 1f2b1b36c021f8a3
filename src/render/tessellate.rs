//! Triangle meshes of MuJoCo's primitive geoms, in the geom's own frame.

use std::f64::consts::PI;

use nalgebra::Point3;

use super::raster::RenderMesh;

/// Angular resolution of round primitives (robot links are ~12 cm across: < 0.3 mm error).
const SEGMENTS: usize = 32;
/// Extent used for an infinite plane (MuJoCo size 0), metres.
const INFINITE_PLANE: f64 = 50.0;

fn mesh(positions: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> RenderMesh {
    RenderMesh { positions, triangles, uvs: None, texture: None, colors: None, closed: false }
}

/// A box with half sizes `h`.
pub fn boxed(h: [f64; 3]) -> RenderMesh {
    let m = crate::geometry::shapes::cuboid([2.0 * h[0], 2.0 * h[1], 2.0 * h[2]]);
    mesh(m.vertices, m.triangles)
}

/// A plane in z = 0 with half sizes `hx`, `hy` (0 = infinite).
pub fn plane(hx: f64, hy: f64) -> RenderMesh {
    let (x, y) = (if hx > 0.0 { hx } else { INFINITE_PLANE }, if hy > 0.0 { hy } else { INFINITE_PLANE });
    mesh(
        vec![Point3::new(-x, -y, 0.0), Point3::new(x, -y, 0.0), Point3::new(x, y, 0.0), Point3::new(-x, y, 0.0)],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// Rings of a surface of revolution about z: `(radius, z)` per ring; radius 0 is a pole.
fn revolve(rings: &[(f64, f64)]) -> RenderMesh {
    let mut m = crate::geometry::shapes::lathe(rings, SEGMENTS);
    m.uvs = None;
    mesh(m.vertices, m.triangles)
}

/// A sphere of radius `r`.
pub fn sphere(r: f64) -> RenderMesh {
    ellipsoid([r, r, r])
}

/// An ellipsoid with semi-axes `s`.
pub fn ellipsoid(s: [f64; 3]) -> RenderMesh {
    let n = SEGMENTS / 2;
    let rings: Vec<(f64, f64)> = (0..=n)
        .map(|i| {
            let a = PI * i as f64 / n as f64;
            // Exact poles at both ends.
            let r = if i == 0 || i == n { 0.0 } else { a.sin() };
            (r, -a.cos())
        })
        .collect();
    let mut m = revolve(&rings);
    for p in &mut m.positions {
        *p = Point3::new(p.x * s[0], p.y * s[1], p.z * s[2]);
    }
    m
}

/// A cylinder along z: radius `r`, half length `h`.
pub fn cylinder(r: f64, h: f64) -> RenderMesh {
    revolve(&[(0.0, -h), (r, -h), (r, h), (0.0, h)])
}

/// A capsule along z: radius `r`, half length `h` of the cylindrical part.
pub fn capsule(r: f64, h: f64) -> RenderMesh {
    let n = SEGMENTS / 4;
    let mut rings = vec![(0.0, -h - r)];
    for i in 1..=n {
        let a = 0.5 * PI * i as f64 / n as f64;
        rings.push((r * a.sin(), -h - r * a.cos()));
    }
    for i in 0..n {
        let a = 0.5 * PI * i as f64 / n as f64;
        rings.push((r * a.cos(), h + r * a.sin()));
    }
    rings.push((0.0, h + r));
    revolve(&rings)
}
