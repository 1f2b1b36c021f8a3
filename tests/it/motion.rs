//! The arm's motion layer: IK, Ruckig joint trajectories, Cartesian lines, servo tracking.

use std::time::Instant;

use grasp_testbed::geometry::Pose;
use grasp_testbed::geometry::pose::pose_difference;
use grasp_testbed::grasp::{
    IkError, IkSolver, JointLimits, JointTrajectory, ServoFeedforward, cartesian_line, point_to_point,
    point_to_point_from_velocity,
};
use grasp_testbed::sim::Physics;
use grasp_testbed::sim::mujoco::MujocoRobot;
use grasp_testbed::sim::spec::ARM_HOME;
use grasp_testbed::sim::{RobotModel, Scene, Sim};
use nalgebra::{Point3, Translation3, Vector3};
use rand::{Rng, SeedableRng};

use crate::common::*;

fn random_q(rng: &mut impl Rng, range: &[[f64; 2]; 7]) -> [f64; 7] {
    std::array::from_fn(|i| rng.random_range(range[i][0]..range[i][1]))
}

#[test]
fn ik_reaches_random_reachable_targets() {
    let scene = paper_scene("bottle");
    let mut ik = IkSolver::tcp(robot(&scene));
    let mut sim = Sim::new(scene.clone());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let range = scene.index.arm_range;
    let (mut converged, mut restarts, mut iterations, mut worst_p, mut worst_r) = (0, 0, vec![], 0.0f64, 0.0f64);
    let mut seconds = vec![];
    for n in 0..30 {
        // Reachable by construction: the TCP pose of a random configuration within the limits.
        let q_true = random_q(&mut rng, &range);
        let target = ik.forward_kinematics(&q_true);
        let t0 = Instant::now();
        let result = ik.solve(&target, &ARM_HOME);
        seconds.push(t0.elapsed().as_secs_f64());
        let sol = result.unwrap_or_else(|e| panic!("target {n} (from q = {q_true:?}): {e}"));
        // Checked independently in a full simulation, not the solver's own scratch data.
        sim.set_arm_q(&sol.q);
        sim.forward();
        let (dp, dr) = pose_difference(&sim.site_pose(scene.index.tcp_site), &target);
        assert!(dp < 1e-3 && dr < 0.5f64.to_radians(), "target {n}: {dp} m, {dr} rad");
        for (i, (q, [lo, hi])) in sol.q.iter().zip(range).enumerate() {
            assert!(*q >= lo && *q <= hi, "target {n}: joint {} out of range", i + 1);
        }
        converged += 1;
        restarts += sol.restarts;
        iterations.push(sol.iterations);
        worst_p = worst_p.max(dp);
        worst_r = worst_r.max(dr);
        // Deterministic: the same query gives the same answer.
        assert_eq!(ik.solve(&target, &ARM_HOME).unwrap().q, sol.q);
    }
    iterations.sort();
    seconds.sort_by(f64::total_cmp);
    println!(
        "IK: {converged}/30 converged, {restarts} restarts in total, iterations median {} max {}, \
         worst error {worst_p:.2e} m / {worst_r:.2e} rad, time median {:.3} ms max {:.3} ms",
        iterations[15],
        iterations[29],
        1e3 * seconds[15],
        1e3 * seconds[29]
    );
}

#[test]
fn ik_approach_axis_variant_reaches_position_and_axis() {
    let scene = paper_scene("bottle");
    let mut ik = IkSolver::tcp(robot(&scene));
    let down = -Vector3::z_axis();
    for (x, y, z) in [(0.0, 0.0, 0.2), (0.15, -0.1, 0.12), (-0.1, 0.12, 0.3)] {
        let p = Point3::new(x, y, z);
        let sol = ik.solve_approach(&p, &down, &ARM_HOME).unwrap();
        let pose = ik.forward_kinematics(&sol.q);
        let axis = pose.rotation * Vector3::z();
        assert!((pose.translation.vector - p.coords).norm() < 1e-3, "position {:?}", pose.translation);
        assert!(axis.angle(&down) < 0.5f64.to_radians(), "approach axis {axis:?}");
    }
}

#[test]
fn ik_reports_an_unreachable_target() {
    let scene = paper_scene("bottle");
    let mut ik = IkSolver::tcp(robot(&scene));
    let home = ik.forward_kinematics(&ARM_HOME);
    let far = Translation3::new(-2.0, 0.0, 0.0) * home;
    let t0 = Instant::now();
    let result = ik.solve(&far, &ARM_HOME);
    let ms = 1e3 * t0.elapsed().as_secs_f64();
    match result {
        Err(IkError::Unreachable { position_error_m, best_q, attempts, .. }) => {
            println!("unreachable after {attempts} attempts in {ms:.1} ms, {position_error_m:.3} m short");
            // The arm reaches ~1.2 m from its shoulder; the target is ~2 m beyond home.
            assert!(position_error_m > 0.5, "{position_error_m}");
            let r = scene.index.arm_range;
            assert!((0..7).all(|i| best_q[i] >= r[i][0] && best_q[i] <= r[i][1]));
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
    assert!(matches!(ik.solve(&Pose::translation(f64::NAN, 0.0, 0.0), &ARM_HOME), Err(IkError::NonFinite { .. })));
}

/// Checks a sampled trajectory: limits, end points, and positions consistent with velocities.
fn check_trajectory(traj: &JointTrajectory, start: &[f64; 7], goal: &[f64; 7], limits: &JointLimits) {
    let dt = traj.dt;
    assert_eq!(traj.positions.len(), traj.velocities.len());
    assert_eq!(traj.positions[0], *start);
    assert_eq!(*traj.last_position().unwrap(), *goal);
    assert!((traj.len() - 1) as f64 * dt >= traj.duration - 1e-12 && (traj.len() as f64 - 2.0) * dt < traj.duration);
    for (k, v) in traj.velocities.iter().enumerate() {
        for (i, (v, vmax)) in v.iter().zip(limits.velocity).enumerate() {
            assert!(v.abs() <= vmax * (1.0 + 1e-9), "sample {k} joint {}: {v} rad/s", i + 1);
        }
    }
    for k in 0..traj.len() - 1 {
        let (p0, p1) = (traj.positions[k], traj.positions[k + 1]);
        let (v0, v1) = (traj.velocities[k], traj.velocities[k + 1]);
        for i in 0..7 {
            assert!(p1[i] >= limits.position[i][0] && p1[i] <= limits.position[i][1]);
            // Trapezoid rule: exact up to dt²·jerk/12 in velocity units.
            let fd = (p1[i] - p0[i]) / dt;
            let mean = 0.5 * (v0[i] + v1[i]);
            assert!(
                (fd - mean).abs() <= limits.jerk[i] * dt * dt / 12.0 + 1e-9,
                "sample {k} joint {}: {fd} vs {mean}",
                i + 1
            );
            // Velocity changes within the acceleration limit.
            assert!(
                ((v1[i] - v0[i]) / dt).abs() <= limits.acceleration[i] * (1.0 + 1e-6),
                "sample {k} joint {}",
                i + 1
            );
        }
    }
}

#[test]
fn ruckig_trajectory_respects_limits_and_end_points() {
    let scene = paper_scene("bottle");
    let limits = JointLimits::lwr4(&robot(&scene).arm_limits());
    let dt = scene.model.opt().timestep;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut seconds = vec![];
    let mut saturated = 0;
    for _ in 0..10 {
        let (a, b) = (random_q(&mut rng, &limits.position), random_q(&mut rng, &limits.position));
        let t0 = Instant::now();
        let traj = point_to_point(&a, &b, &limits, dt).unwrap();
        seconds.push(t0.elapsed().as_secs_f64());
        check_trajectory(&traj, &a, &b, &limits);
        // No joint can be faster than its speed limit allows.
        let bound = (0..7).map(|i| (b[i] - a[i]).abs() / limits.velocity[i]).fold(0.0, f64::max);
        assert!(traj.duration >= bound);
        let peak = traj.peak_velocity();
        if (0..7).any(|i| peak[i] > 0.999 * limits.velocity[i]) {
            saturated += 1;
        }
    }
    // Slower at a speed fraction, from a moving start.
    let slow = limits.clone().with_speed_fraction(0.3);
    let (a, b) = (ARM_HOME, random_q(&mut rng, &limits.position));
    let v0 = [0.2, -0.1, 0.0, 0.3, 0.0, 0.0, -0.2];
    let traj = point_to_point_from_velocity(&a, &v0, &b, &slow, dt).unwrap();
    check_trajectory(&traj, &a, &b, &slow);
    // The trivial motion is one sample.
    assert_eq!(point_to_point(&a, &a, &limits, dt).unwrap().len(), 1);
    let mut out = ARM_HOME;
    out[1] = 2.5;
    assert!(point_to_point(&ARM_HOME, &out, &limits, dt).is_err());
    seconds.sort_by(f64::total_cmp);
    println!(
        "Ruckig: 10 random motions, {saturated} reach a speed limit, compute+sample median {:.3} ms max {:.3} ms",
        1e3 * seconds[5],
        1e3 * seconds[9]
    );
}

/// Steps through a trajectory, commanding `command(k)` during the step from sample `k` to
/// `k + 1`; returns (largest error against the plan while moving, error at the end after
/// `settle_s`).
fn track(
    sim: &mut Sim,
    traj: &JointTrajectory,
    settle_s: f64,
    mut command: impl FnMut(usize) -> [f64; 7],
) -> (f64, [f64; 7]) {
    let mut worst = 0.0f64;
    for k in 0..traj.len() - 1 {
        sim.set_arm_target(&command(k));
        sim.step(1).unwrap();
        let (now, plan) = (sim.arm_q(), traj.positions[k + 1]);
        worst = (0..7).map(|i| (now[i] - plan[i]).abs()).fold(worst, f64::max);
    }
    let goal = *traj.last_position().unwrap();
    sim.set_arm_target(&command(traj.len() - 1));
    sim.step((settle_s / sim.timestep()).round() as usize).unwrap();
    let now = sim.arm_q();
    (worst, std::array::from_fn(|i| now[i] - goal[i]))
}

fn max_abs(v: &[f64; 7]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

#[test]
fn joint_servos_track_planned_motions() {
    let scene = paper_scene("bottle");
    let dt = scene.model.opt().timestep;
    let mut ik = IkSolver::tcp(robot(&scene));
    let limits = JointLimits::lwr4(&robot(&scene).arm_limits());
    // Above the table's centre, hand pointing down as at home.
    let home = ik.forward_kinematics(&ARM_HOME);
    let above = Pose::from_parts(Translation3::new(0.05, 0.1, 0.25), home.rotation);
    let q_above = ik.solve(&above, &ARM_HOME).unwrap().q;
    let ptp = point_to_point(&ARM_HOME, &q_above, &limits, dt).unwrap();

    // The planned positions alone, as the servo targets.
    let mut sim = Sim::new(scene.clone());
    let (moving, end) = track(&mut sim, &ptp, 0.3, |k| ptp.positions[k]);
    println!(
        "PTP {:.2} s, positions only: largest tracking error {moving:.4} rad, after 0.3 s settle {:.1e} rad",
        ptp.duration,
        max_abs(&end)
    );
    assert!(end.iter().all(|e| e.abs() < 0.01), "end error {end:?}");

    // With the inverse-dynamics feed-forward, from a start that holds still under it.
    let mut ff = ServoFeedforward::new(robot(&scene));
    let mut sim = Sim::new(scene.clone());
    sim.set_arm_target(&ff.command(&ptp, 0).unwrap());
    sim.step(250).unwrap();
    let t0 = Instant::now();
    let (moving, end) = track(&mut sim, &ptp, 0.3, |k| ff.command(&ptp, k).unwrap());
    let us = 1e6 * t0.elapsed().as_secs_f64() / ptp.len() as f64;
    println!(
        "PTP with feed-forward: largest tracking error {moving:.1e} rad, end {:.1e} rad ({us:.1} µs per step \
         with the simulation)",
        max_abs(&end)
    );
    assert!(moving < 2e-3 && max_abs(&end) < 1e-3, "moving {moving}, end {end:?}");

    // Then straight down 12 cm at 0.1 m/s.
    let q0 = sim.arm_q();
    let from = ik.forward_kinematics(&q0);
    let to = Translation3::new(0.0, 0.0, -0.12) * from;
    let t0 = Instant::now();
    let line = cartesian_line(&mut ik, &from, &to, &q0, 0.1, dt).unwrap();
    let ms = 1e3 * t0.elapsed().as_secs_f64();
    let peak = line.peak_velocity();
    assert!((0..7).all(|i| peak[i] <= scene.index.arm_velocity_limit[i]));
    // Every sample lies on the line with the start orientation.
    let mut off_line = 0.0f64;
    for q in &line.positions {
        let p = ik.forward_kinematics(q);
        let d = p.translation.vector - from.translation.vector;
        let lateral = (d - Vector3::z() * d.z).norm();
        off_line = off_line.max(lateral).max(p.rotation.angle_to(&from.rotation) * 0.2);
        assert!(d.z <= 1e-4 && d.z >= -0.12 - 1e-4);
    }
    let (_, dr) = pose_difference(&ik.forward_kinematics(line.last_position().unwrap()), &to);
    assert!(off_line < 1e-3 && dr < 1e-3, "off the line by {off_line} m, end rotation {dr} rad");
    let (moving, end) = track(&mut sim, &line, 0.3, |k| ff.command(&line, k).unwrap());
    sim.forward();
    let (dp, _) = pose_difference(&sim.site_pose(scene.index.tcp_site), &to);
    println!(
        "line {:.2} s ({} samples, {ms:.1} ms to plan, {:.1} µs per sample), with feed-forward: largest tracking \
         error {moving:.1e} rad, end {:.1e} rad, TCP {dp:.1e} m from the goal",
        line.duration,
        line.len(),
        1e3 * ms / line.len() as f64,
        max_abs(&end)
    );
    assert!(moving < 2e-3 && max_abs(&end) < 1e-3, "moving {moving}, end {end:?}");
    assert!(dp < 1e-3, "TCP {dp} m from the goal");
    // A line through the arm's base is refused, not panicked on.
    let through = Translation3::new(2.0, 0.0, 0.0) * to;
    let q_end = *line.last_position().unwrap();
    let err = cartesian_line(&mut ik, &to, &through, &q_end, 0.1, dt).unwrap_err();
    println!("line through the base: {err}");
}

/// A MuJoCo robot model of `scene` on scratch data of its own.
fn robot(scene: &std::sync::Arc<Scene>) -> Box<dyn RobotModel> {
    Box::new(MujocoRobot::new(scene.clone()))
}
