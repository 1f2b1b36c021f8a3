//! A segmentation noise model: controlled, reproducible errors applied to a ground-truth mask,
//! so experiments can measure how segmentation quality moves pose accuracy.
//!
//! [`NoiseModel::apply`] runs, in this order:
//! 1. erosion (`erode_dilate_px < 0`) or dilation (`> 0`) by a disk of that radius;
//! 2. boundary jitter: the boundary moves along its normal by a smooth random displacement
//!    field (value noise on a [`JITTER_WAVELENGTH_PX`] grid, uniform in
//!    ±`boundary_jitter_px` at the grid nodes, smoothstep-interpolated between them), so the
//!    object is locally eroded or dilated by up to `boundary_jitter_px`, never salt-and-pepper;
//! 3. `holes` discs of radius `hole_radius_px` cleared, centred on pixels more than
//!    ceil(`hole_radius_px`) + 1 px inside the object and as far from the image edge, so they
//!    leave the outer contour alone (anywhere in the object when it is too thin);
//! 4. `false_blobs` discs of radius `blob_radius_px` set, centred on background pixels more
//!    than ceil(`blob_radius_px`) + 2 px from the object, so each is a separate spurious
//!    component (blobs may overlap one another).
//!
//! A disc of radius r is every pixel within distance r of its centre pixel (at least the centre
//! itself). Negative or non-finite amplitudes and radii count as 0, and they are capped at
//! width + height; hole and blob counts are capped at the number of pixels. All randomness
//! comes from the caller's RNG, in a fixed order, so a seeded RNG gives identical output.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::distance::{FAR, sq_distance_within};
use super::mask::Mask;

/// Grid spacing of the boundary-jitter field: the displacement is correlated over about this
/// many pixels along the boundary.
pub const JITTER_WAVELENGTH_PX: f64 = 16.0;

/// Segmentation errors to apply to a mask; the default is no noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseModel {
    /// Disk erosion (negative) or dilation (positive) radius in px, applied first.
    pub erode_dilate_px: i32,
    /// Largest boundary displacement of the smooth random jitter field, in px.
    pub boundary_jitter_px: f64,
    /// Number of random holes punched inside the object.
    pub holes: usize,
    /// Hole radius in px.
    pub hole_radius_px: f64,
    /// Number of spurious blobs added outside the object.
    pub false_blobs: usize,
    /// Spurious blob radius in px.
    pub blob_radius_px: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        Self::perfect()
    }
}

impl NoiseModel {
    /// Names accepted by [`NoiseModel::from_name`].
    pub const NAMES: [&'static str; 2] = ["perfect", "realistic"];

    /// No noise: `apply` returns the mask unchanged.
    pub fn perfect() -> Self {
        Self {
            erode_dilate_px: 0,
            boundary_jitter_px: 0.0,
            holes: 0,
            hole_radius_px: 0.0,
            false_blobs: 0,
            blob_radius_px: 0.0,
        }
    }

    /// About 2 px of boundary error, as from a good learned segmenter: no systematic
    /// erosion/dilation, boundary jitter of up to 2 px, 2 holes of radius 1.5 px (9 px each)
    /// and 2 spurious blobs of radius 2 px (13 px each).
    pub fn realistic() -> Self {
        Self {
            erode_dilate_px: 0,
            boundary_jitter_px: 2.0,
            holes: 2,
            hole_radius_px: 1.5,
            false_blobs: 2,
            blob_radius_px: 2.0,
        }
    }

    /// The preset called `name` (one of [`NoiseModel::NAMES`]).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "perfect" => Some(Self::perfect()),
            "realistic" => Some(Self::realistic()),
            _ => None,
        }
    }

    /// This model with every displacement and radius multiplied by `k` (counts unchanged):
    /// the scenario's `perception.noise_scale`.
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            erode_dilate_px: (self.erode_dilate_px as f64 * k).round() as i32,
            boundary_jitter_px: self.boundary_jitter_px * k,
            hole_radius_px: self.hole_radius_px * k,
            blob_radius_px: self.blob_radius_px * k,
            ..self.clone()
        }
    }

    /// A degraded copy of `mask` (see the module docs for what is done, in which order).
    pub fn apply(&self, mask: &Mask, rng: &mut impl Rng) -> Mask {
        let mut out = match self.erode_dilate_px {
            k if k < 0 => mask.erode(k.unsigned_abs() as usize),
            k if k > 0 => mask.dilate(k as usize),
            _ => mask.clone(),
        };
        // Nothing moves farther than the image is wide, and the cap keeps the RNG ranges finite.
        let cap = (mask.width + mask.height) as f64;
        let jitter = sanitize(self.boundary_jitter_px).min(cap);
        if jitter > 0.0 {
            out = jitter_boundary(&out, jitter, rng);
        }
        let max_count = mask.data.len();
        if self.holes > 0 {
            let r = sanitize(self.hole_radius_px).min(cap);
            let k = margin(r, 1);
            let candidates = hole_centres(&out, k);
            for _ in 0..self.holes.min(max_count) {
                if candidates.is_empty() {
                    break;
                }
                let c = candidates[rng.random_range(0..candidates.len())];
                paint_disc(&mut out, c, r, false);
            }
        }
        if self.false_blobs > 0 {
            let r = sanitize(self.blob_radius_px).min(cap);
            let k = margin(r, 2);
            let far = far_from(&out, k);
            for _ in 0..self.false_blobs.min(max_count) {
                if far.is_empty() {
                    break;
                }
                let c = far[rng.random_range(0..far.len())];
                paint_disc(&mut out, c, r, true);
            }
        }
        out
    }
}

// Row-major indices of the set pixels more than k px from the background and at least k px from
// the image edge, so holes stay inside and leave the outer contour alone; all set pixels when
// there are none.
fn hole_centres(mask: &Mask, k: usize) -> Vec<usize> {
    let Some(win) = Window::around(mask, k.saturating_add(1)) else {
        return Vec::new();
    };
    let (w, h) = (mask.width, mask.height);
    let interior = win.crop(mask).erode(k);
    let away_from_edge = |i: usize| {
        let (x, y) = (i % w, i / w);
        x >= k && y >= k && x + k < w && y + k < h
    };
    let inside: Vec<usize> = (0..interior.data.len())
        .filter(|&i| interior.data[i])
        .map(|i| win.image_index(i, mask))
        .filter(|&i| away_from_edge(i))
        .collect();
    if inside.is_empty() { (0..mask.data.len()).filter(|&i| mask.data[i]).collect() } else { inside }
}

// Row-major indices of the pixels farther than k px from every set pixel.
fn far_from(mask: &Mask, k: usize) -> Vec<usize> {
    let Some(win) = Window::around(mask, k.saturating_add(1)) else {
        return (0..mask.data.len()).collect();
    };
    let near = win.crop(mask).dilate(k);
    let mut far = Vec::with_capacity(mask.data.len());
    for y in 0..mask.height {
        let row = y * mask.width;
        if !(win.y0..win.y0 + win.height).contains(&y) {
            far.extend(row..row + mask.width);
            continue;
        }
        let near_row = &near.data[(y - win.y0) * win.width..(y - win.y0 + 1) * win.width];
        far.extend(row..row + win.x0);
        far.extend((0..win.width).filter(|&x| !near_row[x]).map(|x| row + win.x0 + x));
        far.extend(row + win.x0 + win.width..row + mask.width);
    }
    far
}

/// The part of an image within `margin` px of a mask's bounding box. Operations reaching less
/// than `margin` px give the same result there as on the whole image, and objects are usually
/// small in the frame.
#[derive(Clone, Copy, Debug)]
struct Window {
    x0: usize,
    y0: usize,
    width: usize,
    height: usize,
}

impl Window {
    fn around(mask: &Mask, margin: usize) -> Option<Self> {
        let (x0, y0, x1, y1) = mask.bbox()?;
        let (x0, y0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
        let x1 = x1.saturating_add(margin).min(mask.width - 1);
        let y1 = y1.saturating_add(margin).min(mask.height - 1);
        Some(Self { x0, y0, width: x1 - x0 + 1, height: y1 - y0 + 1 })
    }

    fn crop(&self, m: &Mask) -> Mask {
        Mask::from_fn(self.width, self.height, |x, y| m.data[(y + self.y0) * m.width + x + self.x0])
    }

    fn paste(&self, src: &Mask, dst: &mut Mask) {
        for y in 0..self.height {
            let at = (y + self.y0) * dst.width + self.x0;
            dst.data[at..at + self.width].copy_from_slice(&src.data[y * self.width..(y + 1) * self.width]);
        }
    }

    // Crop index → image index.
    fn image_index(&self, i: usize, image: &Mask) -> usize {
        (i / self.width + self.y0) * image.width + i % self.width + self.x0
    }
}

fn sanitize(v: f64) -> f64 {
    if v.is_finite() { v.max(0.0) } else { 0.0 }
}

// ceil(r) + extra as a radius in whole pixels (saturating; morphology caps it further).
fn margin(r: f64, extra: usize) -> usize {
    (r.ceil() as usize).saturating_add(extra)
}

fn paint_disc(m: &mut Mask, centre: usize, r: f64, value: bool) {
    let (w, h) = (m.width, m.height);
    let (cx, cy) = (centre % w, centre / w);
    let reach = r.floor() as usize;
    for y in cy.saturating_sub(reach)..=cy.saturating_add(reach).min(h - 1) {
        for x in cx.saturating_sub(reach)..=cx.saturating_add(reach).min(w - 1) {
            let (dx, dy) = (x.abs_diff(cx) as f64, y.abs_diff(cy) as f64);
            if dx * dx + dy * dy <= r * r {
                m.data[y * w + x] = value;
            }
        }
    }
}

/// A smooth random field over the image, |value| ≤ amplitude.
struct ValueNoise {
    nodes_x: usize,
    values: Vec<f64>,
}

impl ValueNoise {
    fn new(width: usize, height: usize, amplitude: f64, rng: &mut impl Rng) -> Self {
        let nodes = |n: usize| (n.saturating_sub(1) as f64 / JITTER_WAVELENGTH_PX).floor() as usize + 2;
        let (nodes_x, nodes_y) = (nodes(width), nodes(height));
        let values = (0..nodes_x * nodes_y).map(|_| rng.random_range(-amplitude..=amplitude)).collect();
        Self { nodes_x, values }
    }

    fn at(&self, x: usize, y: usize) -> f64 {
        let (fx, fy) = (x as f64 / JITTER_WAVELENGTH_PX, y as f64 / JITTER_WAVELENGTH_PX);
        let (ix, iy) = (fx.floor() as usize, fy.floor() as usize);
        // Smoothstep weights: the field and its slope are continuous across grid cells.
        let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
        let (sx, sy) = (smooth(fx - ix as f64), smooth(fy - iy as f64));
        let v = |i: usize, j: usize| self.values[(iy + j) * self.nodes_x + ix + i];
        let top = v(0, 0) + sx * (v(1, 0) - v(0, 0));
        let bottom = v(0, 1) + sx * (v(1, 1) - v(0, 1));
        top + sy * (bottom - top)
    }
}

// Moves the boundary outwards by the field's value (inwards where negative). The boundary lies
// half a pixel beyond the outermost pixel centres, so a pixel at distance d from the other
// side is d - 0.5 from the boundary.
fn jitter_boundary(mask: &Mask, amplitude: f64, rng: &mut impl Rng) -> Mask {
    // The field covers the whole image so the RNG stream does not depend on the object.
    let field = ValueNoise::new(mask.width, mask.height, amplitude, rng);
    let reach = margin(amplitude, 1);
    let Some(win) = Window::around(mask, reach.saturating_add(1)) else {
        return mask.clone();
    };
    let local = win.crop(mask);
    let to_background = sq_distance_within(&local, false, reach);
    let to_object = sq_distance_within(&local, true, reach);
    let mut moved = local.clone();
    for (i, px) in moved.data.iter_mut().enumerate() {
        let d = if local.data[i] { to_background[i] } else { to_object[i] };
        // Farther than the largest displacement: unchanged.
        if d == FAR {
            continue;
        }
        let depth = (d as f64).sqrt() - 0.5;
        let shift = field.at(i % win.width + win.x0, i / win.width + win.y0);
        *px = if local.data[i] { depth + shift > 0.0 } else { shift - depth > 0.0 };
    }
    let mut out = mask.clone();
    win.paste(&moved, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmentation::components::{components, largest_component};
    use crate::segmentation::contour::{outer_contour, polar_signature};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rect_100x60() -> Mask {
        Mask::from_fn(200, 140, |x, y| (50..150).contains(&x) && (40..100).contains(&y))
    }

    fn complement(m: &Mask) -> Mask {
        Mask { data: m.data.iter().map(|b| !b).collect(), ..m.clone() }
    }

    #[test]
    fn perfect_is_identity() {
        let m = rect_100x60();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(NoiseModel::perfect().apply(&m, &mut rng), m);
        assert_eq!(NoiseModel::default(), NoiseModel::perfect());
    }

    #[test]
    fn realistic_keeps_iou_high_but_changes_the_boundary() {
        let m = rect_100x60();
        for seed in 0..10 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let noisy = NoiseModel::realistic().apply(&m, &mut rng);
            let iou = m.iou(&noisy).unwrap();
            assert!(iou > 0.85 && iou < 1.0, "seed {seed}: IoU {iou}");
            // Spurious blobs are separate components; holes are enclosed background.
            assert!(components(&noisy).len() >= 2, "seed {seed}");
            assert!(components(&complement(&noisy)).len() >= 2, "seed {seed}");
            // The object itself stays one piece close to the original.
            let object = largest_component(&noisy).unwrap();
            assert!(m.iou(&object).unwrap() > 0.9, "seed {seed}");
            if seed == 0 {
                println!("realistic noise on a 100x60 rectangle: IoU {iou:.4}, area {} -> {}", m.area(), noisy.area());
            }
        }
    }

    #[test]
    fn same_seed_same_output() {
        let m = rect_100x60();
        let run = |seed| NoiseModel::realistic().apply(&m, &mut ChaCha8Rng::seed_from_u64(seed));
        assert_eq!(run(42), run(42));
        assert_ne!(run(42), run(43));
    }

    #[test]
    fn jitter_is_smooth_along_the_boundary() {
        let disc = Mask::from_fn(160, 160, |x, y| (x as f64 - 80.0).powi(2) + (y as f64 - 80.0).powi(2) <= 50.0 * 50.0);
        let model = NoiseModel { boundary_jitter_px: 3.0, ..NoiseModel::perfect() };
        let noisy = model.apply(&disc, &mut ChaCha8Rng::seed_from_u64(5));
        // No specks, no pinholes: one object, one background.
        assert_eq!(components(&noisy).len(), 1);
        assert_eq!(components(&complement(&noisy)).len(), 1);
        let s = polar_signature(&outer_contour(&noisy).unwrap(), (80.0, 80.0), 360);
        let max_step = (0..360).map(|k| (s[(k + 1) % 360] - s[k]).abs()).fold(0.0, f64::max);
        let max_dev = s.iter().map(|r| (r - 50.0).abs()).fold(0.0, f64::max);
        assert!(max_step < 1.5, "radius jumps by {max_step} px between adjacent degrees");
        assert!(max_dev > 1.0 && max_dev < 3.0 + 1.5, "largest displacement {max_dev} px");
    }

    #[test]
    fn erode_dilate_offset_matches_morphology() {
        let m = rect_100x60();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert_eq!(NoiseModel { erode_dilate_px: -3, ..NoiseModel::perfect() }.apply(&m, &mut rng), m.erode(3));
        assert_eq!(NoiseModel { erode_dilate_px: 2, ..NoiseModel::perfect() }.apply(&m, &mut rng), m.dilate(2));
    }

    #[test]
    fn holes_and_blobs_do_not_touch_the_outer_contour() {
        let m = rect_100x60();
        let model =
            NoiseModel { holes: 5, hole_radius_px: 2.0, false_blobs: 4, blob_radius_px: 3.0, ..NoiseModel::perfect() };
        let noisy = model.apply(&m, &mut ChaCha8Rng::seed_from_u64(9));
        assert_eq!(outer_contour(&noisy), outer_contour(&m));
        assert!(noisy.data.iter().zip(&m.data).any(|(&n, &o)| o && !n), "no hole punched");
        assert!(noisy.data.iter().zip(&m.data).any(|(&n, &o)| !o && n), "no blob added");
    }

    #[test]
    fn bad_parameters_do_not_panic() {
        let m = rect_100x60();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let weird = NoiseModel {
            erode_dilate_px: i32::MIN,
            boundary_jitter_px: f64::NAN,
            holes: 3,
            hole_radius_px: -1.0,
            false_blobs: 2,
            blob_radius_px: f64::INFINITY,
        };
        assert_eq!(weird.apply(&m, &mut rng).area(), 2); // everything eroded; two 1-px blobs
        let empty = Mask::empty(0, 0);
        assert_eq!(NoiseModel::realistic().apply(&empty, &mut rng), empty);
        let huge = NoiseModel { boundary_jitter_px: 1e9, hole_radius_px: 1e9, ..NoiseModel::realistic() };
        let _ = huge.apply(&m, &mut rng);
    }

    #[test]
    fn objects_cut_by_the_image_edge() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let full = Mask::from_fn(50, 40, |_, _| true);
        let noisy = NoiseModel::realistic().apply(&full, &mut rng);
        // No boundary to jitter and no room for blobs; only the two holes, inside.
        assert_eq!(noisy.area(), 50 * 40 - 2 * 9);
        assert_eq!(outer_contour(&noisy), outer_contour(&full));
        // The image edge is not a boundary: the corner stays, only the two inner sides move.
        let corner = Mask::from_fn(100, 80, |x, y| x < 60 && y < 45);
        let noisy = NoiseModel::realistic().apply(&corner, &mut rng);
        let object = largest_component(&noisy).unwrap();
        assert!((0..55).all(|x| object.get(x, 0)) && (0..40).all(|y| object.get(0, y)));
        assert!(corner.iou(&object).unwrap() > 0.9);
    }

    #[test]
    fn presets_by_name() {
        assert_eq!(NoiseModel::from_name("perfect"), Some(NoiseModel::perfect()));
        assert_eq!(NoiseModel::from_name("realistic"), Some(NoiseModel::realistic()));
        assert_eq!(NoiseModel::from_name("bad"), None);
        assert!(NoiseModel::NAMES.iter().all(|n| NoiseModel::from_name(n).is_some()));
    }

    #[test]
    fn realistic_timing_1024x736() {
        let m = Mask::from_fn(1024, 736, |x, y| {
            ((x as f64 - 500.0) / 300.0).powi(2) + ((y as f64 - 380.0) / 200.0).powi(2) <= 1.0
        });
        let t = std::time::Instant::now();
        let noisy = NoiseModel::realistic().apply(&m, &mut ChaCha8Rng::seed_from_u64(0));
        println!(
            "realistic noise on 1024x736: {:.2} ms, IoU {:.4}",
            t.elapsed().as_secs_f64() * 1e3,
            m.iou(&noisy).unwrap()
        );
    }
}
