//! Pose-estimation evaluation: BOP-format datasets (ours, LINEMOD, YCB-V) or the paper's
//! synthetic protocol generated on the fly; errors per image first, scores afterwards (as
//! BOP's `eval_bop19_pose.py`).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use rayon::prelude::*;
use serde::Serialize;

use super::dataset::image_rng;
use super::placement::free_pose;
use crate::bop::{self, ResultRow};
use crate::estimator::{CameraView, Estimate, Estimator, EstimatorConfig, EstimatorModel};
use crate::geometry::{Camera, Pose, TriMesh};
use crate::metrics::pose_error::{BOP_VSD_DELTA_M, BOP_VSD_TAUS, DepthWindow, vsd};
use crate::metrics::pose_error::{NearestNeighbours, add, adds, mspd, mssd, rotation_error, translation_error};
use crate::metrics::summary::{
    BOP_MSPD_THRESHOLDS, BOP_MSSD_THRESHOLDS, BOP_VSD_THRESHOLDS, Stats, average_recall, success_rate,
};
use crate::models::{ObjectModel, Symmetries};
use crate::render::Outputs;
use crate::render::silhouette::{Silhouette, silhouette};
use crate::segmentation::{FrameInput, GroundTruthSegmenter, Mask, NoiseModel, Segmenter};
use crate::sim::{Physics, Scene, Sim};

/// Why an evaluation could not be set up or a sample not estimated.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A BOP file is missing or malformed.
    #[error(transparent)]
    Bop(#[from] bop::BopError),
    /// A model mesh could not be loaded.
    #[error(transparent)]
    Mesh(#[from] crate::geometry::mesh::MeshError),
    /// A mask image could not be read.
    #[error(transparent)]
    Image(#[from] crate::render::io::ImageError),
    /// The estimator could not be set up or could not estimate.
    #[error(transparent)]
    Estimate(#[from] crate::estimator::EstimateError),
    /// The dataset is not laid out as the evaluation needs (the message names the file).
    #[error("{0}")]
    Dataset(String),
}

/// One instant to estimate: ground truth and the masks of each camera (camera 1 first).
pub struct Sample {
    /// BOP scene id of each camera's image (camera 1's first).
    pub scene_ids: Vec<u32>,
    /// BOP image id.
    pub im_id: u32,
    /// Object id (1-based).
    pub obj_id: u32,
    /// Ground-truth pose in camera 1.
    pub gt_cam1_from_model: Pose,
    /// Cameras with world extrinsics (camera 1 first).
    pub cameras: Vec<Camera>,
    /// The object's mask per camera.
    pub masks: Vec<Mask>,
    /// Each camera's depth around the object, for VSD (`None`: the dataset has no depth).
    pub depth: Vec<Option<TestDepth>>,
    /// With a segmenter on RGB: per camera, its mask's IoU against the ground-truth mask
    /// (`None`: no ground truth, or ground-truth masks were used).
    pub mask_iou: Vec<Option<f64>>,
}

/// A window of a test image's depth (metres; 0: no depth) around one object: the
/// object's mask box grown by its own size on each side, which holds any estimate that VSD
/// does not already score as a total miss.
#[derive(Clone, Debug)]
pub struct TestDepth {
    /// Left column, image pixels.
    pub x0: i32,
    /// Top row, image pixels.
    pub y0: i32,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Depths, row-major.
    pub depth: Vec<f32>,
}

impl TestDepth {
    /// The window of `full` (a `width × height` depth image, metres) around `mask`'s box;
    /// the whole image when the mask is empty.
    pub fn around(full: &[f32], width: usize, height: usize, mask: &Mask) -> TestDepth {
        let (x0, y0, x1, y1) = match mask.bbox() {
            Some((x0, y0, x1, y1)) => {
                let (gx, gy) = (x1 - x0 + 1, y1 - y0 + 1);
                (x0.saturating_sub(gx), y0.saturating_sub(gy), (x1 + gx).min(width - 1), (y1 + gy).min(height - 1))
            }
            None => (0, 0, width - 1, height - 1),
        };
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let depth = (y0..=y1).flat_map(|y| full[y * width + x0..y * width + x0 + w].iter().copied()).collect();
        TestDepth { x0: x0 as i32, y0: y0 as i32, width: w, height: h, depth }
    }

    /// As a metrics window.
    pub fn window(&self) -> DepthWindow<'_> {
        DepthWindow { x0: self.x0, y0: self.y0, width: self.width, height: self.height, depth: &self.depth }
    }
}

/// Errors of one estimate against its ground truth (metres, radians, pixels).
#[derive(Clone, Debug, Serialize)]
pub struct SampleResult {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// ADD-S, metres (`None` when the estimator refused the input).
    pub adds_m: Option<f64>,
    /// ADD, metres.
    pub add_m: Option<f64>,
    /// Symmetry-aware MSSD, metres.
    pub mssd_m: Option<f64>,
    /// Symmetry-aware MSPD in camera 1, pixels.
    pub mspd_px: Option<f64>,
    /// VSD in camera 1 at each of BOP's τ ([`BOP_VSD_TAUS`]), δ = 15 mm (`None`: refused, or
    /// the dataset has no depth).
    pub vsd: Option<Vec<f64>>,
    /// Camera 1's image width, pixels (MSPD's thresholds scale with it).
    pub width: u32,
    /// Translation error, metres.
    pub te_m: Option<f64>,
    /// Rotation error, radians.
    pub re_rad: Option<f64>,
    /// Confidence.
    pub score: f64,
    /// Seconds spent.
    pub time_s: f64,
    /// The estimate, camera 1 from model.
    #[serde(skip)]
    pub estimate: Option<Pose>,
    /// Why the estimator refused, if it did.
    pub error: Option<String>,
    /// The estimate left out a camera whose mask showed too little of the object, and came
    /// from the others ([`crate::estimator::Estimator::estimate`]).
    pub partial: bool,
}

/// An object as the evaluation knows it.
pub struct EvalObject {
    /// Name.
    pub name: String,
    /// Estimator model.
    pub model: EstimatorModel,
    /// Point cloud for metrics.
    pub nn: NearestNeighbours,
    /// Symmetry transforms for MSSD/MSPD.
    pub symmetry_transforms: Vec<Pose>,
}

impl EvalObject {
    /// From an estimator model.
    pub fn new(model: EstimatorModel) -> Self {
        let symmetry_transforms = model.symmetries.transforms(crate::models::BOP_CONTINUOUS_STEPS);
        EvalObject { name: model.name.clone(), nn: NearestNeighbours::new(&model.points), model, symmetry_transforms }
    }
}

/// Per-object summary, the paper-style table row.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ObjectSummary {
    /// Images.
    pub n: usize,
    /// Mean ADD-S, metres, over the images with an estimate (`None`: every image refused —
    /// never a perfect-looking 0).
    pub adds_mean_m: Option<f64>,
    /// Std of ADD-S, metres, over the same images.
    pub adds_std_m: Option<f64>,
    /// ADD-S < 10 % of the diameter (refused images count as failures).
    pub success_10: f64,
    /// ADD-S < 15 % D.
    pub success_15: f64,
    /// ADD-S < 20 % D.
    pub success_20: f64,
    /// MSSD < 10 % D.
    pub mssd_success_10: f64,
    /// BOP's average recalls: MSSD over thresholds 5–50 % D, MSPD over 5–50 px × width / 640,
    /// VSD over τ and θ of 0.05–0.5 (refused images fail).
    #[serde(flatten)]
    pub recall: AverageRecalls,
    /// Median translation error, metres (`None`: no estimate).
    pub median_te_m: Option<f64>,
    /// Median rotation error, degrees (`None`: no estimate).
    pub median_re_deg: Option<f64>,
    /// Images the estimator refused.
    pub refused: usize,
    /// Images estimated with a camera left out ([`SampleResult::partial`]).
    pub partial: usize,
}

/// The evaluation report.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Per object name.
    pub objects: BTreeMap<String, ObjectSummary>,
    /// Mean over objects of each field.
    pub mean: ObjectSummary,
    /// BOP's average recalls over all targets of the dataset, as `eval_bop19_pose.py` scores it.
    pub dataset: AverageRecalls,
    /// Mean wall time per image, seconds.
    pub time_per_image_s: f64,
}

/// Estimates every sample (in parallel; results in sample order) and scores the estimate in
/// the image of each camera used, as BOP scores every image of a dataset: one result per
/// camera, camera 1's first, each with the whole estimate's time.
pub fn evaluate(
    samples: &[Sample],
    objects: &BTreeMap<u32, EvalObject>,
    estimators: &EstimatorPool,
    cameras_used: usize,
) -> Vec<SampleResult> {
    let per_sample: Vec<Vec<SampleResult>> = samples
        .par_iter()
        .filter_map(|s| {
            // Datasets are checked at load; samples made by hand may still name no model.
            let obj = objects.get(&s.obj_id)?;
            let n = cameras_used.min(s.cameras.len());
            let views: Vec<CameraView> =
                (0..n).map(|c| CameraView { camera: &s.cameras[c], mask: &s.masks[c] }).collect();
            // Building the object's templates (once, under the pool's lock) is set-up, not the
            // estimate's time.
            let estimator = estimators.get(s.obj_id, &obj.model, &s.cameras[0]);
            let t = std::time::Instant::now();
            let result = estimator.and_then(|e| e.estimate(&views).map_err(EvalError::from));
            let time_s = t.elapsed().as_secs_f64();
            Some((0..n).map(|c| score_sample(s, c, n, obj, &result, time_s)).collect())
        })
        .collect();
    per_sample.into_iter().flatten().collect()
}

/// The result of `result`, estimated from the `views_given` first cameras' masks, in camera
/// `c`'s image of `s`.
fn score_sample(
    s: &Sample,
    c: usize,
    views_given: usize,
    obj: &EvalObject,
    result: &Result<Estimate, EvalError>,
    time_s: f64,
) -> SampleResult {
    let camera = &s.cameras[c];
    let base = SampleResult {
        scene_id: s.scene_ids[c],
        im_id: s.im_id,
        obj_id: s.obj_id,
        adds_m: None,
        add_m: None,
        mssd_m: None,
        mspd_px: None,
        vsd: None,
        width: camera.width,
        te_m: None,
        re_rad: None,
        score: 0.0,
        time_s,
        estimate: None,
        error: None,
        partial: false,
    };
    match result {
        Err(e) => SampleResult { error: Some(e.to_string()), ..base },
        Ok(est) => {
            // Camera c's frame from camera 1's (the identity for camera 1).
            let from_cam1 = camera.camera_from_world * s.cameras[0].world_from_camera();
            let (e, g) = (&(from_cam1 * est.camera_from_model), &(from_cam1 * s.gt_cam1_from_model));
            let pts = &obj.model.points;
            SampleResult {
                adds_m: Some(adds(&obj.nn, pts, e, g)),
                add_m: Some(add(pts, e, g)),
                mssd_m: Some(mssd(pts, e, g, &obj.symmetry_transforms)),
                mspd_px: Some(mspd(pts, e, g, &obj.symmetry_transforms, &camera.k)),
                vsd: s.depth.get(c).and_then(Option::as_ref).map(|d| sample_vsd(d, obj, camera, e, g)),
                te_m: Some(translation_error(e, g)),
                re_rad: Some(rotation_error(e, g)),
                score: est.confidence,
                estimate: Some(*e),
                partial: est.cameras.len() < views_given,
                ..base
            }
        }
    }
}

/// A rendered silhouette's depth as a metrics window (no pixels for an empty render).
fn depth_window(s: &Silhouette) -> DepthWindow<'_> {
    let depth = s.depth.as_deref().unwrap_or(&[]);
    let (width, height) = if depth.is_empty() { (0, 0) } else { (s.width, s.height) };
    DepthWindow { x0: s.x0, y0: s.y0, width, height, depth }
}

/// VSD of one estimate: the model's depth at both poses from the project's rasterizer
/// (nearest front surface), against the test depth.
fn sample_vsd(depth: &TestDepth, obj: &EvalObject, camera: &Camera, est: &Pose, gt: &Pose) -> Vec<f64> {
    let render = |pose: &Pose| silhouette(camera, &obj.model.mesh, pose, true, 0);
    let (e, g) = (render(est), render(gt));
    vsd(
        &depth.window(),
        &depth_window(&e),
        &depth_window(&g),
        &camera.k,
        BOP_VSD_DELTA_M,
        &BOP_VSD_TAUS,
        obj.model.diameter,
    )
}

/// Average recall of VSD over BOP's τ and correctness thresholds θ (both 0.05…0.5): the
/// mean over (τ, θ) of the share of results with e_VSD(τ) < θ; a result without VSD fails.
pub fn ar_vsd(results: &[&SampleResult]) -> f64 {
    let mut total = 0.0;
    for t in 0..BOP_VSD_TAUS.len() {
        let errors: Vec<f64> = results.iter().map(|r| r.vsd.as_ref().map_or(f64::INFINITY, |v| v[t])).collect();
        total += average_recall(&errors, &BOP_VSD_THRESHOLDS);
    }
    total / BOP_VSD_TAUS.len() as f64
}

/// BOP's three average recalls and their mean over some results.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AverageRecalls {
    /// AR_VSD (`None` when some result lacks test depth).
    pub ar_vsd: Option<f64>,
    /// AR_MSSD.
    pub ar_mssd: f64,
    /// AR_MSPD.
    pub ar_mspd: f64,
    /// AR = mean(AR_VSD, AR_MSSD, AR_MSPD), BOP 2019's score (`None` without AR_VSD).
    pub ar: Option<f64>,
}

/// The average recalls of `results`, with `diameter` the diameter of each result's object.
fn average_recalls(results: &[&SampleResult], diameter: impl Fn(&SampleResult) -> f64) -> AverageRecalls {
    let infinite = |e: Option<f64>| e.unwrap_or(f64::INFINITY);
    let mssd: Vec<f64> = results.iter().map(|r| infinite(r.mssd_m) / diameter(r)).collect();
    let mspd: Vec<f64> = results.iter().map(|r| infinite(r.mspd_px) / (r.width as f64 / 640.0)).collect();
    let (ar_mssd, ar_mspd) = (average_recall(&mssd, &BOP_MSSD_THRESHOLDS), average_recall(&mspd, &BOP_MSPD_THRESHOLDS));
    // A refused estimate has no VSD but still counts (as a failure); missing depth does not.
    let has_depth = results.iter().all(|r| r.vsd.is_some() || r.estimate.is_none());
    let ar_vsd = (has_depth && !results.is_empty()).then(|| ar_vsd(results));
    AverageRecalls { ar_vsd, ar_mssd, ar_mspd, ar: ar_vsd.map(|v| (v + ar_mssd + ar_mspd) / 3.0) }
}

/// Builds the report from per-image results.
pub fn summarize(results: &[SampleResult], objects: &BTreeMap<u32, EvalObject>) -> Report {
    let mut per: BTreeMap<String, ObjectSummary> = BTreeMap::new();
    for (id, obj) in objects {
        let rs: Vec<&SampleResult> = results.iter().filter(|r| r.obj_id == *id).collect();
        if rs.is_empty() {
            continue;
        }
        let d = obj.model.diameter;
        // A refused image counts as a failure: its error is +∞.
        let errs = |f: fn(&SampleResult) -> Option<f64>| -> Vec<f64> {
            rs.iter().map(|r| f(r).unwrap_or(f64::INFINITY)).collect()
        };
        let adds_all = errs(|r| r.adds_m);
        let adds_ok: Vec<f64> = rs.iter().filter_map(|r| r.adds_m).collect();
        let st = (!adds_ok.is_empty()).then(|| Stats::new(&adds_ok));
        let te: Vec<f64> = rs.iter().filter_map(|r| r.te_m).collect();
        let re: Vec<f64> = rs.iter().filter_map(|r| r.re_rad.map(f64::to_degrees)).collect();
        let median = |v: &[f64]| (!v.is_empty()).then(|| Stats::new(v).median);
        per.insert(
            obj.name.clone(),
            ObjectSummary {
                n: rs.len(),
                adds_mean_m: st.as_ref().map(|s| s.mean),
                adds_std_m: st.as_ref().map(|s| s.std),
                success_10: success_rate(&adds_all, 0.10 * d),
                success_15: success_rate(&adds_all, 0.15 * d),
                success_20: success_rate(&adds_all, 0.20 * d),
                mssd_success_10: success_rate(&errs(|r| r.mssd_m), 0.10 * d),
                recall: average_recalls(&rs, |_| d),
                median_te_m: median(&te),
                median_re_deg: median(&re),
                refused: rs.iter().filter(|r| r.error.is_some()).count(),
                partial: rs.iter().filter(|r| r.partial).count(),
            },
        );
    }
    let k = per.len().max(1) as f64;
    let mean_of = |f: fn(&ObjectSummary) -> f64| per.values().map(f).sum::<f64>() / k;
    // Over the objects that have a value; none when no object has one.
    let mean_some = |f: fn(&ObjectSummary) -> Option<f64>| {
        let v: Vec<f64> = per.values().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let mean = ObjectSummary {
        n: per.values().map(|s| s.n).sum(),
        adds_mean_m: mean_some(|s| s.adds_mean_m),
        adds_std_m: mean_some(|s| s.adds_std_m),
        success_10: mean_of(|s| s.success_10),
        success_15: mean_of(|s| s.success_15),
        success_20: mean_of(|s| s.success_20),
        mssd_success_10: mean_of(|s| s.mssd_success_10),
        recall: AverageRecalls {
            ar_vsd: mean_some(|s| s.recall.ar_vsd),
            ar_mssd: mean_of(|s| s.recall.ar_mssd),
            ar_mspd: mean_of(|s| s.recall.ar_mspd),
            ar: mean_some(|s| s.recall.ar),
        },
        median_te_m: mean_some(|s| s.median_te_m),
        median_re_deg: mean_some(|s| s.median_re_deg),
        refused: per.values().map(|s| s.refused).sum(),
        partial: per.values().map(|s| s.partial).sum(),
    };
    let time = results.iter().map(|r| r.time_s).sum::<f64>() / results.len().max(1) as f64;
    // BOP's dataset score pools every target (objects weigh by their target count).
    let known: Vec<&SampleResult> = results.iter().filter(|r| objects.contains_key(&r.obj_id)).collect();
    let dataset = average_recalls(&known, |r| objects[&r.obj_id].model.diameter);
    Report { objects: per, mean, dataset, time_per_image_s: time }
}

/// Estimators shared by all worker threads, one per (object, camera-1 intrinsics).
pub struct EstimatorPool {
    config: EstimatorConfig,
    cache_dir: Option<std::path::PathBuf>,
    built: Mutex<BTreeMap<(u32, [u64; 11]), Arc<Estimator>>>,
}

impl EstimatorPool {
    /// A pool with the given settings and template cache.
    pub fn new(config: EstimatorConfig, cache_dir: Option<&Path>) -> Self {
        EstimatorPool { config, cache_dir: cache_dir.map(Path::to_path_buf), built: Mutex::new(BTreeMap::new()) }
    }

    /// The estimator for `obj_id` and `camera`'s intrinsics, built on first use.
    pub fn get(&self, obj_id: u32, model: &EstimatorModel, camera: &Camera) -> Result<Arc<Estimator>, EvalError> {
        let mut key = [0u64; 11];
        for (k, v) in key.iter_mut().zip(camera.k.iter()) {
            *k = v.to_bits();
        }
        key[9] = camera.width as u64;
        key[10] = camera.height as u64;
        let mut built = self.built.lock().expect("pool lock");
        if let Some(e) = built.get(&(obj_id, key)) {
            return Ok(e.clone());
        }
        let e = Arc::new(Estimator::new(model.clone(), camera, self.config, self.cache_dir.as_deref())?);
        built.insert((obj_id, key), e.clone());
        Ok(e)
    }
}

/// Generates the paper's synthetic protocol in memory: per object `scenes` free poses, both
/// cameras, masks from the renderer's segmentation (degraded by `noise`).
///
/// `segmenter` makes the masks: the renderer's ground truth with noise, or a network on the
/// RGB frame (instance `i` is object `i` of the scene), told that the image shows only the
/// one object placed in it ([`FrameInput::shown`]), as a trial's segmenter is.
pub fn synthetic_samples(
    scene: &Arc<Scene>,
    scenes: usize,
    seed: u64,
    segmenter: &dyn Segmenter,
) -> Result<Vec<Sample>, EvalError> {
    let renderer = scene.renderer();
    let n_obj = scene.spec.objects.len();
    let jobs: Vec<(u32, usize)> =
        (0..n_obj).flat_map(|o| (0..scenes).map(move |s| ((o * scenes + s) as u32, o))).collect();
    let outputs = Outputs { rgb: segmenter.needs_rgb() };
    jobs.par_iter()
        .map_init(
            || Sim::new(scene.clone()),
            |sim, &(im_id, object)| {
                let mut rng = image_rng(seed, im_id);
                sim.reset();
                sim.park_objects_except(Some(object));
                let model = &sim.scene().spec.objects[object].0;
                let cameras: Vec<Camera> = (0..sim.scene().cameras().len()).map(|c| sim.camera(c)).collect();
                let pose = free_pose(model, &cameras, 4.0, &mut rng)
                    .ok_or_else(|| EvalError::Dataset(format!("object '{}': no free pose in view", model.name)))?;
                sim.set_object_pose(object, &pose);
                sim.forward();
                let mut masks = Vec::new();
                let mut depth = Vec::new();
                let mut mask_iou = Vec::new();
                for (c, cam) in cameras.iter().enumerate() {
                    let frame = renderer.render_with(sim, cam, outputs);
                    let mask = segmenter
                        .segment(
                            &FrameInput { shown: Some(&[object]), ..FrameInput::from_frame(&frame, c) },
                            object + 1,
                            &mut rng,
                        )
                        .and_then(|mut found| found.swap_remove(object))
                        .map_or_else(|_| Mask::empty(frame.width, frame.height), |d| d.mask);
                    let truth =
                        Mask::from_labels(&frame.seg, frame.width, frame.height, crate::render::seg::object_id(object));
                    mask_iou.push(segmenter.needs_rgb().then(|| truth.ok().and_then(|t| mask.iou(&t).ok())).flatten());
                    depth.push(Some(TestDepth::around(&frame.depth, frame.width, frame.height, &mask)));
                    masks.push(mask);
                }
                Ok(Sample {
                    // As this tool's datasets lay them out: scene k is camera k.
                    scene_ids: (1..=cameras.len() as u32).collect(),
                    im_id,
                    obj_id: object as u32 + 1,
                    gt_cam1_from_model: cameras[0].camera_from_world * pose,
                    cameras,
                    masks,
                    depth,
                    mask_iou,
                })
            },
        )
        .collect()
}

/// The evaluation objects of a scene (obj_id = scene order + 1).
pub fn scene_objects(scene: &Scene) -> BTreeMap<u32, EvalObject> {
    scene
        .objects()
        .enumerate()
        .map(|(i, o): (usize, &ObjectModel)| (i as u32 + 1, EvalObject::new(EstimatorModel::from_object(o))))
        .collect()
}

/// The scene pair a dataset declares as camera 1 and camera 2 of the same instants: this
/// tool's `dataset_info.json` (`"scenes"` naming one scene per camera and
/// `"same_im_id_same_instant": true`); `None` for any other dataset.
pub fn declared_camera_pair(dir: &Path) -> Option<(u32, u32)> {
    let info: serde_json::Value = bop::load_json(&dir.join("dataset_info.json")).ok()?;
    if info.get("same_im_id_same_instant")?.as_bool() != Some(true) {
        return None;
    }
    let mut scenes: Vec<u32> = info.get("scenes")?.as_object()?.keys().filter_map(|k| k.parse().ok()).collect();
    scenes.sort();
    (scenes.len() >= 2).then(|| (scenes[0], scenes[1]))
}

/// Which instances a dataset asks to be found: `test_targets_bop19.json` where present (per
/// scene and image, the objects and their instance counts), else BOP's rule applied per
/// instance (`visib_fract` ≥ 0.1 from `scene_gt_info.json`, every instance without that file).
enum Targets {
    Listed(BTreeMap<(u32, u32, u32), usize>),
    Visible,
}

/// BOP's minimum visible fraction of a target instance (`visib_gt_min` in bop_toolkit).
pub const MIN_VISIBLE_FRACTION: f64 = 0.1;

#[derive(serde::Deserialize)]
struct ListedTarget {
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    inst_count: usize,
}

#[derive(serde::Deserialize)]
struct GtInfo {
    #[serde(default = "fully_visible")]
    visib_fract: f64,
}

fn fully_visible() -> f64 {
    1.0
}

/// Reads a BOP-format dataset: models (PLY, mm) with their info, and per target instance the
/// GT and the masks of one camera, or of two when `cameras` is 2: then `pair` (camera 1's
/// scene, camera 2's) names the scenes, or the dataset declares them
/// ([`declared_camera_pair`]); other datasets are one camera per image. Targets follow BOP
/// (see `Targets`); a dataset without any is an error.
pub fn load_bop(
    dir: &Path,
    cameras: usize,
    pair: Option<(u32, u32)>,
    split: Option<&str>,
    use_visib: bool,
    noise: &NoiseModel,
    seed: u64,
    model: Option<&dyn crate::segmentation::learned::ClassMapModel>,
) -> Result<(Vec<Sample>, BTreeMap<u32, EvalObject>), EvalError> {
    let models_dir = dir.join("models");
    let infos: bop::ModelsInfoFile = bop::load_json(&models_dir.join("models_info.json"))?;
    let names = bop::object_names(dir, infos.keys().copied());
    let mut objects = BTreeMap::new();
    for (id, info) in &infos {
        if !(info.diameter.is_finite() && info.diameter > 0.0) {
            return Err(EvalError::Dataset(format!(
                "{}: obj_id {id} has diameter {} mm; it must be a positive number",
                models_dir.join("models_info.json").display(),
                info.diameter
            )));
        }
        let path = models_dir.join(bop::model_file_name(*id));
        let (mesh, _) = TriMesh::load(&path, 0.001)?;
        // Metrics sample the evaluation model where the dataset has one (BOP's models_eval/).
        let eval_path = dir.join("models_eval").join(bop::model_file_name(*id));
        let eval_mesh = if eval_path.is_file() { TriMesh::load(&eval_path, 0.001)?.0 } else { mesh.clone() };
        let points = if eval_mesh.vertices.len() >= 500 {
            subsample(&eval_mesh.vertices, 3000)
        } else {
            eval_mesh.sample_surface(2000, 0x5eed)
        };
        let syms: Symmetries = info.symmetries();
        let name = names[id].clone();
        let mut model = EstimatorModel::from_mesh(&name, &mesh, points, syms);
        model.diameter = info.diameter / 1000.0;
        objects.insert(*id, EvalObject::new(model));
    }
    let split_dir = ["test", "test_primesense", "val", "train"]
        .iter()
        .map(|s| dir.join(s))
        .find(|p| split.is_none() && p.is_dir())
        .or_else(|| split.map(|s| dir.join(s)))
        .ok_or_else(|| EvalError::Dataset(format!("{}: no test/ (or val/, train/) split folder", dir.display())))?;
    let mut scene_ids: Vec<u32> = std::fs::read_dir(&split_dir)
        .map_err(|e| EvalError::Dataset(format!("{}: {e}", split_dir.display())))?
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect();
    scene_ids.sort();
    let groups: Vec<Vec<u32>> = if cameras >= 2 {
        let (a, b) = pair.or_else(|| declared_camera_pair(dir)).ok_or_else(|| {
            EvalError::Dataset(format!(
                "{}: two cameras need a pair of scenes that show the same instants, and this dataset declares none                  (its dataset_info.json has no \"scenes\" with \"same_im_id_same_instant\": true); pass --pair-scenes A,B                  or evaluate with one camera",
                dir.display()
            ))
        })?;
        for s in [a, b] {
            if !scene_ids.contains(&s) {
                return Err(EvalError::Dataset(format!(
                    "{}: scene {s} of the camera pair ({a}, {b}) does not exist; evaluate one camera (--cameras 1) \
                     or name another pair (--pair-scenes A,B)",
                    split_dir.display()
                )));
            }
        }
        vec![vec![a, b]]
    } else {
        scene_ids.iter().map(|&s| vec![s]).collect()
    };
    let targets_file = dir.join("test_targets_bop19.json");
    let targets = if targets_file.is_file() {
        let listed: Vec<ListedTarget> = bop::load_json(&targets_file)?;
        Targets::Listed(listed.into_iter().map(|t| ((t.scene_id, t.im_id, t.obj_id), t.inst_count)).collect())
    } else {
        Targets::Visible
    };
    let mut samples = Vec::new();
    let segmenter = GroundTruthSegmenter { noise: noise.clone() };
    let mut maps_cache: MapsCache = None;
    for group in groups {
        let load = |sid: u32| -> Result<(bop::SceneCameraFile, bop::SceneGtFile), EvalError> {
            let sdir = split_dir.join(format!("{sid:06}"));
            Ok((bop::load_json(&sdir.join("scene_camera.json"))?, bop::load_json(&sdir.join("scene_gt.json"))?))
        };
        let scenes: Vec<_> = group.iter().map(|&s| load(s)).collect::<Result<_, _>>()?;
        let info_path = split_dir.join(format!("{:06}", group[0])).join("scene_gt_info.json");
        let gt_info: BTreeMap<String, Vec<GtInfo>> =
            if info_path.is_file() { bop::load_json(&info_path)? } else { BTreeMap::new() };
        let (_, gts1) = &scenes[0];
        for (im_id, gts) in gts1 {
            let mut taken: BTreeMap<u32, usize> = BTreeMap::new();
            // An unknown obj_id is an error below, when its instance is reached.
            let shown: Vec<&str> = gts.iter().filter_map(|g| objects.get(&g.obj_id)).map(|o| o.name.as_str()).collect();
            for (gt_id, gt) in gts.iter().enumerate() {
                let rotation = nalgebra::Matrix3::from_row_slice(&gt.cam_R_m2c);
                let orthonormal = (rotation.transpose() * rotation - nalgebra::Matrix3::identity()).amax() < 1e-3
                    && rotation.determinant() > 0.0;
                if !orthonormal || !gt.cam_t_m2c.iter().all(|v| v.is_finite()) {
                    return Err(EvalError::Dataset(format!(
                        "{}: image {im_id}, instance {gt_id}: cam_R_m2c {:?} is not a rotation (or cam_t_m2c is not finite)",
                        split_dir.join(format!("{:06}", group[0])).join("scene_gt.json").display(),
                        gt.cam_R_m2c
                    )));
                }
                if !objects.contains_key(&gt.obj_id) {
                    let gt_file = split_dir.join(format!("{:06}", group[0])).join("scene_gt.json");
                    return Err(EvalError::Dataset(format!(
                        "{}: image {im_id} names obj_id {}, which {} does not list (it has: {})",
                        gt_file.display(),
                        gt.obj_id,
                        models_dir.join("models_info.json").display(),
                        objects.keys().map(u32::to_string).collect::<Vec<_>>().join(", ")
                    )));
                }
                // Every instance is checked; only targets are estimated.
                let wanted = match &targets {
                    Targets::Listed(l) => {
                        let n = taken.entry(gt.obj_id).or_insert(0);
                        *n += 1;
                        *n <= l.get(&(group[0], *im_id, gt.obj_id)).copied().unwrap_or(0)
                    }
                    Targets::Visible => gt_info
                        .get(&im_id.to_string())
                        .and_then(|v| v.get(gt_id))
                        .is_none_or(|i| i.visib_fract >= MIN_VISIBLE_FRACTION),
                };
                if !wanted {
                    continue;
                }
                let mut cams = Vec::new();
                let mut masks = Vec::new();
                let mut depth = Vec::new();
                let mut mask_iou = Vec::new();
                for (k, (camfile, _)) in scenes.iter().enumerate() {
                    let sc = camfile.get(im_id).ok_or_else(|| {
                        EvalError::Dataset(format!("scene {}: no camera for image {im_id}", group[k]))
                    })?;
                    let sub = if use_visib { "mask_visib" } else { "mask" };
                    let scene_dir = split_dir.join(format!("{:06}", group[k]));
                    let path = scene_dir.join(sub).join(bop::mask_file_name(*im_id, gt_id));
                    let has_truth = path.is_file();
                    let predicted = match model {
                        None => None,
                        Some(m) => Some(segment_bop_image(
                            m,
                            &mut maps_cache,
                            &scene_dir,
                            *im_id,
                            &shown,
                            &objects[&gt.obj_id].name,
                        )?),
                    };
                    let (data, w, h) = match (&predicted, has_truth) {
                        (Some((p, _)), false) => (vec![false; p.width * p.height], p.width, p.height),
                        _ => crate::render::io::read_mask(&path)?,
                    };
                    let k_cam = sc.k();
                    let (cx, cy) = (k_cam[(0, 2)], k_cam[(1, 2)]);
                    if !(cx >= 0.0 && cx < w as f64 && cy >= 0.0 && cy < h as f64) {
                        return Err(EvalError::Dataset(format!(
                            "{}: the mask is {w}×{h} but {}'s cam_K puts the principal point at ({cx:.1}, {cy:.1}), \
                             outside it; masks must have the image's size",
                            path.display(),
                            split_dir.join(format!("{:06}", group[k])).join("scene_camera.json").display()
                        )));
                    }
                    let camera_from_world = match sc.camera_from_world() {
                        Some(p) => p,
                        None if k == 0 => {
                            // Single-camera datasets: camera 1 is the world frame.
                            Pose::identity()
                        }
                        None => {
                            return Err(EvalError::Dataset(format!(
                                "scene {}: image {im_id} lacks cam_R_w2c/cam_t_w2c needed for two cameras",
                                group[k]
                            )));
                        }
                    };
                    cams.push(Camera {
                        name: format!("cam{}", k + 1),
                        width: w as u32,
                        height: h as u32,
                        k: sc.k(),
                        camera_from_world,
                    });
                    let truth = Mask { width: w, height: h, data };
                    match predicted {
                        Some((mask, _)) => {
                            mask_iou.push(has_truth.then(|| mask.iou(&truth).ok()).flatten());
                            masks.push(mask);
                        }
                        None => {
                            let labels: Vec<u16> = truth.data.iter().map(|&m| m as u16).collect();
                            let mut rng = image_rng(seed, *im_id * 1000 + gt_id as u32 + 1_000_000 * k as u32);
                            masks.push(
                                segmenter.mask_of(&labels, w, h, 1, &mut rng).unwrap_or_else(|_| Mask::empty(w, h)),
                            );
                            mask_iou.push(None);
                        }
                    }
                    let depth_path = scene_dir.join("depth").join(format!("{im_id:06}.png"));
                    depth.push(
                        depth_path
                            .is_file()
                            .then(|| read_test_depth(&depth_path, sc.depth_scale, (w, h), &masks[k]))
                            .transpose()?,
                    );
                }
                samples.push(Sample {
                    scene_ids: group.clone(),
                    im_id: *im_id,
                    obj_id: gt.obj_id,
                    gt_cam1_from_model: gt.pose(),
                    cameras: cams,
                    masks,
                    depth,
                    mask_iou,
                });
            }
        }
    }
    if samples.is_empty() {
        let why = match targets {
            Targets::Listed(_) => format!("{} lists none of its instances", targets_file.display()),
            Targets::Visible => {
                format!("no instance is visible enough (visib_fract ≥ {MIN_VISIBLE_FRACTION}) or there are none")
            }
        };
        return Err(EvalError::Dataset(format!("{}: nothing to evaluate: {why}", split_dir.display())));
    }
    Ok((samples, objects))
}

/// The last image a segmenter saw: its folder, id, RGB, size and class maps (several objects
/// share an image).
type MapsCache =
    Option<(std::path::PathBuf, u32, Vec<u8>, (usize, usize), crate::segmentation::postprocess::ClassMaps)>;

/// The mask of object `name` that `model` finds in image `im_id` of BOP scene folder
/// `scene_dir` (`rgb/` PNG or JPEG), with its confidence; an empty mask where it finds
/// nothing. The maps are conditioned on the image showing the objects `shown` (its
/// `scene_gt.json`), as BOP's localisation task gives a method the objects in an image.
fn segment_bop_image(
    model: &dyn crate::segmentation::learned::ClassMapModel,
    cache: &mut MapsCache,
    scene_dir: &Path,
    im_id: u32,
    shown: &[&str],
    name: &str,
) -> Result<(Mask, f64), EvalError> {
    use crate::segmentation::postprocess::{RefineParams, class_mask};
    let fresh = !matches!(cache, Some((d, i, ..)) if d == scene_dir && *i == im_id);
    if fresh {
        let path = ["png", "jpg"]
            .iter()
            .map(|ext| scene_dir.join("rgb").join(format!("{im_id:06}.{ext}")))
            .find(|p| p.is_file())
            .ok_or_else(|| {
                EvalError::Dataset(format!("{}: no rgb/{im_id:06}.png or .jpg for the segmenter", scene_dir.display()))
            })?;
        let (rgb, w, h) = crate::render::io::read_rgb(&path).map_err(|e| EvalError::Dataset(e.to_string()))?;
        let maps = model.class_maps(&rgb, w, h).map_err(|e| EvalError::Dataset(format!("{}: {e}", path.display())))?;
        let present: Vec<usize> = shown.iter().filter_map(|o| model.class_of(o).ok()).collect();
        let maps = maps.given_present(&present);
        *cache = Some((scene_dir.to_path_buf(), im_id, rgb, (w, h), maps));
    }
    let (_, _, rgb, (w, h), maps) = cache.as_ref().expect("filled above");
    let class = model.class_of(name).map_err(|e| EvalError::Dataset(e.to_string()))?;
    let found = class_mask(maps, class, rgb, *w, *h, &RefineParams::default(), model.refiner())
        .map_err(|e| EvalError::Dataset(format!("{}: image {im_id}: {e}", scene_dir.display())))?;
    Ok(match found {
        Some(found) => (found.mask, found.score),
        None => (Mask::empty(*w, *h), 0.0),
    })
}

/// A BOP depth PNG (values × `depth_scale` = millimetres) as metres, in the window around
/// `mask`; the image must have the mask's size.
fn read_test_depth(path: &Path, depth_scale: f64, size: (usize, usize), mask: &Mask) -> Result<TestDepth, EvalError> {
    let (raw, w, h) = crate::render::io::read_depth_raw(path)?;
    if (w, h) != size {
        return Err(EvalError::Dataset(format!(
            "{}: the depth image is {w}×{h} but the masks are {}×{}; they must have the image's size",
            path.display(),
            size.0,
            size.1
        )));
    }
    let metres: Vec<f32> = raw.iter().map(|&v| (v as f64 * depth_scale / 1000.0) as f32).collect();
    Ok(TestDepth::around(&metres, w, h, mask))
}

/// Every `len / n`-th point (deterministic).
fn subsample(points: &[nalgebra::Point3<f64>], n: usize) -> Vec<nalgebra::Point3<f64>> {
    let step = points.len().div_ceil(n).max(1);
    points.iter().step_by(step).copied().collect()
}

/// The BOP results rows of per-image results.
///
/// Every row of an image carries the same `time`, the summed estimation time of all that
/// image's estimates, as BOP's submission format asks (bop_toolkit rejects files in which the
/// rows of one image differ in time).
pub fn result_rows(results: &[SampleResult]) -> Vec<ResultRow> {
    let mut per_image: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    for r in results {
        *per_image.entry((r.scene_id, r.im_id)).or_default() += r.time_s;
    }
    results
        .iter()
        .filter_map(|r| {
            r.estimate.map(|pose| ResultRow {
                scene_id: r.scene_id,
                im_id: r.im_id,
                obj_id: r.obj_id,
                score: r.score,
                pose,
                time: per_image[&(r.scene_id, r.im_id)],
            })
        })
        .collect()
}
