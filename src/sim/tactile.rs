//! Tactile pads: a 6 × 14 taxel grid per pad, filled from the engine's contacts on the pad.
//!
//! Each pad also carries a `touch` sensor over the same area; the grid's total equals it
//! (tested), and the grid says *where* on the pad the force acts.

use nalgebra::Vector3;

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

impl Default for Tactile {
    fn default() -> Self {
        Tactile { pressure: [[[0.0; COLS]; ROWS]; PAD_COUNT], pad_force: [0.0; PAD_COUNT] }
    }
}

/// Adds a contact of `normal_force` newton at `local` (the pad box's frame: x thickness, y
/// width across the rows, z length along the columns) to pad `pad` of half sizes `half`.
pub fn add_contact(t: &mut Tactile, pad: usize, local: &Vector3<f64>, half: &[f64; 3], normal_force: f64) {
    let row = (((local.y + half[1]) / (2.0 * half[1])) * ROWS as f64).floor().clamp(0.0, ROWS as f64 - 1.0) as usize;
    let col = (((local.z + half[2]) / (2.0 * half[2])) * COLS as f64).floor().clamp(0.0, COLS as f64 - 1.0) as usize;
    let cell_area = (2.0 * half[1] / ROWS as f64) * (2.0 * half[2] / COLS as f64);
    t.pressure[pad][row][col] += normal_force / cell_area;
    t.pad_force[pad] += normal_force;
}
