//! Training the learned segmenter on a scenario's objects, and measuring a segmentation model
//! on frames it never saw: mask IoU and boundary error per object, at full resolution,
//! after the post-processing a trial uses.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::Scenario;
use super::seg_data::{FrameGenerator, LabelledFrame, SkippedFrame, Split};
use crate::models::object::{CollisionMode, ObjectSource, ObjectSpec};
use crate::segmentation::learned::train::{EpochStats, TrainConfig, TrainSample, Trainer};
use crate::segmentation::learned::{ClassMapModel, LearnedModel, ModelError, refine};
use crate::segmentation::postprocess::{ClassMaps, RefineParams, boundary_error_px, class_mask};
use crate::sim::mujoco::Scene;
use rand::SeedableRng;

/// Density of a BOP model's objects, kg/m³ (water's): BOP publishes no masses, and training
/// frames need the objects only to come to rest on the table, whatever they weigh.
pub const BOP_MODEL_DENSITY: f64 = 1000.0;

/// The objects of a BOP `models/` folder as a scenario's objects, to train on instead of the
/// scenario's own: every `obj_XXXXXX.ply` that its `models_info.json` lists, in millimetres
/// and with the PLY's vertex colours, named as [`crate::bop::object_names`] names them (the
/// dataset's `dataset_info.json` one folder up, else `obj_XXXXXX`), with the declared
/// symmetries, white where a mesh has no colours, and one convex hull each to settle on.
pub fn bop_model_objects(models_dir: &Path) -> Result<Vec<ObjectSpec>, TrainSegError> {
    let info_path = models_dir.join("models_info.json");
    let infos: crate::bop::ModelsInfoFile =
        crate::bop::load_json(&info_path).map_err(|e| TrainSegError::Input(e.to_string()))?;
    if infos.is_empty() {
        return Err(TrainSegError::Input(format!("{}: lists no objects", info_path.display())));
    }
    let canonical = models_dir.canonicalize().unwrap_or_else(|_| models_dir.to_path_buf());
    let dataset = canonical.parent().unwrap_or(&canonical);
    let names = crate::bop::object_names(dataset, infos.keys().copied());
    let mut seen = std::collections::BTreeSet::new();
    for name in names.values() {
        super::scenario::check_file_name(name).map_err(|reason| {
            TrainSegError::Input(format!("{}: object name {reason}", dataset.join("dataset_info.json").display()))
        })?;
        if !seen.insert(name) {
            return Err(TrainSegError::Input(format!(
                "{}: object name '{name}' appears twice; class names must be unique",
                dataset.join("dataset_info.json").display()
            )));
        }
    }
    infos
        .iter()
        .map(|(id, info)| {
            let path = models_dir.join(crate::bop::model_file_name(*id));
            if !path.is_file() {
                return Err(TrainSegError::Input(format!(
                    "{}: obj_id {id} has no mesh {}",
                    info_path.display(),
                    path.display()
                )));
            }
            Ok(ObjectSpec {
                name: names[id].clone(),
                source: ObjectSource::File { path, scale: 0.001 },
                density: BOP_MODEL_DENSITY,
                mass: None,
                symmetries: Some(info.symmetries()),
                collision: Some(CollisionMode::Hull),
                rgba: [1.0; 4],
                material: crate::models::Material::default(),
                grasps: Vec::new(),
            })
        })
        .collect()
}

/// Settings of `train-seg`.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSegOptions {
    /// Training frames rendered (each one to three objects).
    pub images: usize,
    /// Validation frames, from a separate random stream.
    pub validation_images: usize,
    /// Epochs in all (a resumed run continues to this many).
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// The network's width.
    pub base_channels: usize,
    /// Frame pixels per network input pixel.
    pub input_scale: usize,
    /// Adam's initial step size.
    pub learning_rate: f64,
    /// Training crop side, network input pixels ([`TrainConfig::crop`]).
    pub crop: usize,
    /// Seed of frames, weights and shuffles.
    pub seed: u64,
    /// Continue the checkpoint in the output folder.
    pub resume: bool,
    /// Epochs of the crop refiner ([`crate::segmentation::learned::refine`]), trained after
    /// the frame network; 0 trains none.
    pub refiner_epochs: usize,
    /// The refiner's input side, pixels (a multiple of 8).
    pub refiner_side: usize,
    /// Refiner training crops per visible object and frame.
    pub refiner_crops: usize,
    /// Share of the training frames whose objects float free in the air, turned at random
    /// ([`FrameGenerator::with_free_fraction`]); the validation frames always rest.
    pub free_fraction: f64,
    /// Placements per object of the scene check ([`scene_check`]): each object alone at rest,
    /// as a trial shows it, in every camera a trial uses; 0 checks nothing.
    pub scene_placements: usize,
}

impl Default for TrainSegOptions {
    fn default() -> Self {
        TrainSegOptions {
            // 1200 resting frames and 300 free ones (README, "Objects free in the air").
            images: 1500,
            validation_images: 100,
            epochs: 40,
            batch: 8,
            base_channels: 16,
            input_scale: 4,
            learning_rate: 3e-3,
            crop: 128,
            seed: 0,
            resume: false,
            refiner_epochs: 20,
            refiner_side: 96,
            refiner_crops: 2,
            free_fraction: 0.2,
            scene_placements: 10,
        }
    }
}

/// What a training run reports as it goes.
pub trait TrainProgress: Sync {
    /// A frame was rendered (`split` says which set).
    fn frame_rendered(&self, split: Split);
    /// Epoch `epoch` (1-based) made step `step` of `steps` with loss `loss`.
    fn step(&self, epoch: usize, step: usize, steps: usize, loss: f64);
    /// An epoch ended.
    fn epoch(&self, stats: &EpochStats);
    /// The crop refiner's training begins (its epochs are counted from 1 again).
    fn refiner_started(&self, _crops: usize) {}
}

/// One object's segmentation scores on a set of frames.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectSegScore {
    /// Object name.
    pub object: String,
    /// Frames where it is visible (at least [`MIN_VISIBLE_PX`] pixels).
    pub frames: usize,
    /// Frames where the segmenter found no mask.
    pub missed: usize,
    /// Mean IoU against the visible-pixel ground truth (a miss counts 0).
    pub mean_iou: f64,
    /// Mean symmetric boundary distance, pixels, over the frames with a mask.
    pub mean_boundary_px: f64,
    /// Its median over the same frames: the boundary where the right object is found, which a
    /// few masks on another object ([`ObjectSegScore::off_object`]) do not move.
    #[serde(default)]
    pub median_boundary_px: f64,
    /// Frames whose mask lies on something else: IoU under [`OFF_OBJECT_IOU`].
    #[serde(default)]
    pub off_object: usize,
    /// Of its visible pixels in all its frames, the share whose cell on the network's own
    /// grid (before the post-processing) is most probably background: the object not seen.
    #[serde(default)]
    pub pixels_as_background: f64,
    /// The share whose cell is most probably another object: the object seen but taken for
    /// another. Beside `pixels_as_background` this says whether the misses are of finding or
    /// of recognising.
    #[serde(default)]
    pub pixels_as_other_object: f64,
}

/// One camera's scores in the scene check ([`scene_check`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraSegScores {
    /// The camera, from 1.
    pub camera: usize,
    /// Per object.
    pub scores: Vec<ObjectSegScore>,
}

/// Scores `model` on the scene as a trial shows it: each object of `generator`'s scene alone
/// at rest, `per_object` placements each, in the scenario's own look, per camera, after the
/// trial's post-processing with the refiner. Randomised validation frames say how a model
/// generalises; this says what its trials will see: a camera where it misses an object fails
/// that object's trials as `perception_failed`, and a mask on something else misleads the
/// estimate.
pub fn scene_check(
    model: &dyn ClassMapModel,
    generator: &FrameGenerator<'_>,
    per_object: usize,
    stop: Option<&AtomicBool>,
) -> (Vec<CameraSegScores>, Vec<SkippedFrame>) {
    let classes = generator.classes();
    let (per_camera, skipped) = generator.scene_check_frames(per_object, stop);
    let scores = per_camera
        .iter()
        .enumerate()
        .map(|(c, frames)| CameraSegScores {
            camera: c + 1,
            scores: evaluate_segmentation(model, &classes, frames, true),
        })
        .collect();
    (scores, skipped)
}

/// A line for each object and camera of a scene check where some frame's mask missed the
/// object or lay on something else (trials that fail before the grasp, or grasp from a pose
/// the other cameras alone had to carry), or where no frame showed the object to check.
pub fn scene_warnings(check: &[CameraSegScores]) -> Vec<String> {
    check
        .iter()
        .flat_map(|cam| cam.scores.iter().map(move |s| (cam.camera, s)))
        .filter(|(_, s)| s.frames == 0 || s.missed + s.off_object > 0)
        .map(|(camera, s)| match s.frames {
            0 => format!(
                "{} in camera {camera}: not checked, no placement showed it with {MIN_VISIBLE_PX} pixels or more (skipped placements are counted in the card's skipped_frames)",
                s.object
            ),
            _ => format!(
                "{} in camera {camera}: {} of {} frames without a mask on it ({} missed, {} on something else); its trials fail as perception_failed there or estimate from the wrong mask. Retrain with another --seed, or more --images or --epochs",
                s.object,
                s.missed + s.off_object,
                s.frames,
                s.missed,
                s.off_object
            ),
        })
        .collect()
}

/// A mask overlapping the true one less than this is on another thing, not a rough edge.
pub const OFF_OBJECT_IOU: f64 = 0.1;

/// Training frames rendered at once before they are reduced to samples.
const FRAME_CHUNK: usize = 64;

/// Pixels an object needs in a frame to be scored.
pub const MIN_VISIBLE_PX: usize = 100;

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainSegError {
    /// Too many frames could not be simulated to train on the rest.
    #[error(
        "{skipped} of {requested} {split:?} frames could not be simulated (at most half may be skipped); the first, frame {first_index}: {first_error}"
    )]
    Frames {
        /// Which split.
        split: Split,
        /// Frames skipped.
        skipped: usize,
        /// Frames asked for.
        requested: usize,
        /// The first skipped frame's index.
        first_index: u64,
        /// What the simulation said there.
        first_error: String,
    },
    /// The model or checkpoint could not be read or written.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The network failed.
    #[error("training: {0}")]
    Candle(#[from] candle_core::Error),
    /// Wrong settings.
    #[error("{0}")]
    Input(String),
}

/// What a finished (or stopped) run did.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSegSummary {
    /// Epochs done in all (including resumed ones).
    pub epochs: usize,
    /// Full-resolution scores on the validation frames.
    pub validation: Vec<ObjectSegScore>,
    /// The same without the crop refiner, when one was trained.
    pub validation_without_refiner: Option<Vec<ObjectSegScore>>,
    /// The scene check ([`scene_check`]), per camera; empty when none was asked for or the run
    /// was stopped before it.
    pub scene_check: Vec<CameraSegScores>,
    /// Seconds the scene check took, rendering and scoring.
    pub scene_check_s: f64,
    /// Seconds spent rendering frames in this call.
    pub render_s: f64,
    /// Seconds spent training in this call.
    pub train_s: f64,
    /// Frames left out because the simulation could not settle them (at most half a split).
    pub skipped_frames: Vec<SkippedFrame>,
    /// True when `stop` ended it early (the last finished epoch is saved).
    pub interrupted: bool,
}

/// Trains a segmenter for every object of `scene` (built with all of `scenario`'s objects)
/// into model folder `out`, saving the model and a checkpoint after every epoch.
pub fn train_segmenter(
    scenario: &Scenario,
    scene: Arc<Scene>,
    out: &Path,
    options: &TrainSegOptions,
    progress: &dyn TrainProgress,
    stop: Option<&AtomicBool>,
) -> Result<TrainSegSummary, TrainSegError> {
    if options.images == 0 || options.validation_images == 0 || options.batch == 0 || options.epochs == 0 {
        return Err(TrainSegError::Input("images, validation images, batch and epochs must be positive".into()));
    }
    if options.refiner_epochs > 0
        && (options.refiner_side == 0 || options.refiner_side % crate::segmentation::learned::net::INPUT_MULTIPLE != 0)
    {
        return Err(TrainSegError::Input(format!(
            "the refiner's side must be a positive multiple of {}, not {}",
            crate::segmentation::learned::net::INPUT_MULTIPLE,
            options.refiner_side
        )));
    }
    let camera = scene.cameras().first().ok_or_else(|| TrainSegError::Input("the scenario has no camera".into()))?;
    let frame_size = [camera.width as usize, camera.height as usize];
    if !(0.0..=1.0).contains(&options.free_fraction) {
        return Err(TrainSegError::Input(format!(
            "the share of free frames must be within 0–1, not {}",
            options.free_fraction
        )));
    }
    let generator =
        FrameGenerator::new(scenario, scene.clone(), options.seed).with_free_fraction(options.free_fraction);
    let classes = generator.classes();
    let config = TrainConfig {
        classes: classes.clone(),
        base_channels: options.base_channels,
        input_channels: 3,
        input_scale: options.input_scale,
        frame_size,
        epochs: options.epochs,
        batch: options.batch,
        learning_rate: options.learning_rate,
        crop: options.crop,
        seed: options.seed,
    };
    let mut trainer = match options.resume {
        true => {
            check_resumed_frame_counts(out, options)?;
            resumed_or_new(out, &config)?
        }
        false => {
            if out.join(crate::segmentation::learned::CARD_FILE).exists() {
                return Err(TrainSegError::Input(format!(
                    "{} already holds a model; pass --resume to continue its training, or choose another folder",
                    out.display()
                )));
            }
            Trainer::new(config.clone())?
        }
    };
    let t = std::time::Instant::now();
    let mut skipped: Vec<SkippedFrame> = Vec::new();
    let mut render = |split, range| {
        let r = generator.frames(split, range, stop, &|| progress.frame_rendered(split));
        skipped.extend(r.skipped);
        r.frames
    };
    let n_classes = classes.len() + 1;
    let to_samples = |frames: &[LabelledFrame]| -> Vec<TrainSample> {
        frames
            .iter()
            .map(|f| TrainSample::from_frame(&f.rgb, &f.labels, f.width, f.height, options.input_scale, n_classes))
            .collect()
    };
    // Each frame's crops draw from their own stream, so they do not depend on the chunking.
    let refiner_crops = |frames: &[LabelledFrame], split: Split, first: usize| -> Vec<TrainSample> {
        if options.refiner_epochs == 0 {
            return Vec::new();
        }
        frames
            .iter()
            .enumerate()
            .flat_map(|(k, f)| {
                let stream = (0xC809_u64 << 40) ^ ((split as u64) << 32) ^ (first + k) as u64;
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed ^ stream);
                refine::refiner_samples(
                    &f.rgb,
                    &f.labels,
                    f.width,
                    f.height,
                    &f.placed,
                    options.input_scale * crate::segmentation::learned::net::OUTPUT_STRIDE,
                    options.refiner_side,
                    options.refiner_crops,
                    &mut rng,
                )
            })
            .collect()
    };
    let validation_frames = render(Split::Validation, 0..options.validation_images as u64);
    let validation = to_samples(&validation_frames);
    let refiner_validation = refiner_crops(&validation_frames, Split::Validation, 0);
    // Training frames become samples a chunk at a time: full frames are 25 times larger.
    let mut training = Vec::with_capacity(options.images);
    let mut refiner_training = Vec::new();
    for start in (0..options.images as u64).step_by(FRAME_CHUNK) {
        let end = (start + FRAME_CHUNK as u64).min(options.images as u64);
        let frames = render(Split::Training, start..end);
        refiner_training.extend(refiner_crops(&frames, Split::Training, start as usize));
        training.extend(to_samples(&frames));
    }
    check_skipped(&skipped, Split::Validation, options.validation_images)?;
    check_skipped(&skipped, Split::Training, options.images)?;
    let render_s = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let stopped = || stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let notes = |trainer: &Trainer, scores: Option<&[ObjectSegScore]>| {
        serde_json::json!({
            "scenario": scenario.path.display().to_string(),
            "images": options.images,
            "validation_images": options.validation_images,
            "free_fraction": options.free_fraction,
            "skipped_frames": skipped.len(),
            "seed": options.seed,
            "epochs": trainer.history.len(),
            "parameters": trainer.net().parameter_count(),
            "history": trainer.history,
            "validation": scores,
        })
    };
    train_remaining_epochs(&mut trainer, out, &training, &validation, |t| notes(t, None), progress, &stopped)?;
    trainer.save(out, notes(&trainer, None))?;
    let refiner_dir = out.join(refine::REFINER_DIR);
    let refined = options.refiner_epochs > 0 && !refiner_training.is_empty();
    if refined && !stopped() {
        let config = TrainConfig {
            classes: vec![refine::REFINER_CLASS.to_string()],
            input_channels: refine::REFINER_INPUTS,
            input_scale: 1,
            frame_size: [options.refiner_side; 2],
            epochs: options.refiner_epochs,
            crop: 0,
            seed: options.seed ^ 0xC809,
            ..config
        };
        let mut refiner = match options.resume {
            true => resumed_or_new(&refiner_dir, &config)?,
            false => Trainer::new(config)?,
        };
        progress.refiner_started(refiner_training.len());
        let refiner_notes = |r: &Trainer| {
            serde_json::json!({
                "crops": refiner_training.len(),
                "validation_crops": refiner_validation.len(),
                "crops_per_object": options.refiner_crops,
                "epochs": r.history.len(),
                "parameters": r.net().parameter_count(),
                "history": r.history,
            })
        };
        train_remaining_epochs(
            &mut refiner,
            &refiner_dir,
            &refiner_training,
            &refiner_validation,
            refiner_notes,
            progress,
            &stopped,
        )?;
    }
    let train_s = t.elapsed().as_secs_f64();
    // Scored as a trial loads it: from the saved files.
    let model = LearnedModel::load(out)?;
    let scores = evaluate_segmentation(&model, &classes, &validation_frames, true);
    let without = model.refiner().is_some().then(|| evaluate_segmentation(&model, &classes, &validation_frames, false));
    // The frames to train on are done with; the check's frames take their place.
    drop((training, refiner_training));
    let t = std::time::Instant::now();
    let checked = options.scene_placements > 0 && !stopped();
    let (check, check_skipped) = match checked {
        true => scene_check(&model, &generator, options.scene_placements, stop),
        false => (Vec::new(), Vec::new()),
    };
    let scene_check_s = t.elapsed().as_secs_f64();
    let mut card_notes = notes(&trainer, Some(&scores));
    card_notes["validation_without_refiner"] = serde_json::json!(without);
    card_notes["skipped_frames"] = serde_json::json!(skipped.len() + check_skipped.len());
    if checked {
        card_notes["scene_placements"] = serde_json::json!(options.scene_placements);
        card_notes["scene_check"] = serde_json::json!(check);
    }
    trainer.save(out, card_notes)?;
    skipped.extend(check_skipped);
    Ok(TrainSegSummary {
        epochs: trainer.history.len(),
        validation: scores,
        validation_without_refiner: without,
        scene_check: check,
        scene_check_s,
        render_s,
        train_s,
        skipped_frames: skipped,
        interrupted: stopped(),
    })
}

/// Skipped frames are tolerated up to half of a split: beyond that the scene itself is wrong
/// (an object that never comes to rest), and training on the rest would hide it.
pub fn check_skipped(skipped: &[SkippedFrame], split: Split, requested: usize) -> Result<(), TrainSegError> {
    let of_split: Vec<&SkippedFrame> = skipped.iter().filter(|s| s.split == split).collect();
    match of_split.first() {
        Some(first) if 2 * of_split.len() > requested => Err(TrainSegError::Frames {
            split,
            skipped: of_split.len(),
            requested,
            first_index: first.index,
            first_error: first.error.clone(),
        }),
        _ => Ok(()),
    }
}

/// The run checkpointed (or finished) in `folder`, else a fresh one.
fn resumed_or_new(folder: &Path, config: &TrainConfig) -> Result<Trainer, TrainSegError> {
    match Trainer::resume(folder, config)? {
        Some(trainer) => Ok(trainer),
        None => Ok(Trainer::new(config.clone())?),
    }
}

/// Trains `trainer` up to its configured epochs, or until `stopped`, saving it into `folder`
/// with `notes` after every epoch.
fn train_remaining_epochs(
    trainer: &mut Trainer,
    folder: &Path,
    training: &[TrainSample],
    validation: &[TrainSample],
    notes: impl Fn(&Trainer) -> serde_json::Value,
    progress: &dyn TrainProgress,
    stopped: &dyn Fn() -> bool,
) -> Result<(), TrainSegError> {
    while trainer.history.len() < trainer.config.epochs && !stopped() {
        let epoch = trainer.history.len() + 1;
        let stats = trainer.train_epoch(training, validation, |s, n, loss| progress.step(epoch, s, n, loss))?;
        trainer.save(folder, notes(trainer))?;
        progress.epoch(&stats);
    }
    Ok(())
}

/// Refuses to resume the run in `out` when its model card says it rendered other frame counts
/// than `options` ask for: its remaining epochs would train on other frames than its first,
/// and the card would name the new counts for them all. A missing or unreadable card is left
/// to the loading of the checkpoint to report.
fn check_resumed_frame_counts(out: &Path, options: &TrainSegOptions) -> Result<(), TrainSegError> {
    let Ok(card) = crate::segmentation::learned::ModelCard::read(out) else { return Ok(()) };
    let path = out.join(crate::segmentation::learned::CARD_FILE);
    for (key, asked) in [("images", options.images), ("validation_images", options.validation_images)] {
        match card.training.get(key).and_then(|v| v.as_u64()) {
            Some(had) if had != asked as u64 => {
                return Err(TrainSegError::Input(format!(
                    "{}: the run being resumed rendered training.{key} = {had} frames, this one asks for {asked}; pass the same, or train into a new folder",
                    path.display()
                )));
            }
            _ => {}
        }
    }
    // A card from before the key trained on resting frames only.
    let had = card.training.get("free_fraction").and_then(|v| v.as_f64()).unwrap_or(0.0);
    if had != options.free_fraction {
        return Err(TrainSegError::Input(format!(
            "{}: the run being resumed trained with training.free_fraction = {had}, this one asks for {}; pass the same, or train into a new folder",
            path.display(),
            options.free_fraction
        )));
    }
    Ok(())
}

/// IoU and boundary error per object of `model` on `frames` (labels: class `i + 1` is
/// `objects[i]`), after the trial's post-processing: the maps conditioned on the objects
/// placed in the frame, then [`class_mask`], with the model's crop refiner if `use_refiner`.
pub fn evaluate_segmentation(
    model: &dyn ClassMapModel,
    objects: &[String],
    frames: &[LabelledFrame],
    use_refiner: bool,
) -> Vec<ObjectSegScore> {
    let params = RefineParams::default();
    let refiner = model.refiner().filter(|_| use_refiner);
    let model_classes: Vec<Option<usize>> = objects.iter().map(|o| model.class_of(o).ok()).collect();
    // Per object: frames, misses, IoU sum, boundaries, masks off the object.
    let mut sums = vec![(0usize, 0usize, 0f64, Vec::<f64>::new(), 0usize); objects.len()];
    // Per object: visible pixels, those whose cell is background, those whose cell is another object.
    let mut cells = vec![[0usize; 3]; objects.len()];
    for f in frames {
        let present: Vec<usize> = f
            .placed
            .iter()
            .filter_map(|&l| (l as usize).checked_sub(1).and_then(|i| model_classes.get(i)).copied().flatten())
            .collect();
        let maps = model.class_maps(&f.rgb, f.width, f.height).ok().map(|m| m.given_present(&present));
        if let Some(maps) = &maps {
            tally_cell_classes(maps, f, &model_classes, &mut cells);
        }
        for (i, s) in sums.iter_mut().enumerate() {
            let truth = f.mask((i + 1) as u8);
            if truth.area() < MIN_VISIBLE_PX {
                continue;
            }
            s.0 += 1;
            let found = maps
                .as_ref()
                .zip(model_classes[i])
                .and_then(|(maps, c)| class_mask(maps, c, &f.rgb, f.width, f.height, &params, refiner).ok().flatten());
            match found {
                None => s.1 += 1,
                Some(m) => {
                    let iou = m.mask.iou(&truth).unwrap_or(0.0);
                    s.2 += iou;
                    s.3.extend(boundary_error_px(&m.mask, &truth));
                    s.4 += usize::from(iou < OFF_OBJECT_IOU);
                }
            }
        }
    }
    objects
        .iter()
        .zip(sums)
        .zip(cells)
        .map(|((name, (n, missed, iou, boundaries, off_object)), [visible, as_background, as_other])| {
            let boundary = (!boundaries.is_empty()).then(|| crate::metrics::Stats::new(&boundaries));
            ObjectSegScore {
                object: name.clone(),
                frames: n,
                missed,
                mean_iou: iou / n.max(1) as f64,
                mean_boundary_px: boundary.map_or(f64::NAN, |b| b.mean),
                median_boundary_px: boundary.map_or(f64::NAN, |b| b.median),
                off_object,
                pixels_as_background: as_background as f64 / visible.max(1) as f64,
                pixels_as_other_object: as_other as f64 / visible.max(1) as f64,
            }
        })
        .collect()
}

/// Adds to `cells[i]`, for object `i` (label `i + 1`), its visible pixels in `frame` and
/// those whose cell of `maps` is most probably background or another class than its own
/// (`model_classes[i]`; for an object the model lacks, every cell not background is another's).
fn tally_cell_classes(
    maps: &ClassMaps,
    frame: &LabelledFrame,
    model_classes: &[Option<usize>],
    cells: &mut [[usize; 3]],
) {
    if maps.width == 0 || maps.height == 0 {
        return;
    }
    let winner = maps.argmax();
    let cell = |px: usize, cells: usize| ((px as f64 / maps.scale) as usize).min(cells - 1);
    for y in 0..frame.height {
        let row = cell(y, maps.height) * maps.width;
        for x in 0..frame.width {
            let label = frame.labels[y * frame.width + x] as usize;
            let Some(counts) = label.checked_sub(1).and_then(|i| cells.get_mut(i)) else { continue };
            let won = winner[row + cell(x, maps.width)];
            counts[0] += 1;
            if won == 0 {
                counts[1] += 1;
            } else if Some(won) != model_classes[label - 1] {
                counts[2] += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skipped(split: Split, indices: &[u64]) -> Vec<SkippedFrame> {
        indices.iter().map(|&index| SkippedFrame { split, index, error: "unstable".into() }).collect()
    }

    #[test]
    fn up_to_half_a_split_may_be_skipped_and_more_is_an_error_naming_the_first() {
        let mut frames = skipped(Split::Training, &[3, 8]);
        frames.extend(skipped(Split::Validation, &[1, 2, 5]));
        assert!(check_skipped(&frames, Split::Training, 4).is_ok(), "2 of 4");
        assert!(check_skipped(&frames, Split::Validation, 6).is_ok(), "3 of 6");
        assert!(check_skipped(&[], Split::Training, 1).is_ok());
        let e = check_skipped(&frames, Split::Validation, 5).unwrap_err().to_string();
        assert!(e.contains("3 of 5 Validation frames") && e.contains("frame 1: unstable"), "{e}");
        assert!(check_skipped(&frames, Split::Training, 3).is_err(), "2 of 3");
    }

    #[test]
    fn a_resume_with_other_frame_counts_is_refused_naming_the_card_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let options = TrainSegOptions { free_fraction: 0.0, ..TrainSegOptions::default() };
        assert!(check_resumed_frame_counts(dir.path(), &options).is_ok(), "nothing to resume yet");
        let card = crate::segmentation::learned::ModelCard {
            format: crate::segmentation::learned::FORMAT,
            classes: vec!["cup".into()],
            base_channels: 4,
            input_channels: 3,
            input_scale: 4,
            frame_size: [64, 48],
            training: serde_json::json!({ "images": options.images, "validation_images": 7 }),
        };
        std::fs::write(dir.path().join("model.json"), serde_json::to_string(&card).unwrap()).unwrap();
        let same = TrainSegOptions { validation_images: 7, ..options.clone() };
        assert!(check_resumed_frame_counts(dir.path(), &same).is_ok());
        let err = check_resumed_frame_counts(dir.path(), &options).unwrap_err().to_string();
        assert!(err.contains("model.json") && err.contains("validation_images = 7"), "{err}");
        let fewer = TrainSegOptions { images: 8, ..same.clone() };
        let err = check_resumed_frame_counts(dir.path(), &fewer).unwrap_err().to_string();
        assert!(err.contains("training.images") && err.contains("asks for 8"), "{err}");
        // A card without the key trained on resting frames only.
        let floating = TrainSegOptions { free_fraction: 0.2, ..same };
        let err = check_resumed_frame_counts(dir.path(), &floating).unwrap_err().to_string();
        assert!(err.contains("training.free_fraction = 0") && err.contains("asks for 0.2"), "{err}");
    }

    #[test]
    fn each_objects_pixels_are_tallied_by_the_class_of_their_cell() {
        // A 4×2 frame on a 2×1 grid of 2-pixel cells; classes: background, a, b.
        let frame = LabelledFrame {
            width: 4,
            height: 2,
            rgb: vec![0; 24],
            labels: vec![1, 1, 2, 2, 1, 0, 2, 1],
            placed: vec![1, 2],
        };
        // The left cell is most probably a, the right one background.
        let maps = ClassMaps {
            width: 2,
            height: 1,
            classes: 3,
            data: vec![0.2, 0.9, 0.7, 0.1, 0.1, 0.0],
            scale: 2.0,
            unconditioned_background: None,
        };
        let mut cells = vec![[0; 3]; 2];
        tally_cell_classes(&maps, &frame, &[Some(1), Some(2)], &mut cells);
        // a: three pixels on the left (its own), one on the right (background).
        assert_eq!(cells[0], [4, 1, 0]);
        // b: three pixels on the right, all background.
        assert_eq!(cells[1], [3, 3, 0]);
        // With the classes the other way round, a's left pixels are another object's.
        let mut swapped = vec![[0; 3]; 2];
        tally_cell_classes(&maps, &frame, &[Some(2), Some(1)], &mut swapped);
        assert_eq!(swapped[0], [4, 1, 3]);
    }

    /// Class "a" wherever a pixel is red or blue: blue is a distractor it takes for "a".
    struct ColourModel(Vec<String>);

    impl ClassMapModel for ColourModel {
        fn classes(&self) -> &[String] {
            &self.0
        }
        fn path(&self) -> &std::path::Path {
            std::path::Path::new("colour-model")
        }
        fn class_maps(&self, rgb: &[u8], width: usize, height: usize) -> Result<ClassMaps, ModelError> {
            let (w, h) = (width / 8, height / 8);
            let mut data = vec![0f32; 2 * w * h];
            for y in 0..h {
                for x in 0..w {
                    let coloured = (0..64)
                        .filter(|k| {
                            let i = 3 * ((y * 8 + k / 8) * width + x * 8 + k % 8);
                            rgb[i] != rgb[i + 2]
                        })
                        .count() as f32
                        / 64.0;
                    data[w * h + y * w + x] = coloured;
                    data[y * w + x] = 1.0 - coloured;
                }
            }
            Ok(ClassMaps { width: w, height: h, classes: 2, data, scale: 8.0, unconditioned_background: None })
        }
    }

    #[test]
    fn the_scene_check_warns_of_misses_and_of_objects_it_could_not_check() {
        let score = |object: &str, frames, missed, off_object| ObjectSegScore {
            object: object.into(),
            frames,
            missed,
            mean_iou: 0.0,
            mean_boundary_px: f64::NAN,
            median_boundary_px: f64::NAN,
            off_object,
            pixels_as_background: 0.0,
            pixels_as_other_object: 0.0,
        };
        let check = [
            CameraSegScores { camera: 1, scores: vec![score("box", 10, 0, 0), score("cup", 10, 2, 1)] },
            CameraSegScores { camera: 2, scores: vec![score("box", 0, 0, 0), score("cup", 10, 0, 0)] },
        ];
        let warnings = scene_warnings(&check);
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(
            warnings[0]
                .starts_with("cup in camera 1: 3 of 10 frames without a mask on it (2 missed, 1 on something else)")
        );
        assert!(warnings[1].starts_with("box in camera 2: not checked"), "{}", warnings[1]);
    }

    #[test]
    fn a_mask_on_another_thing_counts_apart_and_leaves_the_median_boundary() {
        // 64×48 frames: "a" a red 16×16 square; in the last a bigger blue distractor too.
        let frame = |red: (usize, usize, usize), blue: Option<(usize, usize, usize)>| {
            let inside = |(x0, y0, side): (usize, usize, usize), x: usize, y: usize| {
                (x0..x0 + side).contains(&x) && (y0..y0 + side).contains(&y)
            };
            let (mut rgb, mut labels) = (Vec::new(), Vec::new());
            for y in 0..48 {
                for x in 0..64 {
                    let (colour, label) = if inside(red, x, y) {
                        ([220, 30, 30], 1)
                    } else if blue.is_some_and(|b| inside(b, x, y)) {
                        ([30, 30, 220], 0)
                    } else {
                        ([100, 100, 100], 0)
                    };
                    rgb.extend(colour);
                    labels.push(label);
                }
            }
            LabelledFrame { width: 64, height: 48, rgb, labels, placed: vec![1] }
        };
        let frames = vec![
            frame((8, 8, 16), None),
            frame((32, 16, 16), None),
            frame((16, 24, 16), None),
            frame((0, 0, 11), Some((32, 8, 32))),
        ];
        let model = ColourModel(vec!["a".into()]);
        let [score] = evaluate_segmentation(&model, &["a".into()], &frames, false).try_into().unwrap();
        assert_eq!((score.frames, score.missed, score.off_object), (4, 0, 1), "{score:?}");
        assert!(score.median_boundary_px < 1.0, "{score:?}");
        assert!(score.mean_boundary_px > 5.0, "the distractor's mask is far from the square: {score:?}");
        assert!(score.mean_iou < 0.8 && score.mean_iou > 0.6, "{score:?}");
    }
}
