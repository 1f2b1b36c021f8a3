//! The paper's method (Wolnitza et al.), faithfully: template matching in camera 1 and, with
//! a second camera, the view whose projected silhouette best matches camera 2 wins.

use rayon::prelude::*;

use super::location::paper_pose;
use super::matching::match_templates;
use super::observe::Observation;
use super::shape::{correlation, shape_of};
use super::{Candidate, Estimator};
use crate::geometry::{Camera, Pose};
use crate::render::silhouette::silhouette;
use crate::segmentation::Mask;

/// One candidate per template, with the paper's pose, best first by the deciding cost.
pub fn candidates(est: &Estimator, cams: &[&Camera], obs: &[Observation]) -> Vec<Candidate> {
    let set = &est.templates;
    let o1 = &obs[0];
    let matches = match_templates(&o1.shape.signature, set);
    let mut out: Vec<Candidate> = matches
        .par_iter()
        .map(|m| {
            let t = &set.templates[m.template];
            let cam1_from_model =
                paper_pose(&est.model, cams[0], &set.params, t, m.theta3, o1.shape.area, o1.shape.centroid);
            let world_from_model = cams[0].world_from_camera() * cam1_from_model;
            // With a second camera its cost replaces camera 1's (it implicitly contains it).
            let cost = match (cams.get(1), obs.get(1)) {
                (Some(cam2), Some(o2)) => {
                    1.0 - projected_correlation(est, cam2, &(cam2.camera_from_world * world_from_model), o2)
                }
                _ => m.cost(),
            };
            Candidate { template: m.template, theta3: m.theta3, world_from_model, cost }
        })
        .collect();
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.template.cmp(&b.template)));
    out
}

/// Correlation of the posed model's silhouette signature with the observed one, at zero
/// shift (the pose fixes the in-plane angle); −1 when nothing is in view.
pub fn projected_correlation(est: &Estimator, cam: &Camera, cam_from_model: &Pose, obs: &Observation) -> f64 {
    let sil = silhouette(cam, &est.model.mesh, cam_from_model, false, 2);
    let mask = Mask { width: sil.width, height: sil.height, data: sil.inside };
    match shape_of(&mask, sil.x0, sil.y0, est.templates.params.samples) {
        Some(s) => correlation(&s.signature, &obs.shape.signature),
        None => -1.0,
    }
}
