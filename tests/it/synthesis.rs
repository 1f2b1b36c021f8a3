//! Grasp synthesis (issue 12): candidates from the model at the believed pose, their filters,
//! and trials with synthesised grasps.

use std::sync::Arc;

use grasp_testbed::geometry::Pose;
use grasp_testbed::grasp::strategy::FixedGrasps;
use grasp_testbed::grasp::{
    FailureReason, FingerChoice, GraspAnnotation, GraspConfig, GraspExecutor, GraspMode, GraspPlanner, GraspRequest,
    MotionPlanner, PlannerKind, SynthesizedGrasps, annotations_for,
};
use grasp_testbed::models::ObjectModel;
use grasp_testbed::models::PaperObject;
use grasp_testbed::models::object::ObjectSpec;
use grasp_testbed::sim::Physics;
use nalgebra::{Point3, Translation3, Vector3};

use crate::common::*;
use crate::grasping::{placed_in, summary};

fn synthesis() -> GraspConfig {
    GraspConfig { planner: PlannerKind::Synthesis, ..GraspConfig::default() }
}

/// A fixed-seed trial of `scene`'s object with synthesised grasps and the oracle pose.
fn synthesized_trial(scene: &Arc<grasp_testbed::sim::Scene>, seed: u64) -> grasp_testbed::grasp::GraspOutcome {
    let (mut sim, oracle) = placed_in(scene, seed, 0);
    let mut exec = GraspExecutor::new(&sim);
    exec.execute(&mut sim, 0, &oracle, &synthesis())
}

#[test]
fn each_mode_grasps_a_suitable_primitive() {
    // A spoon's handle is pinched; a bottle (a body of revolution) is taken in a tripod (the
    // cylindrical grasp has its own test below).
    for (name, mode) in [("spoon", GraspMode::Pinch), ("bottle", GraspMode::Tripod)] {
        let o = synthesized_trial(&paper_scene(name), 3);
        println!("{name}: {}", summary(&o));
        assert!(o.success, "{name}: {}", summary(&o));
        let g = o.grasp.as_ref().unwrap();
        assert_eq!(g.planner, "synthesis");
        assert_eq!(g.mode, Some(mode), "{name}");
        let q = g.quality.unwrap();
        assert!(q.epsilon > 0.0 && q.score > 0.0 && q.score <= q.epsilon + 1e-12, "{q:?}");
        assert_eq!(g.planned_contacts.len(), mode.fingers().count());
        // The record says how many candidates survived each filter, never more than before.
        assert!(g.filters.first().is_some_and(|(k, n)| k == "generated" && *n > 0), "{:?}", g.filters);
        assert!(g.filters.windows(2).all(|w| w[1].1 <= w[0].1), "{:?}", g.filters);
    }
}

#[test]
fn a_heavy_box_is_taken_in_a_cylindrical_grasp() {
    // A 0.9 kg box, 20 × 6 × 14 cm, standing on its long edge: two fingers side by side
    // against the thumb (knuckle 0) hold the weight's moment about the pinch line that a
    // two-finger pinch leaves to the pads' torsion.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("heavy_box.stl");
    grasp_testbed::geometry::shapes::cuboid([0.2, 0.06, 0.14]).write_stl(&path).unwrap();
    let model = ObjectModel::build(&mesh_object("heavy_box", &path, 1.0, 0.9 / (0.2 * 0.06 * 0.14))).unwrap();
    assert!((model.mass - 0.9).abs() < 1e-6, "{}", model.mass);
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let o = synthesized_trial(&scene, 2);
    println!("heavy box: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
    let g = o.grasp.as_ref().unwrap();
    assert_eq!(g.mode, Some(GraspMode::Cylindrical), "{}", summary(&o));
    assert_eq!(g.preshape.knuckle_rad, 0.0);
    assert_eq!(g.planned_contacts.len(), 3);
    // The thumb carries both fingers' force: each finger holds the target, the thumb twice it.
    let target = o.grip_target_n["hold"];
    let config = GraspConfig::default();
    let expected =
        config.grip_safety_factor * 0.9 * grasp_testbed::sim::spec::STANDARD_GRAVITY / (config.grip_friction * 4.0);
    let initial = o.grip_initial_target_n.unwrap();
    // (The model's mass is the mesh volume's, equal to 0.9 kg to rounding.)
    assert!((initial - expected.max(config.min_grip_force_n)).abs() < 1e-6, "{initial} N against {expected} N");
    assert!((o.grip_measured_n["hold"] - target).abs() < 0.15 * target, "{:?}", o.grip_measured_n);
}

#[test]
fn a_thirteen_gram_cup_is_grasped() {
    let mut spec = ObjectSpec::paper(PaperObject::Cup);
    spec.mass = Some(0.013);
    let model = ObjectModel::build(&spec).unwrap();
    assert!((model.mass - 0.013).abs() < 1e-9);
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let o = synthesized_trial(&scene, 4);
    println!("13 g cup: {} target {:?}", summary(&o), o.grip_initial_target_n);
    assert!(o.success, "{}", summary(&o));
}

#[test]
fn a_finger_choice_keeps_only_that_modes_candidates() {
    // `--fingers` restricts synthesis: every candidate of a chosen set is of its mode, and the
    // filter counts say how many the choice left; `auto` plans every mode. (A round bottle has
    // no cylindrical grasp: the fingers' far-side normals leave the cone; the box has one.)
    let plan = |object: &str, fingers: FingerChoice| {
        let scene = paper_scene(object);
        let (sim, truth) = placed_in(&scene, 7, 0);
        let config = GraspConfig { fingers, ..synthesis() };
        let request = GraspRequest {
            model: &scene.spec.objects[0].0,
            world_from_model: &truth,
            table_top_z: sim.table_top_z(),
            home_palm: MotionPlanner::new(&sim).home_palm(),
            config: &config,
        };
        SynthesizedGrasps::default().plan(&request)
    };
    let auto = plan("bottle", FingerChoice::Auto);
    let modes: std::collections::BTreeSet<&str> = auto.synthesized.iter().map(|g| g.mode.name()).collect();
    assert!(modes.len() >= 2, "auto plans several modes: {modes:?}");
    assert!(!auto.filters.stages.iter().any(|(k, _)| k == "fingers"), "{:?}", auto.filters);
    for (object, mode) in [("bottle", GraspMode::Pinch), ("bottle", GraspMode::Tripod), ("box", GraspMode::Cylindrical)]
    {
        let ranked = plan(object, mode.fingers().into());
        assert!(!ranked.synthesized.is_empty(), "{object}, {mode:?}: {:?}", ranked.filters);
        assert!(ranked.synthesized.iter().all(|g| g.mode == mode), "{object}, {mode:?}");
        assert!(ranked.candidates.iter().all(|c| c.fingers == mode.fingers()), "{object}, {mode:?}");
        let stages = &ranked.filters.stages;
        assert_eq!(stages[1].0, "fingers", "{stages:?}");
        assert!(stages[1].1 > 0 && stages[1].1 < stages[0].1, "{stages:?}");
    }
}

#[test]
fn synthesis_follows_the_believed_pose_never_the_true_one() {
    // The request carries the model and the believed pose only; a believed pose 4 cm off the
    // truth moves every candidate by exactly those 4 cm.
    let scene = paper_scene("box");
    let (sim, truth) = placed_in(&scene, 7, 0);
    let model = &scene.spec.objects[0].0;
    let motion = MotionPlanner::new(&sim);
    let config = synthesis();
    let wrong = Translation3::new(0.04, -0.03, 0.0) * truth;
    let plan = |pose: &Pose| {
        let request = GraspRequest {
            model,
            world_from_model: pose,
            table_top_z: sim.table_top_z(),
            home_palm: motion.home_palm(),
            config: &config,
        };
        SynthesizedGrasps::default().plan(&request)
    };
    let (at_truth, at_wrong) = (plan(&truth), plan(&wrong));
    assert!(!at_truth.candidates.is_empty());
    assert_eq!(at_truth.annotations, at_wrong.annotations);
    assert_eq!(at_truth.candidates.len(), at_wrong.candidates.len());
    for (a, b) in at_truth.candidates.iter().zip(&at_wrong.candidates) {
        let shift = b.world_from_grasp.translation.vector - a.world_from_grasp.translation.vector;
        assert!((shift - Vector3::new(0.04, -0.03, 0.0)).norm() < 1e-9, "{shift:?}");
        assert!(a.world_from_grasp.rotation.angle_to(&b.world_from_grasp.rotation) < 1e-9);
    }
}

#[test]
fn a_grasp_whose_hand_would_enter_the_table_is_filtered() {
    // Synthesis drops contacts the pads cannot reach above the table: the box believed 6 cm
    // lower, half in the table, keeps only candidates on its upper half.
    let scene = paper_scene("box");
    let (sim, truth) = placed_in(&scene, 2, 0);
    let model = &scene.spec.objects[0].0;
    let motion = MotionPlanner::new(&sim);
    let config = synthesis();
    let sunk = Translation3::new(0.0, 0.0, -0.06) * truth;
    let request = GraspRequest {
        model,
        world_from_model: &sunk,
        table_top_z: sim.table_top_z(),
        home_palm: motion.home_palm(),
        config: &config,
    };
    let (grasps, counts) = SynthesizedGrasps::default().synthesize(&request);
    let stage = |k: &str| counts.stages.iter().find(|(s, _)| s == k).map(|(_, n)| *n).unwrap();
    assert!(stage("above_table") < stage("generated"), "{counts:?}");
    for g in &grasps {
        for c in &g.contacts {
            assert!((sunk * Point3::from(*c)).z > sim.table_top_z(), "{c:?} lies below the table top");
        }
    }
    // The motion planner rejects a grasp whose fingertips would reach into the table when it
    // may not raise the hand, and says so: the spoon's bowl grasp 3 cm deeper.
    let spoon = paper_scene("spoon");
    let (mut sim, truth) = placed_in(&spoon, 2, 0);
    let mut motion = MotionPlanner::new(&sim);
    let mut low: GraspAnnotation = annotations_for(&spoon.spec.objects[0].0)[0].clone();
    assert!(motion.plan(&sim, 0, &truth, &[low.clone()], &GraspConfig::default()).is_ok());
    low.tip_depth_m += 0.03;
    low.max_raise_m = Some(0.005);
    let err = motion.plan(&sim, 0, &truth, &[low.clone()], &GraspConfig::default()).unwrap_err().to_string();
    assert!(err.contains("above the table") && err.contains("rejected by table"), "{err}");
    // Through a whole trial it is a clear failed trial, not a panic.
    let mut exec = GraspExecutor::new(&sim).with_planner(Box::new(FixedGrasps(vec![low])));
    let o = exec.execute(&mut sim, 0, &truth, &GraspConfig::default());
    assert_eq!(o.reason, Some(FailureReason::Unreachable), "{}", summary(&o));
}

#[test]
fn an_object_too_large_for_the_hand_fails_with_the_filter_that_removed_it() {
    // A 40 cm cube: no pinch or tripod spans it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crate.stl");
    grasp_testbed::geometry::shapes::cuboid([0.4, 0.4, 0.4]).write_stl(&path).unwrap();
    let model = ObjectModel::build(&mesh_object("crate", &path, 1.0, 100.0)).unwrap();
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let o = synthesized_trial(&scene, 1);
    println!("crate: {}", summary(&o));
    assert_eq!(o.reason, Some(FailureReason::Unreachable));
    let detail = o.detail.unwrap_or_default();
    assert!(detail.contains("no candidate survived") && detail.contains("generated"), "{detail}");
}

#[test]
fn a_plate_like_disc_from_a_user_mesh_is_grasped() {
    // A 23 cm dish from an STL (no annotations): a 17 cm foot, a rim 2 cm high, 4 mm thick;
    // wider than parallel fingers span, so the pinch across it splays the distal links. (A
    // 26 cm one is too wide even so: the next test slides it to the table's edge.)
    let dir = tempfile::tempdir().unwrap();
    let model = dish(dir.path(), 1.0);
    assert!((model.diameter - 0.23).abs() < 0.005, "{}", model.diameter);
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let o = synthesized_trial(&scene, 5);
    println!("23 cm disc: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
    let g = o.grasp.as_ref().unwrap();
    assert_eq!(g.mode, Some(GraspMode::Pinch));
    assert!(g.preshape.distal_splay_rad > 0.0 && g.preshape.distal_only, "{:?}", g.preshape);
}

/// A dish from an STL, 23 cm across times `scale`: a foot of 17 cm, a rim 2 cm high, 4 mm thick.
fn dish(dir: &std::path::Path, scale: f64) -> ObjectModel {
    let path = dir.join("dish.stl");
    let profile: Vec<(f64, f64)> =
        [(0.0, 0.0), (0.085, 0.0), (0.115, 0.018), (0.115, 0.022), (0.111, 0.022), (0.083, 0.004), (0.0, 0.004)]
            .iter()
            .map(|&(r, z)| (r * scale, z * scale))
            .collect();
    grasp_testbed::geometry::shapes::lathe(&profile, 64).write_stl(&path).unwrap();
    ObjectModel::build(&mesh_object("dish", &path, 1.0, 1100.0)).unwrap()
}

/// The dish scaled to 26 cm (a 19 cm foot, a rim 2.5 cm high).
fn dish_26_cm(dir: &std::path::Path) -> ObjectModel {
    dish(dir, 0.26 / 0.23)
}

#[test]
fn a_plate_like_disc_of_26_cm_is_slid_to_the_tables_edge_and_pinched_there() {
    // No grasp reaches around it where it lies, so the fingers push it by its lip to the
    // robot's edge of the table and pinch what overhangs, one pad under it. (The README gives
    // the rate over seeds: 4 of 10.)
    let dir = tempfile::tempdir().unwrap();
    let model = dish_26_cm(dir.path());
    assert!((model.diameter - 0.26).abs() < 0.005, "{}", model.diameter);
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let (mut sim, oracle) = placed_in(&scene, 4, 0);
    let start = sim.object_pose(0).translation.vector;
    let mut exec = GraspExecutor::new(&sim);
    let o = exec.execute(&mut sim, 0, &oracle, &synthesis());
    println!("26 cm dish: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
    let g = o.grasp.as_ref().unwrap();
    assert_eq!(g.planner, "slide");
    assert_eq!(g.mode, Some(GraspMode::Pinch));
    let slide = g.slide.as_ref().expect("the record has the slide");
    let table = sim.table_top();
    // Slid to an edge, as far as planned to within 2 cm, its centre of mass still on the table.
    let planned = Vector3::from(slide.planned_m);
    let slid = Vector3::from(o.slid_m.expect("the record has the slide's displacement"));
    assert!((planned - slid).norm() < 0.02, "planned {planned:?}, slid {slid:?}");
    let end = start + slid;
    assert!(table.covers(end.x, end.y, 0.0), "{end:?}");
    // The grasp comes from the side, level with the table, and closes vertically.
    let [w, x, y, z] = g.world_from_grasp.quaternion_wxyz;
    let approach = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)) * Vector3::z();
    assert!(approach.z.abs() < 0.05, "{approach:?}");
    assert!(o.phase_s.extra.get("slide").is_some_and(|&t| t > 0.0), "{:?}", o.phase_s);
}

/// Not a check: the 26 cm dish's slide over placements, for the README
/// (`cargo test --release --test it slide_over_placements -- --ignored --nocapture`).
#[test]
#[ignore]
fn slide_over_placements() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Arc::new(scene_with(&paper_scenario(), vec![dish_26_cm(dir.path())]));
    let mut succeeded = 0;
    for seed in 1..=10 {
        let o = synthesized_trial(&scene, seed);
        succeeded += o.success as usize;
        let slide = o.grasp.as_ref().and_then(|g| g.slide.as_ref());
        println!("placement {seed}: {} slide {slide:?} slid {:?}", summary(&o), o.slid_m);
    }
    println!("26 cm dish: {succeeded} of 10 placements grasped");
}

#[test]
fn a_flat_object_without_a_side_to_push_fails_with_the_reason() {
    // A 30 cm, 3 mm sheet: too wide to grasp, and its edge, lower than the fingers may come
    // to the table, cannot be pushed.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sheet.stl");
    grasp_testbed::geometry::shapes::cuboid([0.3, 0.3, 0.002]).write_stl(&path).unwrap();
    let model = ObjectModel::build(&mesh_object("sheet", &path, 1.0, 1000.0)).unwrap();
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let o = synthesized_trial(&scene, 1);
    println!("sheet: {}", summary(&o));
    assert_eq!(o.reason, Some(FailureReason::Unreachable));
    let detail = o.detail.unwrap_or_default();
    assert!(detail.contains("no slide") && detail.contains("steep enough to push"), "{detail}");
}

#[test]
fn a_users_own_grasps_in_the_scenario_are_used_and_checked() {
    // A 6 × 6 × 12 cm block from an STL, with one grasp of the user's: across it, 3 cm below
    // its top.
    let dir = tempfile::tempdir().unwrap();
    grasp_testbed::geometry::shapes::cuboid([0.06, 0.06, 0.12]).write_stl(&dir.path().join("block.stl")).unwrap();
    let text = |grasp: &str| {
        format!(
            "name = \"u\"\nseed = 1\ntrials_per_object = 1\n[[mesh_object]]\nname = \"block\"\npath = \"block.stl\"\n\
             mass_kg = 0.3\n[[mesh_object.grasp]]\nname = \"mine\"\npoint = [0.0, 0.0, 0.03]\n{grasp}"
        )
    };
    let parse = |grasp: &str| grasp_testbed::experiment::Scenario::parse(&text(grasp), &dir.path().join("u.toml"));
    for (bad, key) in [
        ("closing = [0.0, 0.0, 1.0]\n", "mesh_object[0].grasp[0].closing"),
        ("closing = [1.0, 0.0, 0.0]\ntip_depth_m = 0.5\n", "mesh_object[0].grasp[0].tip_depth_m"),
        ("closing = [1.0, 0.0, 0.0]\nfingers = \"four\"\n", "mesh_object[0].grasp[0].fingers"),
    ] {
        let e = parse(bad).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains("u.toml"), "{e}");
    }
    let scenario = parse("closing = [1.0, 0.0, 0.0]\n").unwrap();
    let spec = &scenario.objects[0];
    assert_eq!(spec.grasps.len(), 1);
    let model = ObjectModel::build(spec).unwrap();
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let o = synthesized_trial(&scene, 2);
    println!("block, the user's grasp: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
    let g = o.grasp.as_ref().unwrap();
    assert_eq!((g.planner.as_str(), g.name.as_str()), ("user", "mine"));
}

#[test]
fn the_record_sets_planned_contacts_against_achieved_ones() {
    // The box in its synthesised grasp: each finger lands within 2 cm of where it was planned
    // (the pads spread a face contact over their patch), in the object's frame.
    let o = synthesized_trial(&paper_scene("box"), 11);
    assert!(o.success, "{}", summary(&o));
    let g = o.grasp.as_ref().unwrap();
    assert_eq!(o.achieved_contacts.len(), g.planned_contacts.len(), "{:?}", o.achieved_contacts);
    assert_eq!(o.contact_error_m.len(), g.planned_contacts.len());
    println!("planned {:?}, achieved {:?}, errors {:?}", g.planned_contacts, o.achieved_contacts, o.contact_error_m);
    assert!(o.contact_error_m.iter().all(|&e| e < 0.02), "{:?}", o.contact_error_m);
}
