//! Triangle meshes: loading (OBJ, STL, PLY), light repair of scan defects, mass properties,
//! surface sampling and export. The `f32` boundary to parry3d is here and nowhere else.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An RGB texture image.
pub type Texture = image::RgbImage;

/// Errors from reading or writing a mesh file.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file does not exist or cannot be read.
    #[error("{path}: cannot read mesh: {reason}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The file's extension is none of obj, stl, ply.
    #[error("{path}: unsupported mesh format '{ext}' (allowed: obj, stl, ply)")]
    Format {
        /// The file.
        path: PathBuf,
        /// Its extension.
        ext: String,
    },
    /// A vertex is NaN or infinite.
    #[error("{path}: {} is ({}, {}, {}): every coordinate must be a finite number", where_.as_deref().unwrap_or("a vertex"), value[0], value[1], value[2])]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// Where in the file (`vertex 17 (line 19)` for OBJ), when known.
        where_: Option<String>,
        /// Its coordinates as read.
        value: [f64; 3],
    },
    /// The file parsed but holds no usable triangle.
    #[error("{path}: mesh has no usable triangles after repair")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Writing failed.
    #[error("{path}: cannot write mesh: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// An indexed triangle mesh in metres, optionally textured (per-vertex UVs).
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Counter-clockwise triangles (outward normals) indexing `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex texture coordinates (OBJ convention: v up), if textured.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Diffuse texture, if any.
    pub texture: Option<Arc<Texture>>,
    /// Per-vertex RGB colours (a PLY's `red`, `green`, `blue`, as BOP's models have), if any.
    pub colors: Option<Vec<[u8; 3]>>,
}

/// Mass properties of a closed mesh with unit density.
#[derive(Clone, Copy, Debug)]
pub struct MassProperties {
    /// Enclosed volume, m³.
    pub volume: f64,
    /// Centre of mass.
    pub center: Point3<f64>,
    /// Inertia tensor about the centre of mass, per unit density (m⁵).
    pub inertia: Matrix3<f64>,
}

impl TriMesh {
    /// A mesh from vertices and triangles, untextured.
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh { vertices, triangles, uvs: None, texture: None, colors: None }
    }

    /// Loads an OBJ (with its MTL diffuse texture), STL or PLY file, multiplying coordinates
    /// by `scale`. Returns the mesh and human-readable notes on what was repaired.
    pub fn load(path: &Path, scale: f64) -> Result<(TriMesh, Vec<String>), MeshError> {
        if !path.is_file() {
            return Err(MeshError::Unreadable { path: path.into(), reason: "no such file".into() });
        }
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let mut mesh = match ext.as_str() {
            "obj" => load_obj(path)?,
            "stl" => load_stl(path)?,
            "ply" => load_ply(path)?,
            _ => {
                return Err(MeshError::Format { path: path.into(), ext });
            }
        };
        if let Some(v) = mesh.vertices.iter().find(|v| !v.coords.iter().all(|c| c.is_finite())) {
            let where_ = if ext == "obj" { obj_vertex_line(path) } else { None };
            return Err(MeshError::NonFinite { path: path.into(), where_, value: [v.x, v.y, v.z] });
        }
        if scale != 1.0 {
            for v in &mut mesh.vertices {
                *v = Point3::from(v.coords * scale);
            }
        }
        let notes = mesh.repair();
        if mesh.triangles.is_empty() {
            return Err(MeshError::Empty { path: path.into() });
        }
        Ok((mesh, notes))
    }

    /// Drops non-finite vertices' faces, degenerate faces and unreferenced vertices.
    /// Returns what was changed, for a warning.
    pub fn repair(&mut self) -> Vec<String> {
        let mut notes = Vec::new();
        let n_before = self.triangles.len();
        let verts = &self.vertices;
        let finite = |i: u32| verts.get(i as usize).is_some_and(|p| p.coords.iter().all(|c| c.is_finite()));
        let mut bad_index = 0usize;
        let mut degenerate = 0usize;
        self.triangles.retain(|t| {
            if !t.iter().all(|&i| finite(i)) {
                bad_index += 1;
                return false;
            }
            let (a, b, c) = (verts[t[0] as usize], verts[t[1] as usize], verts[t[2] as usize]);
            let area2 = (b - a).cross(&(c - a)).norm();
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || area2 < 1e-18 {
                degenerate += 1;
                return false;
            }
            true
        });
        if bad_index > 0 {
            notes.push(format!("dropped {bad_index} faces with missing or non-finite vertices"));
        }
        if degenerate > 0 {
            notes.push(format!("dropped {degenerate} degenerate (zero-area) faces of {n_before}"));
        }
        let boundary = self.boundary_edge_count();
        if boundary > 0 {
            notes.push(format!(
                "{boundary} open (boundary) edges: mesh is not watertight; volume and mass are approximate"
            ));
        }
        let removed = self.compact();
        if removed > 0 {
            notes.push(format!("removed {removed} unreferenced vertices"));
        }
        notes
    }

    /// Removes vertices no triangle uses; returns how many.
    fn compact(&mut self) -> usize {
        let mut map = vec![u32::MAX; self.vertices.len()];
        let mut next = 0u32;
        for t in &self.triangles {
            for &i in t {
                if map[i as usize] == u32::MAX {
                    map[i as usize] = next;
                    next += 1;
                }
            }
        }
        let removed = self.vertices.len() - next as usize;
        if removed == 0 {
            return 0;
        }
        let mut vertices = vec![Point3::origin(); next as usize];
        let mut uvs = self.uvs.as_ref().map(|_| vec![[0.0f32; 2]; next as usize]);
        let mut colors = self.colors.as_ref().map(|_| vec![[0u8; 3]; next as usize]);
        for (old, &new) in map.iter().enumerate() {
            if new != u32::MAX {
                vertices[new as usize] = self.vertices[old];
                if let (Some(dst), Some(src)) = (uvs.as_mut(), self.uvs.as_ref()) {
                    dst[new as usize] = src[old];
                }
                if let (Some(dst), Some(src)) = (colors.as_mut(), self.colors.as_ref()) {
                    dst[new as usize] = src[old];
                }
            }
        }
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                *i = map[*i as usize];
            }
        }
        self.vertices = vertices;
        self.uvs = uvs;
        self.colors = colors;
        removed
    }

    /// Closed and outward-facing: no boundary edge and a positive enclosed volume.
    pub fn is_closed(&self) -> bool {
        self.boundary_edge_count() == 0 && self.mass_properties().volume > 0.0
    }

    /// Number of edges used by exactly one triangle, counted on positions (UV seams do not count).
    pub fn boundary_edge_count(&self) -> usize {
        use std::collections::HashMap;
        let key = |p: &Point3<f64>| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let mut ids: HashMap<[u64; 3], u32> = HashMap::new();
        let welded: Vec<u32> = self
            .vertices
            .iter()
            .map(|p| {
                let n = ids.len() as u32;
                *ids.entry(key(p)).or_insert(n)
            })
            .collect();
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (welded[t[k] as usize], welded[t[(k + 1) % 3] as usize]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        edges.values().filter(|&&c| c == 1).count()
    }

    /// Total surface area, m².
    pub fn area(&self) -> f64 {
        self.triangles.iter().map(|t| self.triangle_area(t)).sum()
    }

    fn triangle_area(&self, t: &[u32; 3]) -> f64 {
        let (a, b, c) = self.corners(t);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    #[inline]
    fn corners(&self, t: &[u32; 3]) -> (Point3<f64>, Point3<f64>, Point3<f64>) {
        (self.vertices[t[0] as usize], self.vertices[t[1] as usize], self.vertices[t[2] as usize])
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// Volume, centre of mass and inertia by signed tetrahedra (exact for closed meshes).
    pub fn mass_properties(&self) -> MassProperties {
        let mut volume = 0.0;
        let mut first = Vector3::zeros();
        let mut second = Matrix3::zeros();
        for t in &self.triangles {
            let (a, b, c) = self.corners(t);
            let (a, b, c) = (a.coords, b.coords, c.coords);
            let det = a.dot(&b.cross(&c));
            volume += det / 6.0;
            first += det * (a + b + c) / 24.0;
            let s = a + b + c;
            second += det / 120.0 * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
        }
        let center = if volume.abs() > 1e-15 { first / volume } else { Vector3::zeros() };
        // Inertia about the origin from the second moment, then shifted to the centre of mass.
        let about_origin = Matrix3::identity() * second.trace() - second;
        let shift = volume * (Matrix3::identity() * center.norm_squared() - center * center.transpose());
        MassProperties { volume, center: Point3::from(center), inertia: about_origin - shift }
    }

    /// [`TriMesh::mass_properties`] of the solid the mesh bounds: an open scan can yield a
    /// tiny or negative volume (under 5 % of its bounding box), and then its convex hull's are
    /// taken instead.
    pub fn solid_mass_properties(&self) -> MassProperties {
        let props = self.mass_properties();
        let (lo, hi) = self.bounds();
        let extent = hi - lo;
        if props.volume > 0.05 * extent.x * extent.y * extent.z {
            return props;
        }
        TriMesh::convex_hull_of(&self.vertices).mass_properties()
    }

    /// The convex hull of a point set as a closed mesh (parry3d).
    pub fn convex_hull_of(points: &[Point3<f64>]) -> TriMesh {
        let pts: Vec<parry3d::math::Vector> = points.iter().map(to_parry).collect();
        let (v, t) = parry3d::transformation::convex_hull(&pts);
        TriMesh::new(v.iter().map(from_parry).collect(), t)
    }

    /// `n` points sampled uniformly over the surface, reproducibly from `seed`.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Vec<Point3<f64>> {
        let mut cumulative = Vec::with_capacity(self.triangles.len());
        let mut total = 0.0;
        for t in &self.triangles {
            total += self.triangle_area(t);
            cumulative.push(total);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let pick = rng.random::<f64>() * total;
                let i = cumulative.partition_point(|&c| c < pick).min(self.triangles.len() - 1);
                let (a, b, c) = self.corners(&self.triangles[i]);
                let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
                if u + v > 1.0 {
                    u = 1.0 - u;
                    v = 1.0 - v;
                }
                a + (b - a) * u + (c - a) * v
            })
            .collect()
    }

    /// Vertices of the convex hull (parry3d).
    pub fn convex_hull_vertices(&self) -> Vec<Point3<f64>> {
        let pts: Vec<parry3d::math::Vector> = self.vertices.iter().map(to_parry).collect();
        let (hull, _) = parry3d::transformation::convex_hull(&pts);
        hull.iter().map(from_parry).collect()
    }

    /// Largest distance between two surface points (BOP's model diameter): exact over the
    /// hull's vertices up to [`EXACT_DIAMETER_VERTICES`] of them; above, within
    /// [`DIAMETER_RELATIVE_BOUND`] of the truth, in time linear in the hull size
    /// ([`approximate_diameter`]).
    pub fn diameter(&self) -> f64 {
        let hull = self.convex_hull_vertices();
        if hull.len() <= EXACT_DIAMETER_VERTICES { exact_diameter(&hull) } else { approximate_diameter(&hull) }
    }

    /// Approximate convex decomposition with parry3d's V-HACD. Each part is a hull
    /// (vertices, triangles). `max_parts` caps the part count.
    pub fn convex_decomposition(&self, resolution: u32, concavity: f64, max_parts: u32) -> Vec<TriMesh> {
        use parry3d::transformation::vhacd::{VHACD, VHACDParameters};
        let pts: Vec<parry3d::math::Vector> = self.vertices.iter().map(to_parry).collect();
        let params = VHACDParameters {
            resolution,
            concavity: concavity as f32,
            max_convex_hulls: max_parts,
            ..Default::default()
        };
        let decomposition = VHACD::decompose(&params, &pts, &self.triangles, true);
        decomposition
            .compute_exact_convex_hulls(&pts, &self.triangles)
            .into_iter()
            .filter(|(v, t)| v.len() >= 4 && !t.is_empty())
            .map(|(v, t)| TriMesh::new(v.iter().map(from_parry).collect(), t))
            // Slivers (near-coplanar parts) have no usable hull for MuJoCo.
            .filter(|part| part.mass_properties().volume > 1e-8 && part.min_thickness() > 5e-4)
            .collect()
    }

    /// Smallest extent of the vertices along their principal axes (0 for a flat mesh).
    pub fn min_thickness(&self) -> f64 {
        let n = self.vertices.len().max(1) as f64;
        let mean = self.vertices.iter().fold(Vector3::zeros(), |a, v| a + v.coords) / n;
        let cov = self.vertices.iter().fold(Matrix3::zeros(), |a, v| {
            let d = v.coords - mean;
            a + d * d.transpose()
        }) / n;
        let axes = cov.symmetric_eigen().eigenvectors;
        (0..3)
            .map(|k| {
                let a = axes.column(k);
                let (lo, hi) = self.vertices.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    let d = v.coords.dot(&a);
                    (lo.min(d), hi.max(d))
                });
                hi - lo
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A coarser copy, down to `target_faces` faces (0: as far as the error allows) while its
    /// surface stays within `max_error` (metres) of this one: quadric edge collapses
    /// (meshoptimizer's `meshopt_simplify`), which keep a closed surface closed. Vertices are
    /// first welded by position, so texture seams do not become borders. Textures go.
    pub fn simplified(&self, max_error: f64, target_faces: usize) -> TriMesh {
        use std::collections::HashMap;
        let mut ids: HashMap<[u64; 3], u32> = HashMap::new();
        let mut welded: Vec<[f32; 3]> = Vec::new();
        let mut positions: Vec<Point3<f64>> = Vec::new();
        let remap: Vec<u32> = self
            .vertices
            .iter()
            .map(|p| {
                *ids.entry([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).or_insert_with(|| {
                    welded.push([p.x as f32, p.y as f32, p.z as f32]);
                    positions.push(*p);
                    positions.len() as u32 - 1
                })
            })
            .collect();
        let indices: Vec<u32> = self.triangles.iter().flat_map(|t| t.map(|i| remap[i as usize])).collect();
        let bytes: Vec<u8> = welded.iter().flatten().flat_map(|c| c.to_ne_bytes()).collect();
        let Ok(adapter) = meshopt::VertexDataAdapter::new(&bytes, 12, 0) else {
            return TriMesh::new(positions, self.triangles.iter().map(|t| t.map(|i| remap[i as usize])).collect());
        };
        let kept = meshopt::simplify(
            &indices,
            &adapter,
            3 * target_faces,
            max_error as f32,
            meshopt::SimplifyOptions::ErrorAbsolute,
            None,
        );
        // Compact: keep only the vertices the simplified faces use, in first-use order.
        let mut new_id: HashMap<u32, u32> = HashMap::new();
        let mut vertices = Vec::new();
        let triangles = kept
            .chunks_exact(3)
            .map(|t| {
                [0, 1, 2].map(|k| {
                    *new_id.entry(t[k]).or_insert_with(|| {
                        vertices.push(positions[t[k] as usize]);
                        vertices.len() as u32 - 1
                    })
                })
            })
            .collect();
        TriMesh::new(vertices, triangles)
    }

    /// Applies a similarity transform (scale, then rotation and translation) in place.
    pub fn transform(&mut self, pose: &super::Pose) {
        for v in &mut self.vertices {
            *v = pose * *v;
        }
    }

    /// Writes a binary STL (what MuJoCo reads fastest), in metres.
    pub fn write_stl(&self, path: &Path) -> Result<(), MeshError> {
        let err = |e: std::io::Error| MeshError::Write { path: path.into(), reason: e.to_string() };
        let tris: Vec<stl_io::Triangle> = self
            .triangles
            .iter()
            .map(|t| {
                let (a, b, c) = self.corners(t);
                let n = (b - a).cross(&(c - a)).try_normalize(0.0).unwrap_or_else(Vector3::z);
                let v = |p: Point3<f64>| stl_io::Vertex::new([p.x as f32, p.y as f32, p.z as f32]);
                stl_io::Triangle {
                    normal: stl_io::Normal::new([n.x as f32, n.y as f32, n.z as f32]),
                    vertices: [v(a), v(b), v(c)],
                }
            })
            .collect();
        let mut file = std::io::BufWriter::new(std::fs::File::create(path).map_err(err)?);
        stl_io::write_stl(&mut file, tris.iter()).map_err(err)
    }

    /// Writes an ASCII PLY with per-vertex normals, coordinates multiplied by `scale`
    /// (BOP model files: `scale = 1000` for millimetres).
    pub fn write_ply(&self, path: &Path, scale: f64) -> Result<(), MeshError> {
        use std::io::Write;
        let err = |e: std::io::Error| MeshError::Write { path: path.into(), reason: e.to_string() };
        let normals = self.vertex_normals();
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(err)?);
        let textured = self.uvs.is_some();
        let mut header = format!(
            "ply\nformat ascii 1.0\ncomment grasp-testbed, units: {}\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\n",
            if scale == 1000.0 { "mm" } else { "scaled" },
            self.vertices.len()
        );
        if textured {
            header += "property float texture_u\nproperty float texture_v\n";
        }
        if self.colors.is_some() {
            header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
        }
        header +=
            &format!("element face {}\nproperty list uchar int vertex_indices\nend_header\n", self.triangles.len());
        out.write_all(header.as_bytes()).map_err(err)?;
        for (i, (v, n)) in self.vertices.iter().zip(&normals).enumerate() {
            write!(out, "{} {} {} {:.5} {:.5} {:.5}", v.x * scale, v.y * scale, v.z * scale, n.x, n.y, n.z)
                .map_err(err)?;
            if let Some(uv) = &self.uvs {
                write!(out, " {} {}", uv[i][0], uv[i][1]).map_err(err)?;
            }
            if let Some(c) = &self.colors {
                write!(out, " {} {} {}", c[i][0], c[i][1], c[i][2]).map_err(err)?;
            }
            writeln!(out).map_err(err)?;
        }
        for t in &self.triangles {
            writeln!(out, "3 {} {} {}", t[0], t[1], t[2]).map_err(err)?;
        }
        out.flush().map_err(err)
    }

    /// Area-weighted vertex normals.
    pub fn vertex_normals(&self) -> Vec<Vector3<f64>> {
        let mut normals = vec![Vector3::zeros(); self.vertices.len()];
        for t in &self.triangles {
            let (a, b, c) = self.corners(t);
            let n = (b - a).cross(&(c - a));
            for &i in t {
                normals[i as usize] += n;
            }
        }
        normals.into_iter().map(|n| n.try_normalize(0.0).unwrap_or_else(Vector3::z)).collect()
    }

    /// Appends another mesh (its texture is dropped unless `self` has none yet).
    pub fn append(&mut self, other: &TriMesh) {
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(other.triangles.iter().map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]));
        self.uvs = None;
        self.colors = None;
    }
}

/// Converts to parry3d's `f32` vector.
pub fn to_parry(p: &Point3<f64>) -> parry3d::math::Vector {
    parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

/// Converts from parry3d's `f32` vector.
pub fn from_parry(v: &parry3d::math::Vector) -> Point3<f64> {
    Point3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// The first `v` line of an OBJ file with a non-finite coordinate, as `vertex K (line L)`
/// (1-based, as OBJ counts); readers reorder vertices, so the file itself is searched.
fn obj_vertex_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut vertex = 0;
    for (k, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("v") {
            continue;
        }
        vertex += 1;
        if words.take(3).any(|w| !w.parse::<f64>().is_ok_and(f64::is_finite)) {
            return Some(format!("vertex {vertex} (line {})", k + 1));
        }
    }
    None
}

fn load_obj(path: &Path) -> Result<TriMesh, MeshError> {
    let opts = tobj::LoadOptions { single_index: true, triangulate: true, ignore_points: true, ignore_lines: true };
    let (models, materials) =
        tobj::load_obj(path, &opts).map_err(|e| MeshError::Unreadable { path: path.into(), reason: e.to_string() })?;
    let mut mesh = TriMesh::default();
    let mut uvs: Vec<[f32; 2]> = Vec::new();
    let mut all_have_uv = true;
    for m in &models {
        let offset = mesh.vertices.len() as u32;
        let p = &m.mesh.positions;
        mesh.vertices.extend(p.chunks_exact(3).map(|c| Point3::new(c[0] as f64, c[1] as f64, c[2] as f64)));
        mesh.triangles.extend(m.mesh.indices.chunks_exact(3).map(|c| [c[0] + offset, c[1] + offset, c[2] + offset]));
        let n = p.len() / 3;
        if m.mesh.texcoords.len() == 2 * n {
            uvs.extend(m.mesh.texcoords.chunks_exact(2).map(|c| [c[0], c[1]]));
        } else {
            all_have_uv = false;
            uvs.extend(std::iter::repeat_n([0.0, 0.0], n));
        }
    }
    let texture_file = materials.ok().and_then(|mats| mats.iter().find_map(|m| m.diffuse_texture.clone()));
    if let (true, Some(name)) = (all_have_uv, texture_file) {
        let tex_path = path.parent().unwrap_or(Path::new(".")).join(name.trim());
        // A missing texture is not fatal: the object renders in its flat colour.
        if let Ok(img) = image::open(&tex_path) {
            mesh.texture = Some(Arc::new(img.to_rgb8()));
            mesh.uvs = Some(uvs);
        }
    }
    Ok(mesh)
}

fn load_stl(path: &Path) -> Result<TriMesh, MeshError> {
    let unreadable = |reason: String| MeshError::Unreadable { path: path.into(), reason };
    let mut file = std::fs::File::open(path).map_err(|e| unreadable(e.to_string()))?;
    let stl = stl_io::read_stl(&mut file).map_err(|e| unreadable(e.to_string()))?;
    let vertices = stl.vertices.iter().map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64)).collect();
    let triangles =
        stl.faces.iter().map(|f| [f.vertices[0] as u32, f.vertices[1] as u32, f.vertices[2] as u32]).collect();
    Ok(TriMesh::new(vertices, triangles))
}

fn load_ply(path: &Path) -> Result<TriMesh, MeshError> {
    use ply_rs::parser::Parser;
    use ply_rs::ply::{DefaultElement, Property};
    let unreadable = |reason: String| MeshError::Unreadable { path: path.into(), reason };
    let file = std::fs::File::open(path).map_err(|e| unreadable(e.to_string()))?;
    let mut reader = std::io::BufReader::new(file);
    let ply = Parser::<DefaultElement>::new().read_ply(&mut reader).map_err(|e| unreadable(e.to_string()))?;
    let scalar = |p: Option<&Property>| -> Option<f64> {
        match p? {
            Property::Float(v) => Some(*v as f64),
            Property::Double(v) => Some(*v),
            Property::Int(v) => Some(*v as f64),
            Property::UInt(v) => Some(*v as f64),
            Property::Short(v) => Some(*v as f64),
            Property::UShort(v) => Some(*v as f64),
            Property::Char(v) => Some(*v as f64),
            Property::UChar(v) => Some(*v as f64),
            _ => None,
        }
    };
    let mut vertices = Vec::new();
    let mut colors = Vec::new();
    for v in ply.payload.get("vertex").map(|v| v.as_slice()).unwrap_or(&[]) {
        let (x, y, z) = (scalar(v.get("x")), scalar(v.get("y")), scalar(v.get("z")));
        match (x, y, z) {
            (Some(x), Some(y), Some(z)) => vertices.push(Point3::new(x, y, z)),
            _ => return Err(unreadable("vertex without x, y, z".into())),
        }
        if let (Some(r), Some(g), Some(b)) = (scalar(v.get("red")), scalar(v.get("green")), scalar(v.get("blue"))) {
            // Float colours are in 0–1, integer ones in 0–255.
            let float = matches!(v.get("red"), Some(Property::Float(_) | Property::Double(_)));
            let unit = if float { 255.0 } else { 1.0 };
            colors.push([r, g, b].map(|c| (c * unit).clamp(0.0, 255.0).round() as u8));
        }
    }
    let mut triangles = Vec::new();
    for f in ply.payload.get("face").map(|v| v.as_slice()).unwrap_or(&[]) {
        let list = f.get("vertex_indices").or_else(|| f.get("vertex_index"));
        let idx: Vec<u32> = match list {
            Some(Property::ListInt(l)) => l.iter().map(|&i| i as u32).collect(),
            Some(Property::ListUInt(l)) => l.clone(),
            Some(Property::ListUChar(l)) => l.iter().map(|&i| i as u32).collect(),
            Some(Property::ListShort(l)) => l.iter().map(|&i| i as u32).collect(),
            Some(Property::ListUShort(l)) => l.iter().map(|&i| i as u32).collect(),
            _ => return Err(unreadable("face without vertex_indices".into())),
        };
        for k in 1..idx.len().saturating_sub(1) {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    let mut mesh = TriMesh::new(vertices, triangles);
    // Colours count only when every vertex has them.
    mesh.colors = (!colors.is_empty() && colors.len() == mesh.vertices.len()).then_some(colors);
    Ok(mesh)
}

/// Hull sizes up to which [`TriMesh::diameter`] compares every pair (≈ 12 M pairs, ~10 ms).
pub const EXACT_DIAMETER_VERTICES: usize = 5000;

/// Directions of [`approximate_diameter`], spread over a hemisphere (a width is the same
/// along d and −d).
const DIAMETER_DIRECTIONS: usize = 1024;

/// Largest relative underestimate of [`approximate_diameter`]: 1 − cos of the angle within
/// which every direction has a sampled one (0.06 rad for 1024 on the hemisphere).
pub const DIAMETER_RELATIVE_BOUND: f64 = 2e-3;

fn exact_diameter(points: &[Point3<f64>]) -> f64 {
    let mut best = 0.0f64;
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            best = best.max((a - b).norm_squared());
        }
    }
    best.sqrt()
}

/// The diameter of a large point set without comparing every pair: the points extreme along
/// `DIAMETER_DIRECTIONS` directions are the only candidates, and their farthest pair is
/// exact among them. The true diameter D has a sampled direction within angle θ of its own,
/// along which the set is at least D·cos θ wide, so the result is at least D·cos θ
/// (≥ D·(1 − [`DIAMETER_RELATIVE_BOUND`])); in practice the endpoints are among the candidates
/// and the result is exact.
pub fn approximate_diameter(points: &[Point3<f64>]) -> f64 {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut candidates: Vec<usize> = Vec::with_capacity(2 * DIAMETER_DIRECTIONS);
    for k in 0..DIAMETER_DIRECTIONS {
        let z = (k as f64 + 0.5) / DIAMETER_DIRECTIONS as f64;
        let r = (1.0 - z * z).sqrt();
        let a = golden * k as f64;
        let d = Vector3::new(r * a.cos(), r * a.sin(), z);
        let (mut lo, mut hi) = ((f64::INFINITY, 0), (f64::NEG_INFINITY, 0));
        for (i, p) in points.iter().enumerate() {
            let t = p.coords.dot(&d);
            if t < lo.0 {
                lo = (t, i);
            }
            if t > hi.0 {
                hi = (t, i);
            }
        }
        candidates.extend([lo.1, hi.1]);
    }
    candidates.sort_unstable();
    candidates.dedup();
    let picked: Vec<Point3<f64>> = candidates.into_iter().map(|i| points[i]).collect();
    exact_diameter(&picked)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube with a corner at the origin.
    fn unit_cube() -> TriMesh {
        let mut m = crate::geometry::shapes::cuboid([1.0, 1.0, 1.0]);
        m.transform(&crate::geometry::Pose::translation(0.5, 0.5, 0.5));
        m
    }

    #[test]
    fn cube_mass_properties() {
        let m = unit_cube().mass_properties();
        assert!((m.volume - 1.0).abs() < 1e-12);
        assert!((m.center - Point3::new(0.5, 0.5, 0.5)).norm() < 1e-12);
        // Solid cube: I = m (a² + a²) / 12 = 1/6.
        assert!((m.inertia[(0, 0)] - 1.0 / 6.0).abs() < 1e-12);
        assert!(m.inertia[(0, 1)].abs() < 1e-12);
        assert_eq!(unit_cube().boundary_edge_count(), 0);
        assert!((unit_cube().diameter() - 3f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn the_large_hull_diameter_is_within_its_bound_and_fast() {
        // A fine sphere of radius 0.1 m: 20 000 points, every one on the hull.
        let n = 20_000;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let points: Vec<Point3<f64>> = (0..n)
            .map(|k| {
                let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * k as f64 * 1.618;
                Point3::new(0.1 * r * a.cos(), 0.1 * r * a.sin(), 0.1 * z)
            })
            .collect();
        let exact = exact_diameter(&points);
        let approx = approximate_diameter(&points);
        assert!(approx <= exact + 1e-12 && approx >= exact * (1.0 - DIAMETER_RELATIVE_BOUND), "{approx} vs {exact}");
        // An elongated cloud: the candidates hold the true endpoints.
        let rod: Vec<Point3<f64>> = points.iter().map(|p| Point3::new(p.x * 3.0, p.y, p.z * 0.5)).collect();
        assert!((approximate_diameter(&rod) - exact_diameter(&rod)).abs() < 1e-9);
    }

    #[test]
    fn a_fine_sphere_takes_the_large_hull_path_and_gets_its_diameter() {
        let r = 0.1;
        let profile: Vec<(f64, f64)> = (0..=120)
            .map(|k| {
                let a = std::f64::consts::PI * k as f64 / 120.0;
                (r * a.sin(), -r * a.cos())
            })
            .collect();
        let sphere = crate::geometry::shapes::lathe(&profile, 128);
        assert!(sphere.convex_hull_vertices().len() > EXACT_DIAMETER_VERTICES);
        let d = sphere.diameter();
        // The hull comes through parry's f32: a few 1e-8 m of rounding.
        assert!(d <= 2.0 * r + 1e-6 && d >= 2.0 * r * (1.0 - DIAMETER_RELATIVE_BOUND), "{d}");
    }
}
