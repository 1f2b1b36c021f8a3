//! From a network's per-class probability maps to full-resolution masks: the largest
//! component per class, its boundary refined at full resolution, holes filled.
//!
//! A segmentation network sees a downsampled frame and answers on a coarse grid. The
//! silhouette method needs boundaries to about a pixel, so the coarse probability of the
//! chosen component is upsampled inside a crop around it and refined with a colour guided
//! filter (He, Sun and Tang, "Guided Image Filtering", TPAMI 2013, algorithm 2 with a colour
//! guide), which moves the 0.5 level onto the image's own edges.

use super::components::{label_components, largest_component};
use super::mask::Mask;

/// Per-class probabilities on a coarse grid, as a segmentation network gives them.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassMaps {
    /// Grid width, cells.
    pub width: usize,
    /// Grid height, cells.
    pub height: usize,
    /// Classes, background (0) included.
    pub classes: usize,
    /// Probabilities, class-major: class `c`, cell (x, y) at `c * width * height + y * width + x`.
    pub data: Vec<f32>,
    /// Full-resolution pixels per cell along each axis: cell (i, j) covers pixels
    /// `[i·scale, (i+1)·scale)`.
    pub scale: f64,
}

impl ClassMaps {
    /// The probability of class `class` at cell (x, y).
    pub fn at(&self, class: usize, x: usize, y: usize) -> f32 {
        self.data[class * self.width * self.height + y * self.width + x]
    }

    /// The maps conditioned on the frame showing only the object classes `present` (and
    /// background): every other class's probability is set to zero and each cell
    /// renormalised, p(c | x, c ∈ present). A scenario knows which objects it placed, as
    /// BOP's localisation task tells a method which objects an image shows; without this a
    /// class the scene cannot hold can win a cell. A cell with no mass left is background.
    pub fn given_present(&self, present: &[usize]) -> ClassMaps {
        let n = self.width * self.height;
        let kept = |c: usize| c == 0 || present.contains(&c);
        let mut data = vec![0f32; self.data.len()];
        for i in 0..n {
            let total: f32 = (0..self.classes).filter(|&c| kept(c)).map(|c| self.data[c * n + i]).sum();
            if total <= 0.0 {
                data[i] = 1.0;
                continue;
            }
            for c in (0..self.classes).filter(|&c| kept(c)) {
                data[c * n + i] = self.data[c * n + i] / total;
            }
        }
        ClassMaps { data, ..*self }
    }

    /// The most probable class of each cell, row-major.
    pub fn argmax(&self) -> Vec<usize> {
        let n = self.width * self.height;
        (0..n)
            .map(|i| {
                (0..self.classes).max_by(|&a, &b| self.data[a * n + i].total_cmp(&self.data[b * n + i])).unwrap_or(0)
            })
            .collect()
    }
}

/// Settings of the boundary refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineParams {
    /// Guided-filter window radius, in full-resolution pixels per grid cell (the window must
    /// span the coarse boundary's blur).
    pub radius_per_cell: f64,
    /// Guided-filter regulariser ε on intensities in 0–1: edges with a colour variance below
    /// it are smoothed over.
    pub epsilon: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        // A window of four cells either side: a coarse edge is often a cell or two off the
        // image's edge, and inside a window that sees only the spill, where the probability
        // is flat, the filter cannot move it (one cell either side gave box IoU 0.68 in
        // trials, four 0.98; README). ε = 1e-3 keeps contrasts of about 3 % of full scale (He
        // et al. use 1e-2 to 1e-6).
        RefineParams { radius_per_cell: 4.0, epsilon: 1e-3 }
    }
}

/// What post-processing found of one class.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassMask {
    /// The refined full-resolution mask.
    pub mask: Mask,
    /// Mean probability of the class over its coarse component: the segmenter's confidence.
    pub score: f64,
}

/// The mask of class `class` in a `width`×`height` frame with RGB8 `rgb`: the largest coarse
/// component where the class wins, refined at full resolution, holes filled. `None` when the
/// class wins nowhere.
pub fn class_mask(
    maps: &ClassMaps,
    class: usize,
    rgb: &[u8],
    width: usize,
    height: usize,
    params: &RefineParams,
) -> Option<ClassMask> {
    let winners = maps.argmax();
    let coarse = Mask::from_fn(maps.width, maps.height, |x, y| winners[y * maps.width + x] == class);
    let component = largest_component(&coarse)?;
    let (n, sum) = component
        .data
        .iter()
        .enumerate()
        .filter(|(_, on)| **on)
        .fold((0usize, 0f64), |(n, s), (i, _)| (n + 1, s + maps.at(class, i % maps.width, i / maps.width) as f64));
    let score = sum / n.max(1) as f64;
    // Cells next to the component may hold its soft edge; farther cells belong to others.
    let gate = component.dilate(1);
    let (cx0, cy0, cx1, cy1) = gate.bbox()?;
    let s = maps.scale;
    let margin = s.ceil() as usize;
    let x0 = ((cx0 as f64 * s) as usize).saturating_sub(margin);
    let y0 = ((cy0 as f64 * s) as usize).saturating_sub(margin);
    let x1 = ((((cx1 + 1) as f64) * s).ceil() as usize + margin).min(width);
    let y1 = ((((cy1 + 1) as f64) * s).ceil() as usize + margin).min(height);
    if x1 <= x0 || y1 <= y0 {
        return None;
    }
    let (cw, ch) = (x1 - x0, y1 - y0);
    let gated = |gx: isize, gy: isize| -> f64 {
        let gx = gx.clamp(0, maps.width as isize - 1) as usize;
        let gy = gy.clamp(0, maps.height as isize - 1) as usize;
        if gate.get(gx, gy) { maps.at(class, gx, gy) as f64 } else { 0.0 }
    };
    let mut p = vec![0f64; cw * ch];
    for y in 0..ch {
        // The cell-centre coordinate of this pixel centre.
        let gy = ((y0 + y) as f64 + 0.5) / s - 0.5;
        let (gy0, ty) = (gy.floor() as isize, gy - gy.floor());
        for x in 0..cw {
            let gx = ((x0 + x) as f64 + 0.5) / s - 0.5;
            let (gx0, tx) = (gx.floor() as isize, gx - gx.floor());
            let top = gated(gx0, gy0) * (1.0 - tx) + gated(gx0 + 1, gy0) * tx;
            let bottom = gated(gx0, gy0 + 1) * (1.0 - tx) + gated(gx0 + 1, gy0 + 1) * tx;
            p[y * cw + x] = top * (1.0 - ty) + bottom * ty;
        }
    }
    let guide: Vec<[f64; 3]> = (0..cw * ch)
        .map(|i| {
            let (x, y) = (x0 + i % cw, y0 + i / cw);
            let px = &rgb[3 * (y * width + x)..3 * (y * width + x) + 3];
            [px[0] as f64 / 255.0, px[1] as f64 / 255.0, px[2] as f64 / 255.0]
        })
        .collect();
    let radius = (params.radius_per_cell * s).round().max(1.0) as usize;
    let q = guided_filter(&guide, &p, cw, ch, radius, params.epsilon);
    // Components and holes are found in the crop: outside it the mask is empty, so a crop
    // pixel's background reaches the frame's border exactly when it reaches the crop's.
    let crop = Mask::from_fn(cw, ch, |x, y| q[y * cw + x] > 0.5);
    let crop = fill_holes(&largest_component(&crop)?);
    let mask =
        Mask::from_fn(width, height, |x, y| (x0..x1).contains(&x) && (y0..y1).contains(&y) && crop.get(x - x0, y - y0));
    Some(ClassMask { mask, score })
}

/// The mean symmetric distance between the boundaries of two masks, pixels: each boundary
/// pixel's distance to the nearest boundary pixel of the other mask, averaged over both.
/// `None` when either mask is empty.
pub fn boundary_error_px(a: &Mask, b: &Mask) -> Option<f64> {
    let boundary = |m: &Mask| -> Vec<(i64, i64)> {
        let mut out = Vec::new();
        for y in 0..m.height {
            for x in 0..m.width {
                let edge = m.get(x, y)
                    && (x == 0
                        || y == 0
                        || !m.get(x - 1, y)
                        || !m.get(x + 1, y)
                        || !m.get(x, y - 1)
                        || !m.get(x, y + 1));
                if edge {
                    out.push((x as i64, y as i64));
                }
            }
        }
        out
    };
    let (ba, bb) = (boundary(a), boundary(b));
    if ba.is_empty() || bb.is_empty() {
        return None;
    }
    let index = |pts: &[(i64, i64)]| {
        kiddo::ImmutableKdTree::<f64, 2>::new_from_slice(
            &pts.iter().map(|&(x, y)| [x as f64, y as f64]).collect::<Vec<_>>(),
        )
    };
    let (ta, tb) = (index(&ba), index(&bb));
    let mean_to = |pts: &[(i64, i64)], tree: &kiddo::ImmutableKdTree<f64, 2>| -> f64 {
        pts.iter()
            .map(|&(x, y)| tree.nearest_one::<kiddo::SquaredEuclidean>(&[x as f64, y as f64]).distance.sqrt())
            .sum::<f64>()
    };
    Some((mean_to(&ba, &tb) + mean_to(&bb, &ta)) / (ba.len() + bb.len()) as f64)
}

/// The mask with every background region that does not reach the image border set.
pub fn fill_holes(mask: &Mask) -> Mask {
    let background = Mask { width: mask.width, height: mask.height, data: mask.data.iter().map(|b| !b).collect() };
    let labels = label_components(&background);
    let (w, h) = (mask.width, mask.height);
    let mut outside = vec![false; labels.labels.iter().copied().max().unwrap_or(0) as usize + 1];
    for x in 0..w {
        outside[labels.labels[x] as usize] = true;
        outside[labels.labels[(h - 1) * w + x] as usize] = true;
    }
    for y in 0..h {
        outside[labels.labels[y * w] as usize] = true;
        outside[labels.labels[y * w + w - 1] as usize] = true;
    }
    let data = mask.data.iter().zip(&labels.labels).map(|(&on, &l)| on || (l != 0 && !outside[l as usize])).collect();
    Mask { width: w, height: h, data }
}

/// He et al.'s guided filter of `p` with the colour guide `guide` (both `width`×`height`,
/// row-major), window radius `radius`, regulariser `epsilon`.
pub fn guided_filter(
    guide: &[[f64; 3]],
    p: &[f64],
    width: usize,
    height: usize,
    radius: usize,
    epsilon: f64,
) -> Vec<f64> {
    let n = width * height;
    let channel = |k: usize| -> Vec<f64> { guide.iter().map(|g| g[k]).collect() };
    let (r, g, b) = (channel(0), channel(1), channel(2));
    let product = |a: &[f64], c: &[f64]| -> Vec<f64> { a.iter().zip(c).map(|(x, y)| x * y).collect() };
    let mean = |v: &[f64]| box_mean(v, width, height, radius);
    let (mr, mg, mb, mp) = (mean(&r), mean(&g), mean(&b), mean(p));
    let (rp, gp, bp) = (mean(&product(&r, p)), mean(&product(&g, p)), mean(&product(&b, p)));
    let (rr, rg, rb) = (mean(&product(&r, &r)), mean(&product(&r, &g)), mean(&product(&r, &b)));
    let (gg, gb, bb) = (mean(&product(&g, &g)), mean(&product(&g, &b)), mean(&product(&b, &b)));
    let mut a = vec![[0f64; 3]; n];
    let mut bias = vec![0f64; n];
    for i in 0..n {
        let cov = [rp[i] - mr[i] * mp[i], gp[i] - mg[i] * mp[i], bp[i] - mb[i] * mp[i]];
        let s = nalgebra::Matrix3::new(
            rr[i] - mr[i] * mr[i] + epsilon,
            rg[i] - mr[i] * mg[i],
            rb[i] - mr[i] * mb[i],
            rg[i] - mr[i] * mg[i],
            gg[i] - mg[i] * mg[i] + epsilon,
            gb[i] - mg[i] * mb[i],
            rb[i] - mr[i] * mb[i],
            gb[i] - mg[i] * mb[i],
            bb[i] - mb[i] * mb[i] + epsilon,
        );
        // ε on the diagonal keeps Σ positive definite.
        let ai = s.cholesky().map(|c| c.solve(&nalgebra::Vector3::from(cov))).unwrap_or_else(nalgebra::Vector3::zeros);
        a[i] = [ai.x, ai.y, ai.z];
        bias[i] = mp[i] - ai.x * mr[i] - ai.y * mg[i] - ai.z * mb[i];
    }
    let ma: Vec<Vec<f64>> = (0..3).map(|k| mean(&a.iter().map(|v| v[k]).collect::<Vec<_>>())).collect();
    let mbias = mean(&bias);
    (0..n).map(|i| ma[0][i] * r[i] + ma[1][i] * g[i] + ma[2][i] * b[i] + mbias[i]).collect()
}

/// The mean of `v` over the (2·radius+1)² window around each pixel, clipped at the borders
/// (an integral image).
fn box_mean(v: &[f64], width: usize, height: usize, radius: usize) -> Vec<f64> {
    let stride = width + 1;
    let mut sum = vec![0f64; stride * (height + 1)];
    for y in 0..height {
        let mut row = 0.0;
        for x in 0..width {
            row += v[y * width + x];
            sum[(y + 1) * stride + x + 1] = sum[y * stride + x + 1] + row;
        }
    }
    let mut out = vec![0f64; width * height];
    for y in 0..height {
        let (ya, yb) = (y.saturating_sub(radius), (y + radius + 1).min(height));
        for x in 0..width {
            let (xa, xb) = (x.saturating_sub(radius), (x + radius + 1).min(width));
            let total = sum[yb * stride + xb] - sum[ya * stride + xb] - sum[yb * stride + xa] + sum[ya * stride + xa];
            out[y * width + x] = total / ((yb - ya) * (xb - xa)) as f64;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w`×`h` image of a disc of colour `fg` on `bg`, and its mask.
    fn disc(w: usize, h: usize, c: (f64, f64), r: f64, fg: [u8; 3], bg: [u8; 3]) -> (Vec<u8>, Mask) {
        let mask = Mask::from_fn(w, h, |x, y| (x as f64 - c.0).hypot(y as f64 - c.1) <= r);
        let rgb = mask.data.iter().flat_map(|&on| if on { fg } else { bg }).collect();
        (rgb, mask)
    }

    /// Coarse maps of `classes` classes from per-class masks, as coverage fractions per cell.
    fn coarse(masks: &[(usize, &Mask)], classes: usize, scale: usize) -> ClassMaps {
        let (w, h) = (masks[0].1.width / scale, masks[0].1.height / scale);
        let mut data = vec![0f32; classes * w * h];
        for y in 0..h {
            for x in 0..w {
                let mut taken = 0.0;
                for &(c, m) in masks {
                    let mut on = 0;
                    for dy in 0..scale {
                        for dx in 0..scale {
                            on += m.get(x * scale + dx, y * scale + dy) as usize;
                        }
                    }
                    let f = on as f32 / (scale * scale) as f32;
                    data[c * w * h + y * w + x] = f;
                    taken += f;
                }
                data[y * w + x] = 1.0 - taken;
            }
        }
        ClassMaps { width: w, height: h, classes, data, scale: scale as f64 }
    }

    #[test]
    fn the_refined_boundary_follows_the_image_edge_to_a_pixel() {
        let (rgb, truth) = disc(160, 120, (70.3, 55.7), 31.2, [200, 60, 40], [90, 95, 100]);
        let maps = coarse(&[(1, &truth)], 2, 8);
        let found = class_mask(&maps, 1, &rgb, 160, 120, &RefineParams::default()).expect("the disc is found");
        let iou = found.mask.iou(&truth).unwrap();
        let wrong = found.mask.data.iter().zip(&truth.data).filter(|(a, b)| a != b).count();
        // The disc's perimeter is about 196 px; a boundary within a pixel gets fewer wrong ones.
        assert!(iou > 0.98 && wrong < 100, "IoU {iou}, {wrong} wrong pixels");
        // Upsampling alone, without the guide, is visibly worse.
        let blurred_guide = vec![128u8; rgb.len()];
        let plain = class_mask(&maps, 1, &blurred_guide, 160, 120, &RefineParams::default()).unwrap();
        let plain_wrong = plain.mask.data.iter().zip(&truth.data).filter(|(a, b)| a != b).count();
        assert!(wrong < plain_wrong, "guided {wrong} against unguided {plain_wrong} wrong pixels");
    }

    #[test]
    fn a_coarse_mask_that_spills_past_the_edge_is_pulled_back_onto_it() {
        let (rgb, truth) = disc(240, 200, (118.4, 97.1), 40.0, [200, 120, 40], [150, 110, 80]);
        // The network's disc a cell and a half too wide all round, as its coarse edges often are.
        let (_, spilled) = disc(240, 200, (118.4, 97.1), 52.0, [0; 3], [0; 3]);
        let maps = coarse(&[(1, &spilled)], 2, 8);
        let iou =
            |params: &RefineParams| class_mask(&maps, 1, &rgb, 240, 200, params).unwrap().mask.iou(&truth).unwrap();
        let default = iou(&RefineParams::default());
        let one_cell = iou(&RefineParams { radius_per_cell: 1.0, ..RefineParams::default() });
        assert!(default > 0.97, "IoU {default}");
        assert!(one_cell < 0.8, "a window of one cell either side sees only the spill: IoU {one_cell}");
    }

    #[test]
    fn the_largest_component_of_the_asked_class_is_kept() {
        let (_, big) = disc(160, 120, (50.0, 60.0), 25.0, [0; 3], [0; 3]);
        let (_, small) = disc(160, 120, (130.0, 30.0), 10.0, [0; 3], [0; 3]);
        let (_, other) = disc(160, 120, (120.0, 95.0), 18.0, [0; 3], [0; 3]);
        let both =
            Mask { width: 160, height: 120, data: big.data.iter().zip(&small.data).map(|(a, b)| *a || *b).collect() };
        let rgb: Vec<u8> = (0..160 * 120)
            .flat_map(|i| {
                if both.data[i] {
                    [220, 30, 30]
                } else if other.data[i] {
                    [30, 30, 220]
                } else {
                    [100; 3]
                }
            })
            .collect();
        let maps = coarse(&[(1, &both), (2, &other)], 3, 8);
        let one = class_mask(&maps, 1, &rgb, 160, 120, &RefineParams::default()).unwrap();
        assert!(one.mask.iou(&big).unwrap() > 0.95, "the big disc, not both");
        assert!(one.mask.get(50, 60) && !one.mask.get(130, 30));
        let two = class_mask(&maps, 2, &rgb, 160, 120, &RefineParams::default()).unwrap();
        assert!(two.mask.iou(&other).unwrap() > 0.95);
        assert!(one.score > 0.5 && one.score <= 1.0);
        let none = ClassMaps {
            data: maps.data.iter().enumerate().map(|(i, &v)| if i < 300 { 1.0 } else { v * 0.0 }).collect(),
            ..maps
        };
        assert!(class_mask(&none, 2, &rgb, 160, 120, &RefineParams::default()).is_none());
    }

    #[test]
    fn a_class_the_frame_cannot_hold_gives_its_cells_to_the_others() {
        // Three cells, classes background, 1 and 2; class 2 is not in the frame.
        let maps = ClassMaps {
            width: 3,
            height: 1,
            classes: 3,
            data: vec![0.1, 0.5, 0.0, 0.3, 0.4, 0.0, 0.6, 0.1, 1.0],
            scale: 8.0,
        };
        let given = maps.given_present(&[1]);
        assert_eq!(maps.argmax(), vec![2, 0, 2]);
        assert_eq!(given.argmax(), vec![1, 0, 0], "the first cell goes to class 1, which beats background there");
        for i in 0..3 {
            let sum: f32 = (0..3).map(|c| given.data[c * 3 + i]).sum();
            assert!((sum - 1.0).abs() < 1e-6 || i == 2);
            assert_eq!(given.at(2, i, 0), 0.0);
        }
        assert!((given.at(1, 0, 0) - 0.75).abs() < 1e-6);
        assert_eq!((given.at(0, 2, 0), given.at(1, 2, 0)), (1.0, 0.0), "a cell with no mass left is background");
        let all = maps.given_present(&[1, 2]);
        assert!(
            all.data.iter().zip(&maps.data).all(|(a, b)| (a - b).abs() < 1e-6),
            "with every class present nothing changes"
        );
    }

    #[test]
    fn holes_are_filled_but_bays_are_not() {
        let ring = Mask::from_fn(40, 40, |x, y| {
            let d = (x as f64 - 20.0).hypot(y as f64 - 20.0);
            (5.0..=12.0).contains(&d) && !(x > 30 && (18..=22).contains(&y) && d > 8.0)
        });
        let filled = fill_holes(&ring);
        assert!(filled.get(20, 20), "the ring's hole is filled");
        assert!(!filled.get(0, 0) && !filled.get(39, 20));
        let cup = Mask::from_fn(40, 40, |x, y| {
            (5..35).contains(&x) && (5..35).contains(&y) && !((15..25).contains(&x) && y < 25)
        });
        assert_eq!(fill_holes(&cup), cup, "an open bay reaches the border and stays");
    }
}
