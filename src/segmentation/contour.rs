//! Outer contours (Suzuki & Abe 1985 border following, as OpenCV's `findContours` with
//! `RETR_EXTERNAL` and `CHAIN_APPROX_NONE`) and the polar shape signature r(φ).
//!
//! Orientation: a contour starts at the component's top-left-most pixel (smallest y, then
//! smallest x) and runs counter-clockwise as seen on screen (x right, y down): from a
//! rectangle's top-left corner it goes down the left side first, as OpenCV's outer contours
//! do. Its shoelace area in image coordinates is therefore negative (clockwise in a y-up
//! frame).
//!
//! Angles: φ is measured from +x towards +y, i.e. clockwise on screen because y points down,
//! in [0, 2π).

use std::f64::consts::{PI, TAU};

use super::components::label_components;
use super::mask::Mask;

/// 8-neighbour steps, OpenCV's chain-code order: 0 = E, 1 = NE, 2 = N, 3 = NW, 4 = W, 5 = SW,
/// 6 = S, 7 = SE. Increasing index turns counter-clockwise on screen.
const STEPS: [(i32, i32); 8] = [(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)];

/// The outer boundary of the largest 8-connected component of `mask` (ties: the component
/// that comes first in raster order), pixel by pixel, as pixel coordinates (x, y).
///
/// Starts at the component's top-left-most pixel and runs counter-clockwise on screen (see
/// the module docs). Consecutive points (and last → first) are 8-neighbours; a pixel is
/// repeated when the boundary passes it twice (a one-pixel-wide line is traced there and
/// back). Holes are ignored. Pixels outside the image count as background. `None` when the
/// mask is empty or larger than `i32` coordinates allow.
pub fn outer_contour(mask: &Mask) -> Option<Vec<(i32, i32)>> {
    let (w, h) = (mask.width, mask.height);
    if i32::try_from(w).is_err() || i32::try_from(h).is_err() {
        return None;
    }
    let labeling = label_components(mask);
    let c = labeling.components.first()?;
    let label = c.label;
    let inside = |(x, y): (i32, i32)| {
        x >= 0
            && y >= 0
            && (x as usize) < w
            && (y as usize) < h
            && labeling.labels[y as usize * w + x as usize] == label
    };
    let start = ((c.first_pixel % w) as i32, (c.first_pixel / w) as i32);
    Some(follow_outer_border(start, inside))
}

fn step(p: (i32, i32), dir: usize) -> (i32, i32) {
    (p.0 + STEPS[dir].0, p.1 + STEPS[dir].1)
}

// Suzuki & Abe, step 3, for an outer border: `start`'s west neighbour is background.
fn follow_outer_border(start: (i32, i32), inside: impl Fn((i32, i32)) -> bool) -> Vec<(i32, i32)> {
    // (3.1) Clockwise from the west neighbour, the first pixel of the component.
    let Some(first_dir) = (0..8).map(|i| (4 + 8 - i) % 8).find(|&d| inside(step(start, d))) else {
        return vec![start]; // an isolated pixel
    };
    let p1 = step(start, first_dir);
    let mut contour = vec![start];
    let (mut p3, mut back) = (start, first_dir);
    loop {
        // (3.3) Counter-clockwise from the pixel after the one we came from. It always
        // finds one: at worst the pixel we came from (8 steps on).
        let d4 = (1..=8).map(|i| (back + i) % 8).find(|&d| inside(step(p3, d))).unwrap_or(back);
        let p4 = step(p3, d4);
        // (3.5) Back at the start, entering it the way the trace will leave it again.
        if p4 == start && p3 == p1 {
            break;
        }
        contour.push(p4);
        back = (d4 + 4) % 8;
        p3 = p4;
    }
    contour
}

/// The shape signature r(φ): distance from `center` to the contour along the ray at angle
/// φ_k = 2πk / `samples`, k = 0..samples, φ measured from +x towards +y (clockwise on screen,
/// y down).
///
/// The closed contour (last point joins the first) is walked in polar coordinates around
/// `center`; between consecutive points r is linearly interpolated in φ over the shorter
/// angular arc (the unwrapped angle). Where the contour crosses a ray more than once (a shape
/// not star-shaped about `center`), the largest distance wins (outer envelope). Angles no part
/// of the contour reaches (a centre outside the shape) get 0. Empty when `samples` is 0; all
/// zeros for an empty contour.
pub fn polar_signature(contour: &[(i32, i32)], center: (f64, f64), samples: usize) -> Vec<f64> {
    let mut r = vec![0.0f64; samples];
    if samples == 0 || contour.is_empty() {
        return r;
    }
    let dphi = TAU / samples as f64;
    // Rounding slack so a contour point exactly on a sample angle is never missed.
    let slack = 1e-9;
    let polar: Vec<(f64, f64)> = contour
        .iter()
        .map(|&(x, y)| {
            let (dx, dy) = (x as f64 - center.0, y as f64 - center.1);
            (dy.atan2(dx).rem_euclid(TAU), dx.hypot(dy))
        })
        .collect();
    let n = polar.len();
    for i in 0..n {
        let (mut pa, ra) = polar[i];
        let (mut pb, rb) = polar[(i + 1) % n];
        // A point on the centre has no angle; it takes its neighbour's.
        if ra < 1e-12 {
            pa = pb;
        }
        if rb < 1e-12 {
            pb = pa;
        }
        let d = (pb - pa + PI).rem_euclid(TAU) - PI;
        let (from, span, r0, r1) = if d >= 0.0 { (pa, d, ra, rb) } else { (pb, -d, rb, ra) };
        if !(from.is_finite() && span.is_finite()) {
            continue;
        }
        let k0 = ((from - slack) / dphi).ceil() as i64;
        let k1 = ((from + span + slack) / dphi).floor() as i64;
        for k in k0..=k1 {
            let t = if span > 0.0 { ((k as f64 * dphi - from) / span).clamp(0.0, 1.0) } else { 0.0 };
            let rk = r0 + t * (r1 - r0);
            let slot = &mut r[k.rem_euclid(samples as i64) as usize];
            *slot = slot.max(rk);
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmentation::components::largest_component;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::{HashSet, VecDeque};

    fn rect(w: usize, h: usize, x0: usize, y0: usize, rw: usize, rh: usize) -> Mask {
        Mask::from_fn(w, h, |x, y| (x0..x0 + rw).contains(&x) && (y0..y0 + rh).contains(&y))
    }

    fn signed_area(c: &[(i32, i32)]) -> f64 {
        let n = c.len();
        (0..n).map(|i| (c[i].0 * c[(i + 1) % n].1 - c[(i + 1) % n].0 * c[i].1) as f64).sum::<f64>() / 2.0
    }

    fn assert_chain(c: &[(i32, i32)]) {
        let n = c.len();
        for i in 0..n {
            let (a, b) = (c[i], c[(i + 1) % n]);
            let (dx, dy) = ((a.0 - b.0).abs(), (a.1 - b.1).abs());
            assert!(n == 1 || (dx <= 1 && dy <= 1 && (dx, dy) != (0, 0)), "{a:?} -> {b:?} at {i}");
        }
    }

    #[test]
    fn filled_rectangle() {
        let m = rect(40, 20, 5, 3, 20, 10);
        let c = outer_contour(&m).unwrap();
        assert_eq!(c.len(), 2 * (20 + 10) - 4);
        assert_eq!(c[0], (5, 3));
        // Down the left side first: counter-clockwise on screen.
        assert_eq!(c[1], (5, 4));
        assert_eq!(c[9], (5, 12));
        assert_eq!(c[10], (6, 12));
        assert_eq!(*c.last().unwrap(), (6, 3));
        assert_eq!(signed_area(&c), -(19.0 * 9.0));
        assert_eq!(c.iter().collect::<HashSet<_>>().len(), c.len());
        assert!(c.iter().all(|&(x, y)| x == 5 || x == 24 || y == 3 || y == 12));
        assert_chain(&c);
    }

    #[test]
    fn single_pixel_and_thin_lines() {
        let mut m = Mask::empty(7, 5);
        m.set(3, 2, true);
        assert_eq!(outer_contour(&m).unwrap(), vec![(3, 2)]);

        let line = rect(7, 5, 1, 2, 5, 1);
        let c = outer_contour(&line).unwrap();
        assert_eq!(c, vec![(1, 2), (2, 2), (3, 2), (4, 2), (5, 2), (4, 2), (3, 2), (2, 2)]);

        let column = rect(7, 5, 3, 0, 1, 5);
        assert_eq!(
            outer_contour(&column).unwrap(),
            vec![(3, 0), (3, 1), (3, 2), (3, 3), (3, 4), (3, 3), (3, 2), (3, 1)]
        );

        let diag = Mask::from_fn(6, 6, |x, y| x == y && x < 4);
        assert_eq!(outer_contour(&diag).unwrap(), vec![(0, 0), (1, 1), (2, 2), (3, 3), (2, 2), (1, 1)]);

        let pair = rect(4, 4, 1, 1, 2, 1);
        assert_eq!(outer_contour(&pair).unwrap(), vec![(1, 1), (2, 1)]);
    }

    #[test]
    fn touching_the_border_and_empty() {
        let full = Mask::from_fn(10, 6, |_, _| true);
        let c = outer_contour(&full).unwrap();
        assert_eq!(c.len(), 2 * (10 + 6) - 4);
        assert_eq!((c[0], c[1]), ((0, 0), (0, 1)));
        assert!(c.iter().all(|&(x, y)| (0..10).contains(&x) && (0..6).contains(&y)));
        assert_eq!(outer_contour(&Mask::empty(4, 4)), None);
        assert_eq!(outer_contour(&Mask::empty(0, 0)), None);
    }

    #[test]
    fn largest_component_only_and_holes_ignored() {
        // A 9×9 ring (hole inside) and a small 2×2 blob.
        let m = Mask::from_fn(20, 12, |x, y| {
            let ring = (1..10).contains(&x) && (1..10).contains(&y) && !((4..7).contains(&x) && (4..7).contains(&y));
            ring || ((15..17).contains(&x) && (2..4).contains(&y))
        });
        let c = outer_contour(&m).unwrap();
        assert_eq!(c.len(), 32);
        assert_eq!(c[0], (1, 1));
        assert!(c.iter().all(|&(x, y)| x == 1 || x == 9 || y == 1 || y == 9));
    }

    // Every component pixel 4-adjacent to the outside background lies on the outer contour, and
    // nothing else does.
    #[test]
    fn contour_is_the_outer_boundary_of_random_blobs() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..40 {
            let (w, h) = (rng.random_range(3..30), rng.random_range(3..30));
            let p = rng.random_range(0.3..0.8);
            let m = Mask::from_fn(w, h, |_, _| rng.random_bool(p));
            let Some(comp) = largest_component(&m) else { continue };
            let c = outer_contour(&m).unwrap();
            assert_chain(&c);
            assert!(signed_area(&c) <= 0.0);
            // Background 4-connected to the outside, on a 1-pixel padded grid.
            let (pw, ph) = (w as i32 + 2, h as i32 + 2);
            let bg = |x: i32, y: i32| !comp.get((x - 1) as usize, (y - 1) as usize) || x == 0 || y == 0;
            let mut outside = HashSet::from([(0, 0)]);
            let mut queue = VecDeque::from([(0, 0)]);
            while let Some((x, y)) = queue.pop_front() {
                for (nx, ny) in [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)] {
                    if (0..pw).contains(&nx) && (0..ph).contains(&ny) && bg(nx, ny) && outside.insert((nx, ny)) {
                        queue.push_back((nx, ny));
                    }
                }
            }
            let expected: HashSet<(i32, i32)> = (0..h as i32)
                .flat_map(|y| (0..w as i32).map(move |x| (x, y)))
                .filter(|&(x, y)| comp.get(x as usize, y as usize))
                .filter(|&(x, y)| {
                    [(1, 0), (-1, 0), (0, 1), (0, -1)]
                        .iter()
                        .any(|(dx, dy)| outside.contains(&(x + 1 + dx, y + 1 + dy)))
                })
                .collect();
            let got: HashSet<(i32, i32)> = c.iter().copied().collect();
            assert_eq!(got, expected, "{w}x{h}");
        }
    }

    fn disc(w: usize, h: usize, cx: f64, cy: f64, r: f64) -> Mask {
        Mask::from_fn(w, h, |x, y| (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r)
    }

    #[test]
    fn disc_signature_is_constant() {
        let m = disc(120, 110, 60.3, 54.6, 40.0);
        let c = outer_contour(&m).unwrap();
        let center = m.centroid().unwrap();
        let s = polar_signature(&c, center, 360);
        assert_eq!(s.len(), 360);
        for (k, &r) in s.iter().enumerate() {
            assert!((r - 40.0).abs() < 1.0, "r({k}°) = {r}");
        }
    }

    #[test]
    fn signature_angle_convention() {
        // A wide bar to the right of centre and a short one below it (image y down).
        let m = Mask::from_fn(100, 100, |x, y| {
            ((50..=90).contains(&x) && (48..=52).contains(&y)) || ((48..=52).contains(&x) && (50..=70).contains(&y))
        });
        let c = outer_contour(&m).unwrap();
        let s = polar_signature(&c, (50.0, 50.0), 4);
        assert!((s[0] - 40.0).abs() < 1e-9, "{s:?}"); // φ = 0: +x
        assert!((s[1] - 20.0).abs() < 1e-9, "{s:?}"); // φ = π/2: +y, down on screen
    }

    #[test]
    fn signature_takes_the_outer_envelope() {
        // A U shape open upwards, centre at the bottom of its well: sideways rays cross the
        // inner and outer walls and take the outer one; the ray up the well meets nothing.
        let m = Mask::from_fn(60, 60, |x, y| {
            (10..=50).contains(&x) && (10..=50).contains(&y) && !((20..=40).contains(&x) && y < 40)
        });
        let c = outer_contour(&m).unwrap();
        let s = polar_signature(&c, (30.0, 39.0), 4);
        assert!((s[0] - 20.0).abs() < 1e-9, "{s:?}");
        assert!((s[2] - 20.0).abs() < 1e-9, "{s:?}");
        assert!((s[1] - 11.0).abs() < 1e-9, "{s:?}");
        assert_eq!(s[3], 0.0, "{s:?}");
    }

    #[test]
    fn rotated_rectangle_signature_is_a_circular_shift() {
        let samples = 360usize;
        let (cx, cy) = (100.0, 100.0);
        let rotated_rect = |theta: f64| {
            let (s, c) = theta.sin_cos();
            Mask::from_fn(200, 200, |x, y| {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                // Rotate the pixel back by θ (φ sense: +x towards +y) into the rectangle frame.
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                u.abs() <= 60.0 && v.abs() <= 22.0
            })
        };
        let signature = |m: &Mask| polar_signature(&outer_contour(m).unwrap(), m.centroid().unwrap(), samples);
        let base = signature(&rotated_rect(0.0));
        for deg in [25.0f64, 70.0, 137.0] {
            let rot = signature(&rotated_rect(deg.to_radians()));
            // rot(φ) = base(φ − θ): find the shift minimising the squared difference.
            let cost = |shift: usize| {
                (0..samples).map(|k| (rot[k] - base[(k + samples - shift) % samples]).powi(2)).sum::<f64>()
            };
            let best = (0..samples).min_by(|&a, &b| cost(a).total_cmp(&cost(b))).unwrap();
            // The rectangle is symmetric under a half turn, so compare modulo 180°.
            let expected = deg / (360.0 / samples as f64);
            let err = (best as f64 - expected).rem_euclid(180.0);
            let err = err.min(180.0 - err);
            assert!(err <= 1.0, "θ = {deg}°: best shift {best}, expected {expected}");
        }
    }

    #[test]
    fn degenerate_signatures() {
        assert!(polar_signature(&[(1, 1)], (0.0, 0.0), 0).is_empty());
        assert_eq!(polar_signature(&[], (0.0, 0.0), 3), vec![0.0; 3]);
        // A single point on the +x axis: only φ = 0 sees it.
        assert_eq!(polar_signature(&[(5, 0)], (0.0, 0.0), 4), vec![5.0, 0.0, 0.0, 0.0]);
        assert_eq!(polar_signature(&[(0, 0)], (0.0, 0.0), 2), vec![0.0, 0.0]);
        let nan = polar_signature(&[(0, 0), (1, 0)], (f64::NAN, 0.0), 4);
        assert_eq!(nan.len(), 4);
    }
}
