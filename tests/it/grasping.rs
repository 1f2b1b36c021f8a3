//! Grasp execution: annotations, planning, force-feedback closing, lift and judging.

use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::table_pose;
use grasp_testbed::geometry::Pose;
use grasp_testbed::grasp::{GraspConfig, GraspExecutor, GraspOutcome};
use grasp_testbed::sim::Sim;

use crate::common::*;

/// A simulation of the paper rig with `name` placed as trial `i` of `seed` would place it,
/// settled; returns it with the true (oracle) pose.
fn placed(name: &str, seed: u64, i: u32) -> (Sim, Pose) {
    let scenario = paper_scenario();
    let scene = paper_scene(name);
    let mut sim = Sim::new(scene.clone());
    let pose = table_pose(&scene.spec.objects[0].0, &scenario.placement, &mut image_rng(seed, i));
    sim.set_object_pose(0, &pose);
    sim.forward();
    sim.settle(scenario.placement.settle_s, 0.002).expect("settles");
    let oracle = sim.object_pose(0);
    (sim, oracle)
}

fn trial(name: &str, seed: u64, i: u32, config: &GraspConfig, offset: Option<nalgebra::Vector3<f64>>) -> GraspOutcome {
    let (mut sim, oracle) = placed(name, seed, i);
    let believed = match offset {
        Some(d) => nalgebra::Translation3::from(d) * oracle,
        None => oracle,
    };
    let mut exec = GraspExecutor::new(sim.scene().clone());
    exec.execute(&mut sim, 0, &believed, config)
}

#[test]
#[ignore = "an ad-hoc measurement: GRASP_SWEEP_N trials per object (default 20), GRASP_SWEEP_OBJECTS"]
fn oracle_success_sweep() {
    let n: u32 = std::env::var("GRASP_SWEEP_N").ok().and_then(|v| v.parse().ok()).unwrap_or(20);
    let objects = std::env::var("GRASP_SWEEP_OBJECTS").unwrap_or("box,spoon,bottle,cup,plate".into());
    let seed: u64 = std::env::var("GRASP_SWEEP_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(2026);
    let config = GraspConfig::default();
    for name in objects.split(',') {
        let mut ok = 0;
        let mut reasons = std::collections::BTreeMap::<String, usize>::new();
        let mut wall = vec![];
        for i in 0..n {
            let o = trial(name, seed, i, &config, None);
            wall.push(o.timings_s.total);
            if o.success {
                ok += 1;
            } else {
                *reasons.entry(format!("{:?}", o.reason.unwrap())).or_default() += 1;
                println!("  {name} #{i}: {:?} in {:?}: {}", o.reason.unwrap(), o.failed_in, o.detail.clone().unwrap_or_default());
            }
            if std::env::var("GRASP_SWEEP_VERBOSE").is_ok() {
                let mut o = o.clone();
                o.trace = None;
                println!("  {name} #{i}: {}", serde_json::to_string(&o).unwrap());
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

#[test]
#[ignore = "debug"]
fn debug_trace() {
    let name = std::env::var("GRASP_DEBUG_OBJECT").unwrap_or("box".into());
    let i: u32 = std::env::var("GRASP_DEBUG_I").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let every: usize = std::env::var("GRASP_DEBUG_EVERY").ok().and_then(|v| v.parse().ok()).unwrap_or(10);
    let config = GraspConfig { record: true, ..GraspConfig::default() };
    let o = trial(&name, 2026, i, &config, None);
    for (k, s) in o.trace.as_ref().unwrap().iter().enumerate() {
        if k % every == 0 && !matches!(s.phase, grasp_testbed::grasp::trial::Phase::Reach) {
            println!(
                "{:.3} {:?} hand {:?} cmd {:?} P {:.0} F {:?} obj {:?} {:?}",
                s.time_s,
                s.phase,
                s.hand_q.map(|v| (v * 1000.0).round() / 1000.0),
                s.finger_command.map(|v| (v * 100.0).round() / 100.0),
                s.total_pressure_pa,
                s.pad_force_n.map(|v| (v * 100.0).round() / 100.0),
                s.object_pose.position.map(|v| (v * 1000.0).round() / 1000.0),
                s.object_pose.quaternion_wxyz.map(|v| (v * 1000.0).round() / 1000.0),
            );
        }
    }
    let mut o = o;
    o.trace = None;
    println!("{}", serde_json::to_string_pretty(&o).unwrap());
}
