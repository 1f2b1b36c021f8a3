//! 6D pose and 3D reconstruction of a known object from its 2D silhouette in one or two
//! calibrated cameras — "3D object reconstruction and 6D-pose estimation from 2D shape for
//! robotic grasping of objects" (Wolnitza et al.), and a refined method that goes further.
//!
//! This module takes masks, cameras and an object model; it knows nothing of MuJoCo.
//!
//! Entry points:
//! - [`Estimator::new`] builds (or loads from the cache) the model's templates ([`templates`]).
//! - [`Estimator::estimate`] takes one [`CameraView`] per camera (camera 1 first) and returns an
//!   [`Estimate`].
//!
//! The stages, one file each: [`views`] (view sphere, R_s), [`templates`] (offline silhouettes),
//! [`shape`] (contour and polar signature), [`matching`] (θ3 by correlation), [`location`]
//! (depth from area, R_c), [`paper`] (the paper's method), [`refine`] (beyond the paper).

pub mod location;
pub mod matching;
pub mod model;
pub mod observe;
pub mod paper;
pub mod refine;
pub mod shape;
pub mod templates;
pub mod views;

use std::path::Path;
use std::time::Instant;

pub use model::{Detail, EstimatorModel};
pub use templates::{TemplateParams, TemplateSet};

use crate::geometry::{Camera, Pose};
use crate::segmentation::Mask;

/// Which method estimates the pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper, faithfully: best template in camera 1; with camera 2, its cost decides.
    Paper,
    /// Hypotheses with flips, silhouette scoring in all cameras, 6-DoF contour refinement.
    Refined,
}

crate::names::named_enum!(Method, "method", { Method::Paper => "paper", Method::Refined => "refined" });

/// Estimator settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorConfig {
    /// Method.
    pub method: Method,
    /// Template generation.
    pub templates: TemplateParams,
    /// Template views kept as hypotheses per camera (refined).
    pub top_views: usize,
    /// Hypotheses refined in 6 DoF (refined).
    pub refine_hypotheses: usize,
    /// Iterations of the contour refinement (refined).
    pub refine_iterations: usize,
    /// Iterations of the polish on the exact mesh, for models with a search mesh (refined).
    pub polish_iterations: usize,
    /// Below this silhouette agreement (mean IoU) an estimate is flagged low-confidence.
    pub min_confidence: f64,
    /// World direction the model's +z is known to point (an object standing as modelled on a
    /// table), or `None`. Refined only: among the refined hypotheses whose silhouettes agree
    /// within [`UPRIGHT_TIE_IOU`] of the best, the one nearest upright wins. It settles what
    /// silhouettes cannot (a plate and its upside-down twin), never overrides what they show.
    pub up_prior: Option<nalgebra::Vector3<f64>>,
    /// The plane the object rests on (a table), or `None`. Refined only: the chosen pose is
    /// also turned onto the nearest of the model's stable rests ([`EstimatorModel::rests`])
    /// within [`MAX_SETTLE_TILT_RAD`], lowered onto the plane and refined in the three
    /// freedoms a rest leaves; that pose is kept when its silhouettes agree within
    /// `settle_tie_iou` of the free fit's. Silhouettes fix the height above the table and the
    /// roll of a flat object worst, and a rest fixes both.
    pub support: Option<SupportPlane>,
    /// Silhouette agreement (mean IoU) a settled pose may give up against the free fit.
    pub settle_tie_iou: f64,
}

/// A plane an object rests on, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupportPlane {
    /// Its upward normal.
    pub up: nalgebra::Vector3<f64>,
    /// Its offset along `up`: the plane's points `x` have `x · up = height`.
    pub height: f64,
}

/// Largest turn that settles a free fit onto a stable rest, radians: beyond it the fit says
/// the object does not lie on the plane as any rest would (it leans on something, or the
/// fit is wrong and a rest would not mend it).
pub const MAX_SETTLE_TILT_RAD: f64 = 0.35;

/// A pose on the support plane, and the plane's unit normal.
type OnPlane = (Candidate, nalgebra::Unit<nalgebra::Vector3<f64>>);

/// How far from the support plane, as a fraction of the diameter, a free fit's lowest point
/// may be and still stand on it: one leaning there is kept, and one farther off is taken for a
/// depth the one silhouette could not fix.
pub const ON_PLANE_GAP: f64 = 0.1;

/// Stable rests [`Estimator`] tries on the support plane for a single camera.
pub const PLANE_RESTS: usize = 8;

/// Turns about the plane's normal tried per rest (15° apart).
pub const PLANE_TURNS: usize = 24;

/// Of those, the poses refined on the plane.
pub const PLANE_STARTS: usize = 3;

/// Silhouette agreement (IoU) within which refined hypotheses count as equally good for the
/// upright prior.
pub const UPRIGHT_TIE_IOU: f64 = 0.01;

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            method: Method::Refined,
            templates: TemplateParams::default(),
            top_views: 6,
            refine_hypotheses: 4,
            refine_iterations: 15,
            polish_iterations: 4,
            min_confidence: 0.8,
            up_prior: None,
            support: None,
            settle_tie_iou: 0.1,
        }
    }
}

/// The lead camera's focal lengths (camera 1's, unless it was left out) may differ from the
/// templates' by this fraction at most (beyond
/// it, resampling the mask loses or invents too much of the outline: build templates for it).
pub const MAX_FOCAL_CHANGE: f64 = 0.25;

/// `mask`, seen by `from`, as a camera with `to`'s intrinsics and size would see it (same
/// extrinsics): each pixel of `to` takes the nearest pixel of `from` on the same ray.
fn resample_mask(mask: &Mask, from: &Camera, to: &Camera) -> Mask {
    let (w, h) = (to.width as usize, to.height as usize);
    let mut out = Mask { width: w, height: h, data: vec![false; w * h] };
    let (sx, sy) = (from.fx() / to.fx(), from.fy() / to.fy());
    for y in 0..h {
        let v = ((y as f64 - to.cy()) * sy + from.cy()).round();
        if v < 0.0 || v >= mask.height as f64 {
            continue;
        }
        for x in 0..w {
            let u = ((x as f64 - to.cx()) * sx + from.cx()).round();
            if u >= 0.0 && u < mask.width as f64 && mask.get(u as usize, v as usize) {
                out.data[y * w + x] = true;
            }
        }
    }
    out
}

/// One camera's input: the camera (intrinsics and world-to-camera extrinsics) and the
/// object's binary mask in its image.
#[derive(Clone, Copy, Debug)]
pub struct CameraView<'a> {
    /// The camera.
    pub camera: &'a Camera,
    /// The object's mask, the camera's size.
    pub mask: &'a Mask,
}

/// Errors of the estimator: bad input it cannot estimate from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimateError {
    /// No camera given.
    #[error("no camera view given (camera 1, and optionally camera 2)")]
    NoViews,
    /// A mask's size differs from its camera's image.
    #[error("camera {}: mask is {}×{} but the image is {}×{}", camera + 1, mask.0, mask.1, image.0, image.1)]
    MaskSize {
        /// Camera index (0-based).
        camera: usize,
        /// Mask size.
        mask: (usize, usize),
        /// Image size.
        image: (usize, usize),
    },
    /// The mask is empty.
    #[error("camera {}: empty mask (the object is not visible)", camera + 1)]
    EmptyMask {
        /// Camera index (0-based).
        camera: usize,
    },
    /// The segment is too small to describe a shape.
    #[error("camera {}: segment of {area} px is smaller than the {min} px the estimator needs", camera + 1)]
    SegmentTooSmall {
        /// Camera index.
        camera: usize,
        /// Its area.
        area: usize,
        /// The minimum.
        min: usize,
    },
    /// The segment covers most of the image: not an object on the table.
    #[error("camera {}: segment of {area} px exceeds the plausible {max} px", camera + 1)]
    SegmentTooLarge {
        /// Camera index.
        camera: usize,
        /// Its area.
        area: usize,
        /// The maximum.
        max: usize,
    },
    /// Camera 1's intrinsics differ from those the templates were made with.
    #[error("camera 1's K or size differs from the templates' ({reason}); build the estimator for this camera")]
    InconsistentCamera {
        /// What differs.
        reason: String,
    },
    /// A camera's K is unusable.
    #[error("camera {}: {reason}", camera + 1)]
    BadCamera {
        /// Camera index.
        camera: usize,
        /// Why.
        reason: String,
    },
    /// No template silhouette could be made (degenerate model).
    #[error("the model has no usable template silhouettes")]
    NoTemplates,
}

/// Wall times of one estimate, seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Timings {
    /// Checking the masks and describing their shapes.
    pub observe_s: f64,
    /// Template matching (and, for the paper with two cameras, camera-2 scoring).
    pub match_s: f64,
    /// Hypothesis scoring and refinement (the polish included).
    pub refine_s: f64,
    /// Of `refine_s`, the polish on the exact mesh (0 without a search mesh).
    pub polish_s: f64,
    /// Everything.
    pub total_s: f64,
}

/// A pose hypothesis.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Template it came from.
    pub template: usize,
    /// Its in-plane angle θ3.
    pub theta3: f64,
    /// Object pose in the world.
    pub world_from_model: Pose,
    /// Its cost (lower is better).
    pub cost: f64,
}

/// The result of an estimate.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// Object pose in camera 1's frame (the paper's P).
    pub camera_from_model: Pose,
    /// Object pose in the world (through the extrinsics of the cameras it came from).
    pub world_from_model: Pose,
    /// Confidence in [0, 1]: the silhouettes' mean IoU over the cameras it came from.
    pub confidence: f64,
    /// The deciding cost of the chosen hypothesis.
    pub cost: f64,
    /// Template view index and its angles (θ1, θ2) and θ3, radians: of the template hypothesis
    /// the search started from, in the lead camera's frame (a pose found by
    /// `Estimator::rest_on_plane` keeps the free fit's).
    pub view: (usize, f64, f64, f64),
    /// Why the result deserves less trust, if it does.
    pub low_confidence: Vec<String>,
    /// Whether the pose was settled on [`EstimatorConfig::support`].
    pub settled: bool,
    /// The views it was estimated from (indices into those given; camera 1 is 0): all of
    /// them, unless one showed too little of the object ([`Estimator::estimate`]).
    pub cameras: Vec<usize>,
    /// Wall times.
    pub timings: Timings,
}

impl Estimate {
    /// The reconstruction: the model point cloud in camera 1's frame.
    pub fn reconstruction(&self, model: &EstimatorModel) -> Vec<nalgebra::Point3<f64>> {
        model.points.iter().map(|p| self.camera_from_model * p).collect()
    }
}

/// An estimator for one object model and one reference camera (camera 1).
pub struct Estimator {
    /// The model.
    pub model: EstimatorModel,
    /// Its templates for camera 1's intrinsics.
    pub templates: TemplateSet,
    /// Settings.
    pub config: EstimatorConfig,
    /// Whether the templates came from the cache.
    pub templates_cached: bool,
}

impl Estimator {
    /// The refined hypothesis to return: the lowest contour cost, or with [`EstimatorConfig::up_prior`]
    /// the most upright of those whose silhouettes agree as well as the best's. A best that is
    /// not upright also has its half-turned twins refined, so its upright twin is weighed even
    /// when no template hypothesis led there.
    fn choose(&self, cams: &[&Camera], obs: &[observe::Observation], mut refined: Vec<Candidate>) -> Option<Candidate> {
        let by_cost = |a: &Candidate, b: &Candidate| a.cost.total_cmp(&b.cost).then(a.template.cmp(&b.template));
        let best = refined.iter().min_by(|a, b| by_cost(a, b))?.clone();
        let Some(up) = self.config.up_prior.and_then(|u| nalgebra::Unit::try_new(u, 1e-12)) else { return Some(best) };
        let uprightness = |c: &Candidate| (c.world_from_model.rotation * nalgebra::Vector3::z()).dot(&up);
        if uprightness(&best) < 0.5 {
            refined.extend(refine::refined_twins(self, Detail::Search, cams, obs, &best));
        }
        let iou = |c: &Candidate| 1.0 - refine::silhouette_cost(self, Detail::Search, cams, obs, &c.world_from_model);
        let best_iou = iou(&best);
        self.most_upright(refined, iou, best_iou)
    }

    /// Of `candidates` whose silhouette agreement (`agreement`, higher is better) is within
    /// [`UPRIGHT_TIE_IOU`] of `reference`, the most upright under [`EstimatorConfig::up_prior`]
    /// (all alike without one), then the lowest cost.
    fn most_upright(
        &self,
        candidates: Vec<Candidate>,
        agreement: impl Fn(&Candidate) -> f64,
        reference: f64,
    ) -> Option<Candidate> {
        let up = self.config.up_prior.and_then(|u| nalgebra::Unit::try_new(u, 1e-12));
        let uprightness =
            |c: &Candidate| up.map_or(0.0, |up| (c.world_from_model.rotation * nalgebra::Vector3::z()).dot(&up));
        let by_cost = |a: &Candidate, b: &Candidate| a.cost.total_cmp(&b.cost).then(a.template.cmp(&b.template));
        candidates
            .into_iter()
            .filter(|c| agreement(c) >= reference - UPRIGHT_TIE_IOU)
            .max_by(|a, b| uprightness(a).total_cmp(&uprightness(b)).then_with(|| by_cost(b, a)))
    }

    /// [`EstimatorConfig::support`] and its unit normal, if there is one.
    fn support(&self) -> Option<(SupportPlane, nalgebra::Unit<nalgebra::Vector3<f64>>)> {
        let plane = self.config.support?;
        Some((plane, nalgebra::Unit::try_new(plane.up, 1e-12)?))
    }

    /// `free` turned onto the nearest stable rest on [`EstimatorConfig::support`], lowered onto
    /// the plane and refined on it, when that is within [`MAX_SETTLE_TILT_RAD`] and its
    /// silhouettes agree within `settle_tie_iou` of `free`'s (both of `detail`); with the
    /// plane's unit normal.
    fn settle(
        &self,
        detail: Detail,
        cams: &[&Camera],
        obs: &[observe::Observation],
        free: &Candidate,
    ) -> Option<OnPlane> {
        use nalgebra::UnitQuaternion;
        let (plane, up) = self.support()?;
        let rotation = free.world_from_model.rotation;
        let (rest, tilt) = self
            .model
            .rests
            .iter()
            .map(|r| (r, (rotation * r.down.into_inner()).angle(&-up.into_inner())))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        if tilt > MAX_SETTLE_TILT_RAD {
            return None;
        }
        let turn = UnitQuaternion::rotation_between(&(rotation * rest.down.into_inner()), &-up.into_inner())
            .unwrap_or_else(UnitQuaternion::identity);
        let settled = turn * rotation;
        // About the model centre, then down (or up) until the rest's face is on the plane.
        let centre = free.world_from_model * self.model.center;
        let mut t = centre.coords - settled * self.model.center.coords;
        t += up.into_inner() * (plane.height - (t.dot(&up) - rest.support));
        let start =
            Candidate { world_from_model: Pose::from_parts(t.into(), settled), cost: f64::INFINITY, ..free.clone() };
        let on_plane = refine::refine_on(self, detail, cams, obs, &start, Some(&up));
        (on_plane.cost <= free.cost + self.config.settle_tie_iou).then_some((on_plane, up))
    }

    /// Whether the model's lowest point at `pose` is within [`ON_PLANE_GAP`] of its diameter
    /// from [`EstimatorConfig::support`].
    fn stands_on_plane(&self, pose: &Pose) -> bool {
        let Some((plane, up)) = self.support() else { return false };
        let lowest = self.model.points.iter().map(|p| (pose * p).coords.dot(&up)).fold(f64::INFINITY, f64::min);
        (lowest - plane.height).abs() <= ON_PLANE_GAP * self.model.diameter
    }

    /// One camera and [`EstimatorConfig::support`]: the model on the plane in each of its
    /// stable rests (at most [`PLANE_RESTS`], widest margin first), turned about the plane's
    /// normal in [`PLANE_TURNS`] steps, where the camera's ray through the mask's centroid
    /// meets the height of the model's centre; the [`PLANE_STARTS`] best by silhouette are
    /// refined on the plane, and the best of those is returned when its silhouette agrees
    /// within `settle_tie_iou` of `free`'s.
    fn rest_on_plane(&self, cams: &[&Camera], obs: &[observe::Observation], free: &Candidate) -> Option<OnPlane> {
        use nalgebra::{Unit, UnitQuaternion};
        let (plane, up) = self.support()?;
        let (cam, o) = (cams.first()?, obs.first()?);
        let (u, v) = o.shape.centroid;
        let origin = cam.world_from_camera() * nalgebra::Point3::origin();
        let ray = cam.world_from_camera().rotation * cam.ray(u, v);
        let along = ray.dot(&up);
        if along.abs() < 1e-9 {
            return None;
        }
        let mut starts: Vec<Candidate> = Vec::new();
        for rest in self.model.rests.iter().take(PLANE_RESTS) {
            let down = rest.down.into_inner();
            let onto = UnitQuaternion::rotation_between(&down, &-up.into_inner()).unwrap_or_else(|| {
                // Opposite already: half a turn about any axis across it.
                let across = down.cross(&nalgebra::Vector3::x()).try_normalize(1e-6);
                let across = across.unwrap_or_else(|| down.cross(&nalgebra::Vector3::y()).normalize());
                UnitQuaternion::from_axis_angle(&Unit::new_unchecked(across), std::f64::consts::PI)
            });
            for k in 0..PLANE_TURNS {
                let turn = std::f64::consts::TAU * k as f64 / PLANE_TURNS as f64;
                let rotation = UnitQuaternion::from_axis_angle(&up, turn) * onto;
                let centre_height = plane.height + rest.support + (rotation * self.model.center.coords).dot(&up);
                let distance = (centre_height - origin.coords.dot(&up)) / along;
                if distance <= 0.0 {
                    continue;
                }
                let hit = origin + ray * distance;
                let t = hit.coords - rotation * self.model.center.coords;
                let pose = Pose::from_parts(t.into(), rotation);
                let cost = refine::silhouette_cost(self, Detail::Search, cams, obs, &pose);
                starts.push(Candidate { world_from_model: pose, cost, ..free.clone() });
            }
        }
        starts.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        let refined: Vec<Candidate> = starts
            .iter()
            .take(PLANE_STARTS)
            .map(|s| {
                let start = Candidate { cost: f64::INFINITY, ..s.clone() };
                refine::refine_on(self, Detail::Search, cams, obs, &start, Some(&up))
            })
            .collect();
        // As `choose` does: of the poses that agree as well, the most upright (a cost is one
        // less the silhouettes' mean IoU, so its negative is their agreement).
        let lowest = refined.iter().map(|c| c.cost).fold(f64::INFINITY, f64::min);
        let best = self.most_upright(refined, |c| -c.cost, -lowest)?;
        (best.cost <= free.cost + self.config.settle_tie_iou).then_some((best, up))
    }

    /// Builds the templates (or loads them from `cache_dir`) for `camera1`'s intrinsics.
    pub fn new(
        model: EstimatorModel,
        camera1: &Camera,
        config: EstimatorConfig,
        cache_dir: Option<&Path>,
    ) -> Result<Estimator, EstimateError> {
        camera1.validate().map_err(|e| EstimateError::BadCamera { camera: 0, reason: e.to_string() })?;
        let (templates, templates_cached) = TemplateSet::load_or_build(&model, camera1, config.templates, cache_dir);
        if templates.templates.is_empty() {
            return Err(EstimateError::NoTemplates);
        }
        Ok(Estimator { model, templates, config, templates_cached })
    }

    /// Estimates the pose from one view (camera 1) or two (camera 1, camera 2).
    ///
    /// A camera whose mask shows too little to describe a shape (empty, or smaller than
    /// [`observe::MIN_AREA_PX`] after resampling) is left out while another camera remains:
    /// the pose is estimated from the others, flagged in [`Estimate::low_confidence`], and
    /// [`Estimate::cameras`] names the cameras it came from. Occlusion, or a segmenter that
    /// misses a small object in one view, costs that view's constraint, not the estimate.
    /// `camera_from_model` stays in camera 1's frame. When no camera remains, or the one that
    /// would lead has a K beyond the templates' reach, the error is the first left out's.
    ///
    /// The lead camera (camera 1, or the first one kept) may have other intrinsics than the
    /// templates (a recalibrated or miscalibrated K, another image size, or camera 2): its
    /// mask is resampled into the templates' pixel grid first. Pinhole intrinsics change only
    /// which pixel a ray lands on, so that is exact up to the resampling; focal lengths more
    /// than [`MAX_FOCAL_CHANGE`] apart are refused.
    pub fn estimate(&self, views: &[CameraView]) -> Result<Estimate, EstimateError> {
        let first = views.first().ok_or(EstimateError::NoViews)?;
        let mut kept: Vec<usize> = (0..views.len()).collect();
        let mut left_out: Vec<EstimateError> = Vec::new();
        let mut estimate = loop {
            let subset: Vec<CameraView> = kept.iter().map(|&i| views[i]).collect();
            match self.estimate_all(&subset, &kept) {
                Ok(e) => break e,
                Err(e @ (EstimateError::EmptyMask { camera } | EstimateError::SegmentTooSmall { camera, .. }))
                    if kept.len() > 1 =>
                {
                    kept.retain(|&c| c != camera);
                    left_out.push(e);
                }
                Err(e) => {
                    // Nothing left to estimate from, or a kept camera whose K the templates
                    // cannot reach: the first camera left out says why.
                    let unseen = matches!(
                        e,
                        EstimateError::EmptyMask { .. }
                            | EstimateError::SegmentTooSmall { .. }
                            | EstimateError::InconsistentCamera { .. }
                    );
                    return Err(if unseen && !left_out.is_empty() { left_out.swap_remove(0) } else { e });
                }
            }
        };
        if left_out.is_empty() {
            return Ok(estimate);
        }
        estimate.camera_from_model = first.camera.camera_from_world * estimate.world_from_model;
        let from = match kept.as_slice() {
            [one] => format!("camera {} alone", one + 1),
            more => format!("cameras {}", more.iter().map(|i| (i + 1).to_string()).collect::<Vec<_>>().join(", ")),
        };
        for e in &left_out {
            estimate.low_confidence.push(format!("{e}; estimated from {from}"));
        }
        Ok(estimate)
    }

    /// [`Estimator::estimate`] from every view given; `numbers[i]` is view i's camera index,
    /// for errors and flags.
    fn estimate_all(&self, views: &[CameraView], numbers: &[usize]) -> Result<Estimate, EstimateError> {
        let first = views.first().ok_or(EstimateError::NoViews)?;
        let cam1 = first.camera;
        if cam1.k == self.templates.k && cam1.width == self.templates.width && cam1.height == self.templates.height {
            return self.estimate_matched(views, numbers);
        }
        let differs = || {
            format!(
                "K {:?} {}×{} vs {:?} {}×{}",
                cam1.k.as_slice(),
                cam1.width,
                cam1.height,
                self.templates.k.as_slice(),
                self.templates.width,
                self.templates.height
            )
        };
        cam1.validate().map_err(|e| EstimateError::BadCamera { camera: numbers[0], reason: e.to_string() })?;
        let t = &self.templates.k;
        let change = (cam1.fx() / t[(0, 0)] - 1.0).abs().max((cam1.fy() / t[(1, 1)] - 1.0).abs());
        if change > MAX_FOCAL_CHANGE {
            return Err(EstimateError::InconsistentCamera {
                reason: format!("{}: focal lengths {:.0} % apart", differs(), change * 100.0),
            });
        }
        let camera =
            Camera { k: self.templates.k, width: self.templates.width, height: self.templates.height, ..cam1.clone() };
        let mask = resample_mask(first.mask, cam1, &camera);
        let mut resampled: Vec<CameraView> = views.to_vec();
        resampled[0] = CameraView { camera: &camera, mask: &mask };
        let mut estimate = self.estimate_matched(&resampled, numbers)?;
        estimate.camera_from_model = cam1.camera_from_world * estimate.world_from_model;
        Ok(estimate)
    }

    /// [`Estimator::estimate`] for a camera 1 with the templates' intrinsics.
    fn estimate_matched(&self, views: &[CameraView], numbers: &[usize]) -> Result<Estimate, EstimateError> {
        let start = Instant::now();
        let cam1 = views.first().ok_or(EstimateError::NoViews)?.camera;
        for (i, v) in views.iter().enumerate() {
            v.camera.validate().map_err(|e| EstimateError::BadCamera { camera: numbers[i], reason: e.to_string() })?;
        }
        let samples = self.templates.params.samples;
        let obs = views
            .iter()
            .enumerate()
            .map(|(i, v)| observe::observe(v.mask, v.camera, samples, numbers[i]))
            .collect::<Result<Vec<_>, _>>()?;
        let cams: Vec<&Camera> = views.iter().map(|v| v.camera).collect();
        let t_obs = start.elapsed().as_secs_f64();
        let mut t_polish = 0.0;
        let mut settled = false;
        let (best, t_match) = match self.config.method {
            Method::Paper => {
                let c = paper::candidates(self, &cams, &obs);
                (c.into_iter().next().ok_or(EstimateError::NoTemplates)?, start.elapsed().as_secs_f64() - t_obs)
            }
            Method::Refined => {
                let hyps = refine::hypotheses(self, &cams, &obs);
                let t_match = start.elapsed().as_secs_f64() - t_obs;
                let refined: Vec<Candidate> = {
                    use rayon::prelude::*;
                    hyps.par_iter()
                        .take(self.config.refine_hypotheses)
                        .map(|h| refine::refine(self, Detail::Search, &cams, &obs, h))
                        .collect()
                };
                let chosen = self.choose(&cams, &obs, refined).ok_or(EstimateError::NoTemplates)?;
                let mut settled_pose = self.settle(Detail::Search, &cams, &obs, &chosen);
                // One silhouette leaves the depth to its area, and another face farther away
                // can fit it as well (a box's rectangle seen from above): the plane decides,
                // unless the free fit stands on it tilted from every rest (it leans).
                if obs.len() == 1
                    && (settled_pose.is_some() || !self.stands_on_plane(&chosen.world_from_model))
                    && let Some((rested, up)) = self.rest_on_plane(&cams, &obs, &chosen)
                    && settled_pose.as_ref().is_none_or(|(s, _)| rested.cost < s.cost)
                {
                    settled_pose = Some((rested, up));
                }
                let (chosen, on_plane) = match settled_pose {
                    Some((settled, up)) => (settled, Some(up)),
                    None => (chosen, None),
                };
                settled = on_plane.is_some();
                // Polished on the exact mesh where the search used a coarser one (on the
                // plane, if settled there); the start is unscored, since its cost was the
                // coarse mesh's.
                let best = if self.model.has_search_mesh() {
                    let polish = Instant::now();
                    let unscored = Candidate { cost: f64::INFINITY, ..chosen };
                    let polished = refine::refine_on(self, Detail::Exact, &cams, &obs, &unscored, on_plane.as_ref());
                    t_polish = polish.elapsed().as_secs_f64();
                    polished
                } else {
                    chosen
                };
                (best, t_match)
            }
        };
        let confidence = 1.0 - refine::silhouette_cost(self, Detail::Exact, &cams, &obs, &best.world_from_model);
        let mut low_confidence: Vec<String> = obs.iter().flat_map(|o| o.flags.iter().cloned()).collect();
        if confidence < self.config.min_confidence {
            low_confidence
                .push(format!("silhouette agreement {confidence:.2} is below {:.2}", self.config.min_confidence));
        }
        let t = &self.templates.templates[best.template];
        let total = start.elapsed().as_secs_f64();
        Ok(Estimate {
            camera_from_model: cam1.camera_from_world * best.world_from_model,
            world_from_model: best.world_from_model,
            confidence,
            cost: best.cost,
            view: (best.template, t.view.theta1, t.view.theta2, best.theta3),
            low_confidence,
            settled,
            cameras: numbers.to_vec(),
            timings: Timings {
                observe_s: t_obs,
                match_s: t_match,
                refine_s: total - t_obs - t_match,
                polish_s: t_polish,
                total_s: total,
            },
        })
    }
}
