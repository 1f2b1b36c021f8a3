//! Tactile pads: a 6 × 14 taxel grid per pad, resolved from MuJoCo's contacts on the pad geom.
//!
//! Each pad also carries a MuJoCo `touch` sensor over the same area; the grid's total equals it
//! (tested), and the grid says *where* on the pad the force acts.

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use nalgebra::{Matrix3, Vector3};

use super::scene::SceneIndex;

/// Taxel rows across a pad's width.
pub const ROWS: usize = 6;
/// Taxel columns along a pad's length, from the joint towards the tip.
pub const COLS: usize = 14;
/// Number of pads.
pub const PAD_COUNT: usize = 6;

/// One reading of all pads.
#[derive(Clone, Debug, PartialEq)]
pub struct Tactile {
    /// Pressure per taxel, pascal, `[pad][row][col]`.
    pub pressure: [[[f64; COLS]; ROWS]; PAD_COUNT],
    /// Normal force per pad, newton (sum over its taxels).
    pub pad_force: [f64; PAD_COUNT],
}

impl Tactile {
    /// Total pressure over all pads, pascal (sum of taxel pressures, as the paper's threshold).
    pub fn total_pressure(&self) -> f64 {
        self.pressure.iter().flatten().flatten().sum()
    }

    /// Number of pads with any contact force above `threshold_n` newton.
    pub fn pads_in_contact(&self, threshold_n: f64) -> usize {
        self.pad_force.iter().filter(|&&f| f > threshold_n).count()
    }

    /// Flattened pressures, `[pad][row][col]` row-major.
    pub fn flat(&self) -> Vec<f64> {
        self.pressure.iter().flatten().flatten().copied().collect()
    }
}

/// Reads the taxel grid of every pad from the current contacts.
pub fn read<M: ModelType>(data: &MjData<M>, model: &MjModel, index: &SceneIndex) -> Tactile {
    let mut t = Tactile { pressure: [[[0.0; COLS]; ROWS]; PAD_COUNT], pad_force: [0.0; PAD_COUNT] };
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
        let half = sizes[g];
        // Pad boxes: x is the thickness, y the width (rows), z the length (columns).
        let row =
            (((local.y + half[1]) / (2.0 * half[1])) * ROWS as f64).floor().clamp(0.0, ROWS as f64 - 1.0) as usize;
        let col =
            (((local.z + half[2]) / (2.0 * half[2])) * COLS as f64).floor().clamp(0.0, COLS as f64 - 1.0) as usize;
        let cell_area = (2.0 * half[1] / ROWS as f64) * (2.0 * half[2] / COLS as f64);
        t.pressure[pad][row][col] += normal_force / cell_area;
        t.pad_force[pad] += normal_force;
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
