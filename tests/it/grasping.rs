//! Grasp execution: annotations, planning, force-feedback closing, lift and judging.

use std::sync::Arc;

use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::table_pose;
use grasp_testbed::geometry::Pose;
use grasp_testbed::grasp::strategy::FixedGrasps;
use grasp_testbed::grasp::{
    FailureReason, FingerChoice, FingerSet, GraspConfig, GraspExecutor, GraspOutcome, MotionPlanner, OrientationMode,
    PlannerKind, Preshape, annotations_for, execute_grasp,
};
use grasp_testbed::models::ObjectModel;
use grasp_testbed::models::procedural::lathe;
use grasp_testbed::sim::Physics;
use grasp_testbed::sim::{Scene, Sim};
use nalgebra::{Translation3, UnitQuaternion, Vector3};

use crate::common::*;

const PAPER_OBJECTS: [&str; 5] = ["box", "spoon", "bottle", "cup", "plate"];

/// A simulation of `scene` with its object placed as trial `i` of `seed` places it (the paper
/// scenario's placement distribution) and settled; with the true (oracle) pose.
pub(crate) fn placed_in(scene: &Arc<Scene>, seed: u64, i: u32) -> (Sim, Pose) {
    let scenario = paper_scenario();
    let mut sim = Sim::new(scene.clone());
    let pose = table_pose(&scene.spec.objects[0].0, &scenario.placement, &mut image_rng(seed, i));
    sim.set_object_pose(0, &pose);
    sim.forward();
    sim.settle(scenario.placement.settle_s, 0.002).expect("the object settles");
    let oracle = sim.object_pose(0);
    (sim, oracle)
}

fn placed(name: &str, seed: u64, i: u32) -> (Sim, Pose) {
    placed_in(&paper_scene(name), seed, i)
}

/// One trial of a paper object with the oracle pose, optionally shifted by `offset` (world).
fn trial(name: &str, seed: u64, i: u32, config: &GraspConfig, offset: Option<Vector3<f64>>) -> GraspOutcome {
    let (mut sim, oracle) = placed(name, seed, i);
    let believed = offset.map_or(oracle, |d| Translation3::from(d) * oracle);
    execute_grasp(&mut sim, 0, &believed, config)
}

pub(crate) fn summary(o: &GraspOutcome) -> String {
    let g = o.grasp.as_ref();
    format!(
        "success {} reason {:?} ({}) grasp {:?} gain {:.3} m, {} pads, wall {:.2} s (plan {:.3} s), sim {:.1} s",
        o.success,
        o.reason,
        o.detail.clone().unwrap_or_default(),
        g.map(|g| (&g.name, g.symmetry, g.flipped)),
        o.height_gain_m,
        o.pads_in_contact,
        o.timings_s.total,
        o.timings_s.planning,
        o.sim_time_s
    )
}

#[test]
fn oracle_grasp_of_each_paper_object_succeeds() {
    // With synthesised grasps (the default) and with the hand-made annotations.
    let seed = paper_scenario().seed;
    for planner in [PlannerKind::Synthesis, PlannerKind::Annotated] {
        let config = GraspConfig { planner, ..GraspConfig::default() };
        for name in PAPER_OBJECTS {
            let o = trial(name, seed, 0, &config, None);
            println!("{name}, {planner:?}: {}", summary(&o));
            assert!(o.success, "{name}, {planner:?}: {}", summary(&o));
            assert_eq!(o.reason, None);
            assert!(o.height_gain_m >= config.success_height_m && o.pads_in_contact >= 2);
            let g = o.grasp.as_ref().expect("a chosen grasp");
            match planner {
                PlannerKind::Annotated => assert_eq!(g.fingers, FingerSet::Two),
                _ => assert_eq!(Some(g.fingers), g.mode.map(|m| m.fingers())),
            }
            assert!(o.grasp_pressure_pa.unwrap() > 0.0, "the pads read the grip");
            assert!(o.grip_initial_target_n.unwrap() >= config.min_grip_force_n);
            assert!(o.phase_s.hold >= config.hold_s - 0.01 && o.phase_s.lift > 0.0);
        }
    }
}

#[test]
fn a_remembered_hand_shape_is_the_one_measured_afresh() {
    let (sim, _) = placed("box", paper_scenario().seed, 1);
    let joints =
        |fingers: FingerSet, opening: f64| Preshape { proximal_rad: -opening, ..Preshape::straight(fingers) }.joints();
    let mut warm = MotionPlanner::new(&sim);
    let first = warm.hand().shape(&joints(FingerSet::Three, 0.3), FingerSet::Three);
    // Another configuration moves the hand model's scratch state in between.
    let wide = warm.hand().shape(&joints(FingerSet::Two, 1.1), FingerSet::Two);
    let again = warm.hand().shape(&joints(FingerSet::Three, 0.3), FingerSet::Three);
    let fresh = MotionPlanner::new(&sim).hand().shape(&joints(FingerSet::Three, 0.3), FingerSet::Three);
    assert_eq!(again, first);
    assert_eq!(again, fresh);
    assert!(wide.half_opening_m > again.half_opening_m + 0.02, "{} vs {}", wide.half_opening_m, again.half_opening_m);
    // The same joints for other fingers are another shape.
    let two = warm.hand().shape(&joints(FingerSet::Three, 0.3), FingerSet::Two);
    assert_eq!(two.fingers, FingerSet::Two);
    assert_ne!(two.half_opening_m, again.half_opening_m);
}

#[test]
fn a_pose_5_cm_off_sideways_fails_before_lifting() {
    // The annotated grasps, whose closing direction the test reads.
    let seed = paper_scenario().seed;
    let config = GraspConfig { planner: PlannerKind::Annotated, ..GraspConfig::default() };
    for name in PAPER_OBJECTS {
        let (mut sim, oracle) = placed(name, seed, 1);
        // "Sideways": along the closing direction of the grasp the oracle pose would get, so
        // one finger comes down on the object or both close beside it.
        let mut planner = MotionPlanner::new(&sim);
        let annotations = annotations_for(&sim.scene().spec.objects[0].0);
        let plan = planner.plan(&sim, 0, &oracle, &annotations, &config).expect("the oracle pose plans");
        let closing = plan.candidate.world_from_grasp.rotation * Vector3::y();
        let sideways = Vector3::new(closing.x, closing.y, 0.0).normalize() * 0.05;
        let believed = Translation3::from(sideways) * oracle;
        let o = execute_grasp(&mut sim, 0, &believed, &config);
        println!("{name} 5 cm off: {}", summary(&o));
        assert!(
            matches!(o.reason, Some(FailureReason::CollisionBeforeClosing | FailureReason::ClosedOnNothing)),
            "{name}: {}",
            summary(&o)
        );
        assert!(!o.success && o.detail.is_some() && o.phase_s.lift == 0.0);
    }
}

#[test]
fn the_same_seed_gives_the_same_outcome() {
    let config = GraspConfig { record: true, ..GraspConfig::default() };
    for name in ["cup", "plate"] {
        let run = || {
            let mut o = trial(name, 7, 3, &config, None);
            o.timings_s = Default::default();
            serde_json::to_string(&o).unwrap()
        };
        let (a, b) = (run(), run());
        assert!(a.len() > 100_000, "the trace is recorded");
        assert!(a == b, "{name}: two runs differ");
    }
    // A reused executor gives the same outcome as a fresh one.
    let (mut sim, oracle) = placed("box", 7, 4);
    let mut exec = GraspExecutor::new(&sim);
    let mut first = exec.execute(&mut sim, 0, &oracle, &GraspConfig::default());
    let (mut sim, oracle) = placed("box", 7, 4);
    let mut second = exec.execute(&mut sim, 0, &oracle, &GraspConfig::default());
    first.timings_s = Default::default();
    second.timings_s = Default::default();
    assert_eq!(serde_json::to_string(&first).unwrap(), serde_json::to_string(&second).unwrap());
}

#[test]
fn bad_requests_are_outcomes_not_panics() {
    let (mut sim, oracle) = placed("box", 3, 0);
    let q0 = sim.arm_q();
    let config = GraspConfig::default();
    let nan = Pose::translation(f64::NAN, 0.0, 0.0);
    let o = execute_grasp(&mut sim, 0, &nan, &config);
    assert_eq!(o.reason, Some(FailureReason::InvalidInput), "{}", summary(&o));
    let o = execute_grasp(&mut sim, 5, &oracle, &config);
    assert_eq!(o.reason, Some(FailureReason::InvalidInput), "{}", summary(&o));
    // Two metres beyond the robot: no candidate is reachable.
    let far = Translation3::new(-2.0, 0.0, 0.0) * oracle;
    let o = execute_grasp(&mut sim, 0, &far, &config);
    println!("far: {}", summary(&o));
    assert_eq!(o.reason, Some(FailureReason::Unreachable));
    let detail = o.detail.unwrap();
    assert!(o.grasp.is_none() && detail.contains("rejected by ik"), "{detail}");
    // Upside down: no annotated grasp approaches from above.
    let flipped =
        Pose::from_parts(oracle.translation, oracle.rotation * UnitQuaternion::from_euler_angles(0.0, 2.0, 0.0));
    let o = execute_grasp(
        &mut sim,
        0,
        &flipped,
        &GraspConfig { max_tilt_rad: 0.3, planner: PlannerKind::Annotated, ..config.clone() },
    );
    println!("tilted: {}", summary(&o));
    assert!(!o.success && o.reason.is_some());
    // Nothing was executed for any of these: the arm has not moved.
    assert_eq!(sim.arm_q(), q0);
    let json = serde_json::to_value(&o).unwrap();
    assert!(json["reason"].is_string());
    assert_eq!(serde_json::to_value(FailureReason::CollisionBeforeClosing).unwrap(), "collision_before_closing");
    assert_eq!(serde_json::to_value(FailureReason::ClosedOnNothing).unwrap(), "closed_on_nothing");
}

#[test]
fn fixed_orientation_keeps_the_hand_parallel_to_the_table() {
    let config = GraspConfig { orientation: OrientationMode::Fixed, ..GraspConfig::default() };
    let (mut sim, oracle) = placed("bottle", 11, 2);
    let home = MotionPlanner::new(&sim).home_palm();
    let o = execute_grasp(&mut sim, 0, &oracle, &config);
    println!("bottle, fixed: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
    let q = o.grasp.unwrap().world_from_grasp.quaternion_wxyz;
    let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    // The home orientation, or half a turn about the vertical.
    let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI) * home;
    assert!(r.angle_to(&home).min(r.angle_to(&turned)) < 1e-6, "{r:?} vs {home:?}");
    assert!((r * Vector3::z()).angle(&-Vector3::z()) < 0.01, "the fingers point down");
}

#[test]
fn three_fingers_grasp_the_bottle() {
    let config = GraspConfig { fingers: FingerChoice::Three, ..GraspConfig::default() };
    let o = trial("bottle", 5, 0, &config, None);
    println!("bottle, three fingers: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
    let g = o.grasp.unwrap();
    assert_eq!(g.fingers, FingerSet::Three);
    assert!((g.preshape.knuckle_rad - std::f64::consts::FRAC_PI_3).abs() < 1e-9);
}

#[test]
fn a_user_mesh_gets_a_default_grasp() {
    // A 64 mm × 120 mm can, loaded from STL like any user mesh (so no annotations).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("can.stl");
    lathe(&[(0.0, 0.0), (0.032, 0.0), (0.032, 0.12), (0.0, 0.12)], 48).write_stl(&path).unwrap();
    let model = ObjectModel::build(&mesh_object("can", &path, 1.0, 500.0)).unwrap();
    let annotations = annotations_for(&model);
    assert!(!annotations.is_empty() && annotations.iter().all(|a| a.name.starts_with("axis")));
    let scene = Arc::new(scene_with(&paper_scenario(), vec![model]));
    let (mut sim, oracle) = placed_in(&scene, 1, 0);
    let o = execute_grasp(&mut sim, 0, &oracle, &GraspConfig::default());
    println!("can: {}", summary(&o));
    assert!(o.success, "{}", summary(&o));
}

#[test]
fn the_trace_and_the_observer_see_every_step() {
    let (mut sim, oracle) = placed("spoon", 2, 0);
    let config = GraspConfig { record: true, hold_s: 0.5, ..GraspConfig::default() };
    let exec = GraspExecutor::new(&sim);
    let annotations = annotations_for(&sim.scene().spec.objects[0].0);
    let mut seen = 0usize;
    let mut peak = 0.0f64;
    let mut exec = exec.with_planner(Box::new(FixedGrasps(annotations)));
    let o = exec.execute_with(&mut sim, 0, &oracle, &config, &mut |_, s| {
        seen += 1;
        peak = peak.max(s.total_pressure_pa);
    });
    assert!(o.success, "{}", summary(&o));
    let trace = o.trace.as_ref().unwrap();
    assert_eq!(trace.len(), seen);
    let dt = sim.timestep();
    assert!((trace.len() as f64 * dt - o.sim_time_s).abs() < 1.5 * dt);
    assert!(peak > 0.0);
    // The grip reached its target in the trace before the lift.
    let closing_end = trace.iter().filter(|s| s.phase == grasp_testbed::grasp::Phase::CLOSE).last().unwrap();
    assert!((closing_end.grip_measured_n - closing_end.grip_target_n).abs() <= 0.1 * closing_end.grip_target_n);
    // Phases come in order.
    let phases: Vec<_> = trace.windows(2).filter(|w| w[0].phase != w[1].phase).map(|w| w[1].phase).collect();
    println!("phase changes: {phases:?}");
    assert_eq!(phases.len(), 4);
}

/// Success of the oracle pose over random placements from the paper scenario's distribution.
/// `GRASP_SWEEP_N` trials per object (default 20), `GRASP_SWEEP_OBJECTS` (comma-separated),
/// `GRASP_SWEEP_SEED`, `GRASP_SWEEP_FIXED=1` for the fixed orientation mode,
/// `GRASP_SWEEP_NOISE_M` / `GRASP_SWEEP_NOISE_DEG` to perturb the believed pose.
#[test]
#[ignore = "an ad-hoc measurement, not a test: cargo test --release --test it oracle_success_sweep -- --ignored --nocapture"]
fn oracle_success_sweep() {
    use rand::Rng;
    let env = |k: &str| std::env::var(k).ok();
    let n: u32 = env("GRASP_SWEEP_N").and_then(|v| v.parse().ok()).unwrap_or(20);
    let objects = env("GRASP_SWEEP_OBJECTS").unwrap_or(PAPER_OBJECTS.join(","));
    let seed: u64 = env("GRASP_SWEEP_SEED").and_then(|v| v.parse().ok()).unwrap_or(2026);
    let noise_m: f64 = env("GRASP_SWEEP_NOISE_M").and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let noise_rad: f64 = env("GRASP_SWEEP_NOISE_DEG").and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0).to_radians();
    let mut config = GraspConfig::default();
    if env("GRASP_SWEEP_FIXED").is_some() {
        config.orientation = OrientationMode::Fixed;
    }
    for name in objects.split(',') {
        let scene = paper_scene(name);
        let mut exec = GraspExecutor::new(&Sim::new(scene.clone()));
        let (mut ok, mut reasons, mut wall) = (0, std::collections::BTreeMap::<String, usize>::new(), vec![]);
        for i in 0..n {
            let (mut sim, oracle) = placed_in(&scene, seed, i);
            let mut rng = image_rng(seed ^ 0x9e37, i);
            let dir = |rng: &mut rand_chacha::ChaCha8Rng| {
                Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                    .normalize()
            };
            let shift = dir(&mut rng) * noise_m;
            let turn = UnitQuaternion::from_scaled_axis(dir(&mut rng) * noise_rad);
            let believed = Pose::from_parts((oracle.translation.vector + shift).into(), turn * oracle.rotation);
            let o = exec.execute(&mut sim, 0, &believed, &config);
            wall.push(o.timings_s.total);
            if o.success {
                ok += 1;
            } else {
                *reasons.entry(format!("{:?}", o.reason.unwrap())).or_default() += 1;
                println!("  {name} #{i}: {}", summary(&o));
            }
        }
        wall.sort_by(f64::total_cmp);
        println!(
            "{name}: {ok}/{n} succeeded; failures {reasons:?}; wall per trial median {:.2} s, max {:.2} s",
            wall[wall.len() / 2],
            wall[wall.len() - 1]
        );
    }
}
