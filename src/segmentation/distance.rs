//! Truncated exact Euclidean distance transform, shared by morphology and the noise model.
//!
//! Separable: a row pass gives the horizontal distance to the nearest target pixel, then a
//! column pass combines rows. For small radii the column pass is a brute-force minimum over
//! the 2r+1 rows in reach (a vectorised loop, the fast path for k ≈ 1–10 px); for large radii
//! it is Felzenszwalb & Huttenlocher's lower envelope of parabolas, O(n) whatever the radius.

use super::mask::Mask;

/// Returned for pixels farther than the radius from any target pixel (or when there is none).
pub(crate) const FAR: u32 = u32::MAX;

/// Largest radius honoured; 65535² still fits in a `u32`.
pub(crate) const MAX_RADIUS: usize = 65_535;

/// Above this radius the column pass switches from brute force to the parabola envelope.
const BRUTE_FORCE_MAX_RADIUS: usize = 24;

/// Squared distance from every pixel to the nearest pixel whose value is `target`, exact when
/// it is at most `radius²` and [`FAR`] otherwise. Pixels outside the image are not targets.
pub(crate) fn sq_distance_within(mask: &Mask, target: bool, radius: usize) -> Vec<u32> {
    let (w, h) = (mask.width, mask.height);
    let r = radius.min(MAX_RADIUS).min(w + h);
    let r2 = (r * r) as u32;
    if r <= BRUTE_FORCE_MAX_RADIUS {
        columns_brute_force(&row_sq_distances(mask, target, r, BIG), w, h, r)
    } else {
        let d = columns_envelope(&row_sq_distances(mask, target, r, FAR), w, h);
        d.into_iter().map(|d| if d <= r2 { d } else { FAR }).collect()
    }
}

/// Largest radius [`within_disk`] accepts (horizontal distances are counted in a `u8`).
pub(crate) const MAX_DISK_RADIUS: usize = 254;

/// Per pixel: whether a pixel whose value is `target` lies within distance `k` (the disk
/// dx² + dy² ≤ k²), for `k ≤ MAX_DISK_RADIUS`. Pixels outside the image are not targets.
///
/// The same separable scheme as [`sq_distance_within`], with booleans: a pixel is reached when
/// some row y + dy has a target within the disk's half-width floor(√(k² − dy²)) horizontally.
/// On bytes this vectorises well, the fast path for morphology.
pub(crate) fn within_disk(mask: &Mask, target: bool, k: usize) -> Vec<bool> {
    let (w, h) = (mask.width, mask.height);
    let k = k.min(MAX_DISK_RADIUS);
    let cap = (k + 1) as u8;
    let mut rows = vec![cap; mask.data.len()];
    for (row, dst) in mask.data.chunks_exact(w.max(1)).zip(rows.chunks_exact_mut(w.max(1))) {
        let mut d = cap;
        for (o, &v) in dst.iter_mut().zip(row) {
            d = if v == target { 0 } else { d.saturating_add(1).min(cap) };
            *o = d;
        }
        d = cap;
        for (o, &v) in dst.iter_mut().zip(row).rev() {
            d = if v == target { 0 } else { d.saturating_add(1).min(cap) };
            *o = (*o).min(d);
        }
    }
    let half_width: Vec<u8> = (0..=k).map(|dy| ((k * k - dy * dy) as f64).sqrt().floor() as u8).collect();
    let mut out = vec![false; mask.data.len()];
    for y in 0..h {
        let acc = &mut out[y * w..(y + 1) * w];
        for yy in y.saturating_sub(k)..=(y + k).min(h - 1) {
            let limit = half_width[yy.abs_diff(y)];
            let src = &rows[yy * w..(yy + 1) * w];
            for (a, &d) in acc.iter_mut().zip(src) {
                *a |= d <= limit;
            }
        }
    }
    out
}

// A "far" sentinel for the brute-force pass: adding r² ≤ 24² cannot overflow it, so the inner
// loop needs no saturation and vectorises.
const BIG: u32 = 1 << 30;

// Squared horizontal distance to the nearest target in the row, or `far` beyond `r`.
fn row_sq_distances(mask: &Mask, target: bool, r: usize, far: u32) -> Vec<u32> {
    let w = mask.width;
    let mut out = vec![far; mask.data.len()];
    // Distances are counted up to r + 1 only, so the counter never overflows.
    let cap = r as u32 + 1;
    for (row, dst) in mask.data.chunks_exact(w.max(1)).zip(out.chunks_exact_mut(w.max(1))) {
        let mut d = cap;
        for (o, &v) in dst.iter_mut().zip(row) {
            d = if v == target { 0 } else { (d + 1).min(cap) };
            *o = d;
        }
        d = cap;
        for (o, &v) in dst.iter_mut().zip(row).rev() {
            d = if v == target { 0 } else { (d + 1).min(cap) };
            let m = (*o).min(d);
            *o = if m < cap { m * m } else { far };
        }
    }
    out
}

fn columns_brute_force(rows: &[u32], w: usize, h: usize, r: usize) -> Vec<u32> {
    let r2 = (r * r) as u32;
    let mut out = rows.to_vec();
    for y in 0..h {
        let best = &mut out[y * w..(y + 1) * w];
        for dy in 1..=r.min(h) {
            let add = (dy * dy) as u32;
            for yy in [y.checked_sub(dy), (y + dy < h).then_some(y + dy)].into_iter().flatten() {
                let src = &rows[yy * w..(yy + 1) * w];
                for (b, &s) in best.iter_mut().zip(src) {
                    *b = (*b).min(s + add);
                }
            }
        }
        for b in best.iter_mut() {
            if *b > r2 {
                *b = FAR;
            }
        }
    }
    out
}

fn columns_envelope(rows: &[u32], w: usize, h: usize) -> Vec<u32> {
    let mut out = vec![FAR; rows.len()];
    let mut f = vec![0f64; h];
    let mut v = vec![0usize; h];
    let mut z = vec![0f64; h + 1];
    for x in 0..w {
        // Only finite samples enter the envelope; a column without any stays FAR.
        let mut k = usize::MAX;
        for y in 0..h {
            let d = rows[y * w + x];
            if d == FAR {
                continue;
            }
            f[y] = d as f64;
            let fy = f[y] + (y * y) as f64;
            loop {
                if k == usize::MAX {
                    k = 0;
                    v[0] = y;
                    z[0] = f64::NEG_INFINITY;
                    z[1] = f64::INFINITY;
                    break;
                }
                let q = v[k];
                let s = (fy - (f[q] + (q * q) as f64)) / (2.0 * (y as f64 - q as f64));
                if s <= z[k] {
                    if k == 0 {
                        k = usize::MAX;
                    } else {
                        k -= 1;
                    }
                    continue;
                }
                k += 1;
                v[k] = y;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
        if k == usize::MAX {
            continue;
        }
        let mut j = 0;
        for y in 0..h {
            while z[j + 1] < y as f64 {
                j += 1;
            }
            let q = v[j];
            let dy = y.abs_diff(q) as u64;
            let d = dy * dy + f[q] as u64;
            out[y * w + x] = u32::try_from(d).unwrap_or(FAR);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn naive(mask: &Mask, target: bool, r: usize) -> Vec<u32> {
        let (w, h) = (mask.width as i64, mask.height as i64);
        let mut out = vec![FAR; mask.data.len()];
        for y in 0..h {
            for x in 0..w {
                let mut best = u64::MAX;
                for yy in 0..h {
                    for xx in 0..w {
                        if mask.data[(yy * w + xx) as usize] == target {
                            best = best.min(((x - xx).pow(2) + (y - yy).pow(2)) as u64);
                        }
                    }
                }
                if best <= (r * r) as u64 {
                    out[(y * w + x) as usize] = best as u32;
                }
            }
        }
        out
    }

    #[test]
    fn disk_test_matches_distances() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for &(w, h, p) in &[(37usize, 23usize, 0.02f64), (20, 41, 0.2), (1, 9, 0.3), (9, 1, 0.3), (30, 30, 0.0)] {
            let m = Mask::from_fn(w, h, |_, _| rng.random_bool(p));
            for k in [0, 1, 2, 3, 5, 7, 30, 300] {
                for target in [true, false] {
                    let want: Vec<bool> = naive(&m, target, k).iter().map(|&d| d != FAR).collect();
                    assert_eq!(within_disk(&m, target, k), want, "{w}x{h} k={k} t={target}");
                }
            }
        }
    }

    #[test]
    fn both_column_passes_match_brute_force_reference() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &(w, h, p) in &[(37usize, 23usize, 0.02f64), (20, 41, 0.2), (1, 9, 0.3), (9, 1, 0.3), (30, 30, 0.0)] {
            let m = Mask::from_fn(w, h, |_, _| rng.random_bool(p));
            for r in [0, 1, 3, 7, 30, 100] {
                for target in [true, false] {
                    assert_eq!(sq_distance_within(&m, target, r), naive(&m, target, r), "{w}x{h} r={r} t={target}");
                }
            }
        }
    }
}
