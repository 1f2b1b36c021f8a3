//! A silhouette's shape description: area, centre of mass, outer contour and the paper's
//! polar signature r(φ), normalised so that a dot product is the correlation coefficient.

use crate::segmentation::Mask;
use crate::segmentation::contour::{outer_contour, polar_signature};

/// The shape of one silhouette, in image pixel coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Shape {
    /// Pixel count.
    pub area: f64,
    /// Centre of mass (x, y).
    pub centroid: (f64, f64),
    /// Outer contour, image coordinates.
    pub contour: Vec<(i32, i32)>,
    /// r(φ) at equally spaced angles (φ from +x towards +y), zero mean and unit norm.
    pub signature: Vec<f64>,
    /// Mean radius (the signature's scale before normalising).
    pub mean_radius: f64,
    /// Spread of r(φ): its standard deviation over its mean. Scale-invariant, and what the
    /// normalised signature cannot show: a disc has ~0, an edge-on plate a lot.
    pub spread: f64,
}

/// Zero-mean, unit-norm copy: the dot product of two such vectors is Pearson's r.
pub fn normalise(v: &[f64]) -> Vec<f64> {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let centred: Vec<f64> = v.iter().map(|x| x - mean).collect();
    let norm = centred.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm < 1e-12 { vec![0.0; v.len()] } else { centred.into_iter().map(|x| x / norm).collect() }
}

/// The shape of `mask` (a window whose top-left pixel is image pixel `(x0, y0)`), or `None`
/// for an empty mask.
pub fn shape_of(mask: &Mask, x0: i32, y0: i32, samples: usize) -> Option<Shape> {
    let (cx, cy) = mask.centroid()?;
    let contour = outer_contour(mask)?;
    let raw = polar_signature(&contour, (cx, cy), samples);
    let mean_radius = raw.iter().sum::<f64>() / raw.len().max(1) as f64;
    let var = raw.iter().map(|r| (r - mean_radius).powi(2)).sum::<f64>() / raw.len().max(1) as f64;
    Some(Shape {
        area: mask.area() as f64,
        centroid: (cx + x0 as f64, cy + y0 as f64),
        contour: contour.into_iter().map(|(x, y)| (x + x0, y + y0)).collect(),
        signature: normalise(&raw),
        mean_radius,
        spread: if mean_radius > 0.0 { var.sqrt() / mean_radius } else { 0.0 },
    })
}

/// Correlation coefficient of two normalised signatures at zero shift.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
