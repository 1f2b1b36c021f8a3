//! Fast silhouettes of one posed mesh, rendered only inside the region it covers: what the
//! estimator needs hundreds of times per image. No depth test is needed for a binary
//! silhouette; depth (nearest surface) is kept only when asked, for back-projection.
//!
//! Most triangles of a detailed mesh seen small cover no pixel centre at all, so the cost is
//! per triangle, not per pixel: vertices are transformed once into a reused per-thread
//! buffer, back faces are culled by the sign of their projected area, and rounding uses
//! integer conversions (`f64::floor` is a libm call on baseline x86-64).

use std::cell::RefCell;

use super::raster::{NEAR, RenderMesh};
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
        self.inside.iter().map(|&v| v as usize).sum()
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

    /// Coverage of window row `y` (0-based in the window).
    #[inline]
    pub fn row(&self, y: usize) -> &[bool] {
        &self.inside[y * self.width..(y + 1) * self.width]
    }

    /// Empties the silhouette, keeping its buffers.
    fn reset(&mut self, x0: i32, y0: i32, clipped: bool) {
        self.x0 = x0;
        self.y0 = y0;
        self.width = 0;
        self.height = 0;
        self.inside.clear();
        self.depth = None;
        self.clipped = clipped;
    }
}

/// A projected vertex: pixel coordinates and 1/z.
#[derive(Clone, Copy, Debug, Default)]
struct Vertex {
    x: f64,
    y: f64,
    inv_z: f64,
}

thread_local! {
    /// Projected vertices, reused across calls on one thread (no allocation per silhouette).
    static VERTICES: RefCell<Vec<Vertex>> = const { RefCell::new(Vec::new()) };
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
    let mut out = Silhouette::default();
    silhouette_into(&mut out, camera, mesh, camera_from_model, with_depth, pad);
    out
}

/// [`silhouette`] into `out`, reusing its buffers (for loops that render many poses).
pub fn silhouette_into(
    out: &mut Silhouette,
    camera: &Camera,
    mesh: &RenderMesh,
    camera_from_model: &Pose,
    with_depth: bool,
    pad: i32,
) {
    VERTICES.with_borrow_mut(|verts| render(out, verts, camera, mesh, camera_from_model, with_depth, pad));
}

/// Projects every vertex into `verts`; returns the pixel bounding box (x_lo, y_lo, x_hi,
/// y_hi), or `None` when a vertex is behind the near plane.
fn project_vertices(
    verts: &mut Vec<Vertex>,
    camera: &Camera,
    mesh: &RenderMesh,
    camera_from_model: &Pose,
) -> Option<[f64; 4]> {
    // A rotation matrix costs half a quaternion rotation per vertex.
    let r = camera_from_model.rotation.to_rotation_matrix().into_inner();
    let t = camera_from_model.translation.vector;
    let k = &camera.k;
    let (fx, s, cx, fy, cy) = (k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(1, 1)], k[(1, 2)]);
    verts.clear();
    verts.reserve(mesh.positions.len());
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for p in &mesh.positions {
        let c = r * p.coords + t;
        if c.z < NEAR {
            return None;
        }
        // The same arithmetic as `project_with`.
        let inv_z = 1.0 / c.z;
        let (x, y) = (fx * c.x * inv_z + s * c.y * inv_z + cx, fy * c.y * inv_z + cy);
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        verts.push(Vertex { x, y, inv_z });
    }
    Some(b)
}

#[allow(clippy::too_many_arguments)]
fn render(
    out: &mut Silhouette,
    verts: &mut Vec<Vertex>,
    camera: &Camera,
    mesh: &RenderMesh,
    camera_from_model: &Pose,
    with_depth: bool,
    pad: i32,
) {
    let (w, h) = (camera.width as i32, camera.height as i32);
    let Some([x_lo, y_lo, x_hi, y_hi]) = project_vertices(verts, camera, mesh, camera_from_model) else {
        return out.reset(0, 0, true);
    };
    if !x_lo.is_finite() {
        return out.reset(0, 0, true);
    }
    let x0 = (floor_i(x_lo) - pad).max(0);
    let y0 = (floor_i(y_lo) - pad).max(0);
    let x1 = (ceil_i(x_hi) + pad).min(w - 1);
    let y1 = (ceil_i(y_hi) + pad).min(h - 1);
    let clipped = x_lo < 0.0 || y_lo < 0.0 || x_hi > (w - 1) as f64 || y_hi > (h - 1) as f64;
    if x1 < x0 || y1 < y0 {
        return out.reset(x0, y0, true);
    }
    let (ww, hh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let mut depth = out.depth.take().unwrap_or_default();
    out.reset(x0, y0, clipped);
    (out.width, out.height) = (ww, hh);
    out.inside.resize(ww * hh, false);
    if with_depth {
        depth.clear();
        depth.resize(ww * hh, f32::INFINITY);
    }
    let win = Window { x0, y0, x1, y1, ww };
    // A closed surface's silhouette (and nearest depth) is the union of its front faces. The
    // projected area has the sign of (b − a) × (c − a) · a times det K, so it tells front from back.
    let back = camera.k[(0, 0)] * camera.k[(1, 1)];
    let mut d = with_depth.then_some(&mut depth[..]);
    for t in &mesh.triangles {
        let v = [verts[t[0] as usize], verts[t[1] as usize], verts[t[2] as usize]];
        let area = (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[1].y - v[0].y) * (v[2].x - v[0].x);
        if mesh.closed && area * back >= 0.0 {
            continue;
        }
        fill_triangle(v, area, &win, &mut out.inside, d.as_deref_mut());
    }
    if with_depth {
        out.depth = Some(depth);
    }
}

/// The window in image pixels (inclusive corners) and its row stride.
struct Window {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
    ww: usize,
}

/// ⌊x⌋ for |x| < 2³⁰ (larger values saturate; NaN gives 0).
#[inline]
fn floor_i(x: f64) -> i32 {
    let x = x.clamp(-1e9, 1e9);
    let t = x as i32;
    t - ((t as f64) > x) as i32
}

/// ⌈x⌉ for |x| < 2³⁰ (larger values saturate; NaN gives 0).
#[inline]
fn ceil_i(x: f64) -> i32 {
    let x = x.clamp(-1e9, 1e9);
    let t = x as i32;
    t + ((t as f64) < x) as i32
}

/// One edge function e(x, y) = ex·x + ey·y + e0, ≥ 0 inside.
#[derive(Clone, Copy)]
struct Edge {
    ex: f64,
    ey: f64,
    e0: f64,
    /// Top or left edge: pixel centres exactly on it are inside (the top-left rule).
    top_left: bool,
    inv_ex: f64,
}

impl Edge {
    fn new(p: &Vertex, q: &Vertex) -> Edge {
        let (ex, ey) = (p.y - q.y, q.x - p.x);
        let inv_ex = if ex != 0.0 { 1.0 / ex } else { 0.0 };
        Edge { ex, ey, e0: p.x * q.y - p.y * q.x, top_left: ey > 0.0 || (ey == 0.0 && ex < 0.0), inv_ex }
    }
}

/// Scan-converts one triangle (signed projected area `area`) into the window (top-left rule,
/// pixel centres at integers), writing the nearest depth when `depth` is given.
fn fill_triangle(v: [Vertex; 3], area: f64, win: &Window, inside: &mut [bool], depth: Option<&mut [f32]>) {
    // Most triangles of a small silhouette cover no pixel centre: skip them before any setup.
    let ys = ceil_i(v[0].y.min(v[1].y).min(v[2].y)).max(win.y0);
    let ye = floor_i(v[0].y.max(v[1].y).max(v[2].y)).min(win.y1);
    if ys > ye || ceil_i(v[0].x.min(v[1].x).min(v[2].x)) > floor_i(v[0].x.max(v[1].x).max(v[2].x)) {
        return;
    }
    if area.abs() < 1e-12 {
        return;
    }
    let v = if area > 0.0 { v } else { [v[0], v[2], v[1]] };
    let edges = [Edge::new(&v[1], &v[2]), Edge::new(&v[2], &v[0]), Edge::new(&v[0], &v[1])];
    // 1/z is affine in the image: its plane through the three vertices.
    let plane = depth.is_some().then(|| {
        let inv_area = 1.0 / area.abs();
        let (mut zx, mut zy, mut z0) = (0.0, 0.0, 0.0);
        for i in 0..3 {
            zx += edges[i].ex * v[i].inv_z * inv_area;
            zy += edges[i].ey * v[i].inv_z * inv_area;
            z0 += edges[i].e0 * v[i].inv_z * inv_area;
        }
        (zx, zy, z0)
    });
    // Bounds stay finite and within a pixel or two of the window, so integer rounding is exact.
    let (wx0, wx1) = ((win.x0 - 2) as f64, (win.x1 + 2) as f64);
    let mut depth = depth;
    for y in ys..=ye {
        let yf = y as f64;
        let (mut lo, mut hi) = (win.x0, win.x1);
        let mut empty = false;
        for e in &edges {
            let rest = e.ey * yf + e.e0;
            if e.ex == 0.0 {
                empty |= rest < 0.0 || (rest == 0.0 && !e.top_left);
                continue;
            }
            let bound = (-rest * e.inv_ex).clamp(wx0, wx1);
            if e.ex > 0.0 {
                lo = lo.max(if e.top_left { ceil_i(bound) } else { floor_i(bound) + 1 });
            } else {
                hi = hi.min(if e.top_left { floor_i(bound) } else { ceil_i(bound) - 1 });
            }
        }
        if empty || lo > hi {
            continue;
        }
        let row = (y - win.y0) as usize * win.ww;
        let (xs, xe) = (row + (lo - win.x0) as usize, row + (hi - win.x0) as usize);
        inside[xs..=xe].fill(true);
        if let (Some(d), Some((zx, zy, z0))) = (depth.as_deref_mut(), plane) {
            let base = zy * yf + z0;
            for (x, dz) in (lo..=hi).zip(&mut d[xs..=xe]) {
                let z = 1.0 / (zx * x as f64 + base) as f32;
                if z < *dz {
                    *dz = z;
                }
            }
        }
    }
}
