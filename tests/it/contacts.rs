//! Issue 13: the pad contacts obey Coulomb's law, with no numerical creep; the regulated grip
//! holds its target.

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
        let (dt, top, object) = (r.world().timestep(), r.arm_hold, r.object());
        let forces = r.world().pad_object_forces(object);
        let pads: Vec<usize> = (0..forces.len()).filter(|&p| forces[p] > 0.5).collect();
        let start = on_pads(r, &pads);
        let mass = r.world().object_mass(object);
        let mut recent = std::collections::VecDeque::new();
        for k in 1..(60.0 / dt) as usize {
            let load = self.rate_n_s * k as f64 * dt;
            r.world_mut().set_object_force(object, &Vector3::new(0.0, 0.0, -load));
            let cmd = r.grip.holding(&r.hand_q());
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

/// After the hold, with the grip fixed: a constant downward force of `excess` times the
/// friction's reach beyond the weight, for `for_s`; records (time, slide along gravity in the
/// hand, summed pad normal force) per step.
struct Slide {
    excess: f64,
    for_s: f64,
    mu: f64,
    seen: Arc<Mutex<Vec<(f64, f64, f64)>>>,
    /// The object's mass and the load applied.
    mass_and_load: Arc<Mutex<(f64, f64)>>,
}

impl TrialPhase for Slide {
    fn phase(&self) -> Phase {
        Phase("slide")
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let (dt, top, object) = (r.world().timestep(), r.arm_hold, r.object());
        let mass = r.world().object_mass(object);
        let normal: f64 = r.world().pad_object_forces(object).iter().sum();
        let load = self.excess * (self.mu * normal) - mass * 9.81;
        *self.mass_and_load.lock().unwrap() = (mass, load);
        let start = r.world().object_pose(object).translation.z - r.world().tcp_pose().translation.z;
        for k in 1..=(self.for_s / dt) as usize {
            r.world_mut().set_object_force(object, &Vector3::new(0.0, 0.0, -load));
            let cmd = r.grip.holding(&r.hand_q());
            r.step(&top, &cmd)?;
            let z = r.world().object_pose(object).translation.z - r.world().tcp_pose().translation.z;
            let n: f64 = r.world().pad_object_forces(object).iter().sum();
            self.seen.lock().unwrap().push((k as f64 * dt, start - z, n));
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
        let (dt, top) = (r.world().timestep(), r.arm_hold);
        let start = in_hand(r);
        for _ in 0..(self.for_s / dt) as usize {
            let cmd = r.grip.holding(&r.hand_q());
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

#[test]
fn below_the_needed_friction_a_pinched_box_slides_at_coulombs_rate() {
    // Loaded to 1.5× what friction can carry, the box accelerates out of the grip at
    // a = (m g + L − μ ΣN) / m, with ΣN the pads' normal force while it slides.
    let mu = 0.5;
    let (seen, mass_and_load) = (Arc::new(Mutex::new(Vec::new())), Arc::new(Mutex::new((0.0, 0.0))));
    let slide = Slide { excess: 1.5, for_s: 0.06, mu, seen: seen.clone(), mass_and_load: mass_and_load.clone() };
    let o = grasp_box_then(mu, Box::new(slide));
    assert!(o.stages_passed.len() >= 2, "lifted and held first: {:?}", o.detail);
    let samples = seen.lock().unwrap().clone();
    let (m, load) = *mass_and_load.lock().unwrap();
    // Fit d(t) = d0 + v0 t + a t²/2 over the window after the first 10 ms (the contacts' soft
    // compliance takes up the first sub-millimetre).
    let fit: Vec<&(f64, f64, f64)> = samples.iter().filter(|s| s.0 > 0.01).collect();
    let rows: Vec<[f64; 3]> = fit.iter().map(|s| [1.0, s.0, 0.5 * s.0 * s.0]).collect();
    let a_mat = nalgebra::DMatrix::from_fn(rows.len(), 3, |i, j| rows[i][j]);
    let b = nalgebra::DVector::from_iterator(fit.len(), fit.iter().map(|s| s.1));
    let coef = a_mat.clone().svd(true, true).solve(&b, 1e-12).unwrap();
    let measured = coef[2];
    let normal = fit.iter().map(|s| s.2).sum::<f64>() / fit.len() as f64;
    let predicted = (m * 9.81 + load - mu * normal) / m;
    let slid = samples.last().unwrap().1;
    println!(
        "slid {:.1} mm in {:.2} s: a = {measured:.2} m/s², Coulomb {predicted:.2} m/s² (ΣN {normal:.2} N)",
        slid * 1e3,
        samples.last().unwrap().0
    );
    assert!(slid > 0.002, "it slides: {:.2} mm", slid * 1e3);
    assert!(
        (measured - predicted).abs() < 0.15 * predicted,
        "a = {measured:.2} m/s² against Coulomb's {predicted:.2} m/s²"
    );
}

#[test]
fn the_regulated_grip_holds_its_target_through_the_lift() {
    let scenario = paper_scenario();
    let scene = Arc::new(paper_scene("bottle").with_own_model());
    let mut sim = Sim::new(scene.clone());
    let pose = table_pose(&scene.spec.objects[0].0, &scenario.placement, &mut image_rng(scenario.seed, 0));
    sim.set_object_pose(0, &pose);
    sim.forward();
    sim.settle(scenario.placement.settle_s, 0.002).unwrap();
    let believed = sim.object_pose(0);
    let config = GraspConfig { record: true, ..GraspConfig::default() };
    let o = GraspExecutor::new(&sim).execute(&mut sim, 0, &believed, &config);
    assert!(o.success, "{:?}", o.detail);
    let target = o.grip_initial_target_n.unwrap();
    // Three fingers (tripod or cylindrical) hold no moment with torsion: the weight alone.
    let g = o.grasp.as_ref().unwrap();
    assert_ne!(g.fingers, grasp_testbed::grasp::FingerSet::Two, "the bottle is taken with three fingers");
    let units = g.fingers.grip_units() as f64;
    let expected = 2.0 * scene.spec.objects[0].0.mass * 9.81 / (0.8 * units);
    assert!((target - expected.max(config.min_grip_force_n)).abs() < 1e-9, "{target} vs {expected}");
    let lift: Vec<_> = o.trace.as_ref().unwrap().iter().filter(|s| s.phase == Phase::LIFT).collect();
    assert!(lift.len() > 100);
    let worst = lift.iter().map(|s| (s.grip_measured_n - s.grip_target_n).abs() / s.grip_target_n).fold(0.0, f64::max);
    println!("target {target:.2} N per finger; worst lift error {:.1} %; slips {}", 100.0 * worst, o.slips.len());
    assert!(worst <= 0.10, "the grip strays {:.1} % from its target in the lift", 100.0 * worst);
    let commanded = o.grip_target_n["lift"];
    let measured = o.grip_measured_n["lift"];
    assert!(
        (measured - commanded).abs() < 0.05 * commanded,
        "lift: {measured:.2} N measured, {commanded:.2} N commanded"
    );
}
