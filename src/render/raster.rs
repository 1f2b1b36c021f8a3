//! A multi-threaded CPU triangle rasterizer: depth, segmentation ids and shaded RGB from any
//! list of posed meshes and an OpenCV camera. It knows nothing of MuJoCo, so the estimator
//! renders its templates with the same code that renders the scene.
//!
//! Pixel centres sit at integer coordinates; coverage follows the top-left rule, so triangles
//! sharing an edge never both cover a pixel. Depth is interpolated as 1/z (perspective-correct)
//! and reported as z along the optical axis, as BOP does.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::geometry::mesh::Texture;
use crate::geometry::{Camera, Pose, TriMesh};

/// Nearest distance drawn, metres (triangles are clipped against it).
pub const NEAR: f64 = 0.01;
/// Rows per parallel work band.
const BAND_ROWS: usize = 16;

/// Geometry ready for drawing: positions in its own frame, optional texture.
#[derive(Clone, Debug, Default)]
pub struct RenderMesh {
    /// Vertex positions (local frame, metres).
    pub positions: Vec<Point3<f64>>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex UVs (OBJ convention, v up), with `texture`.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Diffuse texture.
    pub texture: Option<Arc<Texture>>,
    /// Per-vertex RGB colours; a triangle takes the mean of its three.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Closed, outward-facing surface: silhouettes may skip back faces.
    pub closed: bool,
}

impl From<&TriMesh> for RenderMesh {
    fn from(m: &TriMesh) -> Self {
        RenderMesh {
            positions: m.vertices.clone(),
            triangles: m.triangles.clone(),
            uvs: m.uvs.clone(),
            texture: m.texture.clone(),
            colors: m.colors.as_ref().filter(|c| c.len() == m.vertices.len()).cloned(),
            closed: m.is_closed(),
        }
    }
}

/// One mesh placed in the world.
#[derive(Clone, Copy, Debug)]
pub struct DrawItem<'a> {
    /// The mesh.
    pub mesh: &'a RenderMesh,
    /// Its pose in the world.
    pub world_from_local: Pose,
    /// Segmentation id written where it is visible.
    pub seg_id: u16,
    /// Albedo where untextured, linear 0..1.
    pub color: [f32; 3],
}

/// Directional lights and ambient term for Lambertian shading.
#[derive(Clone, Debug)]
pub struct Lighting {
    /// Ambient intensity.
    pub ambient: f32,
    /// (direction the light travels, world frame; diffuse intensity).
    pub lights: Vec<(Vector3<f64>, f32)>,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting { ambient: 0.35, lights: vec![(Vector3::new(0.0, 0.0, -1.0), 0.65)] }
    }
}

/// What to produce besides depth and segmentation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Outputs {
    /// Shaded RGB.
    pub rgb: bool,
}

/// A rendered frame, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Depth along the optical axis, metres; 0 where nothing was drawn.
    pub depth: Vec<f32>,
    /// Segmentation id per pixel; 0 where nothing was drawn.
    pub seg: Vec<u16>,
    /// RGB8, when requested.
    pub rgb: Option<Vec<u8>>,
}

impl Frame {
    /// Binary mask of the pixels carrying `id`.
    pub fn mask(&self, id: u16) -> Vec<bool> {
        self.seg.iter().map(|&s| s == id).collect()
    }
}

/// A triangle in screen space, with what shading needs.
struct ScreenTri {
    p: [[f64; 2]; 3],
    inv_z: [f64; 3],
    /// UV divided by z per vertex, when textured.
    uv_over_z: Option<[[f64; 2]; 3]>,
    item: u32,
    shade: [f32; 3],
    y_min: usize,
    y_max: usize,
}

/// Background colour of RGB frames.
pub const BACKGROUND_RGB: [u8; 3] = [178, 186, 196];

/// Renders `items` through `camera`. Runs on rayon's current pool (all cores by default;
/// install a one-thread pool to render on one core). The result does not depend on the
/// number of threads.
pub fn rasterize(camera: &Camera, items: &[DrawItem], lighting: &Lighting, outputs: Outputs) -> Frame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let tris = setup_triangles(camera, items, lighting, outputs);
    let n_bands = h.div_ceil(BAND_ROWS);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    for (i, t) in tris.iter().enumerate() {
        for band in bins.iter_mut().take(t.y_max / BAND_ROWS + 1).skip(t.y_min / BAND_ROWS) {
            band.push(i as u32);
        }
    }
    let mut inv_z = vec![0.0f32; w * h];
    let mut seg = vec![0u16; w * h];
    let mut rgb = outputs.rgb.then(|| BACKGROUND_RGB.repeat(w * h));
    let band_px = BAND_ROWS * w;
    let rgb_chunks: Vec<Option<&mut [u8]>> = match rgb.as_mut() {
        Some(buf) => buf.chunks_mut(band_px * 3).map(Some).collect(),
        None => (0..n_bands).map(|_| None).collect(),
    };
    inv_z.par_chunks_mut(band_px).zip(seg.par_chunks_mut(band_px)).zip(rgb_chunks).enumerate().for_each(
        |(band, ((inv_z, seg), rgb))| {
            let y0 = band * BAND_ROWS;
            let mut target = Band { width: w, y0, y1: (y0 + BAND_ROWS).min(h) - 1, inv_z, seg, rgb };
            for &ti in &bins[band] {
                draw(&tris[ti as usize], items, &mut target);
            }
        },
    );
    let depth = inv_z.into_iter().map(|iz| if iz > 0.0 { 1.0 / iz } else { 0.0 }).collect();
    Frame { width: w, height: h, depth, seg, rgb }
}

fn setup_triangles(camera: &Camera, items: &[DrawItem], lighting: &Lighting, outputs: Outputs) -> Vec<ScreenTri> {
    let (w, h) = (camera.width as f64, camera.height as f64);
    let k = camera.k;
    let per_item: Vec<Vec<ScreenTri>> = items
        .par_iter()
        .enumerate()
        .map(|(item_index, item)| {
            let cam_from_local = camera.camera_from_world * item.world_from_local;
            let cam_pts: Vec<Point3<f64>> = item.mesh.positions.iter().map(|p| cam_from_local * p).collect();
            let textured = outputs.rgb && item.mesh.texture.is_some() && item.mesh.uvs.is_some();
            let mut out = Vec::new();
            for t in &item.mesh.triangles {
                let v = [cam_pts[t[0] as usize], cam_pts[t[1] as usize], cam_pts[t[2] as usize]];
                if v.iter().all(|p| p.z < NEAR) {
                    continue;
                }
                let mut shade = if outputs.rgb { lambert(&v, camera, lighting, item.color) } else { [0.0; 3] };
                if let (true, Some(colors)) = (outputs.rgb, item.mesh.colors.as_ref()) {
                    for (k, s) in shade.iter_mut().enumerate() {
                        let sum: u32 = t.iter().map(|&i| colors[i as usize][k] as u32).sum();
                        *s *= sum as f32 / (3.0 * 255.0);
                    }
                }
                let uv = |i: usize| -> [f64; 2] {
                    let uvs = item.mesh.uvs.as_ref().expect("textured");
                    let u = uvs[t[i] as usize];
                    [u[0] as f64, u[1] as f64]
                };
                let corners: [(Point3<f64>, [f64; 2]); 3] = if textured {
                    [(v[0], uv(0)), (v[1], uv(1)), (v[2], uv(2))]
                } else {
                    [(v[0], [0.0; 2]), (v[1], [0.0; 2]), (v[2], [0.0; 2])]
                };
                for tri in clip_near(corners) {
                    let mut p = [[0.0; 2]; 3];
                    let mut inv_z = [0.0; 3];
                    let mut uvz = [[0.0; 2]; 3];
                    for (i, (q, uv)) in tri.iter().enumerate() {
                        let px = crate::geometry::camera::project_with(&k, q);
                        p[i] = [px.x, px.y];
                        inv_z[i] = 1.0 / q.z;
                        uvz[i] = [uv[0] * inv_z[i], uv[1] * inv_z[i]];
                    }
                    let y_lo = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).ceil().max(0.0);
                    let y_hi = p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).floor().min(h - 1.0);
                    let x_lo = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min);
                    let x_hi = p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max);
                    if y_lo > y_hi || x_hi < 0.0 || x_lo > w - 1.0 {
                        continue;
                    }
                    out.push(ScreenTri {
                        p,
                        inv_z,
                        uv_over_z: textured.then_some(uvz),
                        item: item_index as u32,
                        shade,
                        y_min: y_lo as usize,
                        y_max: y_hi as usize,
                    });
                }
            }
            out
        })
        .collect();
    per_item.into_iter().flatten().collect()
}

/// Flat Lambertian shade of a triangle (camera frame vertices), lit two-sided.
fn lambert(v: &[Point3<f64>; 3], camera: &Camera, lighting: &Lighting, albedo: [f32; 3]) -> [f32; 3] {
    let n_cam = (v[1] - v[0]).cross(&(v[2] - v[0]));
    let Some(mut n_cam) = n_cam.try_normalize(1e-30) else {
        return [albedo[0] * lighting.ambient, albedo[1] * lighting.ambient, albedo[2] * lighting.ambient];
    };
    // Face the camera: scans have inconsistent winding, and inner walls are seen from inside.
    if n_cam.dot(&v[0].coords) > 0.0 {
        n_cam = -n_cam;
    }
    let n_world = camera.camera_from_world.rotation.inverse() * n_cam;
    let mut intensity = lighting.ambient;
    for (dir, diffuse) in &lighting.lights {
        intensity += diffuse * (-n_world.dot(dir)).max(0.0) as f32;
    }
    let i = intensity.min(1.0);
    [albedo[0] * i, albedo[1] * i, albedo[2] * i]
}

type Corner = (Point3<f64>, [f64; 2]);

/// Sutherland–Hodgman clip of a triangle against z = NEAR; 0, 1 or 2 triangles.
fn clip_near(tri: [Corner; 3]) -> Vec<[Corner; 3]> {
    if tri.iter().all(|(p, _)| p.z >= NEAR) {
        return vec![tri];
    }
    let mut poly: Vec<Corner> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (ina, inb) = (a.0.z >= NEAR, b.0.z >= NEAR);
        if ina {
            poly.push(a);
        }
        if ina != inb {
            let s = (NEAR - a.0.z) / (b.0.z - a.0.z);
            let p = a.0 + (b.0 - a.0) * s;
            let uv = [a.1[0] + (b.1[0] - a.1[0]) * s, a.1[1] + (b.1[1] - a.1[1]) * s];
            poly.push((Point3::new(p.x, p.y, NEAR), uv));
        }
    }
    (1..poly.len().saturating_sub(1)).map(|k| [poly[0], poly[k], poly[k + 1]]).collect()
}

/// Draws one triangle into rows `y0..=y1` of a band.
#[allow(clippy::too_many_arguments)]
/// The rows `y0..=y1` of the image that one worker draws into.
struct Band<'a> {
    width: usize,
    y0: usize,
    y1: usize,
    /// 1/z per pixel (0: nothing drawn).
    inv_z: &'a mut [f32],
    seg: &'a mut [u16],
    rgb: Option<&'a mut [u8]>,
}

fn draw(t: &ScreenTri, items: &[DrawItem], band: &mut Band<'_>) {
    let Band { width: w, y0, y1, inv_z: ref mut zbuf, seg: ref mut sbuf, rgb: ref mut cbuf } = *band;
    let [a, b, c] = t.p;
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area.abs() < 1e-12 {
        return;
    }
    // Orient counter-clockwise in pixel coordinates so every edge function is positive inside.
    let (v, iz, uvz) = if area > 0.0 {
        (t.p, t.inv_z, t.uv_over_z)
    } else {
        ([a, c, b], [t.inv_z[0], t.inv_z[2], t.inv_z[1]], t.uv_over_z.map(|u| [u[0], u[2], u[1]]))
    };
    let area = area.abs();
    // Edge i is opposite vertex i: E_i(x, y) = ex*x + ey*y + e0 = cross(q − p, X − p),
    // positive inside a counter-clockwise triangle and equal to `area` at vertex i.
    let edge = |p: [f64; 2], q: [f64; 2]| {
        let (ex, ey) = (p[1] - q[1], q[0] - p[0]);
        let e0 = p[0] * q[1] - p[1] * q[0];
        // Top-left rule: a top edge (horizontal, pointing left) or a left edge owns its pixels.
        let top_left = ey > 0.0 || (ey == 0.0 && ex < 0.0);
        (ex, ey, e0, top_left)
    };
    let edges = [edge(v[1], v[2]), edge(v[2], v[0]), edge(v[0], v[1])];
    // 1/z is affine in screen space: iz(x, y) = Σ λ_i iz_i with λ_i = E_i / area.
    let plane = |vals: [f64; 3]| -> (f64, f64, f64) {
        let mut ax = 0.0;
        let mut ay = 0.0;
        let mut a0 = 0.0;
        for i in 0..3 {
            ax += edges[i].0 * vals[i];
            ay += edges[i].1 * vals[i];
            a0 += edges[i].2 * vals[i];
        }
        (ax / area, ay / area, a0 / area)
    };
    let (zx, zy, z0) = plane(iz);
    let uv_planes = uvz.map(|u| (plane([u[0][0], u[1][0], u[2][0]]), plane([u[0][1], u[1][1], u[2][1]])));
    let item = &items[t.item as usize];
    let seg_id = item.seg_id;
    let texture = item.mesh.texture.as_deref();
    let ys = t.y_min.max(y0);
    let ye = t.y_max.min(y1);
    let xmax = (w - 1) as f64;
    for y in ys..=ye {
        let yf = y as f64;
        let mut lo = 0.0f64;
        let mut hi = xmax;
        let mut empty = false;
        for &(ex, ey, e0, tl) in &edges {
            let rest = ey * yf + e0;
            if ex == 0.0 {
                if rest < 0.0 || (rest == 0.0 && !tl) {
                    empty = true;
                }
                continue;
            }
            let bound = -rest / ex;
            if ex > 0.0 {
                lo = lo.max(if tl { bound.ceil() } else { bound.floor() + 1.0 });
            } else {
                hi = hi.min(if tl { bound.floor() } else { bound.ceil() - 1.0 });
            }
        }
        if empty || lo > hi {
            continue;
        }
        let (xs, xe) = (lo as usize, hi as usize);
        let row = (y - y0) * w;
        let mut inv_z = zx * xs as f64 + zy * yf + z0;
        for x in xs..=xe {
            let izf = inv_z as f32;
            let idx = row + x;
            if izf > zbuf[idx] {
                zbuf[idx] = izf;
                sbuf[idx] = seg_id;
                if let Some(cb) = cbuf.as_deref_mut() {
                    let mut color = t.shade;
                    if let (Some(tex), Some(((ux, uy, u0), (vx, vy, v0)))) = (texture, uv_planes) {
                        let (xf, z) = (x as f64, 1.0 / inv_z);
                        let u = (ux * xf + uy * yf + u0) * z;
                        let vv = (vx * xf + vy * yf + v0) * z;
                        let texel = sample(tex, u, vv);
                        for k in 0..3 {
                            color[k] *= texel[k];
                        }
                    }
                    let o = idx * 3;
                    for k in 0..3 {
                        cb[o + k] = (color[k].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                    }
                }
            }
            inv_z += zx;
        }
    }
}

/// Nearest texel (OBJ UVs: v up, wrapping).
fn sample(tex: &Texture, u: f64, v: f64) -> [f32; 3] {
    let (tw, th) = (tex.width() as f64, tex.height() as f64);
    let x = ((u - u.floor()) * tw).min(tw - 1.0) as u32;
    let y = (((1.0 - v) - (1.0 - v).floor()) * th).min(th - 1.0) as u32;
    let p = tex.get_pixel(x, y).0;
    [p[0] as f32 / 255.0, p[1] as f32 / 255.0, p[2] as f32 / 255.0]
}
