//! Logistic regression of a binary outcome on one covariate (grasp success on ADD-S / D),
//! fitted by Firth's bias-reduced maximum likelihood (Firth 1993; R's `logistf`): unlike plain
//! maximum likelihood it stays finite when the outcomes are perfectly separated, which small
//! grasp experiments often are, and it matches maximum likelihood as the sample grows.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// A fitted P(y = 1 | x) = σ(intercept + slope · x).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogisticFit {
    /// β₀.
    pub intercept: f64,
    /// β₁.
    pub slope: f64,
    /// Standard error of β₀ (from the inverse Fisher information).
    pub intercept_se: f64,
    /// Standard error of β₁.
    pub slope_se: f64,
    /// The x at which P = 0.5 (−β₀ / β₁), when the slope is not zero.
    pub x50: Option<f64>,
    /// Its standard error (delta method).
    pub x50_se: Option<f64>,
    /// Observations.
    pub n: usize,
    /// Newton iterations used.
    pub iterations: usize,
}

impl LogisticFit {
    /// P(y = 1) at `x`.
    pub fn probability(&self, x: f64) -> f64 {
        sigmoid(self.intercept + self.slope * x)
    }
}

fn sigmoid(t: f64) -> f64 {
    1.0 / (1.0 + (-t).exp())
}

/// Fits `ys` on `xs` (paired); `None` with fewer than 3 observations, a constant covariate or
/// no convergence.
pub fn fit_logistic(xs: &[f64], ys: &[bool]) -> Option<LogisticFit> {
    let n = xs.len().min(ys.len());
    if n < 3 {
        return None;
    }
    let (lo, hi) = xs[..n].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    if !(hi - lo > 1e-12) || !xs[..n].iter().all(|x| x.is_finite()) {
        return None;
    }
    // Centre and scale x so the Newton steps are well conditioned; map back at the end.
    let (mean, scale) = (xs[..n].iter().sum::<f64>() / n as f64, hi - lo);
    let z: Vec<f64> = xs[..n].iter().map(|x| (x - mean) / scale).collect();
    let mut beta = Vector2::zeros();
    let mut iterations = 0;
    let mut converged = false;
    let mut current = penalised_loglik(&z, &ys[..n], &beta)?;
    for it in 0..200 {
        iterations = it + 1;
        let (info, score) = penalised_score(&z, &ys[..n], &beta)?;
        let mut step = info.try_inverse()? * score;
        if step.norm() > 5.0 {
            step *= 5.0 / step.norm();
        }
        // Step halving keeps every iterate uphill on the penalised likelihood.
        let mut next = beta + step;
        let mut value = penalised_loglik(&z, &ys[..n], &next)?;
        let mut halvings = 0;
        while value < current - 1e-12 && halvings < 40 {
            step *= 0.5;
            next = beta + step;
            value = penalised_loglik(&z, &ys[..n], &next)?;
            halvings += 1;
        }
        beta = next;
        let gained = value - current;
        current = value;
        if step.norm() < 1e-9 || (gained.abs() < 1e-13 && score.norm() < 1e-6) {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    let (info, _) = penalised_score(&z, &ys[..n], &beta)?;
    let cov_z = info.try_inverse()?;
    // β (original x) = A β (scaled): slope = b1 / s, intercept = b0 − b1 m / s.
    let a = Matrix2::new(1.0, -mean / scale, 0.0, 1.0 / scale);
    let b = a * beta;
    let cov = a * cov_z * a.transpose();
    let (intercept, slope) = (b[0], b[1]);
    let (x50, x50_se) = if slope.abs() > 1e-12 {
        let g = Vector2::new(-1.0 / slope, intercept / (slope * slope));
        (Some(-intercept / slope), Some((g.transpose() * cov * g)[0].max(0.0).sqrt()))
    } else {
        (None, None)
    };
    Some(LogisticFit {
        intercept,
        slope,
        intercept_se: cov[(0, 0)].max(0.0).sqrt(),
        slope_se: cov[(1, 1)].max(0.0).sqrt(),
        x50,
        x50_se,
        n,
        iterations,
    })
}

/// Log-likelihood plus Firth's penalty ½ log det I(β).
fn penalised_loglik(z: &[f64], ys: &[bool], beta: &Vector2<f64>) -> Option<f64> {
    let mut info = Matrix2::zeros();
    let mut ll = 0.0;
    for (&x, &y) in z.iter().zip(ys) {
        let t = beta[0] + beta[1] * x;
        // log σ(t) and log(1 − σ(t)) without overflow.
        let log_p = if t < -30.0 { t } else { -(-t).exp().ln_1p() };
        let log_q = if t > 30.0 { -t } else { -t.exp().ln_1p() };
        ll += if y { log_p } else { log_q };
        let p = sigmoid(t);
        let row = Vector2::new(1.0, x);
        info += row * row.transpose() * (p * (1.0 - p));
    }
    let det = info.determinant();
    (det > 0.0).then(|| ll + 0.5 * det.ln())
}

/// Fisher information and Firth's modified score at `beta`.
fn penalised_score(z: &[f64], ys: &[bool], beta: &Vector2<f64>) -> Option<(Matrix2<f64>, Vector2<f64>)> {
    let mut info = Matrix2::zeros();
    let p: Vec<f64> = z.iter().map(|&x| sigmoid(beta[0] + beta[1] * x)).collect();
    for (&x, &pi) in z.iter().zip(&p) {
        let row = Vector2::new(1.0, x);
        info += row * row.transpose() * (pi * (1.0 - pi));
    }
    let inv = info.try_inverse()?;
    let mut score = Vector2::zeros();
    for ((&x, &pi), &y) in z.iter().zip(&p).zip(ys) {
        let row = Vector2::new(1.0, x);
        let leverage = pi * (1.0 - pi) * (row.transpose() * inv * row)[0];
        score += row * ((y as u8 as f64) - pi + leverage * (0.5 - pi));
    }
    Some((info, score))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separated_outcomes_give_a_finite_fit() {
        let xs = [0.01, 0.02, 0.03, 0.2, 0.3, 0.4];
        let ys = [true, true, true, false, false, false];
        let f = fit_logistic(&xs, &ys).expect("Firth's fit exists under separation");
        assert!(f.slope < 0.0 && f.slope.is_finite());
        let x50 = f.x50.unwrap();
        assert!(x50 > 0.03 && x50 < 0.2, "x50 {x50}");
    }

    #[test]
    fn degenerate_input_has_no_fit() {
        assert!(fit_logistic(&[0.1, 0.1, 0.1], &[true, false, true]).is_none());
        assert!(fit_logistic(&[0.1, 0.2], &[true, false]).is_none());
    }
}

#[cfg(test)]
mod recovery {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn recovers_known_coefficients() {
        // P(success) = σ(3 − 40 x): 50 % at x = 7.5 %.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (b0, b1) = (3.0, -40.0);
        let xs: Vec<f64> = (0..20_000).map(|_| rng.random_range(0.0..0.3)).collect();
        let ys: Vec<bool> = xs.iter().map(|&x| rng.random_bool(sigmoid(b0 + b1 * x))).collect();
        let f = fit_logistic(&xs, &ys).expect("fit");
        assert!((f.intercept - b0).abs() < 3.0 * f.intercept_se, "β₀ {} ± {}", f.intercept, f.intercept_se);
        assert!((f.slope - b1).abs() < 3.0 * f.slope_se, "β₁ {} ± {}", f.slope, f.slope_se);
        let x50 = f.x50.unwrap();
        assert!((x50 - 0.075).abs() < 3.0 * f.x50_se.unwrap(), "x50 {x50}");
        assert!(f.slope_se < 2.0, "20 000 samples pin the slope down: se {}", f.slope_se);
    }

    #[test]
    fn small_mixed_sample_converges() {
        let xs = [0.0148, 0.0143, 0.0013, 0.0010, 0.0107, 0.0106, 0.0019, 0.0008, 0.0143, 0.0927];
        let ys = [true, true, true, true, true, true, false, false, true, false];
        let f = fit_logistic(&xs, &ys).expect("fit");
        assert!(f.slope < 0.0);
    }
}
