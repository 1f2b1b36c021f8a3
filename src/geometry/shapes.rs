//! Closed primitive meshes shared by the procedural objects and the renderer's tessellation.

use std::f64::consts::TAU;

use nalgebra::{Point3, Vector3};

use super::TriMesh;

/// Flips every triangle if the mesh encloses negative volume (inward normals).
pub(crate) fn orient_outward(m: &mut TriMesh) {
    if m.mass_properties().volume < 0.0 {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
    }
}

/// An axis-aligned box with the given full extents, centred at the origin.
pub fn cuboid(size: [f64; 3]) -> TriMesh {
    let h = Vector3::new(size[0], size[1], size[2]) * 0.5;
    let v = (0..8)
        .map(|i| {
            let s = |bit: usize| if i >> bit & 1 == 1 { 1.0 } else { -1.0 };
            Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z)
        })
        .collect();
    let t = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    TriMesh::new(v, t)
}

/// A closed surface of revolution about z. `profile` runs from the axis back to the axis
/// as (radius, z); points with radius 0 become poles.
pub fn lathe(profile: &[(f64, f64)], segments: usize) -> TriMesh {
    let mut vertices = Vec::new();
    // Per profile point: either a single pole index or a ring start.
    let mut rings: Vec<(bool, u32)> = Vec::new();
    for &(r, z) in profile {
        if r <= 0.0 {
            rings.push((true, vertices.len() as u32));
            vertices.push(Point3::new(0.0, 0.0, z));
        } else {
            rings.push((false, vertices.len() as u32));
            for s in 0..segments {
                let a = TAU * s as f64 / segments as f64;
                vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
            }
        }
    }
    let n = segments as u32;
    let mut triangles = Vec::new();
    for w in rings.windows(2) {
        let ((pole_a, a), (pole_b, b)) = (w[0], w[1]);
        for s in 0..n {
            let s1 = (s + 1) % n;
            match (pole_a, pole_b) {
                (true, true) => {}
                (true, false) => triangles.push([a, b + s1, b + s]),
                (false, true) => triangles.push([a + s, a + s1, b]),
                (false, false) => {
                    triangles.push([a + s, a + s1, b + s1]);
                    triangles.push([a + s, b + s1, b + s]);
                }
            }
        }
    }
    let mut m = TriMesh::new(vertices, triangles);
    orient_outward(&mut m);
    m
}
