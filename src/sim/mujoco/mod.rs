//! The MuJoCo engine: the only module of the crate that uses mujoco-rs.
//!
//! [`compose`] writes the scene's MJCF and attaches the hand with mjSpec; [`scene`] compiles
//! it and resolves indices; [`state`] is [`Sim`], MuJoCo's [`crate::sim::Physics`];
//! [`kinematics`] is [`MujocoRobot`], its [`crate::sim::RobotModel`]; `contacts` classifies
//! contacts; [`tactile`] reads pads; [`visuals`] lists what is drawn; [`urdf`] exports the
//! robot; `gl` (feature `mujoco-gl`) is MuJoCo's own renderer for cross-checks.

pub mod compose;
pub(crate) mod contacts;
pub mod describe;
#[cfg(feature = "mujoco-gl")]
pub mod gl;
pub mod kinematics;
pub mod scene;
pub mod state;
pub mod tactile;
pub mod urdf;
pub mod visuals;

pub use kinematics::MujocoRobot;
pub use scene::{Scene, SceneIndex};
pub use state::Sim;
