//! `grasp-testbed train-seg`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use grasp_testbed::experiment::seg_data::Split;
use grasp_testbed::experiment::train_seg::{
    TrainProgress, TrainSegOptions, bop_model_objects, scene_warnings, train_segmenter,
};
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::segmentation::learned::train::EpochStats;

/// Train the learned segmenter on domain-randomised renders of a scenario's objects.
///
/// Renders `--images` training frames and `--validation-images` frames from a separate random
/// stream (the scenario's table, robot and cameras; one to three of its objects; random
/// colours, textures, lights, camera pose, distractors, occluders, noise, blur and JPEG),
/// then trains with a progress bar showing the loss. After every epoch the model
/// (`OUT/model.json`, `OUT/weights.safetensors`) and a checkpoint (`OUT/checkpoint/`) are
/// written, with the validation IoU; `--resume` continues from the checkpoint. Then the crop
/// refiner trains on crops around each object in the same frames (`OUT/refiner/`, its own
/// card, weights and checkpoint). At the end the model is scored at full resolution on the
/// validation frames (IoU and boundary error per object, with and without the refiner), and
/// the card records it.
///
/// Example: `grasp-testbed train-seg scenarios/paper.toml --out models/segmentation/paper`,
/// or `grasp-testbed train-seg scenarios/paper.toml --bop-models lm/models --out /tmp/lm-seg`
/// for a BOP dataset's objects on the testbed's table.
#[derive(Args, Debug)]
pub struct TrainSegArgs {
    /// Scenario file: its scene and cameras, and its objects are the classes.
    pub scenario: PathBuf,
    /// Train on a BOP dataset's `models/` folder instead of the scenario's objects: every
    /// `obj_XXXXXX.ply` its `models_info.json` lists (millimetres, vertex colours), named as
    /// the dataset's `dataset_info.json` names them (else `obj_XXXXXX`), as `eval --dataset`
    /// names them.
    #[arg(long, value_name = "MODELS_DIR")]
    pub bop_models: Option<PathBuf>,
    /// Model folder to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Training frames.
    #[arg(long, default_value_t = TrainSegOptions::default().images, value_parser = super::count_in(1, 100_000))]
    pub images: usize,
    /// Validation frames (never trained on).
    #[arg(long, default_value_t = TrainSegOptions::default().validation_images, value_parser = super::count_in(1, 10_000))]
    pub validation_images: usize,
    /// Epochs.
    #[arg(long, default_value_t = TrainSegOptions::default().epochs, value_parser = super::count_in(1, 1000))]
    pub epochs: usize,
    /// Frames per step.
    #[arg(long, default_value_t = TrainSegOptions::default().batch, value_parser = super::count_in(1, 256))]
    pub batch: usize,
    /// Channels of the network's first layer.
    #[arg(long, default_value_t = TrainSegOptions::default().base_channels, value_parser = super::count_in(2, 128))]
    pub base_channels: usize,
    /// Frame pixels per network input pixel: the frame is averaged over blocks of this side
    /// (2 sees thin parts twice as wide as 4, for four times the inference cost).
    #[arg(long, default_value_t = TrainSegOptions::default().input_scale, value_parser = super::count_in(1, 8))]
    pub input_scale: usize,
    /// Side of the square training crops, network input pixels (a multiple of 8).
    #[arg(long, default_value_t = TrainSegOptions::default().crop, value_parser = super::count_in(8, 1024))]
    pub crop: usize,
    /// Adam's initial step size.
    #[arg(long, default_value_t = TrainSegOptions::default().learning_rate, value_parser = super::number_in(1e-6, 1.0))]
    pub learning_rate: f64,
    /// Seed of frames, weights and shuffles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Continue the checkpoint in `--out`.
    #[arg(long)]
    pub resume: bool,
    /// Epochs of the crop refiner, trained after the frame network on crops around each
    /// object (`OUT/refiner/`); 0 trains none.
    #[arg(long, default_value_t = TrainSegOptions::default().refiner_epochs, value_parser = super::count_in(0, 1000))]
    pub refiner_epochs: usize,
    /// The crop refiner's input side, pixels (a multiple of 8).
    #[arg(long, default_value_t = TrainSegOptions::default().refiner_side, value_parser = super::count_in(16, 512))]
    pub refiner_side: usize,
    /// Crop refiner training crops per visible object and frame.
    #[arg(long, default_value_t = TrainSegOptions::default().refiner_crops, value_parser = super::count_in(1, 16))]
    pub refiner_crops: usize,
    /// Share of the training frames (0–1) whose objects float free in the air, turned at
    /// random inside the camera's view, as `eval --synthetic` shows them; the rest lie on the
    /// table. Validation frames always lie on the table.
    #[arg(long, default_value_t = TrainSegOptions::default().free_fraction, value_parser = super::number_in(0.0, 1.0))]
    pub free_fraction: f64,
    /// Placements per object of the scene check after training: each object alone at rest in
    /// the scenario's own look, as its trials show it, scored in each camera they use, with a
    /// warning for each object a camera misses; 0 checks nothing. The frames are held in
    /// memory, about 3 MB per placement and camera.
    #[arg(long, default_value_t = TrainSegOptions::default().scene_placements, value_parser = super::count_in(0, 100))]
    pub scene_placements: usize,
}

struct Bars {
    render: ProgressBar,
    train: ProgressBar,
}

impl TrainProgress for Bars {
    fn frame_rendered(&self, _split: Split) {
        self.render.inc(1);
    }

    fn step(&self, epoch: usize, step: usize, steps: usize, loss: f64) {
        if self.train.length() != Some(steps as u64) {
            self.train.set_length(steps as u64);
        }
        self.train.set_position(step as u64);
        self.train.set_message(format!("epoch {epoch}, loss {loss:.4}"));
    }

    fn refiner_started(&self, crops: usize) {
        self.train.println(format!("crop refiner: {crops} training crops"));
    }

    fn epoch(&self, stats: &EpochStats) {
        let iou: Vec<String> = stats.validation_iou.iter().map(|v| format!("{v:.3}")).collect();
        self.train.println(format!(
            "epoch {:>3}: loss {:.4}, validation IoU (coarse grid) [{}], {:.0} s",
            stats.epoch,
            stats.loss,
            iou.join(", "),
            stats.seconds
        ));
    }
}

/// Runs the subcommand.
pub fn run(args: TrainSegArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(dir) = &args.bop_models {
        scenario.objects = bop_model_objects(dir)?;
    }
    let objects = setup::build_objects(&scenario)?;
    let scene = Arc::new(setup::build_scene(&scenario, objects, models)?);
    let stop = Arc::new(AtomicBool::new(false));
    super::on_interrupt(stop.clone(), "finishing the epoch, then saving the model and checkpoint");
    let options = TrainSegOptions {
        images: args.images,
        validation_images: args.validation_images,
        epochs: args.epochs,
        batch: args.batch,
        base_channels: args.base_channels,
        input_scale: args.input_scale,
        learning_rate: args.learning_rate,
        crop: args.crop,
        seed: args.seed,
        resume: args.resume,
        refiner_epochs: args.refiner_epochs,
        refiner_side: args.refiner_side,
        refiner_crops: args.refiner_crops,
        free_fraction: args.free_fraction,
        scene_placements: args.scene_placements,
    };
    let style = |t: &str| ProgressStyle::with_template(t).expect("a valid template");
    let bars = Bars {
        render: ProgressBar::new((args.images + args.validation_images) as u64)
            .with_style(style("rendering {bar:30} {pos}/{len} frames {elapsed}"))
            .with_message(""),
        train: ProgressBar::new(0).with_style(style("training  {bar:30} {pos}/{len} steps {msg} {elapsed}")),
    };
    let summary = train_segmenter(&scenario, scene, &args.out, &options, &bars, Some(&stop))?;
    bars.render.finish_and_clear();
    bars.train.finish_and_clear();
    println!(
        "{} epochs; frames rendered in {:.0} s, trained in {:.0} s; model in {}",
        summary.epochs,
        summary.render_s,
        summary.train_s,
        args.out.display()
    );
    if let Some(first) = summary.skipped_frames.first() {
        eprintln!(
            "skipped {} frames the simulation could not settle (first: {:?} frame {}: {})",
            summary.skipped_frames.len(),
            first.split,
            first.index,
            first.error
        );
    }
    let validation_frames = args.validation_images
        - summary
            .skipped_frames
            .iter()
            .filter(|s| s.split == grasp_testbed::experiment::seg_data::Split::Validation)
            .count();
    println!("validation at full resolution ({validation_frames} frames):");
    let width = super::name_width(summary.validation.iter().map(|s| &s.object), 8);
    for s in &summary.validation {
        println!(
            "  {:<width$}  IoU {:.3}  boundary {:.2} px, median {:.2} px  ({} frames, {} missed, {} on something else; on the grid {:.0} % of its pixels as background, {:.0} % as another object)",
            s.object,
            s.mean_iou,
            s.mean_boundary_px,
            s.median_boundary_px,
            s.frames,
            s.missed,
            s.off_object,
            100.0 * s.pixels_as_background,
            100.0 * s.pixels_as_other_object
        );
    }
    if let Some(without) = &summary.validation_without_refiner {
        println!("without the crop refiner:");
        for s in without {
            println!(
                "  {:<width$}  IoU {:.3}  boundary {:.2} px, median {:.2} px  ({} missed, {} on something else)",
                s.object, s.mean_iou, s.mean_boundary_px, s.median_boundary_px, s.missed, s.off_object
            );
        }
    }
    if !summary.scene_check.is_empty() {
        println!(
            "scene check ({} placements per object, alone at rest in the scenario's own look; {:.0} s):",
            args.scene_placements, summary.scene_check_s
        );
        for cam in &summary.scene_check {
            for s in &cam.scores {
                println!(
                    "  {:<width$}  camera {}  IoU {:.3}  boundary {:.2} px, median {:.2} px  ({} frames, {} missed, {} on something else)",
                    s.object,
                    cam.camera,
                    s.mean_iou,
                    s.mean_boundary_px,
                    s.median_boundary_px,
                    s.frames,
                    s.missed,
                    s.off_object
                );
            }
        }
        for warning in scene_warnings(&summary.scene_check) {
            eprintln!("warning: {warning}");
        }
    }
    if summary.interrupted {
        eprintln!("interrupted: the model and checkpoint of the last finished epoch are saved; --resume continues");
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}
