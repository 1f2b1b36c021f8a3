//! Scene and simulation: model composition, stepping with error detection, tactile pads.
//!
//! Entry points: [`Scene::build`] compiles a [`SceneSpec`]; [`Sim`] owns one `MjData` and
//! steps it, reporting MuJoCo warnings and non-finite states as [`SimError`]s.

pub mod compose;
pub mod scene;
pub mod state;
pub mod tactile;
pub mod urdf;

pub use compose::{CameraSpec, SceneSpec};
pub use scene::{Scene, SceneIndex};
pub use state::{Sim, SimError};
pub use tactile::Tactile;
