//! From a network's per-class probability maps to full-resolution masks: the largest
//! component per class, its boundary refined at full resolution, holes filled.
//!
//! A segmentation network sees a downsampled frame and answers on a coarse grid. The
//! silhouette method needs boundaries to about a pixel, so the coarse probability of the
//! chosen component is upsampled inside a crop around it and refined with a colour guided
//! filter (He, Sun and Tang, "Guided Image Filtering", TPAMI 2013, algorithm 2 with a colour
//! guide), which moves the 0.5 level onto the image's own edges.
//!
//! A coarse grid of 8-pixel cells cannot hold a spoon's handle, and a class the network
//! confused (a spoon's bowl taken for a plate) leaves a part out that no filter can put back.
//! So a model may add a [`CropRefiner`]: a second network that sees a square crop around
//! the component at a finer scale, with the coarse maps as hints, and gives the object's
//! probability on its own grid; its crop grows when what it finds reaches the edge. The
//! guided filter then refines that.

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
    /// The background's probability per cell before [`ClassMaps::given_present`] conditioned
    /// the maps (`None` before): what the network said of "some object here", whichever.
    pub unconditioned_background: Option<Vec<f32>>,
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
        let unconditioned_background =
            Some(self.unconditioned_background.clone().unwrap_or_else(|| self.data[..n].to_vec()));
        ClassMaps { data, unconditioned_background, ..*self }
    }

    /// The probability that cell (x, y) holds some object, of any class, as the network said it
    /// before conditioning.
    pub fn objectness(&self, x: usize, y: usize) -> f32 {
        let i = y * self.width + x;
        1.0 - self.unconditioned_background.as_ref().map_or(self.data[i], |b| b[i])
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
    /// With a [`CropRefiner`], the guided filter's radius in the refiner's output cells.
    pub radius_per_refined_cell: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        // A window of four cells either side: a coarse edge is often a cell or two off the
        // image's edge, and inside a window that sees only the spill, where the probability
        // is flat, the filter cannot move it (one cell either side gave box IoU 0.68 in
        // trials, four 0.98; README). ε = 1e-4 keeps contrasts of about 1 % of full scale,
        // such as a thin shadowed side against the table (He et al. use 1e-2 to 1e-6; 1e-3,
        // 3e-4, 1e-4 and 1e-5 were compared on the validation frames, README). After a
        // refiner, twelve of its cells (a quarter of its crop) either side: chosen on the
        // validation frames from 2, 4, 8, 12 and 16 at ε = 1e-3 (README), where small windows
        // kept the refiner's own ragged edge; at 1e-4, 8 and 12 were a frame or two apart.
        RefineParams { radius_per_cell: 4.0, epsilon: 1e-4, radius_per_refined_cell: 12.0 }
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

/// A square window of a frame, frame pixels (it may reach past the frame's edges): the crop a
/// [`CropRefiner`] sees, resampled to its input side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropWindow {
    /// Left edge.
    pub x0: f64,
    /// Top edge.
    pub y0: f64,
    /// Side.
    pub side: f64,
}

/// How much larger than a coarse component's bounding box its crop window is: the part of an
/// object the coarse grid missed (a spoon's bowl beside the handle it found) must be inside.
const WINDOW_GROWTH: f64 = 0.25;
/// Frame pixels added on each side of a crop window, and its least side's half.
const WINDOW_MARGIN_PX: f64 = 16.0;
/// Refiner passes at most: when what a pass finds reaches its crop's edge, the next pass
/// sees a window around it ([`CropWindow::regrown`]).
pub const REFINER_PASSES: usize = 3;

impl CropWindow {
    /// The window around the pixel box `[x0, x1) × [y0, y1)`: centred on it, its larger side
    /// grown by a quarter and 16 px each side.
    pub fn around(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        let side = (x1 - x0).max(y1 - y0) * (1.0 + WINDOW_GROWTH) + 2.0 * WINDOW_MARGIN_PX;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        CropWindow { x0: cx - side / 2.0, y0: cy - side / 2.0, side }
    }

    /// The window around the cells of `gate` on a grid of `scale` pixels per cell.
    pub fn around_cells(gate: &Mask, scale: f64) -> Option<Self> {
        let (cx0, cy0, cx1, cy1) = gate.bbox()?;
        Some(Self::around(cx0 as f64 * scale, cy0 as f64 * scale, (cx1 + 1) as f64 * scale, (cy1 + 1) as f64 * scale))
    }

    /// The window around what a refiner found in this window (`grid`, its `cells`² output,
    /// over 0.5 where the object is), when that reaches the window's edge and the new window
    /// reaches past this one: the object goes on beyond the crop. `None` when it does not.
    pub fn regrown(&self, grid: &[f32], cells: usize) -> Option<CropWindow> {
        let on = Mask::from_fn(cells, cells, |x, y| grid[y * cells + x] > 0.5);
        let (gx0, gy0, gx1, gy1) = on.bbox()?;
        if gx0 > 0 && gy0 > 0 && gx1 + 1 < cells && gy1 + 1 < cells {
            return None;
        }
        let c = self.side / cells as f64;
        let (x0, y0) = (self.x0 + gx0 as f64 * c, self.y0 + gy0 as f64 * c);
        let wider = CropWindow::around(x0, y0, self.x0 + (gx1 + 1) as f64 * c, self.y0 + (gy1 + 1) as f64 * c);
        let inside = wider.x0 >= self.x0
            && wider.y0 >= self.y0
            && wider.x0 + wider.side <= self.x0 + self.side
            && wider.y0 + wider.side <= self.y0 + self.side;
        (!inside).then_some(wider)
    }

    /// The frame position of the centre of pixel (u, v) of an `n`×`n` resampling.
    pub fn point(&self, n: usize, u: usize, v: usize) -> (f64, f64) {
        let s = self.side / n as f64;
        (self.x0 + (u as f64 + 0.5) * s, self.y0 + (v as f64 + 0.5) * s)
    }

    /// The window's frame pixels, clipped to a `width`×`height` frame: (x0, y0, x1, y1).
    pub fn pixels(&self, width: usize, height: usize) -> (usize, usize, usize, usize) {
        let clip = |v: f64, max: usize| (v.max(0.0) as usize).min(max);
        (
            clip(self.x0.floor(), width),
            clip(self.y0.floor(), height),
            clip((self.x0 + self.side).ceil(), width),
            clip((self.y0 + self.side).ceil(), height),
        )
    }

    /// `K` values per pixel of a `width`×`height` frame (`value(x, y)`) resampled to `n`×`n`
    /// over the window: where a resampled pixel covers frame pixels' centres, their mean, else
    /// (the window magnifies) the frame bilinearly at its centre; `outside` beyond the frame.
    pub fn resample<const K: usize>(
        &self,
        width: usize,
        height: usize,
        n: usize,
        outside: [f32; K],
        value: impl Fn(usize, usize) -> [f32; K],
    ) -> Vec<[f32; K]> {
        let s = self.side / n as f64;
        let mut out = vec![outside; n * n];
        // Frame pixels whose centres lie in [a, b).
        let centres = |a: f64, b: f64, max: usize| -> std::ops::Range<usize> {
            let first = (a - 0.5).ceil().max(0.0) as usize;
            let end = ((b - 0.5).ceil().max(0.0) as usize).min(max);
            first.min(end)..end
        };
        for v in 0..n {
            let (ya, yb) = (self.y0 + v as f64 * s, self.y0 + (v + 1) as f64 * s);
            for u in 0..n {
                let (xa, xb) = (self.x0 + u as f64 * s, self.x0 + (u + 1) as f64 * s);
                let (cx, cy) = ((xa + xb) / 2.0, (ya + yb) / 2.0);
                if cx < 0.0 || cy < 0.0 || cx >= width as f64 || cy >= height as f64 {
                    continue;
                }
                let (xs, ys) = (centres(xa, xb, width), centres(ya, yb, height));
                out[v * n + u] = if s >= 1.0 && !xs.is_empty() && !ys.is_empty() {
                    let mut sum = [0f32; K];
                    for y in ys.clone() {
                        for x in xs.clone() {
                            sum.iter_mut().zip(value(x, y)).for_each(|(t, v)| *t += v);
                        }
                    }
                    let count = (xs.len() * ys.len()) as f32;
                    sum.map(|t| t / count)
                } else {
                    bilinear(cx - 0.5, cy - 0.5, width, height, &value).map(|v| v as f32)
                };
            }
        }
        out
    }
}

/// `value` bilinearly at (x, y) in pixel-index coordinates, clamped to the `width`×`height` grid.
fn bilinear<const K: usize>(
    x: f64,
    y: f64,
    width: usize,
    height: usize,
    value: &impl Fn(usize, usize) -> [f32; K],
) -> [f64; K] {
    let clamp = |v: f64, max: usize| v.clamp(0.0, (max - 1) as f64);
    let (x, y) = (clamp(x, width), clamp(y, height));
    let (xa, ya) = (x.floor() as usize, y.floor() as usize);
    let (xb, yb) = ((xa + 1).min(width - 1), (ya + 1).min(height - 1));
    let (tx, ty) = (x - xa as f64, y - ya as f64);
    let (a, b, c, d) = (value(xa, ya), value(xb, ya), value(xa, yb), value(xb, yb));
    std::array::from_fn(|k| {
        let top = a[k] as f64 * (1.0 - tx) + b[k] as f64 * tx;
        let bottom = c[k] as f64 * (1.0 - tx) + d[k] as f64 * tx;
        top * (1.0 - ty) + bottom * ty
    })
}

/// A network that refines one object's coarse mask inside a crop: it sees the crop's colour
/// and the coarse maps' hints ([`REFINER_HINTS`]), all resampled to its input side, and
/// answers with the object's probability on a grid of half that side (Mask R-CNN's per-box
/// mask head, given the coarse mask as CascadePSP gives it).
pub trait CropRefiner: Send + Sync {
    /// The input's side, pixels.
    fn input_side(&self) -> usize;
    /// The object's probabilities on the (side/2)² output grid, row-major, of an RGB8 crop
    /// (`side`² pixels, interleaved) and its hints ×255 ([`REFINER_HINTS`] planes of `side`²,
    /// row-major).
    fn refine(&self, rgb: &[u8], hints: &[u8]) -> Result<Vec<f32>, String>;
}

/// Hint planes a [`CropRefiner`] sees beside the colour: the class's coarse probability, and
/// the probability of some object of any class ([`ClassMaps::objectness`]). The second keeps
/// what conditioning took away: a spoon's bowl the network called a plate is still an object.
pub const REFINER_HINTS: usize = 2;

/// A refiner's input of one object: the crop's colour in `window` and its
/// [`REFINER_HINTS`] planes from `maps` for class `class`, ×255.
pub fn refiner_input(
    maps: &ClassMaps,
    class: usize,
    rgb: &[u8],
    width: usize,
    height: usize,
    side: usize,
    window: CropWindow,
) -> (Vec<u8>, Vec<u8>) {
    let colour = window.resample(width, height, side, [128.0; 3], |x, y| {
        let i = 3 * (y * width + x);
        [rgb[i] as f32, rgb[i + 1] as f32, rgb[i + 2] as f32]
    });
    let colour = colour.iter().flat_map(|px| px.map(|v| v.round().clamp(0.0, 255.0) as u8)).collect();
    let cell = |x: usize, y: usize| [maps.at(class, x, y), maps.objectness(x, y)];
    let mut hints = vec![0u8; REFINER_HINTS * side * side];
    for i in 0..side * side {
        let (fx, fy) = window.point(side, i % side, i / side);
        let s = maps.scale;
        let h = bilinear(fx / s - 0.5, fy / s - 0.5, maps.width, maps.height, &cell);
        for (k, v) in h.iter().enumerate() {
            hints[k * side * side + i] = (255.0 * v).round().clamp(0.0, 255.0) as u8;
        }
    }
    (colour, hints)
}

/// The least objectness at which [`coarse_component`] takes a class's faint cells.
pub const FAINT_OBJECTNESS: f32 = 0.2;

/// Which rule of [`coarse_component`] found a class's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoarseRule {
    /// The class wins them.
    Wins,
    /// The network saw an object there (objectness over ½) and took it for another class; of
    /// the classes the frame holds, this one is the likeliest.
    Unnamed,
    /// The network saw an object there only faintly (objectness at least
    /// [`FAINT_OBJECTNESS`]); of the classes the frame holds, this one is the likeliest.
    Faint,
}

/// A class's cells on the coarse grid, as [`coarse_component`] finds them.
#[derive(Clone, Debug, PartialEq)]
pub struct CoarseComponent {
    /// The cells, grown by one.
    pub cells: Mask,
    /// The class's mean probability over the cells before growing.
    pub score: f64,
    /// The rule that found them.
    pub rule: CoarseRule,
}

/// The largest coarse component where class `class` wins, grown by a cell (cells next to it may
/// hold its soft edge; farther cells belong to others), and the class's mean probability over
/// the component. Where it wins no cell, the cells where the network saw some object
/// ([`ClassMaps::objectness`] over ½) and took it for this class rather than another
/// candidate: a class known to be in the frame that the network saw but could not name.
/// Where there are none either, the cells it is the likeliest candidate in whose objectness is
/// at least half the best of them, when that best reaches [`FAINT_OBJECTNESS`]: an object the
/// network saw only faintly. The result says which rule found the cells ([`CoarseRule`]).
pub fn coarse_component(maps: &ClassMaps, class: usize) -> Option<CoarseComponent> {
    let winners = maps.argmax();
    let coarse = Mask::from_fn(maps.width, maps.height, |x, y| winners[y * maps.width + x] == class);
    let likeliest = |x: usize, y: usize| {
        let p = maps.at(class, x, y);
        p > 0.0 && (1..maps.classes).all(|c| maps.at(c, x, y) <= p)
    };
    let (component, rule) = largest_component(&coarse)
        .map(|c| (c, CoarseRule::Wins))
        .or_else(|| {
            let unnamed = Mask::from_fn(maps.width, maps.height, |x, y| maps.objectness(x, y) > 0.5 && likeliest(x, y));
            largest_component(&unnamed).map(|c| (c, CoarseRule::Unnamed))
        })
        .or_else(|| {
            let best = (0..maps.height)
                .flat_map(|y| (0..maps.width).map(move |x| (x, y)))
                .filter(|&(x, y)| likeliest(x, y))
                .map(|(x, y)| maps.objectness(x, y))
                .fold(0.0f32, f32::max);
            if best < FAINT_OBJECTNESS {
                return None;
            }
            let faint =
                Mask::from_fn(maps.width, maps.height, |x, y| likeliest(x, y) && maps.objectness(x, y) >= 0.5 * best);
            largest_component(&faint).map(|c| (c, CoarseRule::Faint))
        })?;
    let (n, sum) = component
        .data
        .iter()
        .enumerate()
        .filter(|(_, on)| **on)
        .fold((0usize, 0f64), |(n, s), (i, _)| (n + 1, s + maps.at(class, i % maps.width, i / maps.width) as f64));
    Some(CoarseComponent { cells: component.dilate(1), score: sum / n.max(1) as f64, rule })
}

/// `maps` with class `class`'s probability in the cells of `gate` raised to its share of the
/// object there: [`ClassMaps::objectness`] times its part of the object classes' mass,
/// p(class | object, class ∈ scene) · p(object), which is never below its conditioned
/// probability. For cells [`CoarseRule::Unnamed`] took, where conditioning left the class next
/// to nothing: the refiner and the filter read a low probability as "not here", and would drop
/// the object the rule found. `maps` must be conditioned ([`ClassMaps::given_present`]), so
/// that only the scene's classes hold object mass.
pub fn named_in(maps: &ClassMaps, class: usize, gate: &Mask) -> ClassMaps {
    let n = maps.width * maps.height;
    let mut named = maps.clone();
    for y in 0..maps.height {
        for x in 0..maps.width {
            let objects: f32 = (1..maps.classes).map(|c| maps.at(c, x, y)).sum();
            if gate.get(x, y) && objects > 0.0 {
                named.data[class * n + y * maps.width + x] = maps.objectness(x, y) * maps.at(class, x, y) / objects;
            }
        }
    }
    named
}

/// Class `class`'s probability at frame position (fx, fy), bilinear between the cell centres
/// of `maps`, zero in cells outside `gate`.
fn gated_probability(maps: &ClassMaps, class: usize, gate: &Mask, fx: f64, fy: f64) -> f64 {
    let gated = |gx: usize, gy: usize| [if gate.get(gx, gy) { maps.at(class, gx, gy) } else { 0.0 }];
    let s = maps.scale;
    bilinear(fx / s - 0.5, fy / s - 0.5, maps.width, maps.height, &gated)[0]
}

/// The mask of class `class` in a `width`×`height` frame with RGB8 `rgb`: the coarse component
/// [`coarse_component`] finds (its probability raised by [`named_in`] where
/// [`CoarseRule::Unnamed`] found it), refined at full resolution (by `refiner` in a crop around
/// it where there is one, then by the colour guided filter), holes filled. `Ok(None)` when no
/// rule finds cells or the refinement keeps nothing; `Err` when the refiner fails.
pub fn class_mask(
    maps: &ClassMaps,
    class: usize,
    rgb: &[u8],
    width: usize,
    height: usize,
    params: &RefineParams,
    refiner: Option<&dyn CropRefiner>,
) -> Result<Option<ClassMask>, String> {
    let Some(CoarseComponent { cells: gate, score, rule }) = coarse_component(maps, class) else { return Ok(None) };
    let named;
    let maps = match rule {
        CoarseRule::Unnamed => {
            named = named_in(maps, class, &gate);
            &named
        }
        // Faint cells keep their low probability: where the network saw no object, the
        // likeliest faint cells can be another thing (the robot's fingers, README), and a
        // refiner that reads "hardly this class" keeps nothing there.
        CoarseRule::Wins | CoarseRule::Faint => maps,
    };
    let s = maps.scale;
    let (x0, y0, x1, y1, radius, p) = match refiner {
        None => {
            let Some((cx0, cy0, cx1, cy1)) = gate.bbox() else { return Ok(None) };
            let margin = s.ceil() as usize;
            let x0 = ((cx0 as f64 * s) as usize).saturating_sub(margin);
            let y0 = ((cy0 as f64 * s) as usize).saturating_sub(margin);
            let x1 = ((((cx1 + 1) as f64) * s).ceil() as usize + margin).min(width);
            let y1 = ((((cy1 + 1) as f64) * s).ceil() as usize + margin).min(height);
            let p: Vec<f64> = (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .map(|(x, y)| gated_probability(maps, class, &gate, x as f64 + 0.5, y as f64 + 0.5))
                .collect();
            (x0, y0, x1, y1, params.radius_per_cell * s, p)
        }
        Some(refiner) => {
            let Some(mut window) = CropWindow::around_cells(&gate, s) else { return Ok(None) };
            let side = refiner.input_side();
            let cells = side / 2;
            let mut pass = 1;
            let grid = loop {
                let (colour, hints) = refiner_input(maps, class, rgb, width, height, side, window);
                let grid = refiner.refine(&colour, &hints)?;
                if grid.len() != cells * cells {
                    return Err(format!("the refiner gave {} values, not {cells}²", grid.len()));
                }
                match window.regrown(&grid, cells).filter(|_| pass < REFINER_PASSES) {
                    Some(wider) => window = wider,
                    None => break grid,
                }
                pass += 1;
            };
            let cell = window.side / cells as f64;
            let (x0, y0, x1, y1) = window.pixels(width, height);
            let at = |gx: usize, gy: usize| [grid[gy * cells + gx]];
            let p: Vec<f64> = (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .map(|(x, y)| {
                    let (gx, gy) =
                        ((x as f64 + 0.5 - window.x0) / cell - 0.5, (y as f64 + 0.5 - window.y0) / cell - 0.5);
                    bilinear(gx, gy, cells, cells, &at)[0]
                })
                .collect();
            (x0, y0, x1, y1, params.radius_per_refined_cell * cell, p)
        }
    };
    if x1 <= x0 || y1 <= y0 {
        return Ok(None);
    }
    let (cw, ch) = (x1 - x0, y1 - y0);
    let guide: Vec<[f64; 3]> = (0..cw * ch)
        .map(|i| {
            let (x, y) = (x0 + i % cw, y0 + i / cw);
            let px = &rgb[3 * (y * width + x)..3 * (y * width + x) + 3];
            [px[0] as f64 / 255.0, px[1] as f64 / 255.0, px[2] as f64 / 255.0]
        })
        .collect();
    let q = guided_filter(&guide, &p, cw, ch, radius.round().max(1.0) as usize, params.epsilon);
    // Components and holes are found in the crop: outside it the mask is empty, so a crop
    // pixel's background reaches the frame's border exactly when it reaches the crop's.
    let crop = Mask::from_fn(cw, ch, |x, y| q[y * cw + x] > 0.5);
    let crop = match refiner {
        None => largest_component(&crop),
        // A refiner's wider window may hold other things it took for objects: keep the part
        // on the coarse component.
        Some(_) => most_on_cells(&crop, &gate, s, x0, y0),
    };
    let Some(crop) = crop else { return Ok(None) };
    let crop = fill_holes(&crop);
    let mask =
        Mask::from_fn(width, height, |x, y| (x0..x1).contains(&x) && (y0..y1).contains(&y) && crop.get(x - x0, y - y0));
    Ok(Some(ClassMask { mask, score }))
}

/// The component of `crop` (whose pixel (0, 0) is frame pixel (x0, y0)) with the most pixels
/// in the cells of `gate` (a grid of `scale` pixels per cell), the larger on a tie; the
/// largest when none has any. `None` when `crop` is empty.
fn most_on_cells(crop: &Mask, gate: &Mask, scale: f64, x0: usize, y0: usize) -> Option<Mask> {
    let labels = label_components(crop);
    let mut on = vec![0usize; labels.components.len() + 1];
    for (i, &l) in labels.labels.iter().enumerate() {
        let (gx, gy) =
            (((x0 + i % crop.width) as f64 / scale) as usize, ((y0 + i / crop.width) as f64 / scale) as usize);
        if l != 0 && gx < gate.width && gy < gate.height && gate.get(gx, gy) {
            on[l as usize] += 1;
        }
    }
    // Components come largest first, so the first of the most wins a tie.
    let best = labels.components.iter().fold(None, |best: Option<&super::components::Component>, c| match best {
        Some(b) if on[b.label as usize] >= on[c.label as usize] => Some(b),
        _ => Some(c),
    })?;
    Some(labels.mask_of(best.label))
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
        ClassMaps { width: w, height: h, classes, data, scale: scale as f64, unconditioned_background: None }
    }

    #[test]
    fn the_refined_boundary_follows_the_image_edge_to_a_pixel() {
        let (rgb, truth) = disc(160, 120, (70.3, 55.7), 31.2, [200, 60, 40], [90, 95, 100]);
        let maps = coarse(&[(1, &truth)], 2, 8);
        let found =
            class_mask(&maps, 1, &rgb, 160, 120, &RefineParams::default(), None).unwrap().expect("the disc is found");
        let iou = found.mask.iou(&truth).unwrap();
        let wrong = found.mask.data.iter().zip(&truth.data).filter(|(a, b)| a != b).count();
        // The disc's perimeter is about 196 px; a boundary within a pixel gets fewer wrong ones.
        assert!(iou > 0.98 && wrong < 100, "IoU {iou}, {wrong} wrong pixels");
        // Upsampling alone, without the guide, is visibly worse.
        let blurred_guide = vec![128u8; rgb.len()];
        let plain = class_mask(&maps, 1, &blurred_guide, 160, 120, &RefineParams::default(), None).unwrap().unwrap();
        let plain_wrong = plain.mask.data.iter().zip(&truth.data).filter(|(a, b)| a != b).count();
        assert!(wrong < plain_wrong, "guided {wrong} against unguided {plain_wrong} wrong pixels");
    }

    #[test]
    fn a_coarse_mask_that_spills_past_the_edge_is_pulled_back_onto_it() {
        let (rgb, truth) = disc(240, 200, (118.4, 97.1), 40.0, [200, 120, 40], [150, 110, 80]);
        // The network's disc a cell and a half too wide all round, as its coarse edges often are.
        let (_, spilled) = disc(240, 200, (118.4, 97.1), 52.0, [0; 3], [0; 3]);
        let maps = coarse(&[(1, &spilled)], 2, 8);
        let iou = |params: &RefineParams| {
            class_mask(&maps, 1, &rgb, 240, 200, params, None).unwrap().unwrap().mask.iou(&truth).unwrap()
        };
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
        let one = class_mask(&maps, 1, &rgb, 160, 120, &RefineParams::default(), None).unwrap().unwrap();
        assert!(one.mask.iou(&big).unwrap() > 0.95, "the big disc, not both");
        assert!(one.mask.get(50, 60) && !one.mask.get(130, 30));
        let two = class_mask(&maps, 2, &rgb, 160, 120, &RefineParams::default(), None).unwrap().unwrap();
        assert!(two.mask.iou(&other).unwrap() > 0.95);
        assert!(one.score > 0.5 && one.score <= 1.0);
        let none = ClassMaps {
            data: maps.data.iter().enumerate().map(|(i, &v)| if i < 300 { 1.0 } else { v * 0.0 }).collect(),
            ..maps
        };
        assert!(class_mask(&none, 2, &rgb, 160, 120, &RefineParams::default(), None).unwrap().is_none());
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
            unconditioned_background: None,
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
    fn a_present_class_the_network_sees_but_cannot_name_takes_the_object_cells() {
        // Four cells, classes background, 1, 2 and 3; the frame holds 1 and 2. In the first
        // the network sees an object (background 0.2) but takes it for class 3, so once
        // conditioned background wins; class 1 wins nowhere and is the likelier candidate there.
        let data = vec![
            0.2, 0.9, 0.3, 0.95, // background
            0.15, 0.1, 0.0, 0.05, // class 1
            0.05, 0.0, 0.2, 0.0, // class 2
            0.6, 0.0, 0.5, 0.0, // class 3
        ];
        let maps = ClassMaps { width: 4, height: 1, classes: 4, data, scale: 8.0, unconditioned_background: None };
        let given = maps.given_present(&[1, 2]);
        assert_eq!(given.argmax(), vec![0, 0, 0, 0], "no object class wins a cell");
        let CoarseComponent { cells: one, score, rule } = coarse_component(&given, 1).expect("seen, not named");
        assert_eq!(rule, CoarseRule::Unnamed);
        assert!(one.get(0, 0) && !one.get(2, 0) && !one.get(3, 0), "its cell, grown by one");
        assert!((score - 0.375).abs() < 1e-6, "its conditioned probability there: {score}");
        let two = coarse_component(&given, 2).expect("class 2 is the likelier one in the third cell").cells;
        assert!(two.get(2, 0) && !two.get(0, 0));
        // Where the network sees no object, nothing is taken.
        let empty = ClassMaps {
            data: maps.data.iter().enumerate().map(|(i, &v)| if i < 4 { 0.9 } else { v / 9.0 }).collect(),
            ..maps
        };
        assert!(coarse_component(&empty.given_present(&[1, 2]), 1).is_none());
    }

    /// A refiner that answers its class hint, averaged over each cell of its half-side grid.
    struct HintRefiner(usize);

    impl CropRefiner for HintRefiner {
        fn input_side(&self) -> usize {
            self.0
        }

        fn refine(&self, rgb: &[u8], hints: &[u8]) -> Result<Vec<f32>, String> {
            assert_eq!((rgb.len(), hints.len()), (3 * self.0 * self.0, REFINER_HINTS * self.0 * self.0));
            Ok(half_grid(self.0, |u, v| hints[v * self.0 + u] as f32 / 255.0))
        }
    }

    #[test]
    fn a_class_is_named_by_its_share_of_the_object_in_its_cells_only() {
        // Classes background, 1, 2 and 3; the frame holds 1 and 2. Both cells hold an object
        // (objectness 0.9 and 0.8) the network took mostly for class 3.
        let maps = ClassMaps {
            width: 2,
            height: 1,
            classes: 4,
            data: vec![0.1, 0.2, 0.02, 0.05, 0.08, 0.05, 0.8, 0.7],
            scale: 8.0,
            unconditioned_background: None,
        }
        .given_present(&[1, 2]);
        let gate = Mask::from_fn(2, 1, |x, _| x == 0);
        let named = named_in(&maps, 1, &gate);
        // Objectness 0.9 times class 1's part of the present classes' mass, 0.02 / 0.10.
        assert!((named.at(1, 0, 0) - 0.18).abs() < 1e-6, "{}", named.at(1, 0, 0));
        assert!(named.at(1, 0, 0) > maps.at(1, 0, 0), "raised from its conditioned 0.1");
        assert_eq!(named.at(1, 1, 0), maps.at(1, 1, 0), "a cell outside the gate keeps its probability");
        assert_eq!((named.at(0, 0, 0), named.at(2, 0, 0)), (maps.at(0, 0, 0), maps.at(2, 0, 0)), "other classes");
    }

    #[test]
    fn an_object_seen_but_not_named_is_refined_as_the_class_the_frame_holds() {
        // The frame holds class 1, a disc; the network sees an object there (objectness 0.9)
        // but takes it for class 2, which the frame does not hold. Conditioned on class 1,
        // its probability is 0.03: read as it is, "not here".
        let (rgb, truth) = disc(160, 120, (70.0, 60.0), 30.0, [200, 60, 40], [90, 95, 100]);
        let shares = coarse(&[(1, &truth)], 2, 8);
        let n = shares.width * shares.height;
        let f = |i: usize| shares.data[n + i];
        let data: Vec<f32> = (0..n)
            .map(|i| 1.0 - 0.9 * f(i))
            .chain((0..n).map(|i| 0.003 * f(i)))
            .chain((0..n).map(|i| 0.897 * f(i)))
            .collect();
        let maps = ClassMaps { classes: 3, data, ..shares }.given_present(&[1]);
        let component = coarse_component(&maps, 1).expect("seen, not named");
        assert_eq!(component.rule, CoarseRule::Unnamed);
        assert!(component.score < 0.05, "the confidence stays the network's own: {}", component.score);
        let inside = named_in(&maps, 1, &component.cells).at(1, 70 / 8, 60 / 8);
        assert!((inside - 0.9).abs() < 1e-4, "its share of the object, all of objectness 0.9: {inside}");
        let params = RefineParams::default();
        for (what, refiner) in [("plain", None), ("refined", Some(&HintRefiner(64) as &dyn CropRefiner))] {
            let found = class_mask(&maps, 1, &rgb, 160, 120, &params, refiner).unwrap().expect("the disc is found");
            let iou = found.mask.iou(&truth).unwrap();
            assert!(iou > 0.95, "{what}: IoU {iou}");
            assert_eq!(found.score, component.score, "{what}: the confidence is the coarse component's");
        }
    }

    #[test]
    fn a_present_class_seen_only_faintly_takes_its_likeliest_cells() {
        // Background 0.65 in the first two cells (objectness 0.35 and 0.3), 0.9 and 0.95
        // beyond: class 1 wins nowhere and no cell is over ½ object, but it is in the frame.
        let faint = ClassMaps {
            width: 4,
            height: 1,
            classes: 3,
            data: vec![0.65, 0.7, 0.9, 0.95, 0.3, 0.2, 0.1, 0.05, 0.05, 0.1, 0.0, 0.0],
            scale: 8.0,
            unconditioned_background: None,
        };
        let given = faint.given_present(&[1]);
        assert_eq!(given.argmax(), vec![0, 0, 0, 0]);
        let CoarseComponent { cells: mask, rule, .. } = coarse_component(&given, 1).expect("its faint cells");
        assert_eq!(rule, CoarseRule::Faint);
        // Cells 0 and 1 (objectness ≥ ½ of the best 0.35), grown by one; not the far cell.
        assert!(mask.get(0, 0) && mask.get(1, 0) && mask.get(2, 0) && !mask.get(3, 0));
        // Fainter than FAINT_OBJECTNESS everywhere: nothing.
        let fainter =
            ClassMaps { data: vec![0.85, 0.9, 0.9, 0.95, 0.1, 0.05, 0.1, 0.05, 0.05, 0.05, 0.0, 0.0], ..faint };
        assert!(coarse_component(&fainter.given_present(&[1]), 1).is_none());
    }

    /// A refiner that sees the object as its crop's red pixels, on its half-side grid.
    struct RedRefiner(usize);

    impl CropRefiner for RedRefiner {
        fn input_side(&self) -> usize {
            self.0
        }

        fn refine(&self, rgb: &[u8], hints: &[u8]) -> Result<Vec<f32>, String> {
            assert_eq!((rgb.len(), hints.len()), (3 * self.0 * self.0, REFINER_HINTS * self.0 * self.0));
            Ok(half_grid(self.0, |u, v| (rgb[3 * (v * self.0 + u)] > 150) as u8 as f32))
        }
    }

    /// The means of `at` over the 2 × 2 blocks of a `side`-pixel crop: a refiner's answer on
    /// its half-side grid, row-major.
    fn half_grid(side: usize, at: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        let cells = side / 2;
        (0..cells * cells)
            .map(|i| {
                let (u, v) = (2 * (i % cells), 2 * (i / cells));
                (at(u, v) + at(u + 1, v) + at(u, v + 1) + at(u + 1, v + 1)) / 4.0
            })
            .collect()
    }

    #[test]
    fn a_crop_refiner_completes_a_part_the_coarse_grid_missed() {
        // A spoon-like shape: a handle bar and a bowl; the coarse grid found only the handle.
        let (w, h) = (200, 160);
        let truth = Mask::from_fn(w, h, |x, y| {
            let bar = (60..120).contains(&x) && (72..88).contains(&y);
            bar || (x as f64 - 136.0).hypot(y as f64 - 80.0) <= 18.0
        });
        let rgb: Vec<u8> = truth.data.iter().flat_map(|&on| if on { [220, 40, 40] } else { [90, 95, 100] }).collect();
        let handle = Mask::from_fn(w, h, |x, y| truth.get(x, y) && x < 112);
        let maps = coarse(&[(1, &handle)], 2, 8);
        let params = RefineParams::default();
        let plain = class_mask(&maps, 1, &rgb, w, h, &params, None).unwrap().unwrap();
        let refined = class_mask(&maps, 1, &rgb, w, h, &params, Some(&RedRefiner(64))).unwrap().unwrap();
        let (plain_iou, refined_iou) = (plain.mask.iou(&truth).unwrap(), refined.mask.iou(&truth).unwrap());
        assert!(refined_iou > 0.95, "the refiner's mask: IoU {refined_iou}");
        assert!(plain_iou < 0.8, "the coarse grid alone keeps to the handle: IoU {plain_iou}");
        assert!(refined.mask.get(140, 80), "the bowl is found");
        assert_eq!(refined.score, plain.score, "the confidence is the coarse component's");
        struct Empty;
        impl CropRefiner for Empty {
            fn input_side(&self) -> usize {
                16
            }
            fn refine(&self, _: &[u8], _: &[u8]) -> Result<Vec<f32>, String> {
                Ok(Vec::new())
            }
        }
        let err = class_mask(&maps, 1, &rgb, w, h, &params, Some(&Empty)).unwrap_err();
        assert!(err.contains("0 values, not 8²"), "{err}");
    }

    #[test]
    fn a_window_resamples_by_the_mean_when_it_shrinks_and_bilinearly_when_it_magnifies() {
        // A 4×2 frame whose value is its pixel's x.
        let value = |x: usize, _y: usize| [x as f32];
        let shrink = CropWindow { x0: 0.0, y0: 0.0, side: 4.0 };
        let half = shrink.resample(4, 2, 2, [-1.0], value);
        // Two pixels' mean in each of the top cells; the bottom row lies beyond the frame.
        assert_eq!(half, vec![[0.5], [2.5], [-1.0], [-1.0]]);
        let magnify = CropWindow { x0: 1.0, y0: 0.0, side: 1.0 };
        let quarter = magnify.resample(4, 2, 2, [-1.0], value);
        // Centres at x = 1.25 and 1.75: pixel-index coordinates 0.75 and 1.25.
        assert!((quarter[0][0] - 0.75).abs() < 1e-6 && (quarter[1][0] - 1.25).abs() < 1e-6, "{quarter:?}");
        let around = CropWindow::around(10.0, 20.0, 30.0, 30.0);
        assert!((around.side - (20.0 * 1.25 + 2.0 * WINDOW_MARGIN_PX)).abs() < 1e-9);
        assert!(
            (around.x0 + around.side / 2.0 - 20.0).abs() < 1e-9 && (around.y0 + around.side / 2.0 - 25.0).abs() < 1e-9
        );
        assert_eq!(CropWindow { x0: -3.2, y0: 5.5, side: 10.0 }.pixels(8, 12), (0, 5, 7, 12));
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
