//! The rapier engine: the second implementation of the physics seam (issue 17), built from a
//! [`crate::sim::description::SceneDescription`] so it never reads MuJoCo. Only this module
//! names rapier3d.
//!
//! [`world`] is [`RapierWorld`], rapier's [`crate::sim::Physics`]; [`convert`] moves between
//! the testbed's f64 nalgebra types and rapier's f32 glam ones; [`hull`] is the objects'
//! convex parts, with a contact face that spans the whole of a large face.

pub mod convert;
pub mod hull;
pub mod world;

pub use world::{RapierError, RapierWorld, RobotModelFactory};
