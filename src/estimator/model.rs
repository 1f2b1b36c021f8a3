//! What the estimator knows of an object: its surface, point cloud, centre and symmetries.

use std::cell::RefCell;

use nalgebra::{Matrix3, Point3, Vector3};

use crate::geometry::{Camera, Pose, TriMesh};
use crate::models::{ObjectModel, Symmetries};
use crate::render::RenderMesh;
use crate::render::silhouette::{OutlineMesh, OutlineScratch, Silhouette};

/// Meshes with more triangles than this are decimated for silhouettes.
pub const SILHOUETTE_TRIANGLES: usize = 4000;
/// Vertex-clustering cell for silhouette meshes, as a fraction of the diameter (a 150 mm
/// object: 1.5 mm, under a pixel of the rig's cameras at 1 m).
pub const SILHOUETTE_CELL: f64 = 0.01;

/// An object model as the estimator uses it (no MuJoCo, no physics).
#[derive(Clone, Debug)]
pub struct EstimatorModel {
    /// Name.
    pub name: String,
    /// Surface used to render silhouettes.
    pub mesh: RenderMesh,
    /// The same surface prepared for fast silhouettes (contour edges).
    pub outline: OutlineMesh,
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
    /// From a built object model.
    pub fn from_object(object: &ObjectModel) -> Self {
        Self::from_mesh(&object.name, &object.mesh, object.points.clone(), object.symmetries.clone())
    }

    /// From a mesh and a point cloud on its surface.
    pub fn from_mesh(name: &str, mesh: &TriMesh, points: Vec<Point3<f64>>, symmetries: Symmetries) -> Self {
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
        // Silhouettes need no more detail than a pixel: dense scans are clustered down (and
        // rendered without back-face culling, as clustering can fold thin parts).
        let diameter = mesh.diameter();
        let render_mesh = if mesh.triangles.len() > SILHOUETTE_TRIANGLES {
            RenderMesh::from(&mesh.decimated(SILHOUETTE_CELL * diameter))
        } else {
            RenderMesh::from(mesh)
        };
        EstimatorModel {
            name: name.into(),
            outline: OutlineMesh::new(&render_mesh),
            mesh: render_mesh,
            diameter,
            points,
            center,
            symmetries,
            principal_axes: eig.eigenvectors,
            hash: fnv1a(bytes, 0),
        }
    }
}

thread_local! {
    /// Buffers of [`EstimatorModel::silhouette`], one set per thread.
    static SCRATCH: RefCell<OutlineScratch> = RefCell::new(OutlineScratch::default());
}

impl EstimatorModel {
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
