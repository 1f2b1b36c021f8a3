//! `grasp-testbed dataset`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Args;

use grasp_testbed::experiment::dataset::{DatasetOptions, PoseMode, write_dataset};
use grasp_testbed::experiment::{Scenario, setup};

/// Write a BOP-format dataset of the scenario's objects seen by both cameras.
///
/// Layout (thodan/bop_toolkit): `OUT/models/obj_XXXXXX.ply` (mm) and `models_info.json`;
/// `OUT/test/000001/` is camera 1 and `OUT/test/000002/` camera 2, each with
/// `scene_camera.json`, `scene_gt.json`, `scene_gt_info.json`, `rgb/`, `depth/`, `mask/`,
/// `mask_visib/`. The same im_id in both scenes is the same instant. One object per image;
/// im_ids run object by object.
///
/// Example: `grasp-testbed dataset --scenario scenarios/paper.toml --scenes 20 --pose-mode free --seed 1 --out out/bop`
#[derive(Args, Debug)]
pub struct DatasetArgs {
    /// Scenario file (objects, cameras, placement).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Images per object.
    #[arg(long, default_value_t = 20, value_parser = super::count_in(1, 100_000))]
    pub scenes: usize,
    /// How poses are drawn.
    #[arg(long, default_value = "free", value_parser = super::named::<PoseMode>())]
    pub pose_mode: PoseMode,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output dataset folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace a dataset already in the folder (its images are removed first).
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs the subcommand.
pub fn run(args: DatasetArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario)?;
    let objects = setup::build_objects(&scenario)?;
    let scene = Arc::new(setup::build_scene(&scenario, objects, models)?);
    let stop = Arc::new(AtomicBool::new(false));
    super::on_interrupt(stop.clone(), "finishing the images being written, then writing the JSON files for them");
    let options = DatasetOptions {
        scenes_per_object: args.scenes,
        mode: args.pose_mode,
        seed: args.seed,
        overwrite: args.overwrite,
        stop: Some(stop),
    };
    let summary = write_dataset(&scenario, scene, &options, &args.out)?;
    println!(
        "wrote {} images per camera of {} objects to {} ({} camera views with the object out of view)",
        summary.images,
        summary.objects.len(),
        summary.path.display(),
        summary.empty_masks
    );
    if summary.interrupted {
        eprintln!(
            "interrupted: {} images per camera were written, and the JSON files describe exactly those",
            summary.images
        );
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}
