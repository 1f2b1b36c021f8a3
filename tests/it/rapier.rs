//! The rapier engine against MuJoCo on simple cases before any grasp, then a grasp, the
//! records' determinism and the errors (issue 17).

use std::sync::Arc;

use grasp_testbed::experiment::run::{RunOptions, run_selected};
use grasp_testbed::experiment::scenario::Engine;
use grasp_testbed::experiment::trial::{PerceptionMode, TrialWorker, rapier_world};
use grasp_testbed::geometry::Pose;
use grasp_testbed::grasp::{GraspConfig, IkSolver, JointLimits, ServoFeedforward, execute_grasp, point_to_point};
use grasp_testbed::sim::mujoco::describe::describe;
use grasp_testbed::sim::physics::Primitive;
use grasp_testbed::sim::rapier::{RapierError, RapierWorld};
use grasp_testbed::sim::spec::{ARM_HOME, STANDARD_GRAVITY};
use grasp_testbed::sim::{Physics, RobotModel, Scene, Sim};
use nalgebra::{Translation3, Vector3};

use crate::common::*;

fn both(scene: &Arc<Scene>) -> [Box<dyn Physics>; 2] {
    [
        Box::new(Sim::new(Arc::new(scene.with_own_model()))),
        Box::new(rapier_world(scene).expect("rapier builds the scene")),
    ]
}

/// Sets the scene's object where the scenario's first placement puts it on the table.
fn place_on_table(w: &mut dyn Physics, scene: &Scene, scenario: &grasp_testbed::experiment::Scenario) {
    let pose = grasp_testbed::experiment::placement::table_pose(
        &scene.spec.objects[0].0,
        &scenario.placement,
        &mut grasp_testbed::experiment::streams::image_rng(scenario.seed, 0),
    );
    w.set_object_pose(0, &pose);
    w.forward();
}

fn robot(scene: &Arc<Scene>) -> Box<dyn RobotModel> {
    Box::new(grasp_testbed::sim::mujoco::MujocoRobot::new(scene.clone()))
}

#[test]
fn the_urdf_loads_with_the_mjcf_joints_limits_and_masses() {
    let scene = paper_scene("box");
    let mut rp = rapier_world(&scene).unwrap();
    // Rapier folds a body's mass properties in at its first step.
    rp.step(1).unwrap();
    let inv = rp.robot_inventory();
    let m = &scene.model;
    use mujoco_rs::prelude::*;
    let hinges: Vec<usize> = (0..m.ffi().njnt as usize)
        .filter(|&j| {
            m.jnt_type()[j] == MjtJoint::mjJNT_HINGE && scene.index.robot_bodies.contains(&(m.jnt_bodyid()[j] as usize))
        })
        .collect();
    assert_eq!(inv.joints.len(), hinges.len(), "{:?}", inv.joints);
    assert_eq!(inv.dofs, 15, "7 arm joints and 8 hand joints");
    for j in hinges {
        let name = m.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap();
        let (_, range) = inv.joints.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("rapier lacks {name}"));
        let mj = m.jnt_range()[j];
        assert!((range[0] - mj[0]).abs() < 1e-5 && (range[1] - mj[1]).abs() < 1e-5, "{name}: {range:?} vs {mj:?}");
    }
    assert_eq!(inv.links.len(), scene.index.robot_bodies.len());
    for &b in &scene.index.robot_bodies {
        let name = m.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap();
        let (_, mass) = inv.links.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("rapier lacks link {name}"));
        // The base is fixed: rapier reports no mass for it.
        if b != scene.index.arm_base_body {
            assert!(
                (mass - m.body_mass()[b]).abs() < 1e-5 * m.body_mass()[b].max(1.0),
                "{name}: {mass} vs {}",
                m.body_mass()[b]
            );
        }
    }
}

#[test]
fn rapier_robot_has_the_mjcf_kinematics() {
    let scene = paper_scene("box");
    let [mut mj, mut rp] = both(&scene);
    for q in [[0.0; 7], ARM_HOME, [0.4, -0.3, 0.5, 1.2, -0.7, 0.9, 0.3]] {
        for w in [&mut mj, &mut rp] {
            w.set_arm_q(&q);
            w.set_hand_q(&[0.5, -0.3, 0.4, -0.2, 0.3, -0.1, 0.6]);
            w.forward();
        }
        let (a, b) = (mj.tcp_pose(), rp.tcp_pose());
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-4, "tcp {a:?} vs {b:?}");
        assert!(a.rotation.angle_to(&b.rotation) < 1e-4);
        assert!(rp.arm_q().iter().zip(q).all(|(x, y)| (x - y).abs() < 1e-5), "{:?}", rp.arm_q());
        // Every link, hence every pad and visual, where MuJoCo has it.
        for (p, r) in mj.robot_link_poses().iter().zip(rp.robot_link_poses()) {
            assert!((p.translation.vector - r.translation.vector).norm() < 1e-4);
        }
        let (hm, hr) = (mj.hand_q(), rp.hand_q());
        assert!(hm.iter().zip(hr).all(|(a, b)| (a - b).abs() < 1e-5), "{hm:?} vs {hr:?}");
    }
}

#[test]
fn an_object_falls_freely_in_both_engines() {
    let scene = paper_scene("box");
    for mut w in both(&scene) {
        let start = Pose::translation(0.0, 0.0, 0.6);
        w.set_object_pose(0, &start);
        w.forward();
        let t = 0.2;
        w.step((t / w.timestep()).round() as usize).unwrap();
        let fall = start.translation.z - w.object_pose(0).translation.z;
        let expected = 0.5 * STANDARD_GRAVITY * t * t;
        println!("{}: fell {fall:.5} m in {t} s, free fall {expected:.5} m", w.engine());
        // Semi-implicit Euler over 100 steps is a step's worth of velocity ahead: g·t·dt.
        assert!((fall - expected).abs() < STANDARD_GRAVITY * t * w.timestep() + 1e-4, "{}", w.engine());
    }
}

/// Object–table friction as both engines combine it (MuJoCo and rapier's `Max` rule).
fn table_friction(scene: &Scene) -> f64 {
    let d = describe(scene).unwrap();
    let table = d.fixed.iter().find(|f| f.name == "table_top").unwrap().friction;
    d.object_friction[0].max(table)
}

#[test]
fn a_block_sticks_below_and_slides_above_the_friction_angle() {
    // A horizontal push of m·g·tan θ on a flat table loads the contact as an incline of
    // angle θ does: the block slides exactly when tan θ > μ, and then accelerates at
    // g·(tan θ − μ) (an incline's g·cos θ·(tan θ − μ) with gravity scaled by 1/cos θ).
    let scene = paper_scene("box");
    let mu = table_friction(&scene);
    for mut w in both(&scene) {
        for ratio in [0.7, 1.5] {
            w.reset();
            let z0 = -w.object_min_z(0) + w.object_pose(0).translation.z;
            w.set_object_pose(0, &Pose::translation(0.0, 0.0, z0 + 0.001));
            w.forward();
            w.settle(1.0, 0.001).unwrap();
            let x0 = w.object_pose(0).translation.x;
            let tan = ratio * mu;
            let m = w.object_mass(0);
            w.set_object_force(0, &Vector3::new(m * STANDARD_GRAVITY * tan, 0.0, 0.0));
            let t = 0.3;
            w.step((t / w.timestep()).round() as usize).unwrap();
            let dx = w.object_pose(0).translation.x - x0;
            let expected = 0.5 * STANDARD_GRAVITY * (tan - mu).max(0.0) * t * t;
            println!("{}: μ {mu}, tan θ {tan:.3}: moved {dx:.4} m, Coulomb {expected:.4} m", w.engine());
            if ratio < 1.0 {
                assert!(dx.abs() < 1e-3, "{}: the block crept {dx} m below the friction angle", w.engine());
            } else {
                assert!((dx - expected).abs() < 0.15 * expected, "{}: {dx} m against {expected} m", w.engine());
            }
        }
    }
}

#[test]
fn the_arm_tracks_a_ruckig_trajectory_in_both_engines_alike() {
    let scene = paper_scene("bottle");
    let dt = scene.spec.timestep;
    let mut ik = IkSolver::tcp(robot(&scene));
    let limits = JointLimits::lwr4(&robot(&scene).arm_limits());
    let home = ik.forward_kinematics(&ARM_HOME);
    let above = Pose::from_parts(Translation3::new(0.05, 0.1, 0.25), home.rotation);
    let goal = ik.solve(&above, &ARM_HOME).unwrap().q;
    let ptp = point_to_point(&ARM_HOME, &goal, &limits, dt).unwrap();
    let mut worst = Vec::new();
    for mut w in both(&scene) {
        let mut ff = ServoFeedforward::new(robot(&scene));
        w.set_arm_target(&ff.command(&ptp, 0).unwrap());
        w.step(250).unwrap();
        let q0 = w.arm_q();
        let hold = (0..7).map(|i| (q0[i] - ptp.positions[0][i]).abs()).fold(0.0f64, f64::max);
        println!("{}: holding the start, error {hold:.2e} rad", w.engine());
        let mut err = 0.0f64;
        for k in 0..ptp.len() - 1 {
            w.set_arm_target(&ff.command(&ptp, k).unwrap());
            w.step(1).unwrap();
            let (now, plan) = (w.arm_q(), ptp.positions[k + 1]);
            err = (0..7).map(|i| (now[i] - plan[i]).abs()).fold(err, f64::max);
        }
        println!("{}: largest joint error during a {:.2} s reach {err:.2e} rad", w.engine(), ptp.duration);
        worst.push(err);
    }
    // The check is the tolerance a grasp needs: under 2.5 mrad, about 2 mm at the hand, in both.
    println!("rapier / mujoco tracking error: {:.2}×", worst[1] / worst[0]);
    assert!(worst.iter().all(|&e| e < 2.5e-3), "rapier {:.2e} rad, mujoco {:.2e} rad", worst[1], worst[0]);
    // Issue 17's target: within 2× MuJoCo's error (measured 1.0×, README). Without the implicit
    // spring's correction in RapierWorld::apply_motors it is 3.8×; with a whole step of lead
    // instead of the substeps' mean, 2.3×.
    assert!(worst[1] < 2.0 * worst[0], "rapier {:.2e} rad against mujoco {:.2e} rad", worst[1], worst[0]);
}

#[test]
fn a_pinched_box_feels_the_grip_the_regulator_commands_in_both_engines() {
    // The regulator holds a known per-finger force; each engine's pads must read it.
    let scene = paper_scene("box");
    let scenario = paper_scenario();
    let config = GraspConfig::default();
    for mut w in both(&scene) {
        place_on_table(w.as_mut(), &scene, &scenario);
        w.settle(scenario.placement.settle_s, 0.002).unwrap();
        let oracle = w.object_pose(0);
        let o = execute_grasp(w.as_mut(), 0, &oracle, &config);
        let (target, measured) = (o.grip_target_n["hold"], o.grip_measured_n["hold"]);
        println!("{}: success {}, hold target {target:.2} N per finger, pads {measured:.2} N", w.engine(), o.success);
        assert!(o.success, "{}: {:?} {:?}", w.engine(), o.reason, o.detail);
        assert!((measured - target).abs() < 0.15 * target, "{}: {measured} N against {target} N", w.engine());
        let drift = o.hold_drift.expect("a drift over the hold");
        assert!(drift.translation_m < 0.005, "{}: the box moved {drift:?} in the hand", w.engine());
    }
}

#[test]
fn a_fixed_seed_oracle_trial_of_the_box_succeeds_in_rapier() {
    let mut scenario = paper_scenario();
    scenario.objects.retain(|o| o.name == "box");
    scenario.physics.engine = Engine::Rapier;
    let opts =
        RunOptions { trials_per_object: Some(2), perception: Some(PerceptionMode::Oracle), ..Default::default() };
    let records = run_selected(&scenario, &repo().join("models"), &opts, &[0, 1], &|_| {}).unwrap();
    for r in &records {
        assert_eq!(r.engine, "rapier");
        assert!(r.success, "trial {}: {:?} {:?}", r.trial, r.reason, r.detail);
    }
}

#[test]
fn the_same_seed_gives_the_same_rapier_records_at_one_and_two_threads() {
    let mut scenario = paper_scenario();
    scenario.objects.retain(|o| o.name == "cup");
    scenario.physics.engine = Engine::Rapier;
    let run = |threads| {
        let opts = RunOptions {
            trials_per_object: Some(3),
            perception: Some(PerceptionMode::Oracle),
            threads: Some(threads),
            ..Default::default()
        };
        let mut rs = run_selected(&scenario, &repo().join("models"), &opts, &[0, 1, 2], &|_| {}).unwrap();
        rs.sort_by_key(|r| r.trial);
        rs.into_iter()
            .map(|mut r| {
                r.timings_s = Default::default();
                serde_json::to_string(&r).unwrap()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn a_worker_repeats_a_trial_exactly_after_reset() {
    // Rapier's contact caches and islands are restored with everything else.
    let scene = paper_scene("box");
    let mut worker = TrialWorker::rapier(&scene).unwrap();
    let mut run = || {
        let w = worker.world.as_mut();
        w.reset();
        w.set_object_pose(0, &Pose::translation(0.01, 0.02, 0.2));
        w.step(300).unwrap();
        w.object_pose(0)
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
}

#[test]
fn a_non_finite_state_stops_the_step_with_an_error() {
    let scene = paper_scene("box");
    let mut rp = rapier_world(&scene).unwrap();
    rp.set_object_force(0, &Vector3::new(f64::NAN, 0.0, 0.0));
    let err = rp.step(5).unwrap_err();
    assert!(matches!(err, grasp_testbed::sim::SimError::NonFinite { .. }), "{err}");
}

#[test]
fn a_bad_urdf_or_a_flat_part_is_a_clear_error() {
    let scene = paper_scene("box");
    let mut desc = describe(&scene).unwrap();
    let factory: grasp_testbed::sim::rapier::RobotModelFactory = {
        let s = scene.clone();
        Arc::new(move || Box::new(grasp_testbed::sim::mujoco::MujocoRobot::new(s.clone())) as Box<dyn RobotModel>)
    };
    let good = desc.clone();
    desc.urdf = "<robot name=\"x\"><link name=\"a\"/><joint".into();
    let e = RapierWorld::new(Arc::new(desc), factory.clone()).err().expect("a broken URDF fails");
    assert!(matches!(e, RapierError::Urdf(_)), "{e}");
    println!("{e}");

    let mut flat = good.clone();
    let part = &mut flat.spec.objects[0].0.collision[0];
    for v in &mut part.vertices {
        v.z = 0.0;
    }
    let e = RapierWorld::new(Arc::new(flat), factory.clone()).err().expect("a flat part fails");
    let text = e.to_string();
    assert!(text.contains("box") && text.contains("part 0"), "{text}");

    let mut no_table = good;
    no_table.fixed.retain(|f| f.name != "table_top");
    let e = RapierWorld::new(Arc::new(no_table), factory).err().expect("no table fails");
    assert!(e.to_string().contains("table_top"), "{e}");
    let _ = Primitive::Sphere(0.0);
}

#[test]
fn every_paper_object_comes_to_rest_on_the_table_in_both_engines() {
    // Round bases (bottle, cup, plate) rocked for ever in rapier while parry's contact face held
    // only the first four vertices of a many-sided face (`sim::rapier::hull`); every object
    // rested 0.4 mm lower in rapier before its contact skin took MuJoCo's margin.
    let scenario = paper_scenario();
    for name in ["box", "spoon", "bottle", "cup", "plate"] {
        let scene = paper_scene(name);
        let mut rest = Vec::new();
        for mut w in both(&scene) {
            place_on_table(w.as_mut(), &scene, &scenario);
            w.step((1.0 / w.timestep()).round() as usize).unwrap();
            let (v, omega) = w.object_speed(0);
            println!("{name} in {}: after 1 s, {:.2} mm/s, {omega:.4} rad/s", w.engine(), v * 1e3);
            assert!(v < 1e-3 && omega < 0.01, "{name} in {}: still moving, {v} m/s, {omega} rad/s", w.engine());
            rest.push(w.object_pose(0));
        }
        let apart = rest[0].rotation.angle_to(&rest[1].rotation);
        let higher = rest[0].translation.z - rest[1].translation.z;
        println!("{name}: resting poses {:.3}° apart, MuJoCo's {:.3} mm higher", apart.to_degrees(), higher * 1e3);
        assert!(apart < 1f64.to_radians(), "{name}: resting poses {}° apart", apart.to_degrees());
        // Both keep the objects' contact margin (rapier as its contact skin).
        assert!(higher.abs() < 2e-4, "{name}: MuJoCo's rests {} mm higher", higher * 1e3);
    }
}
