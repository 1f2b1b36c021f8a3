//! The taxel grids and touch sensors read from MuJoCo's contacts and sensor data.

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use nalgebra::{Matrix3, Vector3};

use super::scene::SceneIndex;
use crate::sim::tactile::{PAD_COUNT, Tactile, add_contact};

/// Reads the taxel grid of every pad from the current contacts.
pub fn read<M: ModelType>(data: &MjData<M>, model: &MjModel, index: &SceneIndex) -> Tactile {
    let mut t = Tactile::default();
    let sizes = model.geom_size();
    let xpos = data.geom_xpos();
    let xmat = data.geom_xmat();
    for (k, c) in data.contact().iter().enumerate() {
        let pad = index.pad_geom.iter().position(|&g| g as i32 == c.geom1 || g as i32 == c.geom2);
        let Some(pad) = pad else { continue };
        let normal_force = data.contact_force(k)[0];
        if normal_force <= 0.0 {
            continue;
        }
        let g = index.pad_geom[pad];
        let r = Matrix3::from_row_slice(&xmat[g]);
        let local = r.transpose() * (Vector3::from(c.pos) - Vector3::from(xpos[g]));
        add_contact(&mut t, pad, &local, &sizes[g], normal_force);
    }
    t
}

/// The pads' MuJoCo `touch` sensor readings, newton.
pub fn touch_sensors<M: ModelType>(data: &MjData<M>, index: &SceneIndex) -> [f64; PAD_COUNT] {
    let s = data.sensordata();
    let mut out = [0.0; PAD_COUNT];
    for (o, &adr) in out.iter_mut().zip(&index.pad_sensor) {
        *o = s[adr];
    }
    out
}
