//! Writes BOP-format datasets from the simulated rig. Camera 1 is scene `000001`, camera 2
//! scene `000002`; the same `im_id` in both is the same instant.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use super::placement::{free_pose, table_pose};
use super::scenario::Scenario;
use crate::bop::{self, GtInfo, GtPose, ModelInfo, SceneCamera};
use crate::render::raster::Frame;
use crate::render::{Outputs, io, seg};
use crate::sim::{Physics, Scene, SceneRenderer, Sim, SimError};

/// How object poses are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseMode {
    /// Uniformly random orientation, anywhere in both views, not touching the table (the
    /// paper's synthetic evaluation).
    #[default]
    Free,
    /// Resting on the table after physics settles it (the grasp trials' start).
    Table,
}

crate::names::named_enum!(PoseMode, "pose mode", { PoseMode::Free => "free", PoseMode::Table => "table" });

/// Errors writing a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A folder or file could not be written.
    #[error("{path}: cannot write: {reason}")]
    Io {
        /// The path.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// An image could not be written.
    #[error(transparent)]
    Image(#[from] io::ImageError),
    /// The folder already holds a dataset.
    #[error("{}: already holds a dataset; pass --overwrite to replace it (its images are removed first), or another --out", path.display())]
    Exists {
        /// The folder.
        path: PathBuf,
    },
    /// A BOP file could not be written.
    #[error(transparent)]
    Bop(#[from] bop::BopError),
    /// The simulation failed while settling an object.
    #[error("image {im_id}: {cause}")]
    Sim {
        /// Image id.
        im_id: u32,
        /// Cause.
        cause: SimError,
    },
    /// No free pose fits in both views.
    #[error("object '{object}': no pose found with the whole object inside every camera's image")]
    NoFreePose {
        /// Object name.
        object: String,
    },
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::Io { path: path.into(), reason: e.to_string() }
}

pub use super::streams::image_rng;

/// What one image produced, per camera.
struct ImageRecord {
    im_id: u32,
    cameras: Vec<(SceneCamera, GtPose, GtInfo)>,
}

/// Summary of a written dataset.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetSummary {
    /// Dataset folder.
    pub path: PathBuf,
    /// Images per camera.
    pub images: usize,
    /// Objects.
    pub objects: Vec<String>,
    /// Per object, how many images had it fully out of some camera's view.
    pub empty_masks: usize,
    /// The images asked for were not all written (stopped): the files describe those that were.
    pub interrupted: bool,
}

/// What [`write_dataset`] writes.
#[derive(Clone, Debug, Default)]
pub struct DatasetOptions {
    /// Images per object (and camera).
    pub scenes_per_object: usize,
    /// How poses are drawn.
    pub mode: PoseMode,
    /// The dataset's seed.
    pub seed: u64,
    /// Replace a dataset already in the folder (its images are removed first).
    pub overwrite: bool,
    /// Set to stop: images being written finish, no new one starts, and the JSON files describe
    /// what was written.
    pub stop: Option<Arc<AtomicBool>>,
}

/// Writes `scenes_per_object` images per object and camera into `out`.
pub fn write_dataset(
    scenario: &Scenario,
    scene: Arc<Scene>,
    options: &DatasetOptions,
    out: &Path,
) -> Result<DatasetSummary, DatasetError> {
    let DatasetOptions { scenes_per_object, mode, seed, overwrite, ref stop } = *options;
    let split = out.join("test");
    let holds_dataset = ["models", "test", "dataset_info.json", "camera.json"].iter().any(|f| out.join(f).exists());
    if holds_dataset {
        if !overwrite {
            return Err(DatasetError::Exists { path: out.into() });
        }
        for stale in ["models", "models_eval", "test"] {
            let d = out.join(stale);
            if d.exists() {
                std::fs::remove_dir_all(&d).map_err(|e| io_err(&d, e))?;
            }
        }
    }
    let n_cams = scene.cameras().len();
    for d in ["models", "models_eval"] {
        std::fs::create_dir_all(out.join(d)).map_err(|e| io_err(&out.join(d), e))?;
    }
    for c in 0..n_cams {
        for sub in ["rgb", "depth", "mask", "mask_visib"] {
            let d = split.join(format!("{:06}", c + 1)).join(sub);
            std::fs::create_dir_all(&d).map_err(|e| io_err(&d, e))?;
        }
    }
    let mut models_info = bop::ModelsInfoFile::new();
    for (i, obj) in scene.objects().enumerate() {
        let id = i as u32 + 1;
        // An untextured object's flat colour goes into the PLY as vertex colours, as BOP's
        // models carry theirs, so a model trained on the folder sees what rgb/ shows.
        let mut mesh = obj.mesh.clone();
        if mesh.colors.is_none() && mesh.texture.is_none() {
            let c = obj.rgba.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
            mesh.colors = Some(vec![[c[0], c[1], c[2]]; mesh.vertices.len()]);
        }
        // The evaluation models are the models themselves: their surface is what the metrics
        // sample, and bop_toolkit's scripts read models_eval/.
        for d in ["models", "models_eval"] {
            mesh.write_ply(&out.join(d).join(bop::model_file_name(id)), 1000.0).map_err(|e| io_err(&out.join(d), e))?;
        }
        models_info.insert(id, ModelInfo::of(obj));
    }
    bop::save_json(&out.join("models/models_info.json"), &models_info)?;
    bop::save_json(&out.join("models_eval/models_info.json"), &models_info)?;
    let renderer = scene.renderer();
    let n_objects = scene.spec.objects.len();
    let jobs: Vec<(u32, usize)> = (0..n_objects)
        .flat_map(|o| (0..scenes_per_object).map(move |s| ((o * scenes_per_object + s) as u32, o)))
        .collect();
    let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));
    let records: Vec<Option<ImageRecord>> = jobs
        .par_iter()
        .map_init(
            || Sim::new(scene.clone()),
            |sim, &(im_id, object)| {
                if stopped() {
                    return Ok(None);
                }
                ImageWriter { scenario, renderer: &renderer, mode, seed, split: &split }
                    .write(sim, im_id, object)
                    .map(Some)
            },
        )
        .collect::<Result<_, _>>()?;
    let interrupted = records.iter().any(Option::is_none);
    let records: Vec<ImageRecord> = records.into_iter().flatten().collect();
    let mut empty = 0;
    for c in 0..n_cams {
        let dir = split.join(format!("{:06}", c + 1));
        let mut cams = bop::SceneCameraFile::new();
        let mut gts = bop::SceneGtFile::new();
        let mut infos = bop::SceneGtInfoFile::new();
        for r in &records {
            let (cam, gt, info) = r.cameras[c].clone();
            if info.px_count_visib == 0 {
                empty += 1;
            }
            cams.insert(r.im_id, cam);
            gts.insert(r.im_id, vec![gt]);
            infos.insert(r.im_id, vec![info]);
        }
        bop::save_json(&dir.join("scene_camera.json"), &cams)?;
        bop::save_json(&dir.join("scene_gt.json"), &gts)?;
        bop::save_json(&dir.join("scene_gt_info.json"), &infos)?;
    }
    // BOP's target list: every instance visible enough, in every scene (camera).
    let targets: Vec<serde_json::Value> = (0..n_cams)
        .flat_map(|c| {
            records.iter().filter_map(move |r| {
                let (_, gt, info) = &r.cameras[c];
                (info.visib_fract >= super::evaluate::MIN_VISIBLE_FRACTION).then(
                    || serde_json::json!({"scene_id": c + 1, "im_id": r.im_id, "obj_id": gt.obj_id, "inst_count": 1}),
                )
            })
        })
        .collect();
    bop::save_json(&out.join("test_targets_bop19.json"), &targets)?;
    let sim = Sim::new(scene.clone());
    let c0 = sim.camera(0);
    bop::save_json(
        &out.join("camera.json"),
        &serde_json::json!({"cx": c0.cx(), "cy": c0.cy(), "fx": c0.fx(), "fy": c0.fy(), "width": c0.width, "height": c0.height, "depth_scale": 1.0}),
    )?;
    let names: Vec<String> = scene.objects().map(|o| o.name.clone()).collect();
    let scenes: serde_json::Map<String, serde_json::Value> =
        scene.cameras().iter().enumerate().map(|(c, cam)| (format!("{:06}", c + 1), cam.name.clone().into())).collect();
    bop::save_json(
        &out.join("dataset_info.json"),
        &serde_json::json!({
            "generator": "grasp-testbed dataset",
            "scenario": scenario.path.display().to_string(),
            "split": "test",
            "scenes": scenes,
            "same_im_id_same_instant": true,
            "objects": names.iter().enumerate().map(|(i, n)| (format!("{}", i + 1), serde_json::Value::from(n.clone()))).collect::<serde_json::Map<_, _>>(),
            "pose_mode": mode,
            "seed": seed,
            "images_per_scene": records.len(),
            "units": "mm (BOP)",
        }),
    )?;
    Ok(DatasetSummary { path: out.into(), images: records.len(), objects: names, empty_masks: empty, interrupted })
}

#[allow(clippy::too_many_arguments)]
/// What every image of one dataset is written with.
struct ImageWriter<'a> {
    scenario: &'a Scenario,
    renderer: &'a SceneRenderer,
    mode: PoseMode,
    seed: u64,
    /// The split folder (`test/`).
    split: &'a Path,
}

impl ImageWriter<'_> {
    /// Poses object `object` for image `im_id`, renders every camera and writes its files.
    fn write(&self, sim: &mut Sim, im_id: u32, object: usize) -> Result<ImageRecord, DatasetError> {
        let ImageWriter { scenario, renderer, mode, seed, split } = *self;
        let mut rng = image_rng(seed, im_id);
        sim.reset();
        sim.park_objects_except(Some(object));
        let model = &sim.scene().spec.objects[object].0;
        let cameras: Vec<_> = (0..sim.scene().cameras().len()).map(|c| sim.camera(c)).collect();
        match mode {
            PoseMode::Free => {
                let pose = free_pose(model, &cameras, 4.0, &mut rng)
                    .ok_or_else(|| DatasetError::NoFreePose { object: model.name.clone() })?;
                sim.set_object_pose(object, &pose);
                sim.forward();
            }
            PoseMode::Table => {
                let pose = table_pose(model, &scenario.placement, &mut rng);
                sim.set_object_pose(object, &pose);
                sim.forward();
                sim.settle(scenario.placement.settle_s.max(0.5), 2e-3)
                    .map_err(|cause| DatasetError::Sim { im_id, cause })?;
            }
        }
        let id = seg::object_id(object);
        let mut per_cam = Vec::new();
        for (c, cam) in cameras.iter().enumerate() {
            let dir = split.join(format!("{:06}", c + 1));
            let frame = renderer.render_with(sim, cam, Outputs { rgb: true });
            let full = renderer.render_object_only(sim, cam, object);
            io::write_rgb(&frame, &dir.join("rgb").join(format!("{im_id:06}.png")))?;
            io::write_depth_mm(&frame, &dir.join("depth").join(format!("{im_id:06}.png")))?;
            let visib = frame.mask(id);
            let all = full.mask(id);
            io::write_mask(&all, frame.width, frame.height, &dir.join("mask").join(bop::mask_file_name(im_id, 0)))?;
            io::write_mask(
                &visib,
                frame.width,
                frame.height,
                &dir.join("mask_visib").join(bop::mask_file_name(im_id, 0)),
            )?;
            let (r_w2c, t_w2c) = bop::pose_to_bop(&cam.camera_from_world);
            let (r_m2c, t_m2c) = bop::pose_to_bop(&(cam.camera_from_world * sim.object_pose(object)));
            let camera = SceneCamera {
                cam_K: bop::k_to_bop(&cam.k),
                depth_scale: 1.0,
                cam_R_w2c: Some(r_w2c),
                cam_t_w2c: Some(t_w2c),
            };
            let gt = GtPose { obj_id: object as u32 + 1, cam_R_m2c: r_m2c, cam_t_m2c: t_m2c };
            per_cam.push((camera, gt, gt_info(&all, &visib, &frame)));
        }
        Ok(ImageRecord { im_id, cameras: per_cam })
    }
}

/// Bounding box (x, y, w, h) of a mask; -1s when empty.
pub fn bbox(mask: &[bool], width: usize) -> [i64; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, -1i64, -1i64);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = ((i % width) as i64, (i / width) as i64);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x1 < 0 { [-1, -1, -1, -1] } else { [x0, y0, x1 - x0 + 1, y1 - y0 + 1] }
}

/// BOP `scene_gt_info` entry from the full and visible masks of one object.
pub fn gt_info(all: &[bool], visib: &[bool], frame: &Frame) -> GtInfo {
    let count = |m: &[bool]| m.iter().filter(|&&v| v).count() as u64;
    let px_all = count(all);
    let px_visib = count(visib);
    let valid = all.iter().zip(&frame.depth).filter(|(m, d)| **m && **d > 0.0).count() as u64;
    GtInfo {
        bbox_obj: bbox(all, frame.width),
        bbox_visib: bbox(visib, frame.width),
        px_count_all: px_all,
        px_count_valid: valid,
        px_count_visib: px_visib,
        visib_fract: if px_all > 0 { px_visib as f64 / px_all as f64 } else { 0.0 },
    }
}
