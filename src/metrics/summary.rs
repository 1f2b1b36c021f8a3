//! Summaries of per-object results: descriptive statistics, success rates at a threshold,
//! and binomial confidence intervals for those rates.

use serde::{Deserialize, Serialize};

/// The two-sided 95 % standard-normal quantile, for [`wilson_interval`].
pub const Z_95: f64 = 1.959_963_984_540_054;

/// Descriptive statistics of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Population standard deviation (divides by `n`, as NumPy's default `ddof = 0`).
    pub std: f64,
    /// Median (mean of the two middle values when `n` is even).
    pub median: f64,
}

impl Stats {
    /// Statistics of `values`; all zeros when empty. Non-finite values propagate into
    /// `mean` and `std` (and sort last for the median), so a missing estimate stays visible.
    pub fn new(values: &[f64]) -> Self {
        let n = values.len();
        if n == 0 {
            return Stats::default();
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        // Two passes: avoids the cancellation of E[x²] − E[x]².
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        let mut sorted = values.to_vec();
        sorted.sort_unstable_by(f64::total_cmp);
        let median = if n % 2 == 1 { sorted[n / 2] } else { 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]) };
        Stats { n, mean, std: var.sqrt(), median }
    }
}

/// Fraction of `errors` strictly below `threshold` (same units as the errors); 0 when empty.
/// `NaN` errors count as failures.
pub fn success_rate(errors: &[f64], threshold: f64) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    errors.iter().filter(|&&e| e < threshold).count() as f64 / errors.len() as f64
}

/// BOP's MSSD thresholds, fractions of the object diameter: 0.05, 0.10, …, 0.50
/// (bop_toolkit `eval_bop19_pose.py`, `correct_th`).
pub const BOP_MSSD_THRESHOLDS: [f64; 10] = [0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50];

/// BOP's VSD correctness thresholds θ (error below θ is correct): 0.05, 0.10, …, 0.50.
pub const BOP_VSD_THRESHOLDS: [f64; 10] = [0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50];

/// BOP's MSPD thresholds, pixels for an image 640 px wide (scaled by width / 640): 5, 10, …, 50.
pub const BOP_MSPD_THRESHOLDS: [f64; 10] = [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0];

/// Average recall (BOP's AR for one error function): the mean over `thresholds` of the
/// fraction of `errors` strictly below each ([`success_rate`]; `NaN` errors, missing
/// estimates, are failures). 0 when empty.
pub fn average_recall(errors: &[f64], thresholds: &[f64]) -> f64 {
    if thresholds.is_empty() {
        return 0.0;
    }
    thresholds.iter().map(|&t| success_rate(errors, t)).sum::<f64>() / thresholds.len() as f64
}

/// Wilson score interval for a binomial proportion (Wilson, "Probable inference, the law of
/// succession, and statistical inference", JASA 1927).
///
/// `successes` out of `trials`, `z` the standard-normal quantile ([`Z_95`] for 95 %).
/// Returns `(lower, upper)` within `[0, 1]`; `(0, 1)` when `trials` is 0 (nothing is known).
/// Unlike the normal approximation it stays inside `[0, 1]` and is sensible at 0 or `trials` successes.
///
/// # Panics
/// If `successes > trials`.
pub fn wilson_interval(successes: usize, trials: usize, z: f64) -> (f64, f64) {
    assert!(successes <= trials, "wilson_interval: {successes} successes out of {trials} trials");
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    // Exact bounds at the edges, where centre ∓ half cancels only up to rounding.
    let lower = if successes == 0 { 0.0 } else { (centre - half).max(0.0) };
    let upper = if successes == trials { 1.0 } else { (centre + half).min(1.0) };
    (lower, upper)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_recall_of_known_errors() {
        // Errors 0.07, 0.22 and a missing one, thresholds 0.05 … 0.50: the first passes 9 of
        // 10 thresholds, the second 6, the third none: (9 + 6 + 0) / 30.
        let errors = [0.07, 0.22, f64::NAN];
        assert!((average_recall(&errors, &BOP_MSSD_THRESHOLDS) - 15.0 / 30.0).abs() < 1e-12);
        assert_eq!(average_recall(&[], &BOP_MSSD_THRESHOLDS), 0.0);
        assert_eq!(average_recall(&[1.0], &[]), 0.0);
    }

    #[test]
    fn stats_of_known_array() {
        // NumPy: mean 5, std 2 (ddof = 0), median 4.5.
        let s = Stats::new(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(s.n, 8);
        assert!((s.mean - 5.0).abs() < 1e-15);
        assert!((s.std - 2.0).abs() < 1e-15);
        assert_eq!(s.median, 4.5);
        // Odd length, unsorted input.
        let s = Stats::new(&[3.0, 1.0, 2.0]);
        assert_eq!(s.median, 2.0);
        assert!((s.std - (2.0f64 / 3.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn stats_of_empty_is_zero() {
        assert_eq!(Stats::new(&[]), Stats { n: 0, mean: 0.0, std: 0.0, median: 0.0 });
    }

    #[test]
    fn success_rate_is_strict() {
        let e = [0.001, 0.002, 0.01, 0.02, f64::NAN];
        assert_eq!(success_rate(&e, 0.01), 0.4);
        assert_eq!(success_rate(&e, 1.0), 0.8);
        assert_eq!(success_rate(&[], 0.01), 0.0);
    }

    #[test]
    fn wilson_matches_textbook() {
        // 8/10 at 95 %: the textbook Wilson interval [0.4902, 0.9433].
        let (lo, hi) = wilson_interval(8, 10, 1.959964);
        assert!((lo - 0.4902).abs() < 1e-4, "{lo}");
        assert!((hi - 0.9433).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson_interval(0, 20, Z_95);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.16113).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson_interval(20, 20, Z_95);
        assert!((lo - (1.0 - 0.16113)).abs() < 1e-4 && hi == 1.0);
        assert_eq!(wilson_interval(0, 0, Z_95), (0.0, 1.0));
    }
}
