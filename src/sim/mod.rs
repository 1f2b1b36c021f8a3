//! Simulation: what a scene is, the physics seam every trial goes through, and its MuJoCo
//! implementation.
//!
//! - [`spec`]: the scene as plain data ([`SceneSpec`], [`CameraSpec`], joint and pad names).
//! - [`physics`]: the seam — [`Physics`] (one running world) and [`RobotModel`] (the robot's
//!   kinematics and dynamics on scratch state). Grasping, rendering, logging and the trial
//!   runner use only these.
//! - [`tactile`]: the 6 × 14 taxel grid of each pad.
//! - [`render`]: [`SceneRenderer`], the CPU rasterizer over any world's visuals and poses.
//! - [`mujoco`]: the MuJoCo engine — model composition ([`mujoco::compose`]), the compiled
//!   [`Scene`], [`Sim`] (its [`Physics`]), the robot model, contacts, URDF export and, behind
//!   the `mujoco-gl` feature, MuJoCo's own OpenGL renderer. Nothing else in the crate names
//!   mujoco-rs.
//! - [`description`]: a scene as a second engine builds it, read off the MJCF by
//!   [`mujoco::describe`].
//! - [`rapier`]: the rapier engine, [`rapier::RapierWorld`], built from a description. Nothing
//!   else names the rapier crates.

pub mod description;
pub mod mujoco;
pub mod physics;
pub mod rapier;
pub mod render;
pub mod spec;
pub mod tactile;

pub use mujoco::{Scene, SceneIndex, Sim, compose, scene, urdf};
pub use physics::{Physics, RobotModel, SimError, TableTop};
pub use render::{RenderError, SceneRenderer};
pub use spec::{CameraSpec, SceneSpec};
pub use tactile::Tactile;
