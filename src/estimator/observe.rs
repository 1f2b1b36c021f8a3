//! The observed silhouette in one camera, checked and described once per image.

use super::EstimateError;
use super::shape::{Shape, shape_of};
use crate::geometry::Camera;
use crate::segmentation::{Mask, components};

/// Smallest segment the estimator accepts, pixels.
pub const MIN_AREA_PX: usize = 30;
/// Largest fraction of the image a segment may cover.
pub const MAX_AREA_FRACTION: f64 = 0.6;

/// One camera's observation.
pub struct Observation {
    /// The largest connected component, cropped to its bounding box.
    pub window: Mask,
    /// Image pixel of the window's top-left corner.
    pub origin: (i32, i32),
    /// Its shape description (image coordinates).
    pub shape: Shape,
    /// Boundary pixels (x, y), image coordinates, by row, then column.
    pub boundary: Vec<[f64; 2]>,
    /// Outward unit normal of the outline at each boundary pixel (zero where undefined).
    pub normals: Vec<[f64; 2]>,
    /// The same pixels, indexed for nearest-neighbour queries.
    index: BoundaryIndex,
    /// Reasons to trust the result less (several blobs, cut by the border).
    pub flags: Vec<String>,
}

impl Observation {
    /// The observed boundary pixel nearest to `p` (rounded to a pixel); the mean of those
    /// equally near.
    pub fn nearest_boundary(&self, p: [f64; 2]) -> [f64; 2] {
        let mut ties = Vec::new();
        self.nearest_boundary_mean([p[0].round() as i32, p[1].round() as i32], &mut ties)
    }

    /// The mean of the observed boundary pixels nearest to pixel `q` (`ties`: a buffer).
    #[inline]
    pub fn nearest_boundary_mean(&self, q: [i32; 2], ties: &mut Vec<u32>) -> [f64; 2] {
        self.nearest_with_normal(q, ties).0
    }

    /// The mean of the observed boundary pixels nearest to pixel `q`, and of their normals
    /// (`ties`: a buffer).
    #[inline]
    pub fn nearest_with_normal(&self, q: [i32; 2], ties: &mut Vec<u32>) -> ([f64; 2], [f64; 2]) {
        self.index.nearest_all(q, ties);
        let sum = ties.iter().fold([0.0; 4], |s, &i| {
            let (b, n) = (self.boundary[i as usize], self.normals[i as usize]);
            [s[0] + b[0], s[1] + b[1], s[2] + n[0], s[3] + n[1]]
        });
        let n = ties.len().max(1) as f64;
        ([sum[0] / n, sum[1] / n], unit([sum[2], sum[3]]))
    }

    /// Whether image pixel (x, y) is inside the observed silhouette.
    #[inline]
    pub fn contains(&self, x: i32, y: i32) -> bool {
        let (lx, ly) = (x - self.origin.0, y - self.origin.1);
        lx >= 0
            && ly >= 0
            && (lx as usize) < self.window.width
            && (ly as usize) < self.window.height
            && self.window.data[ly as usize * self.window.width + lx as usize]
    }
}

/// A bool slice as bytes (each bool is one byte, 0 or 1).
pub(crate) fn bytemuck_bools(v: &[bool]) -> &[u8] {
    // SAFETY: bool has size and alignment 1 and only the values 0 and 1, all valid u8s.
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, v.len()) }
}

/// Bounding box (x0, y0, x1, y1 inclusive) of the set pixels, scanning rows once.
fn bounds(mask: &Mask) -> Option<(usize, usize, usize, usize)> {
    let w = mask.width;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (y, row) in mask.data.chunks_exact(w).enumerate() {
        // Most rows are empty: test them eight pixels at a time.
        let bytes: &[u8] = bytemuck_bools(row);
        if bytes.chunks(8).all(|c| c.iter().fold(0u8, |a, &b| a | b) == 0) {
            continue;
        }
        if let Some(first) = row.iter().position(|&v| v) {
            let last = w - 1 - row.iter().rev().position(|&v| v).expect("has a set pixel");
            x0 = x0.min(first);
            x1 = x1.max(last);
            y0 = y0.min(y);
            y1 = y;
        }
    }
    (x0 != usize::MAX).then_some((x0, y0, x1, y1))
}

/// Pixels of `inside` (row-major `w`×`h`, offset `x0`, `y0`) with a 4-neighbour outside.
pub fn boundary_pixels(inside: &[bool], w: usize, h: usize, x0: i32, y0: i32) -> Vec<[f64; 2]> {
    let mut points = Vec::new();
    boundary_points(inside, w, h, x0, y0, &mut points);
    points.into_iter().map(|[x, y]| [x as f64, y as f64]).collect()
}

/// [`boundary_pixels`] as integer pixels, into `out` (cleared first), by row, then column.
/// Pixels on the window's border count as boundary (outside the window is uncovered).
pub fn boundary_points(inside: &[bool], w: usize, h: usize, x0: i32, y0: i32, out: &mut Vec<[i32; 2]>) {
    out.clear();
    let bytes = bytemuck_bools(&inside[..w * h]);
    const ONES: u64 = 0x0101_0101_0101_0101;
    let word = |row: &[u8], x: usize| u64::from_le_bytes(row[x..x + 8].try_into().expect("8 bytes"));
    for y in 0..h {
        let row = &bytes[y * w..(y + 1) * w];
        let (up, down) = (y.checked_sub(1).map(|u| &bytes[u * w..(u + 1) * w]), bytes.get((y + 1) * w..(y + 2) * w));
        let mut x = 0;
        while x < w {
            // Eight pixels at once: skip runs that are all outside, or all inside with every
            // neighbour inside too (the bulk of a silhouette).
            if x + 8 <= w {
                let c = word(row, x);
                if c == 0 {
                    x += 8;
                    continue;
                }
                if let (Some(u), Some(d), true, true) = (up, down, x > 0, x + 8 < w)
                    && c == ONES
                    && word(u, x) == ONES
                    && word(d, x) == ONES
                    && row[x - 1] != 0
                    && row[x + 8] != 0
                {
                    x += 8;
                    continue;
                }
            }
            let end = (x + 8).min(w);
            for xi in x..end {
                if row[xi] == 0 {
                    continue;
                }
                let interior = xi > 0
                    && xi + 1 < w
                    && row[xi - 1] != 0
                    && row[xi + 1] != 0
                    && up.is_some_and(|u| u[xi] != 0)
                    && down.is_some_and(|d| d[xi] != 0);
                if !interior {
                    out.push([xi as i32 + x0, y as i32 + y0]);
                }
            }
            x = end;
        }
    }
}

/// A unit vector along `v`, or zero.
fn unit(v: [f64; 2]) -> [f64; 2] {
    let n = v[0].hypot(v[1]);
    if n > 1e-9 { [v[0] / n, v[1] / n] } else { [0.0, 0.0] }
}

/// Outward unit normals of a mask's outline at `points` (image pixels): away from the mask's
/// mass within two pixels, which averages out the staircase of a pixelated edge.
pub fn boundary_normals(inside: &[bool], w: usize, h: usize, x0: i32, y0: i32, points: &[[i32; 2]]) -> Vec<[f64; 2]> {
    const R: i32 = 2;
    points
        .iter()
        .map(|p| {
            let (px, py) = (p[0] - x0, p[1] - y0);
            let mut m = [0.0, 0.0];
            for dy in -R..=R {
                for dx in -R..=R {
                    let (x, y) = (px + dx, py + dy);
                    if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && inside[y as usize * w + x as usize] {
                        m = [m[0] - dx as f64, m[1] - dy as f64];
                    }
                }
            }
            unit(m)
        })
        .collect()
}

/// Pixels sorted by row, then column, indexed for exact nearest-neighbour queries: a query
/// visits rows outward from its own and stops once a row is farther than the best so far.
#[derive(Clone, Debug, Default)]
pub struct BoundaryIndex {
    /// First row.
    y0: i32,
    /// Row y0 + r holds columns `xs[rows[r]..rows[r + 1]]`.
    rows: Vec<u32>,
    /// Columns, row after row.
    xs: Vec<i32>,
}

impl BoundaryIndex {
    /// Indexes `points` (sorted by row, then column).
    pub fn new(points: &[[i32; 2]]) -> BoundaryIndex {
        let mut index = BoundaryIndex::default();
        index.rebuild(points);
        index
    }

    /// Re-indexes `points` (sorted by row, then column), reusing the buffers.
    pub fn rebuild(&mut self, points: &[[i32; 2]]) {
        self.rows.clear();
        self.xs.clear();
        let (Some(first), Some(last)) = (points.first(), points.last()) else { return };
        self.y0 = first[1];
        self.rows.resize((last[1] - first[1] + 2) as usize, 0);
        for p in points {
            self.rows[(p[1] - self.y0 + 1) as usize] += 1;
            self.xs.push(p[0]);
        }
        for r in 1..self.rows.len() {
            self.rows[r] += self.rows[r - 1];
        }
    }

    /// Index of a point nearest to `q` (Euclidean; of equally near ones the first listed by
    /// [`BoundaryIndex::nearest_all`]), or `None` when there are no points.
    pub fn nearest(&self, q: [i32; 2]) -> Option<usize> {
        let mut ties = Vec::new();
        self.nearest_all(q, &mut ties);
        ties.first().map(|&i| i as usize)
    }

    /// Indices of all points nearest to `q` into `ties` (cleared first; empty when there are
    /// no points). On a pixel grid ties are common, and picking one of them would pull every
    /// residual the same way: callers average them.
    pub fn nearest_all(&self, q: [i32; 2], ties: &mut Vec<u32>) {
        ties.clear();
        let Some(rows) = self.rows.len().checked_sub(1).filter(|&n| n > 0) else { return };
        let (qx, qy) = (q[0], q[1]);
        let y1 = self.y0 + rows as i32 - 1;
        let mut best = i64::MAX;
        let mut dy = (self.y0 - qy).max(qy - y1).max(0);
        while (dy as i64) * (dy as i64) <= best && (qy - dy >= self.y0 || qy + dy <= y1) {
            self.search_row(qy - dy, qx, dy, &mut best, ties);
            if dy > 0 {
                self.search_row(qy + dy, qx, dy, &mut best, ties);
            }
            dy += 1;
        }
    }

    /// Offers row `y`'s points nearest to column `qx` (the row is `dy` from the query).
    #[inline]
    fn search_row(&self, y: i32, qx: i32, dy: i32, best: &mut i64, ties: &mut Vec<u32>) {
        let r = y - self.y0;
        if r < 0 || r as usize + 1 >= self.rows.len() {
            return;
        }
        let (lo, hi) = (self.rows[r as usize] as usize, self.rows[r as usize + 1] as usize);
        let at = lo + self.xs[lo..hi].partition_point(|&x| x < qx);
        let dy2 = (dy as i64) * (dy as i64);
        for i in [at.wrapping_sub(1), at] {
            if i >= lo && i < hi {
                let dx = (self.xs[i] - qx) as i64;
                let d2 = dx * dx + dy2;
                if d2 < *best {
                    *best = d2;
                    ties.clear();
                }
                if d2 == *best {
                    ties.push(i as u32);
                }
            }
        }
    }
}

/// Checks a mask against its camera and describes its largest blob. Works on the mask's
/// bounding box only, so its cost follows the object's size, not the image's.
pub fn observe(
    mask: &Mask,
    camera: &Camera,
    samples: usize,
    camera_index: usize,
) -> Result<Observation, EstimateError> {
    if mask.width != camera.width as usize
        || mask.height != camera.height as usize
        || mask.data.len() != mask.width * mask.height
    {
        return Err(EstimateError::MaskSize {
            camera: camera_index,
            mask: (mask.width, mask.height),
            image: (camera.width as usize, camera.height as usize),
        });
    }
    let Some((bx0, by0, bx1, by1)) = bounds(mask) else {
        return Err(EstimateError::EmptyMask { camera: camera_index });
    };
    let image = mask.width * mask.height;
    let crop = Mask::from_fn(bx1 - bx0 + 1, by1 - by0 + 1, |x, y| mask.data[(y + by0) * mask.width + x + bx0]);
    let comps = components(&crop);
    let largest = comps.first().ok_or(EstimateError::EmptyMask { camera: camera_index })?;
    let mut flags = Vec::new();
    let others: usize = comps[1..].iter().map(|c| c.area).sum();
    if others > largest.area / 20 {
        flags.push(format!(
            "camera {}: {} blobs ({} px outside the largest); using the largest",
            camera_index + 1,
            comps.len(),
            others
        ));
    }
    if largest.area < MIN_AREA_PX {
        return Err(EstimateError::SegmentTooSmall { camera: camera_index, area: largest.area, min: MIN_AREA_PX });
    }
    if largest.area as f64 > MAX_AREA_FRACTION * image as f64 {
        return Err(EstimateError::SegmentTooLarge {
            camera: camera_index,
            area: largest.area,
            max: (MAX_AREA_FRACTION * image as f64) as usize,
        });
    }
    let single =
        if comps.len() == 1 { crop } else { crate::segmentation::largest_component(&crop).expect("non-empty") };
    let (cx0, cy0, cx1, cy1) = single.bbox().expect("non-empty");
    let window = Mask::from_fn(cx1 - cx0 + 1, cy1 - cy0 + 1, |x, y| single.data[(y + cy0) * single.width + x + cx0]);
    let origin = ((bx0 + cx0) as i32, (by0 + cy0) as i32);
    if origin.0 == 0
        || origin.1 == 0
        || origin.0 as usize + window.width == mask.width
        || origin.1 as usize + window.height == mask.height
    {
        flags.push(format!("camera {}: the segment is cut by the image border", camera_index + 1));
    }
    let shape =
        shape_of(&window, origin.0, origin.1, samples).ok_or(EstimateError::EmptyMask { camera: camera_index })?;
    let mut points = Vec::new();
    boundary_points(&window.data, window.width, window.height, origin.0, origin.1, &mut points);
    let index = BoundaryIndex::new(&points);
    let boundary = points.iter().map(|&[x, y]| [x as f64, y as f64]).collect();
    let normals = boundary_normals(&window.data, window.width, window.height, origin.0, origin.1, &points);
    Ok(Observation { window, origin, shape, boundary, normals, index, flags })
}
