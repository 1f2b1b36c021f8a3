//! Issue 13 (in part): the pad contacts obey Coulomb's law, with no numerical creep.

use std::sync::{Arc, Mutex};

use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::table_pose;
use grasp_testbed::grasp::{GraspConfig, GraspExecutor, Phase, PhaseRun, Stop, TrialPhase};
use grasp_testbed::sim::spec::PADS;
use grasp_testbed::sim::{Physics, Sim};
use nalgebra::Vector3;

use crate::common::*;

/// What a load phase saw: at the first slip, the load along gravity, the summed pad normal
/// force and the object's mass; or the largest drift of a hold.
#[derive(Clone, Debug, Default)]
struct Seen {
    slip: Option<(f64, f64, f64)>,
    drift_m: f64,
}

/// The object's position in the TCP frame.
fn in_hand(r: &PhaseRun<'_>) -> Vector3<f64> {
    let w = r.world();
    (w.tcp_pose().inverse() * w.object_pose(r.object())).translation.vector
}

/// Where the object is in the frame of each finger link whose pad touches it: a slip moves
/// it in all of them, a finger giving way under the load in none.
fn on_pads(r: &PhaseRun<'_>, pads: &[usize]) -> Vec<Vector3<f64>> {
    let w = r.world();
    let (links, poses) = (w.robot_links(), w.robot_link_poses());
    let object = w.object_pose(r.object());
    pads.iter()
        .map(|&p| {
            let name = format!("hand_{}", PADS[p]);
            let k = links.iter().position(|l| l.name == name).expect("each pad's link");
            (poses[k].inverse() * object).translation.vector
        })
        .collect()
}

/// After the hold: a downward force on the object grows by `rate` N/s until the object has
/// slid 1 mm on every pad that holds it.
struct Ramp {
    rate_n_s: f64,
    seen: Arc<Mutex<Seen>>,
}

impl TrialPhase for Ramp {
    fn phase(&self) -> Phase {
        Phase("ramp")
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let (dt, law, top, object) = (r.world().timestep(), r.law(), r.arm_hold, r.object());
        let forces = r.world().pad_object_forces(object);
        let pads: Vec<usize> = (0..forces.len()).filter(|&p| forces[p] > 0.5).collect();
        let start = on_pads(r, &pads);
        let mass = r.world().object_mass(object);
        let mut recent = std::collections::VecDeque::new();
        for k in 1..(60.0 / dt) as usize {
            let load = self.rate_n_s * k as f64 * dt;
            r.world_mut().set_object_force(object, &Vector3::new(0.0, 0.0, -load));
            let cmd = law.holding(&r.hand_q());
            r.step(&top, &cmd)?;
            let now = on_pads(r, &pads);
            // The grip 0.1 s earlier: a slip's own jolt presses the pads harder.
            recent.push_back(r.world().pad_object_forces(object).iter().sum::<f64>());
            let normal = if recent.len() > (0.1 / dt) as usize { recent.pop_front().unwrap_or(0.0) } else { recent[0] };
            if now.iter().zip(&start).all(|(a, b)| (a - b).norm() > 0.001) {
                self.seen.lock().unwrap().slip = Some((mass * 9.81 + load, normal, mass));
                break;
            }
        }
        r.world_mut().set_object_force(object, &Vector3::zeros());
        Ok(())
    }
}

/// Holds still for `for_s`, noting how far the object moves in the hand.
struct StillHold {
    for_s: f64,
    seen: Arc<Mutex<Seen>>,
}

impl TrialPhase for StillHold {
    fn phase(&self) -> Phase {
        Phase("long_hold")
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let (dt, law, top) = (r.world().timestep(), r.law(), r.arm_hold);
        let start = in_hand(r);
        for _ in 0..(self.for_s / dt) as usize {
            let cmd = law.holding(&r.hand_q());
            r.step(&top, &cmd)?;
            let mut seen = self.seen.lock().unwrap();
            seen.drift_m = seen.drift_m.max((in_hand(r) - start).norm());
        }
        Ok(())
    }
}

/// The box of the paper scenario grasped with the oracle pose and lifted, then `extra`.
fn grasp_box_then(friction: f64, extra: Box<dyn TrialPhase>) -> grasp_testbed::grasp::GraspOutcome {
    let scenario = paper_scenario();
    let scene = Arc::new(paper_scene("box").with_own_model());
    let mut sim = Sim::new(scene.clone());
    sim.set_object_physics(0, friction, 1.0);
    let pose = table_pose(&scene.spec.objects[0].0, &scenario.placement, &mut image_rng(scenario.seed, 0));
    sim.set_object_pose(0, &pose);
    sim.forward();
    sim.settle(scenario.placement.settle_s, 0.002).unwrap();
    let believed = sim.object_pose(0);
    let mut exec = GraspExecutor::new(&sim);
    exec.phases_mut().push(extra);
    exec.execute(&mut sim, 0, &believed, &GraspConfig::default())
}

#[test]
fn a_pinched_box_starts_to_slide_where_coulomb_says() {
    for mu in [0.5, 0.8] {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let o = grasp_box_then(mu, Box::new(Ramp { rate_n_s: 2.0, seen: seen.clone() }));
        assert!(o.failed_in.is_none_or(|p| p == Phase("ramp")), "{:?}", o.detail);
        let (load, normal, mass) = seen.lock().unwrap().slip.expect("the box slides before 120 N");
        // Two pads, each carrying friction up to μ times its normal force.
        let predicted = mu * normal;
        println!("μ {mu}: slid at {load:.2} N (m g = {:.2} N), μ ΣN = {predicted:.2} N", mass * 9.81);
        assert!((load - predicted).abs() < 0.1 * predicted, "slid at {load:.2} N, Coulomb predicts {predicted:.2} N");
    }
}

#[test]
fn a_held_box_does_not_creep() {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let o = grasp_box_then(0.8, Box::new(StillHold { for_s: 30.0, seen: seen.clone() }));
    assert!(o.success, "{:?}", o.detail);
    let drift = seen.lock().unwrap().drift_m;
    println!("drift in the hand over 30 s: {:.3} mm", drift * 1e3);
    assert!(drift < 0.0005, "the box crept {:.2} mm in 30 s", drift * 1e3);
}
