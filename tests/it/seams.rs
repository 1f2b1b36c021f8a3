//! The plug-in points and the layering rule: a second segmenter, a second grasp planner and an
//! added phase run in a trial; the estimator, the rendering core and the Python extension stay
//! free of MuJoCo, clap and rerun.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use grasp_testbed::estimator::{Estimator, EstimatorConfig, EstimatorModel, TemplateParams};
use grasp_testbed::experiment::Scenario;

use grasp_testbed::experiment::setup::SetupError;
use grasp_testbed::experiment::trial::{
    NoObserver, PerceptionMode, TrialContext, TrialObserver, TrialRecord, TrialWorker, run_trial, trial_seed,
};
use grasp_testbed::geometry::Camera;
use grasp_testbed::grasp::{
    FailureReason, GraspConfig, GraspPlanner, GraspRequest, Phase, PhaseRun, PrincipalAxesGrasps, RankedGrasps, Stop,
    TraceStep, TrialPhase,
};
use grasp_testbed::render::{Frame, Outputs};
use grasp_testbed::segmentation::{
    BackgroundDifference, FrameInput, GroundTruthSegmenter, InstanceResult, Mask, SegmentationError, Segmenter,
};
use grasp_testbed::sim::{Physics, Sim};

use crate::common::*;

/// The `crate::` modules a source file's code names (comments are prose, not dependencies).
fn crate_refs(text: &str) -> BTreeSet<String> {
    let code: String = text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n");
    let text = code.as_str();
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        let rest = &text[i + "crate::".len()..];
        let name: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
        let before = text[..i].chars().last();
        // `grasp_testbed::` in doc examples is not a `crate::` path.
        if !name.is_empty() && before != Some('_') {
            out.insert(name);
        }
    }
    out
}

/// Every `.rs` file below `dir`.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return out };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// The files of a top-level module of the library (`src/NAME/**` or `src/NAME.rs`).
fn module_files(module: &str) -> Vec<PathBuf> {
    let src = repo().join("src");
    let dir = src.join(module);
    if dir.is_dir() { rust_files(&dir) } else { vec![src.join(format!("{module}.rs"))] }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn the_estimator_reaches_only_engine_free_modules() {
    let allowed: BTreeSet<&str> = ["estimator", "geometry", "models", "segmentation", "render", "names"].into();
    let mut seen = BTreeSet::new();
    let mut todo = vec!["estimator".to_string()];
    while let Some(m) = todo.pop() {
        if !seen.insert(m.clone()) {
            continue;
        }
        assert!(allowed.contains(m.as_str()), "the estimator reaches `crate::{m}`, outside {allowed:?}");
        for f in module_files(&m) {
            let text = read(&f);
            assert!(!text.contains("mujoco_rs"), "{} names mujoco_rs, and the estimator reaches it", f.display());
            todo.extend(crate_refs(&text));
        }
    }
    assert!(seen.contains("render") && seen.contains("segmentation"), "{seen:?}");
}

#[test]
fn the_rendering_core_depends_on_geometry_alone() {
    for f in module_files("render") {
        let refs = crate_refs(&read(&f));
        let outside: Vec<_> = refs.iter().filter(|m| !["render", "geometry"].contains(&m.as_str())).collect();
        assert!(outside.is_empty(), "{} uses {outside:?}", f.display());
    }
}

#[test]
fn only_each_engine_names_its_crate_and_only_the_binary_names_clap_and_rerun() {
    let src = repo().join("src");
    let engine = src.join("sim").join("mujoco");
    let rapier = src.join("sim").join("rapier");
    let binary = repo().join("cli").join("src");
    let library = rust_files(&src);
    assert!(library.len() > 50 && !rust_files(&binary).is_empty());
    for f in library.iter().chain(&rust_files(&binary)) {
        let text = read(f);
        if !f.starts_with(&engine) {
            assert!(!text.contains("mujoco_rs"), "{} names mujoco_rs outside sim/mujoco/", f.display());
        }
        if !f.starts_with(&rapier) {
            assert!(!text.contains("rapier3d"), "{} names rapier3d outside sim/rapier/", f.display());
        }
        if !f.starts_with(&binary) {
            for dep in ["clap", "indicatif", "ctrlc", "rerun"] {
                assert!(!text.contains(&format!("{dep}::")), "{} uses {dep}, which only the binary may", f.display());
            }
        }
    }
}

#[test]
fn the_python_extension_links_neither_rerun_nor_clap() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .current_dir(repo())
        .args(["tree", "-p", "grasp-testbed-python", "-e", "normal", "--prefix", "none", "--offline"])
        .output()
        .expect("cargo runs");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(tree.lines().any(|l| l.starts_with("grasp-testbed ")), "{tree}");
    for dep in ["rerun ", "clap ", "indicatif ", "ctrlc "] {
        assert!(!tree.lines().any(|l| l.starts_with(dep)), "the Python extension depends on {dep}:\n{tree}");
    }
}

/// The paper scenario for one object, estimated perception with two cameras.
fn one_object(name: &str) -> Scenario {
    let mut s = paper_scenario();
    s.objects.retain(|o| o.name == name);
    s
}

fn estimator_for(world: &dyn Physics) -> Estimator {
    let config = EstimatorConfig {
        templates: TemplateParams { views: 200, ..Default::default() },
        up_prior: Some(nalgebra::Vector3::z()),
        ..Default::default()
    };
    let model = EstimatorModel::from_object(&world.spec().objects[0].0);
    Estimator::new(model, &world.camera(0), config, Some(&repo().join(".cache").join("templates")))
        .expect("the estimator sets up")
}

/// One trial with explicit parts.
fn trial_with(
    scenario: &Scenario,
    worker: &mut TrialWorker,
    segmenter: &dyn Segmenter,
    estimator: Option<&Estimator>,
    perception: PerceptionMode,
    observer: &mut dyn TrialObserver,
    trial: usize,
) -> TrialRecord {
    run_trial(TrialContext {
        scenario,
        worker,
        segmenter,
        estimator,
        perception,
        grasp: &GraspConfig::default(),
        observer,
        trial,
        seed: trial_seed(scenario.seed, trial),
    })
}

/// Keeps the masks the segmenter handed to the estimator.
#[derive(Default)]
struct MaskSpy {
    masks: Vec<Mask>,
}

impl TrialObserver for MaskSpy {
    fn camera(&mut self, _: &dyn Physics, _: usize, _: &Camera, _: &Frame, mask: Option<&Mask>) {
        self.masks.extend(mask.cloned());
    }
}

#[test]
fn a_background_difference_segmenter_plugs_into_a_trial() {
    let scenario = one_object("box");
    let scene = paper_scene("box");
    let mut worker = TrialWorker::mujoco(&scene);
    // The empty scene as each camera sees it: the arm at home, the object parked away.
    let (backgrounds, width, height) = {
        let world = worker.world.as_mut();
        world.reset();
        world.park_objects_except(None);
        world.forward();
        let frames: Vec<Frame> =
            (0..2).map(|c| worker.renderer().render(&*worker.world, c, Outputs { rgb: true }).unwrap()).collect();
        let (w, h) = (frames[0].width, frames[0].height);
        (frames.into_iter().map(|f| f.rgb.unwrap()).collect(), w, h)
    };
    let segmenter = BackgroundDifference { backgrounds, width, height, threshold: 12 };
    let estimator = estimator_for(worker.world.as_ref());
    let mut spy = MaskSpy::default();
    let learned =
        trial_with(&scenario, &mut worker, &segmenter, Some(&estimator), PerceptionMode::Estimated, &mut spy, 0);
    let mut truth_spy = MaskSpy::default();
    let truth = trial_with(
        &scenario,
        &mut worker,
        &GroundTruthSegmenter::default(),
        Some(&estimator),
        PerceptionMode::Estimated,
        &mut truth_spy,
        0,
    );
    assert_eq!(spy.masks.len(), 2, "both cameras were segmented: {:?}", learned.detail);
    for (m, t) in spy.masks.iter().zip(&truth_spy.masks) {
        let iou = m.iou(t).unwrap();
        println!("background difference vs ground truth: IoU {iou:.4}, {} vs {} px", m.area(), t.area());
        assert!(iou > 0.95, "IoU {iou}");
    }
    // It reads RGB only: a frame without RGB is an error, not a silent ground truth.
    let frame = worker.renderer().render(&*worker.world, 0, Outputs { rgb: false }).unwrap();
    let mut rng = grasp_testbed::experiment::dataset::image_rng(0, 0);
    let e = segmenter.segment(&FrameInput::from_frame(&frame, 0), 1, &mut rng).unwrap_err();
    assert!(e.to_string().contains("rgb"), "{e}");
    assert_eq!(learned.true_pose, truth.true_pose, "same trial, same placement");
    assert!(learned.success, "{:?}", learned.detail);
    assert!(learned.adds_over_diameter.unwrap() < 0.05, "{:?}", learned.adds_over_diameter);
}

/// The renderer's masks, except in the cameras `blind`, where nothing is found.
struct BlindIn {
    blind: &'static [usize],
}

impl Segmenter for BlindIn {
    fn name(&self) -> &str {
        "blind_in"
    }

    fn needs_rgb(&self) -> bool {
        false
    }

    fn segment(
        &self,
        frame: &FrameInput<'_>,
        instances: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<Vec<InstanceResult>, SegmentationError> {
        if self.blind.contains(&frame.camera) {
            return Ok((0..instances).map(|_| Err(SegmentationError::NotFound { class: "box".into() })).collect());
        }
        GroundTruthSegmenter::default().segment(frame, instances, rng)
    }
}

#[test]
fn a_camera_that_finds_nothing_is_left_out_and_the_trial_goes_on() {
    // The rest prior on, as a learned segmenter has it: the table fixes what one silhouette
    // leaves open.
    let mut scenario = one_object("box");
    scenario.perception.rest_prior = grasp_testbed::experiment::scenario::RestPrior::On;
    let scene = paper_scene("box");
    let mut worker = TrialWorker::mujoco(&scene);
    let cache = repo().join(".cache").join("templates");
    let estimator = grasp_testbed::experiment::setup::build_estimator(&scenario, &scene, Some(&cache)).unwrap();
    for (blind, cameras) in [(0, &[0][..]), (1, &[1][..])] {
        let r = trial_with(
            &scenario,
            &mut worker,
            &BlindIn { blind: cameras },
            Some(&estimator),
            PerceptionMode::Estimated,
            &mut NoObserver,
            0,
        );
        assert_ne!(r.reason.as_deref(), Some("perception_failed"), "camera {}: {:?}", blind + 1, r.detail);
        let left_out: Vec<bool> = r.segmentation.iter().map(|c| c.left_out).collect();
        assert_eq!(left_out, (0..2).map(|c| c == blind).collect::<Vec<_>>(), "camera {}", blind + 1);
        // Camera 2 looks straight down, and its rectangle alone matches other faces deeper
        // down as well: the table decides (`Estimator::rest_on_plane`).
        assert!(r.adds_over_diameter.unwrap() < 0.1, "camera {} blind: {:?}", blind + 1, r.adds_over_diameter);
        assert!(r.success, "camera {} blind: {:?} {:?}", blind + 1, r.reason, r.detail);
    }
    // Blind in both: nothing to estimate from, and the segmenter's reason is kept.
    let r = trial_with(
        &scenario,
        &mut worker,
        &BlindIn { blind: &[0, 1] },
        Some(&estimator),
        PerceptionMode::Estimated,
        &mut NoObserver,
        0,
    );
    assert_eq!(r.reason.as_deref(), Some("perception_failed"));
    let detail = r.detail.unwrap_or_default();
    assert!(
        detail.contains("camera 1: the segmenter finds no pixel of 'box'") && detail.contains("camera 2"),
        "{detail}"
    );
}

/// A planner of our own: the principal-axes grasps, noting the believed positions it was
/// asked about.
struct Noting {
    asked: Arc<Mutex<Vec<[f64; 3]>>>,
}

impl GraspPlanner for Noting {
    fn name(&self) -> &str {
        "noting"
    }

    fn plan(&self, request: &GraspRequest<'_>) -> RankedGrasps {
        let t = request.world_from_model.translation.vector;
        self.asked.lock().unwrap().push([t.x, t.y, t.z]);
        PrincipalAxesGrasps.plan(request)
    }
}

#[test]
fn a_second_grasp_planner_plugs_into_a_trial() {
    let scenario = one_object("box");
    let scene = paper_scene("box");
    let segmenter = GroundTruthSegmenter::default();
    let mut annotated = TrialWorker::mujoco(&scene);
    assert_eq!(annotated.executor_mut().grasp_planner().name_for(&GraspConfig::default()), "synthesis");
    let reference = trial_with(&scenario, &mut annotated, &segmenter, None, PerceptionMode::Oracle, &mut NoObserver, 1);
    let asked = Arc::new(Mutex::new(Vec::new()));
    let mut worker = TrialWorker::mujoco(&scene).with_planner(Box::new(Noting { asked: asked.clone() }));
    let record = trial_with(&scenario, &mut worker, &segmenter, None, PerceptionMode::Oracle, &mut NoObserver, 1);
    let (a, b) = (reference.grasp.clone().unwrap(), record.grasp.clone().unwrap());
    println!("annotated: {}; principal axes: {}", a.name, b.name);
    assert!(record.success, "{:?}", record.detail);
    assert_ne!(a.name, b.name, "the second planner's own grasp was used");
    // Asked once, about the believed pose (the oracle's: the true pose).
    let t = record.true_pose;
    assert_eq!(*asked.lock().unwrap(), vec![[t[0][3], t[1][3], t[2][3]]]);
}

/// Holds the grip still for a while after the default phases (a protocol stage of its own).
struct Pause {
    seconds: f64,
}

impl TrialPhase for Pause {
    fn phase(&self) -> Phase {
        Phase("pause")
    }

    fn run(&mut self, run: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let hold = run.arm_hold;
        let steps = (self.seconds / run.world().timestep()).round() as usize;
        for _ in 0..steps {
            let cmd = run.grip_command();
            run.step(&hold, &cmd)?;
        }
        Ok(())
    }
}

/// A stage that always fails, to show the bookkeeping names it.
struct Refuse;

impl TrialPhase for Refuse {
    fn phase(&self) -> Phase {
        Phase("refuse")
    }

    fn run(&mut self, _: &mut PhaseRun<'_>) -> Result<(), Stop> {
        Err(Stop { reason: FailureReason::Dropped, detail: "refused on purpose".into() })
    }
}

#[test]
fn an_added_phase_runs_and_is_booked() {
    let scene = paper_scene("bottle");
    let mut sim = Sim::new(scene.clone());
    let pose = grasp_testbed::experiment::placement::table_pose(
        &scene.spec.objects[0].0,
        &paper_scenario().placement,
        &mut grasp_testbed::experiment::dataset::image_rng(3, 0),
    );
    sim.set_object_pose(0, &pose);
    sim.forward();
    sim.settle(1.5, 2e-3).unwrap();
    let truth = sim.object_pose(0);
    let start = sim.data().time();
    let config = GraspConfig { record: true, hold_s: 0.5, ..GraspConfig::default() };
    let mut exec = grasp_testbed::grasp::GraspExecutor::new(&sim);
    exec.phases_mut().push(Box::new(Pause { seconds: 0.4 }));
    let mut phases: BTreeMap<String, usize> = BTreeMap::new();
    let o = exec.execute_with(&mut sim, 0, &truth, &config, &mut |_: &dyn Physics, s: &TraceStep| {
        *phases.entry(s.phase.to_string()).or_default() += 1;
    });
    assert!(o.success, "{:?}", o.detail);
    assert_eq!(phases.get("pause"), Some(&200), "{phases:?}");
    assert!((o.phase_s.extra["pause"] - 0.4).abs() < 1e-9, "{:?}", o.phase_s);
    assert!((sim.data().time() - start - o.sim_time_s).abs() < 1e-9);
    let order: Vec<String> = {
        let trace = o.trace.as_ref().unwrap();
        let mut v: Vec<String> = vec![trace[0].phase.to_string()];
        for s in trace {
            if v.last() != Some(&s.phase.to_string()) {
                v.push(s.phase.to_string());
            }
        }
        v
    };
    assert_eq!(order, ["reach", "approach", "close", "lift", "hold", "pause"]);
    // A failing stage is where the trial failed.
    let mut sim = Sim::new(scene.clone());
    sim.set_object_pose(0, &pose);
    sim.forward();
    sim.settle(1.5, 2e-3).unwrap();
    let mut exec = grasp_testbed::grasp::GraspExecutor::new(&sim);
    exec.phases_mut().insert(4, Box::new(Refuse));
    let o = exec.execute(&mut sim, 0, &truth, &config);
    assert!(!o.success);
    assert_eq!(o.failed_in, Some(Phase("refuse")));
    assert_eq!(o.reason, Some(FailureReason::Dropped));
    assert_eq!(o.phase_s.hold, 0.0, "the hold never ran");
}

#[test]
fn estimator_setup_errors_name_the_object() {
    // A camera the scenario checks would refuse (fovy 0: K is not finite), put in by hand.
    let mut scenario = one_object("cup");
    scenario.cameras[0].fovy = 0.0;
    let objects = grasp_testbed::experiment::setup::build_objects(&scenario).unwrap();
    let scene = std::sync::Arc::new(
        grasp_testbed::experiment::setup::build_scene(&scenario, objects, &repo().join("models")).unwrap(),
    );
    let e = grasp_testbed::experiment::setup::build_estimator(&scenario, &scene, None).err().expect("no estimator");
    let text = e.to_string();
    println!("{text}");
    assert!(matches!(e, SetupError::Estimator { ref object, .. } if object == "cup"), "{text}");
    assert!(text.contains("'cup'") && text.contains("camera"), "{text}");
}

fn names_round_trip<T: grasp_testbed::names::Named + PartialEq + std::fmt::Debug + serde::Serialize>() {
    for &v in T::ALL {
        assert_eq!(T::from_name(v.name()), Ok(v));
        // The serde name is the same name, so files, flags and Python agree.
        assert_eq!(serde_json::to_value(v).unwrap(), serde_json::Value::String(v.name().into()));
    }
    let e = T::from_name("nonsense").unwrap_err().to_string();
    assert!(e.contains(T::KIND) && e.contains(T::ALL[0].name()), "{e}");
}

#[test]
fn choice_names_are_defined_once_and_match_serde() {
    names_round_trip::<grasp_testbed::estimator::Method>();
    names_round_trip::<PerceptionMode>();
    names_round_trip::<grasp_testbed::experiment::dataset::PoseMode>();
    names_round_trip::<grasp_testbed::grasp::OrientationMode>();
    names_round_trip::<grasp_testbed::grasp::FingerSet>();
    names_round_trip::<grasp_testbed::grasp::Stage>();
}
