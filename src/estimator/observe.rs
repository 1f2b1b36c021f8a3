//! The observed silhouette in one camera, checked and described once per image.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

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
    /// Boundary pixels (x, y), image coordinates.
    pub boundary: Vec<[f64; 2]>,
    tree: ImmutableKdTree<f64, 2>,
    /// Reasons to trust the result less (several blobs, cut by the border).
    pub flags: Vec<String>,
}

impl Observation {
    /// The observed boundary pixel nearest to `p`.
    pub fn nearest_boundary(&self, p: [f64; 2]) -> [f64; 2] {
        let n = self.tree.nearest_one::<SquaredEuclidean>(&p);
        self.boundary[n.item as usize]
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
fn bytemuck_bools(v: &[bool]) -> &[u8] {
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
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if !inside[y * w + x] {
                continue;
            }
            let edge = x == 0
                || y == 0
                || x + 1 == w
                || y + 1 == h
                || !inside[y * w + x - 1]
                || !inside[y * w + x + 1]
                || !inside[(y - 1) * w + x]
                || !inside[(y + 1) * w + x];
            if edge {
                out.push([(x as i32 + x0) as f64, (y as i32 + y0) as f64]);
            }
        }
    }
    out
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
    let boundary = boundary_pixels(&window.data, window.width, window.height, origin.0, origin.1);
    let tree = ImmutableKdTree::new_from_slice(&boundary);
    Ok(Observation { window, origin, shape, boundary, tree, flags })
}
