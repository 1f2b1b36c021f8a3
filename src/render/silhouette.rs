//! Fast silhouettes of one posed mesh, rendered only inside the region it covers: what the
//! estimator needs hundreds of times per image. No depth test is needed for a binary
//! silhouette; depth (nearest surface) is kept only when asked, for back-projection.

use nalgebra::Point3;

use super::raster::{NEAR, RenderMesh};
use crate::geometry::camera::project_with;
use crate::geometry::{Camera, Pose};

/// A silhouette inside an image window.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Silhouette {
    /// Window origin (pixel), inclusive.
    pub x0: i32,
    /// Window origin (pixel), inclusive.
    pub y0: i32,
    /// Window width.
    pub width: usize,
    /// Window height.
    pub height: usize,
    /// Coverage, row-major in the window.
    pub inside: Vec<bool>,
    /// Nearest depth per pixel (z, metres; `f32::INFINITY` outside), when requested.
    pub depth: Option<Vec<f32>>,
    /// True when the silhouette was cut by the image border.
    pub clipped: bool,
}

impl Silhouette {
    /// Number of covered pixels.
    pub fn area(&self) -> usize {
        self.inside.iter().filter(|&&v| v).count()
    }

    /// Whether image pixel (x, y) is covered.
    #[inline]
    pub fn contains(&self, x: i32, y: i32) -> bool {
        let (lx, ly) = (x - self.x0, y - self.y0);
        lx >= 0
            && ly >= 0
            && (lx as usize) < self.width
            && (ly as usize) < self.height
            && self.inside[ly as usize * self.width + lx as usize]
    }
}

/// Renders the silhouette of `mesh` at `camera_from_model` through `camera` (whose
/// extrinsics are ignored: the pose is already in the camera frame). The window is the
/// projected bounding box, clamped to the image, grown by `pad` pixels.
pub fn silhouette(
    camera: &Camera,
    mesh: &RenderMesh,
    camera_from_model: &Pose,
    with_depth: bool,
    pad: i32,
) -> Silhouette {
    let pts: Vec<Point3<f64>> = mesh.positions.iter().map(|p| camera_from_model * p).collect();
    let (w, h) = (camera.width as i32, camera.height as i32);
    let mut px = Vec::with_capacity(pts.len());
    let (mut x_lo, mut y_lo, mut x_hi, mut y_hi) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut behind = false;
    for p in &pts {
        if p.z < NEAR {
            behind = true;
            px.push([f64::NAN, f64::NAN]);
            continue;
        }
        let q = project_with(&camera.k, p);
        x_lo = x_lo.min(q.x);
        y_lo = y_lo.min(q.y);
        x_hi = x_hi.max(q.x);
        y_hi = y_hi.max(q.y);
        px.push([q.x, q.y]);
    }
    if behind || !x_lo.is_finite() {
        return Silhouette { clipped: true, ..Default::default() };
    }
    let x0 = (x_lo.floor() as i32 - pad).max(0);
    let y0 = (y_lo.floor() as i32 - pad).max(0);
    let x1 = (x_hi.ceil() as i32 + pad).min(w - 1);
    let y1 = (y_hi.ceil() as i32 + pad).min(h - 1);
    let clipped = x_lo < 0.0 || y_lo < 0.0 || x_hi > (w - 1) as f64 || y_hi > (h - 1) as f64;
    if x1 < x0 || y1 < y0 {
        return Silhouette { x0, y0, clipped: true, ..Default::default() };
    }
    let (ww, hh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let mut inside = vec![false; ww * hh];
    let mut depth = with_depth.then(|| vec![f32::INFINITY; ww * hh]);
    for t in &mesh.triangles {
        let (pa, pb, pc) = (pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]);
        // A closed surface's silhouette (and nearest depth) is the union of its front faces.
        if mesh.closed && (pb - pa).cross(&(pc - pa)).dot(&pa.coords) >= 0.0 {
            continue;
        }
        let (a, b, c) = (px[t[0] as usize], px[t[1] as usize], px[t[2] as usize]);
        let iz = [1.0 / pts[t[0] as usize].z, 1.0 / pts[t[1] as usize].z, 1.0 / pts[t[2] as usize].z];
        fill_triangle([a, b, c], iz, x0, y0, ww, hh, &mut inside, depth.as_deref_mut());
    }
    Silhouette { x0, y0, width: ww, height: hh, inside, depth, clipped }
}

/// Scan-converts one triangle into the window (top-left rule, pixel centres at integers).
#[allow(clippy::too_many_arguments)]
fn fill_triangle(
    v: [[f64; 2]; 3],
    iz: [f64; 3],
    x0: i32,
    y0: i32,
    ww: usize,
    hh: usize,
    inside: &mut [bool],
    mut depth: Option<&mut [f32]>,
) {
    let [a, b, c] = v;
    // Most triangles of a small silhouette cover no pixel centre: skip them before any setup.
    let (ylo, yhi) = (a[1].min(b[1]).min(c[1]).ceil(), a[1].max(b[1]).max(c[1]).floor());
    let (xlo, xhi) = (a[0].min(b[0]).min(c[0]).ceil(), a[0].max(b[0]).max(c[0]).floor());
    if ylo > yhi || xlo > xhi {
        return;
    }
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area.abs() < 1e-12 {
        return;
    }
    let (v, iz) = if area > 0.0 { (v, iz) } else { ([a, c, b], [iz[0], iz[2], iz[1]]) };
    let area = area.abs();
    let edge = |p: [f64; 2], q: [f64; 2]| {
        let (ex, ey) = (p[1] - q[1], q[0] - p[0]);
        let inv = if ex != 0.0 { 1.0 / ex } else { 0.0 };
        (ex, ey, p[0] * q[1] - p[1] * q[0], ey > 0.0 || (ey == 0.0 && ex < 0.0), inv)
    };
    let edges = [edge(v[1], v[2]), edge(v[2], v[0]), edge(v[0], v[1])];
    let (mut zx, mut zy, mut z0) = (0.0, 0.0, 0.0);
    if depth.is_some() {
        let inv_area = 1.0 / area;
        for i in 0..3 {
            zx += edges[i].0 * iz[i] * inv_area;
            zy += edges[i].1 * iz[i] * inv_area;
            z0 += edges[i].2 * iz[i] * inv_area;
        }
    }
    let ys = (v.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min).ceil() as i32).max(y0);
    let ye = (v.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max).floor() as i32).min(y0 + hh as i32 - 1);
    let (wx0, wx1) = (x0 as f64, (x0 + ww as i32 - 1) as f64);
    for y in ys..=ye {
        let yf = y as f64;
        let (mut lo, mut hi) = (wx0, wx1);
        let mut empty = false;
        for &(ex, ey, e0, tl, inv) in &edges {
            let rest = ey * yf + e0;
            if ex == 0.0 {
                empty |= rest < 0.0 || (rest == 0.0 && !tl);
                continue;
            }
            let bound = -rest * inv;
            if ex > 0.0 {
                lo = lo.max(if tl { bound.ceil() } else { bound.floor() + 1.0 });
            } else {
                hi = hi.min(if tl { bound.floor() } else { bound.ceil() - 1.0 });
            }
        }
        if empty || lo > hi {
            continue;
        }
        let row = (y - y0) as usize * ww;
        let (xs, xe) = (lo as i32 - x0, hi as i32 - x0);
        match depth.as_deref_mut() {
            None => inside[row + xs as usize..=row + xe as usize].fill(true),
            Some(d) => {
                for x in xs..=xe {
                    let i = row + x as usize;
                    inside[i] = true;
                    let z = 1.0 / (zx * (x + x0) as f64 + zy * yf + z0) as f32;
                    if z < d[i] {
                        d[i] = z;
                    }
                }
            }
        }
    }
}
