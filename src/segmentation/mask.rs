//! Binary masks: row-major, pixel (x, y) at `y * width + x`, pixel centres at integer
//! coordinates.

use super::SegmentationError;
use super::distance::{FAR, MAX_DISK_RADIUS, MAX_RADIUS, sq_distance_within, within_disk};

/// A binary mask (silhouette).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` values, row-major.
    pub data: Vec<bool>,
}

impl Mask {
    /// A mask from row-major data; errors unless `data.len() == width * height`.
    pub fn new(width: usize, height: usize, data: Vec<bool>) -> Result<Self, SegmentationError> {
        check_len("mask data", data.len(), width, height)?;
        Ok(Self { width, height, data })
    }

    /// An all-background mask.
    pub fn empty(width: usize, height: usize) -> Self {
        Self::from_fn(width, height, |_, _| false)
    }

    /// A mask with pixel (x, y) set to `f(x, y)`, evaluated in row-major order.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> bool) -> Self {
        let data = (0..height).flat_map(|y| (0..width).map(move |x| (x, y))).map(|(x, y)| f(x, y)).collect();
        Self { width, height, data }
    }

    /// The pixels of a segmentation-id image equal to `id`; errors unless
    /// `labels.len() == width * height`.
    pub fn from_labels(labels: &[u16], width: usize, height: usize, id: u16) -> Result<Self, SegmentationError> {
        check_len("labels", labels.len(), width, height)?;
        Ok(Self { width, height, data: labels.iter().map(|&l| l == id).collect() })
    }

    /// Pixel (x, y); false outside the image.
    pub fn get(&self, x: usize, y: usize) -> bool {
        x < self.width && y < self.height && self.data[y * self.width + x]
    }

    /// Sets pixel (x, y); ignored outside the image.
    pub fn set(&mut self, x: usize, y: usize, value: bool) {
        if x < self.width && y < self.height {
            self.data[y * self.width + x] = value;
        }
    }

    /// Number of set pixels.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Mean of the set pixels' centres (x, y); `None` when empty.
    pub fn centroid(&self) -> Option<(f64, f64)> {
        let (mut n, mut sx, mut sy) = (0u64, 0f64, 0f64);
        for (i, _) in self.data.iter().enumerate().filter(|(_, b)| **b) {
            n += 1;
            sx += (i % self.width) as f64;
            sy += (i / self.width) as f64;
        }
        (n > 0).then(|| (sx / n as f64, sy / n as f64))
    }

    /// Bounding box `(x0, y0, x1, y1)`, all inclusive; `None` when empty.
    pub fn bbox(&self) -> Option<(usize, usize, usize, usize)> {
        let mut b: Option<(usize, usize, usize, usize)> = None;
        for (y, row) in self.data.chunks_exact(self.width.max(1)).enumerate() {
            let (Some(first), Some(last)) = (row.iter().position(|&v| v), row.iter().rposition(|&v| v)) else {
                continue;
            };
            b = Some(match b {
                None => (first, y, last, y),
                Some((x0, y0, x1, _)) => (x0.min(first), y0, x1.max(last), y),
            });
        }
        b
    }

    /// Whether any set pixel lies on the first or last row or column (the object is cut by
    /// the image edge, so its silhouette is incomplete).
    pub fn touches_border(&self) -> bool {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return false;
        }
        let rows = self.data[..w].iter().chain(&self.data[(h - 1) * w..]).any(|&b| b);
        rows || (0..h).any(|y| self.data[y * w] || self.data[y * w + w - 1])
    }

    /// Erosion by a disk of radius `k` px (offsets with dx² + dy² ≤ k²): a pixel stays set when
    /// no background pixel lies within distance k. As OpenCV's default border, pixels outside
    /// the image do not erode, so an object cut by the image edge keeps that edge.
    pub fn erode(&self, k: usize) -> Mask {
        if k == 0 {
            return self.clone();
        }
        let near_background = near(self, false, k);
        let data = self.data.iter().zip(&near_background).map(|(&b, &n)| b && !n).collect();
        Mask { width: self.width, height: self.height, data }
    }

    /// Dilation by a disk of radius `k` px (offsets with dx² + dy² ≤ k²): a pixel is set when a
    /// set pixel lies within distance k.
    pub fn dilate(&self, k: usize) -> Mask {
        if k == 0 {
            return self.clone();
        }
        Mask { width: self.width, height: self.height, data: near(self, true, k) }
    }

    /// Intersection over union with `other`; 1 when both are empty (they agree). Errors when
    /// the sizes differ.
    pub fn iou(&self, other: &Mask) -> Result<f64, SegmentationError> {
        if (self.width, self.height) != (other.width, other.height) {
            return Err(SegmentationError::SizeMismatch {
                what: "other mask",
                len: other.data.len(),
                width: self.width,
                height: self.height,
            });
        }
        let (mut inter, mut union) = (0usize, 0usize);
        for (&a, &b) in self.data.iter().zip(&other.data) {
            inter += (a && b) as usize;
            union += (a || b) as usize;
        }
        Ok(if union == 0 { 1.0 } else { inter as f64 / union as f64 })
    }
}

// Whether a pixel of value `target` lies within distance k: booleans for usual radii, exact
// distances (O(n) whatever k) beyond.
fn near(mask: &Mask, target: bool, k: usize) -> Vec<bool> {
    if k <= MAX_DISK_RADIUS {
        within_disk(mask, target, k)
    } else {
        sq_distance_within(mask, target, k.min(MAX_RADIUS)).iter().map(|&d| d != FAR).collect()
    }
}

fn check_len(what: &'static str, len: usize, width: usize, height: usize) -> Result<(), SegmentationError> {
    if width.checked_mul(height) == Some(len) {
        Ok(())
    } else {
        Err(SegmentationError::SizeMismatch { what, len, width, height })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;
    use std::time::Instant;

    fn rect(w: usize, h: usize, x0: usize, y0: usize, rw: usize, rh: usize) -> Mask {
        Mask::from_fn(w, h, |x, y| (x0..x0 + rw).contains(&x) && (y0..y0 + rh).contains(&y))
    }

    fn disc(w: usize, h: usize, cx: f64, cy: f64, r: f64) -> Mask {
        Mask::from_fn(w, h, |x, y| (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r)
    }

    #[test]
    fn basic_measures() {
        let m = rect(50, 40, 10, 5, 20, 8);
        assert_eq!(m.area(), 160);
        assert_eq!(m.bbox(), Some((10, 5, 29, 12)));
        let (cx, cy) = m.centroid().unwrap();
        assert!((cx - 19.5).abs() < 1e-12 && (cy - 8.5).abs() < 1e-12, "{cx} {cy}");
        assert!(!m.touches_border());
        assert!(rect(50, 40, 0, 5, 3, 3).touches_border());
        assert!(rect(50, 40, 47, 5, 3, 3).touches_border());
        assert!(rect(50, 40, 10, 37, 3, 3).touches_border());
        let e = Mask::empty(5, 5);
        assert_eq!((e.area(), e.centroid(), e.bbox(), e.touches_border()), (0, None, None, false));
    }

    #[test]
    fn constructors_check_sizes() {
        assert!(Mask::new(3, 2, vec![false; 6]).is_ok());
        let e = Mask::new(3, 2, vec![false; 5]).unwrap_err();
        assert_eq!(e, SegmentationError::SizeMismatch { what: "mask data", len: 5, width: 3, height: 2 });
        assert!(Mask::from_labels(&[0; 4], usize::MAX, 2, 0).is_err());
        let m = Mask::from_labels(&[0, 7, 7, 1, 7, 0], 3, 2, 7).unwrap();
        assert_eq!(m.data, vec![false, true, true, false, true, false]);
    }

    #[test]
    fn dilating_a_pixel_gives_a_disc() {
        for (k, exact) in [(1usize, 5usize), (2, 13), (3, 29), (5, 81), (10, 317), (30, 2821)] {
            let mut m = Mask::empty(101, 101);
            m.set(50, 50, true);
            let d = m.dilate(k);
            assert_eq!(d.area(), exact, "k={k}");
            let ratio = d.area() as f64 / (PI * (k * k) as f64);
            assert!((ratio - 1.0).abs() < if k >= 5 { 0.05 } else { 0.65 }, "k={k} ratio={ratio}");
            assert_eq!(d.bbox(), Some((50 - k, 50 - k, 50 + k, 50 + k)));
        }
    }

    #[test]
    fn erosion_removes_about_perimeter_times_k() {
        let m = rect(200, 150, 50, 40, 100, 60);
        for k in [1usize, 3, 5] {
            let e = m.erode(k);
            // A rectangle shrinks by exactly k on every side.
            assert_eq!(e.area(), (100 - 2 * k) * (60 - 2 * k), "k={k}");
            // About perimeter · k, less the four k × k corners counted twice.
            let removed = (m.area() - e.area()) as f64;
            let predicted = 320.0 * k as f64;
            assert!((removed / predicted - 1.0).abs() < 0.07, "k={k}: {removed} vs {predicted}");
            assert_eq!(removed, predicted - 4.0 * (k * k) as f64);
        }
        let d = disc(120, 120, 60.0, 60.0, 30.0);
        let e = d.erode(3);
        // perimeter · k less the curvature term π k², up to lattice effects.
        let removed = (d.area() - e.area()) as f64;
        let perimeter_k = 2.0 * PI * 30.0 * 3.0;
        let predicted = perimeter_k - PI * 9.0;
        assert!((removed - predicted).abs() / perimeter_k < 0.05, "{removed} vs {predicted}");
    }

    #[test]
    fn erosion_and_dilation_are_dual_and_border_does_not_erode() {
        let m = disc(80, 60, 10.0, 30.0, 25.0); // cut by the left edge
        let k = 4;
        let complement = |m: &Mask| Mask { data: m.data.iter().map(|b| !b).collect(), ..m.clone() };
        assert_eq!(m.erode(k), complement(&complement(&m).dilate(k)));
        // Column 0 is only eroded near the disc's own boundary, not by the image edge.
        assert!(m.erode(k).get(0, 30));
        assert_eq!(Mask::from_fn(10, 10, |_, _| true).erode(3).area(), 100);
        assert_eq!(Mask::empty(10, 10).dilate(3).area(), 0);
        // Huge radii saturate instead of overflowing.
        assert_eq!(m.erode(usize::MAX).area(), 0);
        assert_eq!(m.dilate(usize::MAX).area(), 80 * 60);
    }

    #[test]
    fn iou_values() {
        let a = rect(20, 20, 0, 0, 10, 10);
        let b = rect(20, 20, 5, 0, 10, 10);
        assert!((a.iou(&b).unwrap() - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(a.iou(&a).unwrap(), 1.0);
        assert_eq!(Mask::empty(3, 3).iou(&Mask::empty(3, 3)).unwrap(), 1.0);
        assert!(a.iou(&Mask::empty(3, 3)).is_err());
    }

    #[test]
    fn morphology_timing_1024x736() {
        let m = Mask::from_fn(1024, 736, |x, y| {
            let (dx, dy) = ((x as f64 - 500.0) / 300.0, (y as f64 - 380.0) / 200.0);
            dx * dx + dy * dy <= 1.0 || (x / 37 + y / 41) % 7 == 0
        });
        for k in [1usize, 3, 5] {
            let _ = m.erode(k); // warm up
            let t = Instant::now();
            let e = m.erode(k);
            let te = t.elapsed();
            let t = Instant::now();
            let d = m.dilate(k);
            let td = t.elapsed();
            println!(
                "1024x736 k={k}: erode {:.2} ms, dilate {:.2} ms (areas {} {} {})",
                te.as_secs_f64() * 1e3,
                td.as_secs_f64() * 1e3,
                e.area(),
                m.area(),
                d.area()
            );
            assert!(e.area() < m.area() && m.area() < d.area());
        }
    }
}
