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
fn project(
    verts: &mut Vec<Vertex>,
    positions: &[Point3<f64>],
    camera: &Camera,
    camera_from_model: &Pose,
) -> Option<[f64; 4]> {
    // A rotation matrix costs half a quaternion rotation per vertex.
    let r = camera_from_model.rotation.to_rotation_matrix().into_inner();
    let t = camera_from_model.translation.vector;
    let k = &camera.k;
    let (fx, s, cx, fy, cy) = (k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(1, 1)], k[(1, 2)]);
    verts.resize(positions.len(), Vertex::default());
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for (p, v) in positions.iter().zip(verts.iter_mut()) {
        let c = r * p.coords + t;
        if c.z < NEAR {
            return None;
        }
        // The same arithmetic as `project_with`.
        let inv_z = 1.0 / c.z;
        let (x, y) = (fx * c.x * inv_z + s * c.y * inv_z + cx, fy * c.y * inv_z + cy);
        // Plain comparisons: `f64::min` spends instructions on NaN, which cannot occur here.
        if x < b[0] {
            b[0] = x;
        }
        if y < b[1] {
            b[1] = y;
        }
        if x > b[2] {
            b[2] = x;
        }
        if y > b[3] {
            b[3] = y;
        }
        *v = Vertex { x, y, inv_z };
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
    // Not `clamp`: it checks its bounds and NaN on every call.
    let x = x.max(-1e9).min(1e9);
    let t = x as i32;
    t - ((t as f64) > x) as i32
}

/// ⌈x⌉ for |x| < 2³⁰ (larger values saturate; NaN gives 0).
#[inline]
fn ceil_i(x: f64) -> i32 {
    let x = x.max(-1e9).min(1e9);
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

/// A closed mesh prepared for fast silhouettes: its vertices welded by position, its face
/// planes and its edges with the faces on either side.
///
/// The silhouette of a closed surface is the union of its front faces, and the number of
/// front faces over a pixel is the winding number of their boundary: the contour edges
/// (front on one side, back on the other). So only the contour edges are scan-converted,
/// with the same edge functions and top-left rule as [`silhouette`]: the coverage agrees
/// with it except for pixel centres within rounding of a vertex or of an edge-on face.
/// Meshes that are not closed fall back to rasterizing every triangle.
#[derive(Clone, Debug, Default)]
pub struct OutlineMesh {
    /// Distinct vertex positions (local frame).
    positions: Vec<Point3<f64>>,
    /// Triangles over `positions`.
    triangles: Vec<[u32; 3]>,
    /// Face planes n · x = d with n = (b − a) × (c − a), as columns for a vectorised test.
    planes: [Vec<f64>; 4],
    /// Edges (vertex pairs, first < second) between exactly two faces, and those faces.
    pairs: Vec<[u32; 2]>,
    pair_faces: Vec<[u32; 2]>,
    /// +1 where the face runs its edge from the first vertex to the second, else −1.
    pair_signs: Vec<[i32; 2]>,
    /// The other edges (open or shared by more than two faces): faces and signs of edge k
    /// are `other_faces[other_start[k]..other_start[k + 1]]`.
    others: Vec<[u32; 2]>,
    other_start: Vec<u32>,
    other_faces: Vec<(u32, i32)>,
    /// Closed and outward-facing: only then are back faces culled and contours used.
    closed: bool,
}

impl OutlineMesh {
    /// Welds `mesh`'s vertices (equal positions are one vertex, as in its closedness test)
    /// and lists its face planes and edges.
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
        let triangles: Vec<[u32; 3]> = mesh
            .triangles
            .iter()
            .map(|t| [welded[t[0] as usize], welded[t[1] as usize], welded[t[2] as usize]])
            .collect();
        let mut planes: [Vec<f64>; 4] = Default::default();
        for t in &triangles {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let n = (b - a).cross(&(c - a));
            for (column, v) in planes.iter_mut().zip([n.x, n.y, n.z, n.dot(&a.coords)]) {
                column.push(v);
            }
        }
        // Every edge with the faces that use it, in first-use order (deterministic).
        let mut edge_ids: HashMap<[u32; 2], usize> = HashMap::new();
        let mut edges: Vec<([u32; 2], Vec<(u32, i32)>)> = Vec::new();
        for (f, t) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let key = [a.min(b), a.max(b)];
                let id = *edge_ids.entry(key).or_insert_with(|| {
                    edges.push((key, Vec::new()));
                    edges.len() - 1
                });
                edges[id].1.push((f as u32, if a < b { 1 } else { -1 }));
            }
        }
        let mut out = OutlineMesh { positions, triangles, planes, closed: mesh.closed, ..Default::default() };
        out.other_start.push(0);
        for (key, faces) in edges {
            if let [(f0, s0), (f1, s1)] = faces[..] {
                out.pairs.push(key);
                out.pair_faces.push([f0, f1]);
                out.pair_signs.push([s0, s1]);
            } else {
                out.others.push(key);
                out.other_faces.extend(faces);
                out.other_start.push(out.other_faces.len() as u32);
            }
        }
        out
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
        scratch.rendered = false;
        let Some(bounds) = project(&mut scratch.verts, &self.positions, camera, camera_from_model) else {
            return out.reset(0, 0, true);
        };
        let Some(win) = window(out, camera, bounds, pad) else { return };
        scratch.rendered = true;
        // A face is in front when the camera is on its outer side (a closed mesh's normals
        // point out); a vectorised plane test, without gathering its vertices.
        let eye = camera_from_model.inverse().translation.vector;
        let [nx, ny, nz, nd] = &self.planes;
        scratch.front.clear();
        scratch.front.extend(
            nx.iter()
                .zip(ny)
                .zip(nz)
                .zip(nd)
                .map(|(((x, y), z), d)| (!self.closed || x * eye.x + y * eye.y + z * eye.z > *d) as u8),
        );
        if self.closed {
            self.fill_contours(scratch, out, &win, camera.k[(0, 0)] * camera.k[(1, 1)]);
        } else {
            for t in &self.triangles {
                let v = t.map(|i| scratch.verts[i as usize]);
                fill_triangle(v, signed_area(&v), &win, &mut out.inside, None);
            }
        }
    }

    /// The contour edges under the last render's front faces, with their windings.
    fn contours<'a>(&'a self, front: &'a [u8]) -> impl Iterator<Item = ([u32; 2], i32)> + 'a {
        let pairs = self.pairs.iter().zip(&self.pair_faces).zip(&self.pair_signs).filter_map(|((e, f), s)| {
            let n = s[0] * front[f[0] as usize] as i32 + s[1] * front[f[1] as usize] as i32;
            (n != 0).then_some((*e, n))
        });
        let others = self.others.iter().enumerate().filter_map(|(k, e)| {
            let faces = &self.other_faces[self.other_start[k] as usize..self.other_start[k + 1] as usize];
            let n: i32 = faces.iter().map(|&(f, s)| s * front[f as usize] as i32).sum();
            (n != 0).then_some((*e, n))
        });
        pairs.chain(others)
    }

    /// Coverage from the contour edges: each adds its winding to the rows it crosses, at
    /// the first pixel right of it; sweeping each row's crossings left to right counts the
    /// front faces over every pixel, and runs with a positive count are covered.
    fn fill_contours(&self, scratch: &mut OutlineScratch, out: &mut Silhouette, win: &Window, det_k: f64) {
        let OutlineScratch { verts, front, crossings, rows, cursor, .. } = scratch;
        let hh = (win.y1 - win.y0 + 1) as usize;
        rows.clear();
        rows.resize(hh + 1, 0);
        crossings.clear();
        let (wx0, wx1) = ((win.x0 - 2) as f64, (win.x1 + 2) as f64);
        for (edge, n) in self.contours(front) {
            let (a, b) = (&verts[edge[0] as usize], &verts[edge[1] as usize]);
            // Walk the edge in the direction a triangle's left edge has (ex > 0); a front
            // face, turned to positive projected area, runs the edge against its winding
            // when det K > 0.
            let (p, q, w) = if a.y > b.y { (a, b, n) } else { (b, a, -n) };
            let w = if det_k > 0.0 { -w } else { w };
            let e = Edge::new(p, q);
            // Rows y with q.y ≤ y < p.y: the half-open rule splits rows at shared vertices.
            let ys = ceil_i(q.y).max(win.y0);
            let ye = (ceil_i(p.y) - 1).min(win.y1);
            for y in ys..=ye {
                let bound = (-(e.ey * y as f64 + e.e0) * e.inv_ex).clamp(wx0, wx1);
                let start = if e.top_left { ceil_i(bound) } else { floor_i(bound) + 1 };
                let col = (start - win.x0).clamp(0, win.ww as i32);
                rows[(y - win.y0) as usize + 1] += 1;
                crossings.push(Crossing { row: (y - win.y0) as u32, col, winding: w });
            }
        }
        // Bucket the crossings by row (counting sort), then sweep each row.
        for r in 1..rows.len() {
            rows[r] += rows[r - 1];
        }
        cursor.clear();
        cursor.extend_from_slice(&rows[..hh]);
        let sorted = &mut scratch.sorted;
        sorted.resize(crossings.len(), (0, 0));
        for c in crossings.iter() {
            let at = &mut cursor[c.row as usize];
            sorted[*at as usize] = (c.col, c.winding);
            *at += 1;
        }
        for (r, cover) in out.inside.chunks_exact_mut(win.ww).enumerate() {
            let row = &mut sorted[rows[r] as usize..rows[r + 1] as usize];
            row.sort_unstable_by_key(|c| c.0);
            let (mut winding, mut from) = (0, 0);
            for &(col, w) in row.iter() {
                if winding > 0 {
                    cover[from..col as usize].fill(true);
                }
                winding += w;
                from = col as usize;
            }
            if winding > 0 {
                cover[from..].fill(true);
            }
        }
    }

    /// Nearest depth (z, metres) of the front faces at each of `pixels` (distinct image
    /// pixels inside `sil`'s window, sorted by row, then column), for the pose of the last
    /// [`OutlineMesh::render`] into `scratch` (which rendered `sil`); `f32::INFINITY` where
    /// no face covers the pixel. Exact, and cheap when few pixels are asked for.
    pub fn depth_at(&self, scratch: &mut OutlineScratch, _sil: &Silhouette, pixels: &[[i32; 2]], depth: &mut Vec<f32>) {
        depth.clear();
        depth.resize(pixels.len(), f32::INFINITY);
        if pixels.is_empty() || !scratch.rendered {
            return;
        }
        let (y0, y1) = (pixels[0][1], pixels[pixels.len() - 1][1]);
        let (x0, x1) = pixels.iter().fold((i32::MAX, i32::MIN), |(lo, hi), p| (lo.min(p[0]), hi.max(p[0])));
        let lookup = Lookup::build(&mut scratch.table, pixels, [x0, y0, x1, y1]);
        let OutlineScratch { verts, front, faces, boxes, .. } = scratch;
        // Sized once, never shrunk: every slot used is written first.
        if faces.len() < self.triangles.len() {
            faces.resize(self.triangles.len(), 0);
            boxes.resize(self.triangles.len(), Candidate::default());
        }
        // The drawn faces, then those whose box holds a pixel centre near a listed pixel,
        // each compacted without branches (a face is in front, a tiny face holds a centre,
        // about as often as not).
        let mut m = 0;
        for (f, &flag) in front.iter().enumerate() {
            faces[m] = f as u32;
            m += flag as usize;
        }
        let mut n = 0;
        for &t in &faces[..m] {
            let [a, b, c] = self.triangles[t as usize].map(|i| verts[i as usize]);
            let ys = ceil_i(min3(a.y, b.y, c.y)).max(y0);
            let ye = floor_i(max3(a.y, b.y, c.y)).min(y1);
            let xs = ceil_i(min3(a.x, b.x, c.x)).max(x0);
            let xe = floor_i(max3(a.x, b.x, c.x)).min(x1);
            boxes[n] = Candidate { triangle: t, ys, ye, xs, xe };
            n += (ys <= ye && xs <= xe) as usize;
        }
        for c in &boxes[..n] {
            let t = self.triangles[c.triangle as usize];
            let v = [verts[t[0] as usize], verts[t[1] as usize], verts[t[2] as usize]];
            depth_in_triangle(v, c, pixels, &lookup, depth);
        }
    }
}

/// A contour edge crossing a window row: the first covered column right of it (window
/// coordinates, up to the width) and its winding.
#[derive(Clone, Copy, Debug)]
struct Crossing {
    row: u32,
    col: i32,
    winding: i32,
}

/// A front face and the pixel box (inclusive) it may cover.
#[derive(Clone, Copy, Debug, Default)]
struct Candidate {
    triangle: u32,
    ys: i32,
    ye: i32,
    xs: i32,
    xe: i32,
}

#[inline]
fn min3(a: f64, b: f64, c: f64) -> f64 {
    let m = if a < b { a } else { b };
    if m < c { m } else { c }
}

#[inline]
fn max3(a: f64, b: f64, c: f64) -> f64 {
    let m = if a > b { a } else { b };
    if m > c { m } else { c }
}

/// Listed pixels by position: a summed-area table over their bounding box, so a face's box
/// is tested at once and a row of it maps to a slice of the (row-sorted) pixels.
struct Lookup<'a> {
    /// sums[r · (w + 1) + c]: listed pixels above row r and left of column c of the box.
    sums: &'a [u32],
    stride: usize,
    x0: i32,
    y0: i32,
}

impl Lookup<'_> {
    /// The table of `pixels` (sorted by row, then column) within `[x0, y0, x1, y1]`.
    fn build<'a>(table: &'a mut Vec<u32>, pixels: &[[i32; 2]], [x0, y0, x1, y1]: [i32; 4]) -> Lookup<'a> {
        let stride = (x1 - x0 + 2) as usize;
        let rows = (y1 - y0 + 2) as usize;
        table.clear();
        table.resize(stride * rows, 0);
        for p in pixels {
            table[(p[1] - y0 + 1) as usize * stride + (p[0] - x0 + 1) as usize] += 1;
        }
        for r in 1..rows {
            let mut run = 0;
            for c in 0..stride {
                run += table[r * stride + c];
                table[r * stride + c] = run + table[(r - 1) * stride + c];
            }
        }
        Lookup { sums: table, stride, x0, y0 }
    }

    #[inline]
    fn at(&self, y: i32, x: i32) -> u32 {
        self.sums[(y - self.y0) as usize * self.stride + (x - self.x0) as usize]
    }

    /// Listed pixels in rows `ys..=ye`, columns `xs..=xe` (within the box).
    #[inline]
    fn count(&self, ys: i32, ye: i32, xs: i32, xe: i32) -> u32 {
        self.at(ye + 1, xe + 1) + self.at(ys, xs) - self.at(ys, xe + 1) - self.at(ye + 1, xs)
    }

    /// Indices (into the pixels) of those of row `y` in columns `xs..=xe`.
    #[inline]
    fn range(&self, y: i32, xs: i32, xe: i32) -> std::ops::Range<usize> {
        let above = self.sums[(y - self.y0) as usize * self.stride + self.stride - 1];
        let first = above + self.at(y + 1, xs) - self.at(y, xs);
        let end = above + self.at(y + 1, xe + 1) - self.at(y, xe + 1);
        first as usize..end as usize
    }
}

/// Per-thread buffers of [`OutlineMesh::render`] and [`OutlineMesh::depth_at`].
#[derive(Clone, Debug, Default)]
pub struct OutlineScratch {
    verts: Vec<Vertex>,
    /// Per face: 1 when the last render drew it (front faces of a closed mesh).
    front: Vec<u8>,
    /// Whether `verts` and `front` hold a rendered pose.
    rendered: bool,
    /// Drawn faces, listed by [`OutlineMesh::depth_at`].
    faces: Vec<u32>,
    crossings: Vec<Crossing>,
    /// Crossings bucketed by row: row r's are `sorted[rows[r]..rows[r + 1]]`.
    rows: Vec<u32>,
    cursor: Vec<u32>,
    sorted: Vec<(i32, i32)>,
    table: Vec<u32>,
    boxes: Vec<Candidate>,
}

/// Twice the signed projected area of a triangle.
#[inline]
fn signed_area(v: &[Vertex; 3]) -> f64 {
    (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[1].y - v[0].y) * (v[2].x - v[0].x)
}

/// Lowers `depth[i]` to the triangle's depth at each listed pixel it covers within its box
/// (edges included, with a rounding margin: the pixels come from a coverage computed
/// another way).
fn depth_in_triangle(v: [Vertex; 3], b: &Candidate, pixels: &[[i32; 2]], lookup: &Lookup, depth: &mut [f32]) {
    // Most boxes hold no listed pixel: test the whole box, then set up edges and depth.
    if lookup.count(b.ys, b.ye, b.xs, b.xe) == 0 {
        return;
    }
    let Some((edges, slack, (zx, zy, z0))) = depth_setup(v) else { return };
    for y in b.ys..b.ye + 1 {
        let yf = y as f64;
        for i in lookup.range(y, b.xs, b.xe) {
            let xf = pixels[i][0] as f64;
            if (0..3).all(|k| edges[k].ex * xf + edges[k].ey * yf + edges[k].e0 >= slack[k]) {
                let z = 1.0 / (zx * xf + zy * yf + z0) as f32;
                if z < depth[i] {
                    depth[i] = z;
                }
            }
        }
    }
}

/// Edge functions (positive inside), their rounding margins and the 1/z plane of a triangle;
/// `None` when it is degenerate.
#[allow(clippy::type_complexity)]
fn depth_setup(v: [Vertex; 3]) -> Option<([Edge; 3], [f64; 3], (f64, f64, f64))> {
    let area = signed_area(&v);
    if area.abs() < 1e-12 {
        return None;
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
    Some((edges, slack, (zx, zy, z0)))
}
