//! Cameras' images: a CPU rasterizer (default, headless, multi-threaded) and, behind the
//! `mujoco-gl` feature, MuJoCo's own OpenGL renderer for cross-checks.
//!
//! Entry points: [`SceneRenderer`] renders a live simulation; [`raster::rasterize`] renders
//! any posed meshes (the estimator's templates). Ids are in [`seg`]; files in [`io`].

pub mod io;
#[cfg(feature = "mujoco-gl")]
pub mod mujoco_gl;
pub mod raster;
pub mod scene;
pub mod seg;
pub mod silhouette;
pub mod tessellate;

pub use raster::{DrawItem, Frame, Lighting, Outputs, RenderMesh};
pub use scene::{RenderError, SceneRenderer};
