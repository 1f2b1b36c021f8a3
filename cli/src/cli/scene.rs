//! `grasp-testbed scene`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::geometry::pose::pose_to_rows;
use grasp_testbed::sim::tactile::{COLS, PAD_COUNT, ROWS};
use grasp_testbed::sim::{Physics, Scene, Sim};

/// Summarise a scenario's scene.
///
/// Example: `grasp-testbed scene --scenario scenarios/paper.toml --json`
#[derive(Args, Debug)]
pub struct SceneArgs {
    /// Scenario file.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the composed MJCF here (self-contained: meshes inline).
    #[arg(long, value_name = "OUT")]
    pub save_xml: Option<PathBuf>,
    /// Write the arm and hand as URDF here.
    #[arg(long, value_name = "OUT")]
    pub save_urdf: Option<PathBuf>,
}

/// Loads a scenario and compiles its scene with every object.
pub fn load_scene(scenario: &Path, models: &Path) -> anyhow::Result<(Scenario, Scene)> {
    let scenario = Scenario::load(scenario)?;
    let objects = setup::build_objects(&scenario)?;
    for o in &objects {
        for note in &o.repairs {
            eprintln!("warning: object '{}' ({}): {note}", o.name, o.origin());
        }
    }
    let scene = setup::build_scene(&scenario, objects, models)?;
    Ok((scenario, scene))
}

/// The scene summary as JSON.
pub fn summary(scene: &Scene) -> serde_json::Value {
    let sim = Sim::new(std::sync::Arc::new(scene.clone()));
    let cameras: Vec<_> = (0..scene.cameras().len())
        .map(|i| {
            let c = sim.camera(i);
            json!({
                "name": c.name,
                "width": c.width,
                "height": c.height,
                "K": [[c.k[(0,0)], c.k[(0,1)], c.k[(0,2)]], [c.k[(1,0)], c.k[(1,1)], c.k[(1,2)]], [c.k[(2,0)], c.k[(2,1)], c.k[(2,2)]]],
                "fovy_deg": c.fovy().to_degrees(),
                "world_to_camera": pose_to_rows(&c.camera_from_world),
            })
        })
        .collect();
    let objects: Vec<_> = scene
        .objects()
        .map(|o| {
            json!({
                "name": o.name,
                "origin": o.origin(),
                "mass": o.mass,
                "diameter": o.diameter,
                "symmetry": o.symmetries.label(),
                "collision_parts": o.collision.len(),
            })
        })
        .collect();
    json!({
        "arm_dof": scene.index.arm_qpos.len(),
        "hand_actuators": scene.hand_actuator_count(),
        "taxels": PAD_COUNT * ROWS * COLS,
        "pads": PAD_COUNT,
        "taxel_grid": [ROWS, COLS],
        "timestep": scene.model.opt().timestep,
        "cameras": cameras,
        "objects": objects,
    })
}

/// Runs the subcommand.
pub fn run(args: SceneArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let (scenario, scene) = load_scene(&args.scenario, models)?;
    let s = summary(&scene);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        println!("scenario {} ({})", scenario.name, scenario.path.display());
        println!(
            "arm: Kuka LWR 4+, {} DoF; hand: SDH-style, {} actuators; tactile: {} pads × {}×{} = {} taxels",
            s["arm_dof"], s["hand_actuators"], PAD_COUNT, ROWS, COLS, s["taxels"]
        );
        for c in s["cameras"].as_array().into_iter().flatten() {
            let k = &c["K"];
            println!(
                "camera {}: {}×{} px, fx {:.2} fy {:.2} cx {:.2} cy {:.2}, fovy {:.2}°",
                c["name"].as_str().unwrap_or(""),
                c["width"],
                c["height"],
                k[0][0].as_f64().unwrap_or(0.0),
                k[1][1].as_f64().unwrap_or(0.0),
                k[0][2].as_f64().unwrap_or(0.0),
                k[1][2].as_f64().unwrap_or(0.0),
                c["fovy_deg"].as_f64().unwrap_or(0.0)
            );
        }
        for o in s["objects"].as_array().into_iter().flatten() {
            println!(
                "object {:<8} mass {:.3} kg, diameter {:.1} mm, symmetry {}, {} collision parts",
                o["name"].as_str().unwrap_or(""),
                o["mass"].as_f64().unwrap_or(0.0),
                1000.0 * o["diameter"].as_f64().unwrap_or(0.0),
                o["symmetry"].as_str().unwrap_or(""),
                o["collision_parts"]
            );
        }
    }
    if let Some(out) = &args.save_xml {
        let spec = grasp_testbed::sim::compose::build_spec(&scene.spec)?;
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let mut spec = spec;
        spec.compile().map_err(|e| anyhow::anyhow!("{e}"))?;
        spec.save_xml(out).map_err(|e| anyhow::anyhow!("{}: cannot write MJCF: {e}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    if let Some(out) = &args.save_urdf {
        grasp_testbed::sim::urdf::write(&scene, out).map_err(anyhow::Error::msg)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}
