//! `grasp-testbed render`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::separated_table_poses;
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::geometry::pose::pose_to_rows;
use grasp_testbed::render::{Outputs, io, seg};
use grasp_testbed::sim::{Physics, Sim};

/// Render both cameras of a scenario's scene: objects placed as a trial would, then settled.
///
/// Writes `camN_rgb.png`, `camN_depth.png` (16-bit, mm), `camN_seg.png` (16-bit ids, see
/// `labels.json`), a mask per object (`camN_mask.png`, or `camN_mask_<object>.png` with
/// `--all-objects`) and `cameras.json`.
///
/// Example: `grasp-testbed render --scenario scenarios/paper.toml --seed 3 --out out/render`
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scenario file.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Seed of the placement.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Which object to place (default: the scenario's first).
    #[arg(long, conflicts_with = "all_objects")]
    pub object: Option<String>,
    /// Place every object of the scenario (apart from each other).
    #[arg(long)]
    pub all_objects: bool,
}

/// Runs the subcommand.
pub fn run(args: RenderArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario)?;
    let mut objects = setup::build_objects(&scenario)?;
    if !args.all_objects {
        let name = args.object.clone().unwrap_or_else(|| objects[0].name.clone());
        let i = objects.iter().position(|o| o.name == name).with_context(|| {
            format!(
                "unknown object '{name}' (the scenario has: {})",
                objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", ")
            )
        })?;
        objects = vec![objects.swap_remove(i)];
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    let scene = Arc::new(setup::build_scene(&scenario, objects, models)?);
    let mut sim = Sim::new(scene.clone());
    let mut rng = image_rng(args.seed, 0);
    let models: Vec<_> = scene.spec.objects.iter().map(|(o, _)| o).collect();
    for (i, pose) in separated_table_poses(&models, &scenario.placement, &mut rng).iter().enumerate() {
        sim.set_object_pose(i, pose);
    }
    sim.forward();
    sim.settle(scenario.placement.settle_s, 2e-3)?;
    let renderer = scene.renderer();
    let mut cams = Vec::new();
    for c in 0..scene.cameras().len() {
        let cam = renderer.camera(&sim, c)?;
        let frame = renderer.render_with(&sim, &cam, Outputs { rgb: true });
        let name = &cam.name;
        let out = |f: String| args.out.join(f);
        io::write_rgb(&frame, &out(format!("{name}_rgb.png")))?;
        io::write_depth_mm(&frame, &out(format!("{name}_depth.png")))?;
        let seg_img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
            frame.width as u32,
            frame.height as u32,
            frame.seg.clone(),
        )
        .context("frame size")?;
        seg_img
            .save(out(format!("{name}_seg.png")))
            .with_context(|| format!("{}: cannot write", args.out.display()))?;
        for (i, (obj, _)) in scene.spec.objects.iter().enumerate() {
            let file =
                if args.all_objects { format!("{name}_mask_{}.png", obj.name) } else { format!("{name}_mask.png") };
            io::write_mask(&frame.mask(seg::object_id(i)), frame.width, frame.height, &out(file))?;
        }
        cams.push(json!({
            "name": name,
            "width": cam.width,
            "height": cam.height,
            "K": [[cam.k[(0,0)], cam.k[(0,1)], cam.k[(0,2)]], [cam.k[(1,0)], cam.k[(1,1)], cam.k[(1,2)]], [cam.k[(2,0)], cam.k[(2,1)], cam.k[(2,2)]]],
            "world_to_camera": pose_to_rows(&cam.camera_from_world),
            "convention": "OpenCV: x right, y down, z forward; pixel centres at integer coordinates; metres",
        }));
    }
    let objects: Vec<_> = scene
        .spec
        .objects
        .iter()
        .enumerate()
        .map(|(i, (o, _))| json!({"name": o.name, "seg_id": seg::object_id(i), "world_from_model": pose_to_rows(&sim.object_pose(i))}))
        .collect();
    std::fs::write(
        args.out.join("cameras.json"),
        serde_json::to_string_pretty(&json!({"cameras": cams, "objects": objects}))?,
    )?;
    let labels: serde_json::Map<String, serde_json::Value> =
        renderer.labels.iter().map(|(id, n)| (id.to_string(), n.clone().into())).collect();
    std::fs::write(args.out.join("labels.json"), serde_json::to_string_pretty(&labels)?)?;
    eprintln!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
