//! The engine-free rendering core: a CPU rasterizer, single-mesh silhouettes, tessellated
//! primitives, segmentation ids and image files. It depends on [`crate::geometry`] alone, so
//! the estimator renders its templates with the same code that renders a scene.
//!
//! Entry points: [`raster::rasterize`] renders any posed meshes; [`silhouette`] renders the
//! estimator's windowed silhouettes; ids are in [`seg`]; files in [`io`]. Rendering a live
//! simulation is `sim::SceneRenderer`, beside the engines.

pub mod io;
pub mod raster;
pub mod seg;
pub mod silhouette;
pub mod tessellate;

pub use raster::{DrawItem, Frame, Lighting, Outputs, RenderMesh};
