//! 2D shape matching: for every template, the circular shift of its polar signature with the
//! best correlation coefficient against the observed one. The shift is θ3; the cost 1 − r.

use rayon::prelude::*;
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

use super::templates::TemplateSet;

/// The best in-plane alignment of one template.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignatureMatch {
    /// Template index.
    pub template: usize,
    /// Best circular shift, samples.
    pub shift: usize,
    /// θ3: the in-plane rotation (radians, about the optical axis, x towards y) that turns the
    /// template's silhouette into the observed one.
    pub theta3: f64,
    /// Correlation coefficient at that shift.
    pub correlation: f64,
}

impl SignatureMatch {
    /// The paper's matching cost.
    pub fn cost(&self) -> f64 {
        1.0 - self.correlation
    }
}

/// Circular cross-correlation `c[k] = Σ_i obs[i + k] · tmpl[i]` for every k, by FFT.
pub fn circular_correlation(observed: &[f64], template_conj_spectrum: &[Complex<f64>]) -> Vec<f64> {
    let n = observed.len();
    let mut planner = FftPlanner::new();
    let mut a: Vec<Complex<f64>> = observed.iter().map(|&x| Complex::new(x, 0.0)).collect();
    planner.plan_fft_forward(n).process(&mut a);
    for (x, t) in a.iter_mut().zip(template_conj_spectrum) {
        *x *= t;
    }
    planner.plan_fft_inverse(n).process(&mut a);
    a.into_iter().map(|c| c.re / n as f64).collect()
}

/// Best shift of every template against the observed (normalised) signature, best first.
/// Ties keep template order, so the result is deterministic.
pub fn match_templates(observed: &[f64], set: &TemplateSet) -> Vec<SignatureMatch> {
    let n = observed.len();
    let mut planner = FftPlanner::new();
    let forward = planner.plan_fft_forward(n);
    let inverse = planner.plan_fft_inverse(n);
    let mut spectrum: Vec<Complex<f64>> = observed.iter().map(|&x| Complex::new(x, 0.0)).collect();
    forward.process(&mut spectrum);
    let mut matches: Vec<SignatureMatch> = set
        .templates
        .par_iter()
        .enumerate()
        .map_init(
            || vec![Complex::new(0.0, 0.0); n],
            |buf, (i, t)| {
                for ((b, s), c) in buf.iter_mut().zip(&spectrum).zip(&t.spectrum) {
                    *b = s * c;
                }
                inverse.process(buf);
                let (shift, best) = buf
                    .iter()
                    .enumerate()
                    .fold((0, f64::NEG_INFINITY), |(bi, bv), (k, c)| if c.re > bv { (k, c.re) } else { (bi, bv) });
                SignatureMatch {
                    template: i,
                    shift,
                    theta3: std::f64::consts::TAU * shift as f64 / n as f64,
                    correlation: best / n as f64,
                }
            },
        )
        .collect();
    matches.sort_by(|a, b| b.correlation.total_cmp(&a.correlation).then(a.template.cmp(&b.template)));
    matches
}
