//! Fast silhouettes of one posed mesh, rendered only inside the region it covers: what the
//! estimator needs hundreds of times per image. No depth test is needed for a binary
//! silhouette; depth (nearest surface) is kept only when asked, for back-projection.
//!
//! Most triangles of a detailed mesh seen small cover no pixel centre at all, so the cost is
//! per triangle, not per pixel: vertices are transformed once into a reused per-thread
//! buffer, back faces are culled by the sign of their projected area, and rounding uses
//! integer conversions (`f64::floor` is a libm call on baseline x86-64).

use std::cell::RefCell;

use nalgebra::Point3;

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

/// Projects `positions` into `verts`; returns the pixel bounding box (x_lo, y_lo, x_hi,
/// y_hi), or `None` when a vertex is behind the near plane.
fn project(verts: &mut Vec<Vertex>, positions: &[Point3<f64>], camera: &Camera, camera_from_model: &Pose) -> Option<[f64; 4]> {
    // A rotation matrix costs half a quaternion rotation per vertex.
    let r = camera_from_model.rotation.to_rotation_matrix().into_inner();
    let t = camera_from_model.translation.vector;
    let k = &camera.k;
    let (fx, s, cx, fy, cy) = (k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(1, 1)], k[(1, 2)]);
    verts.clear();
    verts.reserve(positions.len());
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for p in positions {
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
    b[0].is_finite().then_some(b)
}

/// Sizes `out` to the projected bounding box grown by `pad` and clamped to the image, all
/// uncovered; `None` (and an empty, clipped `out`) when nothing of it is in the image.
fn window(out: &mut Silhouette, camera: &Camera, [x_lo, y_lo, x_hi, y_hi]: [f64; 4], pad: i32) -> Option<Window> {
    let (w, h) = (camera.width as i32, camera.height as i32);
    let x0 = (floor_i(x_lo) - pad).max(0);
    let y0 = (floor_i(y_lo) - pad).max(0);
    let x1 = (ceil_i(x_hi) + pad).min(w - 1);
    let y1 = (ceil_i(y_hi) + pad).min(h - 1);
    let clipped = x_lo < 0.0 || y_lo < 0.0 || x_hi > (w - 1) as f64 || y_hi > (h - 1) as f64;
    if x1 < x0 || y1 < y0 {
        out.reset(x0, y0, true);
        return None;
    }
    let (ww, hh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    out.reset(x0, y0, clipped);
    (out.width, out.height) = (ww, hh);
    out.inside.resize(ww * hh, false);
    Some(Window { x0, y0, x1, y1, ww })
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
    let mut depth = out.depth.take().unwrap_or_default();
    let Some(bounds) = project(verts, &mesh.positions, camera, camera_from_model) else {
        return out.reset(0, 0, true);
    };
    let Some(win) = window(out, camera, bounds, pad) else { return };
    if with_depth {
        depth.clear();
        depth.resize(out.inside.len(), f32::INFINITY);
    }
    // A closed surface's silhouette (and nearest depth) is the union of its front faces. The
    // projected area has the sign of (b − a) × (c − a) · a times det K, so it tells front from back.
    let back = camera.k[(0, 0)] * camera.k[(1, 1)];
    let mut d = with_depth.then_some(&mut depth[..]);
    for t in &mesh.triangles {
        let v = [verts[t[0] as usize], verts[t[1] as usize], verts[t[2] as usize]];
        let area = signed_area(&v);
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

/// A closed mesh prepared for fast silhouettes: its vertices welded by position and its
/// edges with the triangles on either side.
///
/// The silhouette of a closed surface is the union of its front faces, and the number of
/// front faces over a pixel is the winding number of their boundary: the contour edges
/// (front on one side, back on the other). So only the contour edges are scan-converted,
/// with the same edge functions and top-left rule as [`silhouette`]: the coverage agrees
/// with it except for pixel centres within rounding of a vertex. Meshes that are not closed
/// fall back to rasterizing every triangle.
#[derive(Clone, Debug, Default)]
pub struct OutlineMesh {
    /// Distinct vertex positions (local frame).
    positions: Vec<Point3<f64>>,
    /// Triangles over `positions`.
    triangles: Vec<[u32; 3]>,
    /// Each triangle's edges: index into `edges`, the top bit set when the triangle runs the
    /// edge from its second vertex to its first.
    triangle_edges: Vec<[u32; 3]>,
    /// Edges (vertex pairs, first < second).
    edges: Vec<[u32; 2]>,
    /// Closed and outward-facing: only then are back faces culled and contours used.
    closed: bool,
}

/// The top bit of a [`OutlineMesh::triangle_edges`] entry: the edge runs backwards.
const REVERSED: u32 = 1 << 31;

impl OutlineMesh {
    /// Welds `mesh`'s vertices (equal positions are one vertex, as in its closedness test)
    /// and lists its edges.
    pub fn new(mesh: &RenderMesh) -> OutlineMesh {
        use std::collections::HashMap;
        let mut ids: HashMap<[u64; 3], u32> = HashMap::new();
        let mut positions = Vec::new();
        let welded: Vec<u32> = mesh
            .positions
            .iter()
            .map(|p| {
                *ids.entry([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).or_insert_with(|| {
                    positions.push(*p);
                    positions.len() as u32 - 1
                })
            })
            .collect();
        let triangles: Vec<[u32; 3]> =
            mesh.triangles.iter().map(|t| [welded[t[0] as usize], welded[t[1] as usize], welded[t[2] as usize]]).collect();
        let mut edge_ids: HashMap<[u32; 2], u32> = HashMap::new();
        let mut edges = Vec::new();
        let triangle_edges = triangles
            .iter()
            .map(|t| {
                std::array::from_fn(|k| {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    let id = *edge_ids.entry([a.min(b), a.max(b)]).or_insert_with(|| {
                        edges.push([a.min(b), a.max(b)]);
                        edges.len() as u32 - 1
                    });
                    if a < b { id } else { id | REVERSED }
                })
            })
            .collect();
        OutlineMesh { positions, triangles, triangle_edges, edges, closed: mesh.closed }
    }

    /// Renders the silhouette at `camera_from_model` into `out` (as [`silhouette`] without
    /// depth), keeping the projection in `scratch` for [`OutlineMesh::depth_at`].
    pub fn render(
        &self,
        scratch: &mut OutlineScratch,
        out: &mut Silhouette,
        camera: &Camera,
        camera_from_model: &Pose,
        pad: i32,
    ) {
        scratch.valid = false;
        let Some(bounds) = project(&mut scratch.verts, &self.positions, camera, camera_from_model) else {
            return out.reset(0, 0, true);
        };
        let Some(win) = window(out, camera, bounds, pad) else { return };
        scratch.valid = true;
        // Front faces have a projected area of the sign opposite to det K (see `render`).
        let back = camera.k[(0, 0)] * camera.k[(1, 1)];
        scratch.front.clear();
        scratch.front.extend(self.triangles.iter().map(|t| {
            let v = [scratch.verts[t[0] as usize], scratch.verts[t[1] as usize], scratch.verts[t[2] as usize]];
            !self.closed || signed_area(&v) * back < 0.0
        }));
        if !self.closed {
            for (t, _) in self.triangles.iter().zip(&scratch.front) {
                let v = [scratch.verts[t[0] as usize], scratch.verts[t[1] as usize], scratch.verts[t[2] as usize]];
                fill_triangle(v, signed_area(&v), &win, &mut out.inside, None);
            }
            return;
        }
        self.fill_contours(scratch, out, &win, back.signum());
    }

    /// Coverage from the contour edges: each adds its winding to the rows it crosses, at
    /// the first pixel right of it; a running sum along each row counts the front faces.
    fn fill_contours(&self, scratch: &mut OutlineScratch, out: &mut Silhouette, win: &Window, sign: f64) {
        let net = &mut scratch.net;
        net.clear();
        net.resize(self.edges.len(), 0);
        for (te, &front) in self.triangle_edges.iter().zip(&scratch.front) {
            if front {
                for &e in te {
                    net[(e & !REVERSED) as usize] += if e & REVERSED == 0 { 1 } else { -1 };
                }
            }
        }
        // One spare column: a crossing right of the window still ends a run.
        let stride = win.ww + 1;
        let hh = (win.y1 - win.y0 + 1) as usize;
        let acc = &mut scratch.acc;
        acc.clear();
        acc.resize(stride * hh, 0);
        let (wx0, wx1) = ((win.x0 - 2) as f64, (win.x1 + 2) as f64);
        for (edge, &n) in self.edges.iter().zip(net.iter()) {
            if n == 0 {
                continue;
            }
            let (a, b) = (&scratch.verts[edge[0] as usize], &scratch.verts[edge[1] as usize]);
            // Walk the edge in the direction a triangle's left edge has (ex > 0); a front
            // triangle, turned to positive area, runs the stored edge against its winding.
            let (p, q, w) = if a.y > b.y { (a, b, n) } else { (b, a, -n) };
            let w = if sign > 0.0 { -w } else { w };
            let e = Edge::new(p, q);
            if e.ex == 0.0 {
                continue;
            }
            // Rows y with q.y ≤ y < p.y: the half-open rule splits rows at shared vertices.
            let ys = ceil_i(q.y).max(win.y0);
            let ye = (ceil_i(p.y) - 1).min(win.y1);
            for y in ys..=ye {
                let bound = (-(e.ey * y as f64 + e.e0) * e.inv_ex).clamp(wx0, wx1);
                let start = if e.top_left { ceil_i(bound) } else { floor_i(bound) + 1 };
                let col = (start - win.x0).clamp(0, win.ww as i32) as usize;
                acc[(y - win.y0) as usize * stride + col] += w;
            }
        }
        for (row, cover) in acc.chunks_exact(stride).zip(out.inside.chunks_exact_mut(win.ww)) {
            let mut winding = 0;
            for (c, &d) in cover.iter_mut().zip(row) {
                winding += d;
                *c = winding > 0;
            }
        }
    }

    /// Nearest depth (z, metres) of the front faces at each of `pixels` (image pixel
    /// centres, sorted by row), for the pose of the last [`OutlineMesh::render`] into
    /// `scratch`; `f32::INFINITY` where no face covers the pixel.
    pub fn depth_at(&self, scratch: &mut OutlineScratch, pixels: &[[i32; 2]], depth: &mut Vec<f32>) {
        depth.clear();
        depth.resize(pixels.len(), f32::INFINITY);
        let (Some(first), Some(last)) = (pixels.first(), pixels.last()) else { return };
        if !scratch.valid {
            return;
        }
        // Row r's pixels are pixels[rows[r − y0] .. rows[r − y0 + 1]].
        let (y0, y1) = (first[1], last[1]);
        let rows = &mut scratch.rows;
        rows.clear();
        rows.resize((y1 - y0 + 2) as usize, 0);
        for p in pixels {
            rows[(p[1] - y0 + 1) as usize] += 1;
        }
        for r in 1..rows.len() {
            rows[r] += rows[r - 1];
        }
        for (t, &front) in self.triangles.iter().zip(&scratch.front) {
            if front {
                let v = [scratch.verts[t[0] as usize], scratch.verts[t[1] as usize], scratch.verts[t[2] as usize]];
                depth_in_triangle(v, pixels, rows, y0, y1, depth);
            }
        }
    }
}

/// Per-thread buffers of [`OutlineMesh::render`] and [`OutlineMesh::depth_at`].
#[derive(Clone, Debug, Default)]
pub struct OutlineScratch {
    verts: Vec<Vertex>,
    front: Vec<bool>,
    net: Vec<i32>,
    acc: Vec<i32>,
    rows: Vec<usize>,
    /// Whether `verts` and `front` hold a rendered pose.
    valid: bool,
}

/// Twice the signed projected area of a triangle.
#[inline]
fn signed_area(v: &[Vertex; 3]) -> f64 {
    (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[1].y - v[0].y) * (v[2].x - v[0].x)
}

/// Lowers `depth[i]` to the triangle's depth at each listed pixel it covers (edges included,
/// with a rounding margin: the pixels come from a coverage computed another way).
fn depth_in_triangle(v: [Vertex; 3], pixels: &[[i32; 2]], rows: &[usize], y0: i32, y1: i32, depth: &mut [f32]) {
    let ys = ceil_i(v[0].y.min(v[1].y).min(v[2].y)).max(y0);
    let ye = floor_i(v[0].y.max(v[1].y).max(v[2].y)).min(y1);
    if ys > ye {
        return;
    }
    let (xs, xe) = (ceil_i(v[0].x.min(v[1].x).min(v[2].x)), floor_i(v[0].x.max(v[1].x).max(v[2].x)));
    if xs > xe {
        return;
    }
    let area = signed_area(&v);
    if area.abs() < 1e-12 {
        return;
    }
    let v = if area > 0.0 { v } else { [v[0], v[2], v[1]] };
    let edges = [Edge::new(&v[1], &v[2]), Edge::new(&v[2], &v[0]), Edge::new(&v[0], &v[1])];
    let slack = edges.map(|e| -1e-9 * (e.ex.abs() + e.ey.abs()));
    let inv_area = 1.0 / area.abs();
    let (mut zx, mut zy, mut z0) = (0.0, 0.0, 0.0);
    for i in 0..3 {
        zx += edges[i].ex * v[i].inv_z * inv_area;
        zy += edges[i].ey * v[i].inv_z * inv_area;
        z0 += edges[i].e0 * v[i].inv_z * inv_area;
    }
    for y in ys..=ye {
        let r = (y - y0) as usize;
        for i in rows[r]..rows[r + 1] {
            let x = pixels[i][0];
            if x < xs || x > xe {
                continue;
            }
            let (xf, yf) = (x as f64, y as f64);
            if (0..3).all(|k| edges[k].ex * xf + edges[k].ey * yf + edges[k].e0 >= slack[k]) {
                let z = 1.0 / (zx * xf + zy * yf + z0) as f32;
                if z < depth[i] {
                    depth[i] = z;
                }
            }
        }
    }
}
