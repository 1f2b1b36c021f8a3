//! What the estimator knows of an object: its surface, point cloud, centre and symmetries.

use std::cell::RefCell;

use nalgebra::{Matrix3, Point3, Vector3};

use crate::geometry::rest::{Rest, stable_rests};
use crate::geometry::{Camera, Pose, TriMesh};
use crate::models::{ObjectModel, Symmetries};
use crate::render::RenderMesh;
use crate::render::silhouette::{OutlineMesh, OutlineScratch, Silhouette};

/// Meshes with more triangles than this are decimated for silhouettes.
pub const SILHOUETTE_TRIANGLES: usize = 4000;
/// Largest surface deviation of the exact silhouette mesh, as a fraction of the diameter:
/// small enough that silhouettes keep an IoU of 0.999 with the full mesh (tested on scans).
pub const EXACT_SILHOUETTE_ERROR: f64 = 0.0001;
/// Largest surface deviation of the search mesh, as a fraction of the diameter (a 150 mm
/// object: 0.9 mm, a fifth of a pixel of the paper rig's cameras): hypotheses and their
/// refinement need the pose only to within what the exact polish corrects.
pub const SEARCH_SILHOUETTE_ERROR: f64 = 0.006;
/// Faces the search mesh is simplified down to, where its error bound allows.
pub const SEARCH_SILHOUETTE_FACES: usize = 1000;

/// Which of a model's silhouette meshes to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Detail {
    /// The coarse mesh: templates, hypotheses and their refinement.
    Search,
    /// The exact mesh: the final polish and the confidence.
    Exact,
}

/// A surface simplified for silhouettes, and its contour-edge form.
#[derive(Clone, Debug)]
pub struct SilhouetteMesh {
    /// Triangles to rasterize.
    pub mesh: RenderMesh,
    /// The same surface prepared for fast silhouettes.
    pub outline: OutlineMesh,
}

impl SilhouetteMesh {
    fn new(mesh: RenderMesh) -> Self {
        SilhouetteMesh { outline: OutlineMesh::new(&mesh), mesh }
    }
}

/// An object model as the estimator uses it (no MuJoCo, no physics).
#[derive(Clone, Debug)]
pub struct EstimatorModel {
    /// Name.
    pub name: String,
    /// Surface used to render silhouettes (the exact one, see [`Detail`]).
    pub mesh: RenderMesh,
    /// The same surface prepared for fast silhouettes (contour edges).
    pub outline: OutlineMesh,
    /// A coarser surface for the search, for meshes dense enough to need one.
    pub search: Option<SilhouetteMesh>,
    /// Surface point cloud (reconstruction and metrics).
    pub points: Vec<Point3<f64>>,
    /// Centre of the bounding box: the point templates are rendered around.
    pub center: Point3<f64>,
    /// Diameter, metres.
    pub diameter: f64,
    /// Declared symmetries.
    pub symmetries: Symmetries,
    /// Principal axes of the point cloud (columns), for flip hypotheses.
    pub principal_axes: Matrix3<f64>,
    /// The faces it can rest on, about the centre of mass of the body that rests (uniform
    /// density, [`TriMesh::solid_mass_properties`], unless the object model says), for
    /// [`super::EstimatorConfig::support`].
    pub rests: Vec<Rest>,
    /// Content hash of the surface (template cache key).
    pub hash: u64,
}

/// FNV-1a, 64 bit: a stable hash (unlike `DefaultHasher`) for cache keys.
pub fn fnv1a(bytes: impl IntoIterator<Item = u8>, seed: u64) -> u64 {
    let mut h = 0xcbf29ce484222325u64 ^ seed;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl EstimatorModel {
    /// From a built object model. Its rests are those of the body the physics holds: the
    /// collision parts about the modelled centre of mass.
    pub fn from_object(object: &ObjectModel) -> Self {
        let parts: Vec<Point3<f64>> = object.collision.iter().flat_map(|p| p.vertices.iter().copied()).collect();
        let body = (!parts.is_empty()).then_some((parts.as_slice(), object.center_of_mass));
        Self::build(&object.name, &object.mesh, object.points.clone(), object.symmetries.clone(), body)
    }

    /// From a mesh and a point cloud on its surface; it rests as the solid the mesh bounds.
    pub fn from_mesh(name: &str, mesh: &TriMesh, points: Vec<Point3<f64>>, symmetries: Symmetries) -> Self {
        Self::build(name, mesh, points, symmetries, None)
    }

    /// `body`: the points of the body that rests and its centre of mass, where that is not
    /// the solid `mesh` bounds.
    fn build(
        name: &str,
        mesh: &TriMesh,
        points: Vec<Point3<f64>>,
        symmetries: Symmetries,
        body: Option<(&[Point3<f64>], Point3<f64>)>,
    ) -> Self {
        let (lo, hi) = mesh.bounds();
        let center = Point3::from((lo.coords + hi.coords) * 0.5);
        let n = points.len().max(1) as f64;
        let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
        let cov = points.iter().fold(Matrix3::zeros(), |a, p| {
            let d = p.coords - mean;
            a + d * d.transpose()
        }) / n;
        let eig = cov.symmetric_eigen();
        let bytes = mesh
            .vertices
            .iter()
            .flat_map(|v| [v.x, v.y, v.z])
            .flat_map(|c| c.to_le_bytes())
            .chain(mesh.triangles.iter().flatten().flat_map(|i| i.to_le_bytes()));
        // Silhouettes need no more detail than a fraction of a pixel: dense scans are
        // simplified, unless that would open a closed surface (which loses the fast
        // contour-edge silhouettes).
        let diameter = mesh.diameter();
        let (rest_points, center_of_mass) =
            body.unwrap_or_else(|| (mesh.vertices.as_slice(), mesh.solid_mass_properties().center));
        let rests = stable_rests(rest_points, &center_of_mass);
        let dense = mesh.triangles.len() > SILHOUETTE_TRIANGLES;
        let closed = mesh.is_closed();
        let simplified = |fraction: f64, faces: usize| {
            let simple = RenderMesh::from(&mesh.simplified(fraction * diameter, faces));
            (simple.closed || !closed).then_some(simple)
        };
        let render_mesh =
            dense.then(|| simplified(EXACT_SILHOUETTE_ERROR, 0)).flatten().unwrap_or_else(|| RenderMesh::from(mesh));
        let search = dense
            .then(|| simplified(SEARCH_SILHOUETTE_ERROR, SEARCH_SILHOUETTE_FACES))
            .flatten()
            .map(SilhouetteMesh::new);
        // The search mesh is what templates are rendered from: its parameters key the cache.
        let key = [SEARCH_SILHOUETTE_ERROR.to_le_bytes(), (SEARCH_SILHOUETTE_FACES as u64).to_le_bytes()];
        let bytes = bytes.chain(search.is_some().then_some(key).into_iter().flatten().flatten());
        EstimatorModel {
            name: name.into(),
            outline: OutlineMesh::new(&render_mesh),
            mesh: render_mesh,
            search,
            diameter,
            points,
            center,
            symmetries,
            principal_axes: eig.eigenvectors,
            rests,
            hash: fnv1a(bytes, 0),
        }
    }
}

thread_local! {
    /// Buffers of [`EstimatorModel::silhouette`], one set per thread.
    static SCRATCH: RefCell<OutlineScratch> = RefCell::new(OutlineScratch::default());
}

impl EstimatorModel {
    /// Whether the search uses a coarser mesh than the exact one.
    pub fn has_search_mesh(&self) -> bool {
        self.search.is_some()
    }

    /// The contour-edge mesh of that detail (the exact one when there is no search mesh).
    pub fn outline(&self, detail: Detail) -> &OutlineMesh {
        match (detail, &self.search) {
            (Detail::Search, Some(s)) => &s.outline,
            _ => &self.outline,
        }
    }

    /// The triangle mesh of that detail (the exact one when there is no search mesh).
    pub fn render_mesh(&self, detail: Detail) -> &RenderMesh {
        match (detail, &self.search) {
            (Detail::Search, Some(s)) => &s.mesh,
            _ => &self.mesh,
        }
    }

    /// The model's silhouette at `camera_from_model` (coverage only, as
    /// [`crate::render::silhouette::silhouette`] renders it), into `out`.
    pub fn silhouette_into(&self, out: &mut Silhouette, camera: &Camera, camera_from_model: &Pose, pad: i32) {
        SCRATCH.with_borrow_mut(|scratch| self.outline.render(scratch, out, camera, camera_from_model, pad));
    }

    /// [`EstimatorModel::silhouette_into`] into a new silhouette.
    pub fn silhouette(&self, camera: &Camera, camera_from_model: &Pose, pad: i32) -> Silhouette {
        let mut out = Silhouette::default();
        self.silhouette_into(&mut out, camera, camera_from_model, pad);
        out
    }
}
