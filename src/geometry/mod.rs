//! Geometry shared by every stage: poses, cameras and projection, triangle meshes and point clouds.
//!
//! Everything here is `f64` and SI (metres, radians). Cameras follow OpenCV
//! (x right, y down, z forward; pixel centres at integer coordinates).
//! parry3d works in `f32`; the only conversions live in [`mesh`].

pub mod camera;
pub mod mesh;
pub mod pose;
pub mod rest;
pub mod shapes;

pub use camera::Camera;
pub use mesh::TriMesh;
pub use pose::Pose;
