//! One graspable object, ready for simulation, rendering and evaluation.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point3};
use serde::{Deserialize, Serialize};

use super::material::Material;
use super::procedural::PaperObject;
use super::symmetry::Symmetries;
use crate::geometry::TriMesh;

/// Number of surface points kept for pose estimation and ADD-S.
pub const POINT_CLOUD_SIZE: usize = 2000;

/// Where an object's shape comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ObjectSource {
    /// One of the paper's procedural objects.
    Paper(PaperObject),
    /// A user mesh (OBJ, STL or PLY); coordinates are multiplied by `scale` to get metres.
    File {
        /// Mesh file.
        path: PathBuf,
        /// Unit scale to metres (0.001 for a file in millimetres).
        scale: f64,
    },
}

/// How collisions see the object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionMode {
    /// One convex hull (exact for convex objects).
    Hull,
    /// A V-HACD convex decomposition (handles, rims, bowls).
    Decompose,
}

/// What a scenario says about an object, before anything is built.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSpec {
    /// Name, unique in a scenario.
    pub name: String,
    /// Shape source.
    pub source: ObjectSource,
    /// Density, kg/m³ (ignored when `mass` is given).
    pub density: f64,
    /// Measured mass, kg: the density becomes mass / volume (uniform, like `density`).
    pub mass: Option<f64>,
    /// Symmetries; `None` means the source's default (declared for paper objects, none for files).
    pub symmetries: Option<Symmetries>,
    /// Collision representation; `None` picks by shape.
    pub collision: Option<CollisionMode>,
    /// RGBA used where the mesh has no texture.
    pub rgba: [f32; 4],
    /// Surface material (its friction on the table).
    #[serde(default)]
    pub material: Material,
    /// Grasps the user gives (`[[mesh_object.grasp]]`); when present, every planner uses them.
    #[serde(default)]
    pub grasps: Vec<GraspSpec>,
}

/// A grasp a user gives for an object, in its model frame (the mesh's coordinates times its
/// scale), metres: the point the pads close on, the direction the fingers point, the closing
/// direction (finger 2 towards finger 1), how far the fingertips reach past the point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspSpec {
    /// Name in records.
    pub name: String,
    /// The point the pads close on.
    pub point: [f64; 3],
    /// Direction the fingers point (need not be unit).
    pub approach: [f64; 3],
    /// Closing direction (its part along the approach is ignored).
    pub closing: [f64; 3],
    /// Fingertips past the point along the approach, metres.
    pub tip_depth_m: f64,
    /// Grasping finger set by name (`two`, `three` or `cylindrical`, validated by the
    /// scenario); `None` suits the run's finger set.
    pub fingers: Option<String>,
}

impl ObjectSpec {
    /// The spec of a paper object with its default density and colour.
    pub fn paper(object: PaperObject) -> Self {
        ObjectSpec {
            name: object.name().to_string(),
            source: ObjectSource::Paper(object),
            density: object.density(),
            mass: None,
            symmetries: None,
            collision: None,
            rgba: default_rgba(object),
            material: object.material(),
            grasps: Vec::new(),
        }
    }

    /// The spec of a mesh file (`scale` to metres: 1, or 0.001 for millimetres) with no
    /// declared symmetry, collision chosen by shape and a neutral grey.
    pub fn file(name: &str, path: &std::path::Path, scale: f64, density: f64) -> Self {
        ObjectSpec {
            name: name.into(),
            source: ObjectSource::File { path: path.into(), scale },
            density,
            mass: None,
            symmetries: None,
            collision: None,
            rgba: [0.5, 0.5, 0.5, 1.0],
            material: Material::default(),
            grasps: Vec::new(),
        }
    }
}

fn default_rgba(object: PaperObject) -> [f32; 4] {
    match object {
        PaperObject::Box => [0.80, 0.55, 0.25, 1.0],
        PaperObject::Spoon => [0.75, 0.76, 0.78, 1.0],
        PaperObject::Bottle => [0.20, 0.55, 0.30, 1.0],
        PaperObject::Cup => [0.85, 0.30, 0.25, 1.0],
        PaperObject::Plate => [0.90, 0.90, 0.85, 1.0],
    }
}

/// A built object model. All quantities in the model frame, SI units.
#[derive(Clone, Debug)]
pub struct ObjectModel {
    /// Name (unique in a scenario).
    pub name: String,
    /// The visual surface.
    pub mesh: TriMesh,
    /// Convex collision parts.
    pub collision: Vec<TriMesh>,
    /// Dense surface point cloud (pose estimation, ADD-S).
    pub points: Vec<Point3<f64>>,
    /// Largest distance between two surface points, metres.
    pub diameter: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, model frame.
    pub center_of_mass: Point3<f64>,
    /// Inertia about the centre of mass, kg·m².
    pub inertia: Matrix3<f64>,
    /// Declared symmetries.
    pub symmetries: Symmetries,
    /// Flat colour where there is no texture.
    pub rgba: [f32; 4],
    /// What was repaired while loading, for a warning.
    pub repairs: Vec<String>,
    /// Where its shape came from (grasp planners key on it, never on a name).
    pub source: ObjectSource,
    /// Surface material.
    pub material: Material,
    /// Grasps the user gave; when present, every planner uses them.
    pub grasps: Vec<GraspSpec>,
}

/// Errors building an object.
#[derive(Debug, thiserror::Error)]
pub enum ObjectError {
    /// The mesh could not be loaded.
    #[error(transparent)]
    Mesh(#[from] crate::geometry::mesh::MeshError),
    /// The mesh is unusable as a solid.
    #[error("object '{name}': {reason}")]
    Invalid {
        /// Object name.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// What tells two object models apart for a cache of geometry derived from them: name,
/// triangle, part and point counts, and diameter (a rescaled mesh differs in the last).
pub type ModelKey = (String, usize, usize, usize, u64);

impl ObjectModel {
    /// Its key for caches of derived geometry ([`ModelKey`]).
    pub fn cache_key(&self) -> ModelKey {
        (self.name.clone(), self.mesh.triangles.len(), self.collision.len(), self.points.len(), self.diameter.to_bits())
    }

    /// Builds an object from its spec: loads or generates the mesh, decomposes it for
    /// collisions, computes mass properties from the density and samples the point cloud.
    pub fn build(spec: &ObjectSpec) -> Result<ObjectModel, ObjectError> {
        let mut designed_parts = None;
        let (mesh, repairs, default_symmetry, concave) = match &spec.source {
            ObjectSource::Paper(p) => {
                let (mesh, parts) = p.mesh_and_parts();
                designed_parts = parts;
                let sym = match p {
                    PaperObject::Box => Symmetries::box_like(Point3::origin()),
                    PaperObject::Bottle | PaperObject::Plate => Symmetries::revolution_z(Point3::origin()),
                    PaperObject::Spoon | PaperObject::Cup => Symmetries::none(),
                };
                (mesh, vec![], sym, p.is_concave())
            }
            ObjectSource::File { path, scale } => {
                let (mesh, notes) = TriMesh::load(path, *scale)?;
                (mesh, notes, Symmetries::none(), true)
            }
        };
        let invalid = |reason: String| ObjectError::Invalid { name: spec.name.clone(), reason };
        let (lo, hi) = mesh.bounds();
        let extent = hi - lo;
        if extent.max() > 2.0 || extent.min() < 1e-4 {
            return Err(invalid(format!(
                "bounding box {:.4} × {:.4} × {:.4} m is not a graspable object (check the mesh scale)",
                extent.x, extent.y, extent.z
            )));
        }
        let props = mesh.solid_mass_properties();
        let (volume, center, inertia) = (props.volume, props.center, props.inertia);
        let density = spec.mass.map_or(spec.density, |m| m / volume);
        let mass = density * volume;
        if !(mass.is_finite() && mass > 0.0) {
            return Err(invalid(format!("mass {mass} kg from density {density} kg/m³ is not positive")));
        }
        let mode = spec.collision.unwrap_or(if concave { CollisionMode::Decompose } else { CollisionMode::Hull });
        let collision = match mode {
            CollisionMode::Hull => vec![hull_mesh(&mesh)],
            CollisionMode::Decompose => match designed_parts {
                Some(parts) => parts,
                None => {
                    let parts = mesh.convex_decomposition(64, 0.005, 24);
                    if parts.is_empty() { vec![hull_mesh(&mesh)] } else { parts }
                }
            },
        };
        let points = mesh.sample_surface(POINT_CLOUD_SIZE, 0x5eed);
        Ok(ObjectModel {
            name: spec.name.clone(),
            diameter: mesh.diameter(),
            mesh,
            collision,
            points,
            mass,
            center_of_mass: center,
            inertia: inertia * density,
            symmetries: spec.symmetries.clone().unwrap_or(default_symmetry),
            rgba: spec.rgba,
            repairs,
            source: spec.source.clone(),
            material: spec.material,
            grasps: spec.grasps.clone(),
        })
    }

    /// Human-readable origin: `procedural:cup`, or the file path.
    pub fn origin(&self) -> String {
        match &self.source {
            ObjectSource::Paper(p) => format!("procedural:{}", p.name()),
            ObjectSource::File { path, .. } => path.display().to_string(),
        }
    }

    /// The paper object this model was generated from, if any.
    pub fn paper_object(&self) -> Option<PaperObject> {
        match self.source {
            ObjectSource::Paper(p) => Some(p),
            ObjectSource::File { .. } => None,
        }
    }

    /// Half extents of the axis-aligned bounding box and its centre.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        self.mesh.bounds()
    }

    /// Path of the source mesh, when it came from a file.
    pub fn source_path(spec: &ObjectSpec) -> Option<&Path> {
        match &spec.source {
            ObjectSource::File { path, .. } => Some(path),
            ObjectSource::Paper(_) => None,
        }
    }
}

/// The convex hull of a mesh as a closed mesh.
pub fn hull_mesh(mesh: &TriMesh) -> TriMesh {
    TriMesh::convex_hull_of(&mesh.vertices)
}
