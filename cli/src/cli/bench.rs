//! `grasp-testbed bench`: the speed figures quoted in the README.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::{Args, ValueEnum};

use grasp_testbed::experiment::run::on_threads;
use grasp_testbed::experiment::scenario::Engine;
use grasp_testbed::experiment::trial::PerceptionMode;
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::geometry::Pose;
use grasp_testbed::models::object::ObjectSpec;
use grasp_testbed::names::Named;
use grasp_testbed::sim::{Physics, Scene, Sim};

/// Benchmarks. Figures depend on the machine; compare ratios within one run.
///
/// Example: `grasp-testbed bench sim --scenario scenarios/paper.toml`
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Which benchmark (default: all).
    #[arg(value_enum)]
    pub which: Vec<BenchKind>,
    /// Scenario providing the scene.
    #[arg(long, default_value_os_t = super::default_scenario())]
    pub scenario: PathBuf,
    /// Simulated seconds per object for `sim`.
    #[arg(long, default_value_t = 10.0, value_parser = super::number_in(0.01, 3600.0))]
    pub seconds: f64,
    /// Trials per object for `run` (the paper scenario's 5 objects: 50 trials by default).
    #[arg(long, default_value_t = 10, value_parser = super::count_in(1, super::MAX_TRIALS))]
    pub trials: usize,
    /// Folder of scanned meshes (`NAME/textured.obj`, metres) that `estimate` adds to the
    /// scenario's objects (default: `../shared/objects` beside the checkout, when present).
    #[arg(long)]
    pub scans: Option<PathBuf>,
    /// Model folder for `segment` (default: the scenario's `perception.segmenter_model`).
    #[arg(long)]
    pub segmenter_model: Option<PathBuf>,
}

/// A benchmark.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchKind {
    /// Steps per second and real-time factor of the full scene (arm, hand, taxels, one object), one core.
    Sim,
    /// Time to render one camera of the full scene at its resolution: depth + segmentation, and with RGB.
    Render,
    /// Pose estimation per object: paper method (1 camera) and refined (2 cameras), template build.
    Estimate,
    /// Run throughput (trials per minute) on 1 and 2 threads, without and with a rerun recording.
    Run,
    /// Grasp planning per trial (candidates, filters, IK, trajectories), one core: synthesis
    /// against the annotations, per object.
    Plan,
    /// The learned segmenter per 1024×736 frame, one core: the network, then the
    /// post-processing (`--segmenter-model`, default the scenario's).
    Segment,
}

/// Runs the subcommand.
pub fn run(args: BenchArgs, models: &Path) -> anyhow::Result<ExitCode> {
    let which = if args.which.is_empty() {
        vec![BenchKind::Sim, BenchKind::Render, BenchKind::Estimate]
    } else {
        args.which.clone()
    };
    let scenario = Scenario::load(&args.scenario)?;
    for kind in which {
        match kind {
            BenchKind::Sim => bench_sim(&scenario, models, args.seconds)?,
            BenchKind::Render => bench_render(&scenario, models)?,
            BenchKind::Estimate => bench_estimate(&scenario, models, args.scans.as_deref())?,
            BenchKind::Run => bench_run(&scenario, models, args.trials)?,
            BenchKind::Plan => bench_plan(&scenario, models)?,
            BenchKind::Segment => bench_segment(&scenario, models, args.segmenter_model.as_deref())?,
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The learned segmenter on one core: network and post-processing per frame, median over
/// domain-randomised validation frames of the scenario's objects.
fn bench_segment(scenario: &Scenario, models: &Path, model: Option<&Path>) -> anyhow::Result<()> {
    use grasp_testbed::experiment::seg_data::{FrameGenerator, Split};
    use grasp_testbed::segmentation::learned::{ClassMapModel, LearnedModel};
    use grasp_testbed::segmentation::postprocess::{RefineParams, class_mask};
    let path = model
        .map(Path::to_path_buf)
        .or_else(|| scenario.perception.segmenter_model.clone())
        .ok_or_else(|| anyhow::anyhow!("bench segment: give --segmenter-model (the scenario names none)"))?;
    let net = LearnedModel::load(&path)?;
    let scene = Arc::new(setup::build_scene(scenario, setup::build_objects(scenario)?, models)?);
    let generator = FrameGenerator::new(scenario, scene, 99);
    let frames = generator.frames(Split::Validation, 0..12, None, &|| {}).frames;
    anyhow::ensure!(!frames.is_empty(), "bench segment: no frame of the scenario could be simulated");
    let (mut network, mut post, mut refined) = (Vec::new(), Vec::new(), Vec::new());
    on_threads(Some(1), || -> anyhow::Result<()> {
        for f in &frames {
            let t = Instant::now();
            let maps = net.class_maps(&f.rgb, f.width, f.height)?;
            network.push(t.elapsed().as_secs_f64());
            // A trial's segmenter refines its one object; the frame's first class stands in.
            let class = f.labels.iter().copied().find(|&l| l > 0).unwrap_or(1) as usize;
            let t = Instant::now();
            let _ = class_mask(&maps, class, &f.rgb, f.width, f.height, &RefineParams::default(), None);
            post.push(t.elapsed().as_secs_f64());
            if let Some(refiner) = net.refiner() {
                let t = Instant::now();
                let _ = class_mask(&maps, class, &f.rgb, f.width, f.height, &RefineParams::default(), Some(refiner));
                refined.push(t.elapsed().as_secs_f64());
            }
        }
        Ok(())
    })?;
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2] * 1e3
    };
    let (n, p) = (median(&mut network), median(&mut post));
    println!(
        "bench segment ({}, {} parameters): {}×{} frame, one core, median of {}: network {n:.1} ms, post-processing {p:.1} ms, total {:.1} ms",
        path.display(),
        net.net().parameter_count(),
        frames[0].width,
        frames[0].height,
        frames.len(),
        n + p
    );
    if !refined.is_empty() {
        let r = median(&mut refined);
        println!(
            "  with the crop refiner: post-processing {r:.1} ms (refiner and guided filter, one object), total {:.1} ms",
            n + r
        );
    }
    Ok(())
}

/// Whole runs (estimated perception): trials per minute on 1 and 2 threads, without and with
/// `--rrd`. Templates are built (and cached) before timing.
fn bench_run(scenario: &Scenario, models: &Path, trials: usize) -> anyhow::Result<()> {
    use crate::logging::RerunLog;
    use grasp_testbed::experiment::run::{RunOptions, run_observed, run_selected};
    let cache = std::env::temp_dir().join("grasp-testbed-bench-templates");
    let opts = |threads| RunOptions {
        trials_per_object: Some(trials),
        perception: Some(PerceptionMode::Estimated),
        threads: Some(threads),
        cache_dir: Some(cache.clone()),
        ..Default::default()
    };
    let all: Vec<usize> = (0..scenario.objects.len() * trials).collect();
    // Warm-up: builds the template cache.
    run_selected(scenario, models, &opts(1), &all[..scenario.objects.len().min(all.len())], &|_| {})?;
    println!("bench run: {} trials ({} per object), estimated perception", all.len(), trials);
    println!("{:<8} {:>8} {:>14} {:>10}", "threads", "rrd", "trials/min", "wall s");
    let mut rates = std::collections::BTreeMap::new();
    let rrd = std::env::temp_dir().join(format!("grasp-testbed-bench-{}.rrd", std::process::id()));
    for threads in [1usize, 2] {
        for with_rrd in [false, true] {
            let t0 = Instant::now();
            if with_rrd {
                let objects: Vec<String> = scenario.objects.iter().map(|o| o.name.clone()).collect();
                let log = RerunLog::save(&rrd, &objects)?;
                run_observed(scenario, models, &opts(threads), &all, &|t| log.observer(t), &|r| log.finished(r))?;
                for warning in log.flush()? {
                    eprintln!("warning: {warning}");
                }
            } else {
                run_selected(scenario, models, &opts(threads), &all, &|_| {})?;
            }
            let wall = t0.elapsed().as_secs_f64();
            let rate = all.len() as f64 / wall * 60.0;
            rates.insert((threads, with_rrd), rate);
            println!("{:<8} {:>8} {:>14.1} {:>10.1}", threads, if with_rrd { "yes" } else { "no" }, rate, wall);
        }
    }
    // The same trials in each engine, one thread, no recording: the physics' share of a trial.
    let mut wall = Vec::new();
    for engine in [Engine::Mujoco, Engine::Rapier] {
        let mut s = scenario.clone();
        s.physics.engine = engine;
        let t0 = Instant::now();
        let records = run_selected(&s, models, &opts(1), &all, &|_| {})?;
        let w = t0.elapsed().as_secs_f64();
        let ok = records.iter().filter(|r| r.success).count();
        println!(
            "engine {:<7} {:>8.2} s per trial  ({} trials, {} succeeded, 1 thread, no rrd)",
            engine.name(),
            w / all.len() as f64,
            all.len(),
            ok
        );
        wall.push(w);
    }
    println!("rapier / mujoco wall time per trial: {:.2}×", wall[1] / wall[0]);
    let size = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_file(&rrd);
    println!(
        "scaling 1 → 2 threads: {:.2}× (no rrd), {:.2}× (rrd); rrd cost: {:.0} % (1 thread), {:.0} % (2 threads); recording {:.1} MB",
        rates[&(2, false)] / rates[&(1, false)],
        rates[&(2, true)] / rates[&(1, true)],
        100.0 * (1.0 - rates[&(1, true)] / rates[&(1, false)]),
        100.0 * (1.0 - rates[&(2, true)] / rates[&(2, false)]),
        size as f64 / 1e6
    );
    Ok(())
}

/// One scene per object: the arm holds home, the hand closes slowly, the object rests on
/// the table, and every step reads all taxels.
fn bench_sim(scenario: &Scenario, models: &Path, seconds: f64) -> anyhow::Result<()> {
    println!(
        "bench sim: one object per scene, timestep {} s, {} s simulated, single thread",
        scenario.physics.timestep, seconds
    );
    println!("{:<8} {:>12} {:>10} {:>9}", "object", "steps/s", "RTF", "contacts");
    let objects = setup::build_objects(scenario)?;
    let mut total_steps = 0usize;
    let mut total_wall = 0.0;
    for obj in objects {
        let name = obj.name.clone();
        let scene = Arc::new(setup::build_scene(scenario, vec![obj], models)?);
        let mut sim = Sim::new(scene.clone());
        sim.set_object_pose(0, &resting_pose(&scene));
        sim.forward();
        sim.settle(1.0, 1e-3)?;
        let steps = (seconds / sim.timestep()).round() as usize;
        let mut contacts = 0usize;
        let mut taxel_sum = 0.0;
        let start = Instant::now();
        for _ in 0..steps {
            sim.set_hand_velocity(&[0.0, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]);
            sim.step(1)?;
            taxel_sum += sim.tactile().total_pressure();
            contacts += sim.data().ncon() as usize;
        }
        let wall = start.elapsed().as_secs_f64();
        std::hint::black_box(taxel_sum);
        total_steps += steps;
        total_wall += wall;
        println!(
            "{:<8} {:>12.0} {:>9.1}× {:>9.1}",
            name,
            steps as f64 / wall,
            seconds / wall,
            contacts as f64 / steps as f64
        );
    }
    let rate = total_steps as f64 / total_wall;
    println!("{:<8} {:>12.0} {:>9.1}×", "all", rate, rate * scenario.physics.timestep);
    Ok(())
}

/// Planning time per trial with each planner, the object settled at the table centre: the
/// first plan (which prepares the surface) and the median of the next ones.
fn bench_plan(scenario: &Scenario, models: &Path) -> anyhow::Result<()> {
    use grasp_testbed::grasp::{
        ConfiguredPlanner, GraspConfig, GraspPlanner, GraspRequest, MotionPlanner, PlannerKind,
    };
    const REPEATS: usize = 15;
    println!("bench plan: one core, {REPEATS} plans per object and planner (first: surface prepared; then the median)");
    println!(
        "{:<16} {:>7} {:>12} {:>11} {:>12} {:>11} {:>8}",
        "object", "faces", "synth first", "synth ms", "annot first", "annot ms", "ratio"
    );
    let objects = setup::build_objects(scenario)?;
    for obj in objects {
        let name = obj.name.clone();
        let faces = obj.mesh.triangles.len();
        let scene = Arc::new(setup::build_scene(scenario, vec![obj], models)?);
        let mut sim = Sim::new(scene.clone());
        sim.set_object_pose(0, &resting_pose(&scene));
        sim.forward();
        sim.settle(1.0, 1e-3)?;
        let believed = sim.object_pose(0);
        let mut motion = MotionPlanner::new(&sim);
        let mut row = Vec::new();
        for kind in [PlannerKind::Synthesis, PlannerKind::Annotated] {
            let planner = ConfiguredPlanner::default();
            let config = GraspConfig { planner: kind, ..GraspConfig::default() };
            let mut times = Vec::new();
            for _ in 0..REPEATS {
                let t0 = Instant::now();
                let model = &scene.spec.objects[0].0;
                let request = GraspRequest {
                    model,
                    world_from_model: &believed,
                    table_top_z: sim.table_top_z(),
                    home_palm: motion.home_palm(),
                    config: &config,
                };
                let ranked = planner.plan(&request);
                let plan = motion.plan_ranked(&sim, 0, &believed, &ranked, &config);
                std::hint::black_box(plan.is_ok());
                times.push(t0.elapsed().as_secs_f64() * 1e3);
            }
            let first = times[0];
            let mut rest = times[1..].to_vec();
            rest.sort_by(f64::total_cmp);
            row.push((first, rest[rest.len() / 2]));
        }
        println!(
            "{:<16} {:>7} {:>12.1} {:>11.1} {:>12.1} {:>11.1} {:>7.2}×",
            name,
            faces,
            row[0].0,
            row[0].1,
            row[1].0,
            row[1].1,
            row[0].1 / row[1].1
        );
    }
    Ok(())
}

/// The object standing at the table centre, just above the surface.
fn resting_pose(scene: &Scene) -> Pose {
    let obj = &scene.spec.objects[0].0;
    let (lo, _) = obj.bounds();
    Pose::translation(0.0, 0.0, -lo.z + 0.002)
}

/// Median wall time of `reps` calls, milliseconds.
pub fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

fn bench_render(scenario: &Scenario, models: &Path) -> anyhow::Result<()> {
    use grasp_testbed::render::Outputs;
    let objects = setup::build_objects(scenario)?;
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("bench render: full scene (table, arm, hand, one object), median of 30 frames, {cpus} cores available");
    println!(
        "{:<8} {:<6} {:>16} {:>16} {:>16} {:>16}",
        "object",
        "camera",
        "depth+seg 1 core",
        format!("depth+seg {cpus} cores"),
        "+RGB 1 core",
        format!("+RGB {cpus} cores")
    );
    for obj in objects.into_iter().filter(|o| o.name == "cup" || o.name == "plate") {
        let name = obj.name.clone();
        let scene = Arc::new(setup::build_scene(scenario, vec![obj], models)?);
        let mut sim = Sim::new(scene.clone());
        sim.set_object_pose(0, &resting_pose(&scene));
        sim.forward();
        let renderer = scene.renderer();
        for cam in 0..scene.cameras().len() {
            let mut row = Vec::new();
            for rgb in [false, true] {
                for threads in [1, cpus] {
                    row.push(on_threads(Some(threads), || {
                        median_ms(30, || {
                            std::hint::black_box(renderer.render(&sim, cam, Outputs { rgb }).expect("camera"));
                        })
                    }));
                }
            }
            println!(
                "{:<8} {:<6} {:>13.2} ms {:>13.2} ms {:>13.2} ms {:>13.2} ms",
                name,
                scene.cameras()[cam].name,
                row[0],
                row[1],
                row[2],
                row[3]
            );
        }
    }
    Ok(())
}

/// Scanned meshes to bench beside the scenario's objects: every `NAME/textured.obj` under
/// `dir`, or under `../shared/objects` beside the checkout when no folder is given.
fn scan_specs(dir: Option<&Path>, models: &Path) -> anyhow::Result<Vec<ObjectSpec>> {
    let default = models.parent().and_then(Path::parent).map(|p| p.join("shared").join("objects"));
    let dir = match (dir, default) {
        (Some(d), _) => d.to_path_buf(),
        (None, Some(d)) if d.is_dir() => d,
        (None, d) => {
            let shown = d.map_or_else(|| "../shared/objects".into(), |d| d.display().to_string());
            println!("bench estimate: no scans ({shown} is absent; pass --scans DIR)");
            return Ok(Vec::new());
        }
    };
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| anyhow::anyhow!("--scans {}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("textured.obj").is_file())
        .collect();
    entries.sort();
    if entries.is_empty() {
        anyhow::bail!("--scans {}: no NAME/textured.obj inside", dir.display());
    }
    // Density only sets masses, which the estimator never sees.
    Ok(entries
        .iter()
        .map(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            ObjectSpec::file(&name, &p.join("textured.obj"), 1.0, 500.0)
        })
        .collect())
}

fn bench_estimate(scenario: &Scenario, models: &Path, scans: Option<&Path>) -> anyhow::Result<()> {
    use grasp_testbed::estimator::{CameraView, Detail, Estimator, EstimatorConfig, EstimatorModel, Method};
    use grasp_testbed::experiment::evaluate::synthetic_samples;
    use grasp_testbed::segmentation::NoiseModel;
    const POSES: usize = 20;
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut scenario = scenario.clone();
    scenario.objects.extend(scan_specs(scans, models)?);
    let scene = Arc::new(setup::build_scene(&scenario, setup::build_objects(&scenario)?, models)?);
    let samples = synthetic_samples(
        &scene,
        POSES,
        7,
        &grasp_testbed::segmentation::GroundTruthSegmenter { noise: NoiseModel::perfect() },
    )?;
    println!(
        "bench estimate: 1024×736 masks, 200 templates, median over {POSES} free poses per object (template build: median of 3, no cache)"
    );
    println!(
        "{:<20} {:>7} {:>12} {:>12} {:>14} {:>14} {:>16} {:>16} {:>16} {:>16} {:>10}",
        "object",
        "faces",
        "exact/search",
        "build 1 core",
        "paper 1 cam 1c",
        format!("paper 1 cam {cpus}c"),
        "refined 2 cam 1c",
        format!("refined 2 cam {cpus}c"),
        "exact only 1c",
        "refined 1 cam 1c",
        "+ table 1c"
    );
    // Median of each stage of the refined two-camera estimate on one core.
    let mut stages: Vec<(String, [f64; 4])> = Vec::new();
    for (i, obj) in scene.objects().enumerate() {
        let model = EstimatorModel::from_object(obj);
        let mine = &samples[i * POSES..(i + 1) * POSES];
        let cam1 = &mine[0].cameras[0];
        let build = on_threads(Some(1), || {
            median_ms(3, || {
                std::hint::black_box(
                    Estimator::new(model.clone(), cam1, EstimatorConfig::default(), None).expect("templates"),
                );
            })
        });
        let time = |est: &Estimator, cams: usize, threads: usize| {
            let mut k = 0;
            on_threads(Some(threads), || {
                median_ms(POSES, || {
                    let s = &mine[k % POSES];
                    k += 1;
                    let views: Vec<CameraView> =
                        (0..cams).map(|c| CameraView { camera: &s.cameras[c], mask: &s.masks[c] }).collect();
                    std::hint::black_box(est.estimate(&views).ok());
                })
            })
        };
        let mut row = vec![build];
        for (method, cams) in [(Method::Paper, 1usize), (Method::Refined, 2)] {
            let est = Estimator::new(model.clone(), cam1, EstimatorConfig { method, ..Default::default() }, None)?;
            for threads in [1, cpus] {
                row.push(time(&est, cams, threads));
            }
            if method == Method::Refined {
                let timings: Vec<_> = on_threads(Some(1), || {
                    mine.iter()
                        .filter_map(|s| {
                            let views: Vec<CameraView> =
                                (0..2).map(|c| CameraView { camera: &s.cameras[c], mask: &s.masks[c] }).collect();
                            est.estimate(&views).ok().map(|e| e.timings)
                        })
                        .collect()
                });
                let median = |f: &dyn Fn(&grasp_testbed::estimator::Timings) -> f64| {
                    let mut v: Vec<f64> = timings.iter().map(|t| f(t) * 1e3).collect();
                    v.sort_by(f64::total_cmp);
                    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
                };
                stages.push((
                    obj.name.clone(),
                    [
                        median(&|t| t.observe_s),
                        median(&|t| t.match_s),
                        median(&|t| t.refine_s - t.polish_s),
                        median(&|t| t.polish_s),
                    ],
                ));
            }
        }
        // The same estimate with the exact mesh throughout: what the search mesh saves.
        let exact_only = if model.has_search_mesh() {
            let exact = EstimatorModel { search: None, ..model.clone() };
            let est = Estimator::new(exact, cam1, EstimatorConfig::default(), None)?;
            format!("{:>13.2} ms", time(&est, 2, 1))
        } else {
            format!("{:>16}", "-")
        };
        // One camera, without and with the table's plane: its stable rests tried on it
        // (`Estimator::rest_on_plane`); the poses are free, so this is its cost, not its use.
        let mut one_camera = Estimator::new(model.clone(), cam1, EstimatorConfig::default(), None)?;
        let alone = time(&one_camera, 1, 1);
        one_camera.config.support =
            Some(grasp_testbed::estimator::SupportPlane { up: nalgebra::Vector3::z(), height: 0.0 });
        let on_table = time(&one_camera, 1, 1);
        println!(
            "{:<20} {:>7} {:>12} {:>9.1} ms {:>11.2} ms {:>11.2} ms {:>13.2} ms {:>13.2} ms {exact_only} {alone:>13.2} ms {on_table:>7.2} ms",
            obj.name,
            obj.mesh.triangles.len(),
            format!(
                "{}/{}{}",
                model.mesh.triangles.len(),
                model.render_mesh(Detail::Search).triangles.len(),
                if model.mesh.closed { "" } else { " open" }
            ),
            row[0],
            row[1],
            row[2],
            row[3],
            row[4]
        );
    }
    println!("where the time goes (refined, 2 cameras, 1 core; medians):");
    println!("{:<20} {:>10} {:>12} {:>14} {:>10}", "object", "observe", "hypotheses", "search refine", "polish");
    for (name, [observe, hypotheses, refine, polish]) in stages {
        println!("{name:<20} {observe:>7.2} ms {hypotheses:>9.2} ms {refine:>11.2} ms {polish:>7.2} ms");
    }
    Ok(())
}
