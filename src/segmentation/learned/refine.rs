//! The crop refiner: a second, class-agnostic network that sees one object's crop at up to
//! full resolution with the coarse network's probability for it, and answers where the object
//! is on a grid of a pixel or a few. The coarse network sees the frame at a quarter of its
//! side and answers on 8-pixel cells, too coarse for a spoon's handle or a boundary to a pixel.
//!
//! Beside the colour it sees two hints from the coarse maps: the class's probability, and the
//! probability of some object of any class, as the network said it before the maps were
//! conditioned on the scene's objects ([`ClassMaps::objectness`]): a spoon's bowl that the
//! network took for a small plate is still an object beside the spoon's handle.
//!
//! It is trained on crops of the same frames, with the coarse maps simulated from the true
//! masks and corrupted as a coarse network errs: parts missed or taken for another object,
//! edges spilled or blurred, the whole shifted by a cell ([`refiner_samples`]). So it learns to complete
//! and correct a coarse mask of any network, not only of the one it was trained beside.

use candle_core::{Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::net::{self, OUTPUT_STRIDE};
use super::train::TrainSample;
use super::{LearnedModel, ModelError};
use crate::segmentation::mask::Mask;
use crate::segmentation::postprocess::{
    ClassMaps, CropRefiner, CropWindow, REFINER_HINTS, coarse_component, refiner_input,
};

/// The refiner's folder inside a model folder.
pub const REFINER_DIR: &str = "refiner";
/// The refiner's one class.
pub const REFINER_CLASS: &str = "object";
/// Input planes: colour and the hints.
pub const REFINER_INPUTS: usize = 3 + REFINER_HINTS;

impl LearnedModel {
    /// Checks that this model is a crop refiner ([`REFINER_INPUTS`] input planes, one class, a
    /// square input).
    pub fn check_refiner(&self) -> Result<(), ModelError> {
        let c = &self.card;
        let [w, h] = c.frame_size;
        if c.input_channels != REFINER_INPUTS || c.classes != [REFINER_CLASS] || w != h || w % net::INPUT_MULTIPLE != 0
        {
            return Err(ModelError::Corrupt {
                path: self.folder.join(super::CARD_FILE),
                detail: format!(
                    "not a crop refiner: one class '{REFINER_CLASS}', {REFINER_INPUTS} input channels and a square frame_size of a multiple of {} expected, found classes {:?}, {} input channels, frame_size {:?}",
                    net::INPUT_MULTIPLE,
                    c.classes,
                    c.input_channels,
                    c.frame_size
                ),
            });
        }
        Ok(())
    }
}

impl CropRefiner for LearnedModel {
    fn input_side(&self) -> usize {
        self.card.frame_size[0]
    }

    fn refine(&self, rgb: &[u8], hints: &[u8]) -> Result<Vec<f32>, String> {
        let side = self.input_side();
        if rgb.len() != 3 * side * side || hints.len() != REFINER_HINTS * side * side {
            return Err(format!("the refiner takes {side}×{side} crops with {REFINER_HINTS} hint planes"));
        }
        let (mut x, _, _) = net::normalise(rgb, side, side);
        for plane in hints.chunks_exact(side * side) {
            x.extend(net::normalise_plane(plane, side, side));
        }
        let run = || -> candle_core::Result<Vec<f32>> {
            let x = Tensor::from_vec(x, (1, REFINER_INPUTS, side, side), &Device::Cpu)?;
            let p = candle_nn::ops::softmax(&self.net().forward(&x)?, 1)?;
            p.narrow(1, 1, 1)?.flatten_all()?.to_vec1::<f32>()
        };
        run().map_err(|e| format!("{}: {e}", self.folder.display()))
    }
}

/// Frame pixels an object needs to give the refiner training crops.
const MIN_OBJECT_PX: usize = 40;

/// Training crops of a `width`×`height` frame (RGB8 `rgb`, class per pixel `labels`): for each
/// label in `objects` visible in the frame, `per_object` crops with a simulated coarse
/// probability on cells of `cell` pixels ([`corrupted_coarse`]), each through the same window
/// and hint as inference ([`refiner_input`]), the window's size and place jittered. The target
/// is the object's share of each output cell. One difference: where only the
/// [`CoarseRule::Unnamed`](crate::segmentation::postprocess::CoarseRule::Unnamed) rule finds
/// the object, inference raises its class hint
/// ([`named_in`](crate::segmentation::postprocess::named_in)) and these crops keep the
/// simulated one. The shipped refiner was trained so; raising it here too would change what
/// the defaults train.
#[allow(clippy::too_many_arguments)]
pub fn refiner_samples(
    rgb: &[u8],
    labels: &[u8],
    width: usize,
    height: usize,
    objects: &[u8],
    cell: usize,
    side: usize,
    per_object: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<TrainSample> {
    let mut out = Vec::new();
    let any_object = Mask::from_fn(width, height, |x, y| objects.contains(&labels[y * width + x]));
    for &label in objects {
        let truth = Mask::from_fn(width, height, |x, y| labels[y * width + x] == label);
        if truth.area() < MIN_OBJECT_PX {
            continue;
        }
        for _ in 0..per_object {
            let maps = corrupted_coarse(&truth, &any_object, cell, rng);
            let Some(gate) = coarse_component(&maps, 1).map(|c| c.cells) else { continue };
            let Some(window) = CropWindow::around_cells(&gate, maps.scale) else { continue };
            // A later pass's window is around what the last one found: here the object's own box.
            let window = match (rng.random_bool(0.3), truth.bbox()) {
                (true, Some((x0, y0, x1, y1))) => {
                    CropWindow::around(x0 as f64, y0 as f64, (x1 + 1) as f64, (y1 + 1) as f64)
                }
                _ => window,
            };
            let grow = rng.random_range(0.85..1.2);
            let side_px = window.side * grow;
            let shift = 0.1 * side_px;
            let window = CropWindow {
                x0: window.x0 - (side_px - window.side) / 2.0 + rng.random_range(-shift..shift),
                y0: window.y0 - (side_px - window.side) / 2.0 + rng.random_range(-shift..shift),
                side: side_px,
            };
            let (small, hints) = refiner_input(&maps, 1, rgb, width, height, side, window);
            let share = window.resample(width, height, side, [0.0], |x, y| [truth.get(x, y) as u8 as f32]);
            let cells = side / OUTPUT_STRIDE;
            let mut target = vec![0u8; 2 * cells * cells];
            for gy in 0..cells {
                for gx in 0..cells {
                    let mut f = 0.0;
                    for dy in 0..OUTPUT_STRIDE {
                        for dx in 0..OUTPUT_STRIDE {
                            f += share[(gy * OUTPUT_STRIDE + dy) * side + gx * OUTPUT_STRIDE + dx][0];
                        }
                    }
                    let object = (255.0 * f / (OUTPUT_STRIDE * OUTPUT_STRIDE) as f32).round() as u8;
                    target[gy * cells + gx] = 255 - object;
                    target[cells * cells + gy * cells + gx] = object;
                }
            }
            out.push(TrainSample { small, width: side, height: side, target, extra: hints });
        }
    }
    out
}

/// A coarse network's maps for one object, simulated from its true mask `truth` and the mask
/// of every object in the frame `objects`: per `cell`-pixel cell, the object's share and the
/// share of any object, scaled and noised; in some draws a part of the object cut away beyond
/// a line across it (in half of those still an object, as when it is taken for another class;
/// a spoon's bowl for a plate), its edge spilled by a cell, the whole shifted by a cell, or
/// its edges softened over the neighbouring cells. Two
/// classes, background and the object, conditioned: the shares of any object are the
/// [`ClassMaps::unconditioned_background`]'s complement.
pub fn corrupted_coarse(truth: &Mask, objects: &Mask, cell: usize, rng: &mut ChaCha8Rng) -> ClassMaps {
    let (gw, gh) = (truth.width.div_ceil(cell), truth.height.div_ceil(cell));
    let shares = |m: &Mask| -> Vec<f32> {
        let mut q = vec![0f32; gw * gh];
        for y in 0..m.height {
            for x in 0..m.width {
                if m.get(x, y) {
                    q[(y / cell) * gw + x / cell] += 1.0;
                }
            }
        }
        q.iter().map(|v| v / (cell * cell) as f32).collect()
    };
    let (mut q, mut o) = (shares(truth), shares(objects));
    let clean = rng.random_bool(0.2);
    let normal = rand_distr::Normal::new(0.0f32, 0.08).expect("a positive deviation");
    for plane in [&mut q, &mut o] {
        let gain: f32 = rng.random_range(0.6..1.0);
        for v in plane.iter_mut() {
            let noise = if clean || *v == 0.0 { 0.0 } else { rand_distr::Distribution::sample(&normal, rng) };
            *v = (*v * gain + noise).clamp(0.0, 1.0);
        }
    }
    if !clean && rng.random_bool(0.5) {
        let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let (dx, dy) = (angle.cos(), angle.sin());
        let along = |i: usize| (i % gw) as f64 * dx + (i / gw) as f64 * dy;
        let on: Vec<f64> = (0..q.len()).filter(|&i| q[i] > 0.25).map(along).collect();
        if let (Some(lo), Some(hi)) = (on.iter().copied().reduce(f64::min), on.iter().copied().reduce(f64::max)) {
            let cut = lo + rng.random_range(0.3..1.0) * (hi - lo);
            let kept: f32 = rng.random_range(0.0..0.4);
            let other_class = rng.random_bool(0.5);
            for i in 0..q.len() {
                if along(i) > cut && q[i] > 0.0 {
                    if !other_class {
                        o[i] = (o[i] - q[i] * (1.0 - kept)).max(0.0);
                    }
                    q[i] *= kept;
                }
            }
        }
    }
    if !clean && rng.random_bool(0.4) {
        // Spill: cells beside the object taken for it.
        let on: Vec<bool> = q.iter().map(|&v| v > 0.5).collect();
        for y in 0..gh {
            for x in 0..gw {
                let near = (y.saturating_sub(1)..(y + 2).min(gh))
                    .any(|ny| (x.saturating_sub(1)..(x + 2).min(gw)).any(|nx| on[ny * gw + nx]));
                let i = y * gw + x;
                if near && !on[i] && rng.random_bool(0.5) {
                    q[i] = q[i].max(rng.random_range(0.3..0.7));
                    o[i] = o[i].max(q[i]);
                }
            }
        }
    }
    if !clean && rng.random_bool(0.3) {
        let (sx, sy) = (rng.random_range(-1i64..=1) as isize, rng.random_range(-1i64..=1) as isize);
        let shift = |plane: &[f32]| -> Vec<f32> {
            let mut shifted = vec![0f32; plane.len()];
            for y in 0..gh as isize {
                for x in 0..gw as isize {
                    let (fx, fy) = (x - sx, y - sy);
                    if (0..gw as isize).contains(&fx) && (0..gh as isize).contains(&fy) {
                        shifted[(y * gw as isize + x) as usize] = plane[(fy * gw as isize + fx) as usize];
                    }
                }
            }
            shifted
        };
        (q, o) = (shift(&q), shift(&o));
    }
    if !clean && rng.random_bool(0.6) {
        // A coarse network's edges are soft over a cell or so, not the true shares' steps.
        let centre: f32 = rng.random_range(0.3..1.0);
        let blur = |plane: &[f32]| -> Vec<f32> {
            let mut out = vec![0f32; plane.len()];
            for y in 0..gh {
                for x in 0..gw {
                    let (mut sum, mut weight) = (0.0, 0.0);
                    for ny in y.saturating_sub(1)..(y + 2).min(gh) {
                        for nx in x.saturating_sub(1)..(x + 2).min(gw) {
                            let w = if (nx, ny) == (x, y) { centre } else { (1.0 - centre) / 8.0 };
                            sum += w * plane[ny * gw + nx];
                            weight += w;
                        }
                    }
                    out[y * gw + x] = sum / weight;
                }
            }
            out
        };
        (q, o) = (blur(&q), blur(&o));
    }
    // The object's share is part of the shares of any object.
    let o: Vec<f32> = o.iter().zip(&q).map(|(o, q)| o.max(*q)).collect();
    let mut data: Vec<f32> = q.iter().map(|v| 1.0 - v).collect();
    data.extend(&q);
    ClassMaps {
        width: gw,
        height: gh,
        classes: 2,
        data,
        scale: cell as f64,
        unconditioned_background: Some(o.iter().map(|v| 1.0 - v).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn training_crops_hold_the_objects_share_and_hints_that_keep_to_the_maps_rules() {
        // A 96×64 frame: object 1 a bar, object 2 a square beside it.
        let (w, h) = (96, 64);
        let labels: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (10..60).contains(&x) && (24..40).contains(&y) {
                    1
                } else if (66..86).contains(&x) && (20..40).contains(&y) {
                    2
                } else {
                    0
                }
            })
            .collect();
        let rgb: Vec<u8> = labels.iter().flat_map(|&l| [40 + 80 * l, 90, 100]).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let side = 32;
        let samples = refiner_samples(&rgb, &labels, w, h, &[1, 2], 8, side, 20, &mut rng);
        assert!(samples.len() >= 36, "{} crops of 40", samples.len());
        let cells = (side / 2) * (side / 2);
        let mut some_object = 0;
        for s in &samples {
            assert_eq!((s.small.len(), s.extra.len(), s.target.len()), (3 * side * side, 2 * side * side, 2 * cells));
            for i in 0..cells {
                assert_eq!(s.target[i] as u32 + s.target[cells + i] as u32, 255, "background and object shares");
            }
            some_object += s.target[cells..].iter().any(|&v| v > 128) as usize;
        }
        assert!(some_object * 10 >= samples.len() * 9, "the object is in the crop: {some_object} of {}", samples.len());
        // Objectness includes the object: a cell's object probability is never above it.
        let truth = Mask::from_fn(w, h, |x, y| labels[y * w + x] == 1);
        let any = Mask::from_fn(w, h, |x, y| labels[y * w + x] > 0);
        for _ in 0..50 {
            let maps = corrupted_coarse(&truth, &any, 8, &mut rng);
            assert_eq!((maps.width, maps.height, maps.classes), (12, 8, 2));
            for y in 0..maps.height {
                for x in 0..maps.width {
                    let (p, o) = (maps.at(1, x, y), maps.objectness(x, y));
                    assert!((0.0..=1.0).contains(&p) && p <= o + 1e-6 && o <= 1.0, "p {p}, objectness {o}");
                    assert!((maps.at(0, x, y) + p - 1.0).abs() < 1e-6);
                }
            }
        }
        // The second object is an object but not this one.
        let maps = corrupted_coarse(&truth, &any, 8, &mut ChaCha8Rng::seed_from_u64(0));
        assert!(maps.objectness(9, 3) > 0.3 && maps.at(1, 9, 3) < 0.2);
    }
}
