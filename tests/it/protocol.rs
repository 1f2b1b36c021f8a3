//! Issue 13 (in part): success protocols whose stages a grasp can fail, each judged at its end.

use std::path::Path;

use grasp_testbed::experiment::trial::{NoObserver, PerceptionMode, TrialContext, TrialRecord, TrialWorker, run_trial};
use grasp_testbed::experiment::{Scenario, streams::trial_seed};
use grasp_testbed::grasp::config::GraspConfig;
use grasp_testbed::grasp::protocol::{Protocol, Stage, Transport};
use grasp_testbed::grasp::{Phase, PhaseRun, Stop, TrialPhase};
use grasp_testbed::segmentation::GroundTruthSegmenter;

use crate::common::*;

fn one_object(name: &str, protocol: &str) -> Scenario {
    let text =
        std::fs::read_to_string(repo().join("scenarios/paper.toml")).unwrap().replace("protocol = \"paper\"", protocol);
    let mut s = Scenario::parse(&text, &repo().join("scenarios/paper.toml")).unwrap();
    s.objects.retain(|o| o.name == name);
    s
}

fn oracle_trial(scenario: &Scenario, worker: &mut TrialWorker) -> TrialRecord {
    run_trial(TrialContext {
        scenario,
        worker,
        segmenter: &GroundTruthSegmenter::default(),
        estimator: None,
        perception: PerceptionMode::Oracle,
        grasp: &GraspConfig::default(),
        observer: &mut NoObserver,
        trial: 0,
        seed: trial_seed(scenario.seed, 0),
    })
}

#[test]
fn the_full_protocol_runs_every_stage_and_books_it() {
    // The cup: its synthesised tripod holds through every disturbance (the box's cylindrical
    // grasp drops in about half of them, README "Grasp synthesis").
    let scenario = one_object("cup", "protocol = \"full\"");
    assert_eq!(scenario.protocol, Protocol::full());
    let mut worker = TrialWorker::mujoco(&paper_scene("cup")).with_protocol(&scenario.protocol);
    let r = oracle_trial(&scenario, &mut worker);
    assert!(r.success, "{:?} in {:?}", r.detail, r.failed_in);
    assert_eq!(r.stages_passed, ["lift", "hold", "transport", "disturbance"]);
    assert_eq!(r.failed_in, None);
}

/// The real transport, after the object's friction is taken away: the grip cannot hold it.
struct SlipperyTransport(Transport);

impl TrialPhase for SlipperyTransport {
    fn phase(&self) -> Phase {
        Phase::TRANSPORT
    }

    fn run(&mut self, r: &mut PhaseRun<'_>) -> Result<(), Stop> {
        let object = r.object();
        r.world_mut().set_object_physics(object, 0.0, 1.0);
        self.0.run(r)
    }
}

#[test]
fn a_grasp_lost_in_transport_fails_in_transport() {
    let scenario = one_object("bottle", "protocol = \"full\"");
    let mut worker = TrialWorker::mujoco(&paper_scene("bottle")).with_protocol(&scenario.protocol);
    let phases = worker.executor_mut().phases_mut();
    let at = phases.iter().position(|p| p.phase() == Phase::TRANSPORT).expect("the full protocol transports");
    phases[at] = Box::new(SlipperyTransport(Transport { distance_m: scenario.protocol.transport_m }));
    let r = oracle_trial(&scenario, &mut worker);
    assert!(!r.success);
    assert_eq!(r.failed_in.as_deref(), Some("transport"), "{:?}", r.detail);
    assert_eq!(r.stages_passed, ["lift", "hold"]);
    assert!(matches!(r.reason.as_deref(), Some("dropped") | Some("slipped")), "{:?}", r.reason);
}

#[test]
fn the_paper_protocol_is_lift_and_hold() {
    let scenario = one_object("spoon", "protocol = \"paper\"");
    assert_eq!(scenario.protocol.stages, [Stage::Lift, Stage::Hold]);
    let mut worker = TrialWorker::mujoco(&paper_scene("spoon")).with_protocol(&scenario.protocol);
    let r = oracle_trial(&scenario, &mut worker);
    assert!(r.success, "{:?}", r.detail);
    assert_eq!(r.stages_passed, ["lift", "hold"]);
}

#[test]
fn protocol_mistakes_are_scenario_errors_naming_the_key() {
    let head = "name = \"case\"\nseed = 1\ntrials_per_object = 1\nobjects = [\"box\"]\n";
    let parse =
        |extra: &str| Scenario::parse(&format!("{head}{extra}"), Path::new("case.toml")).map_err(|e| e.to_string());
    for (extra, key, what) in [
        ("protocol = \"gentle\"\n", "protocol", "allowed: full, paper"),
        ("[protocol]\nhold_s = -1.0\n", "protocol.hold_s", "outside"),
        ("[protocol]\ndisturbance_s = -0.5\n", "protocol.disturbance_s", "outside"),
        ("[protocol]\nstages = [\"lift\", \"wobble\"]\n", "protocol.stages[1]", "allowed: lift, hold, transport"),
        ("[protocol]\nstages = [\"hold\"]\n", "protocol.stages", "first stage must be \"lift\""),
        ("[protocol]\nstages = [\"lift\", \"lift\"]\n", "protocol.stages[1]", "twice"),
        ("[protocol]\ntransport = 0.3\n", "transport", "unknown"),
        ("[physics]\nfriction = [0.5, 3.5]\n", "physics.friction", "≤ 3"),
        ("[grasp]\nslip_gain = 0.0\n", "grasp.slip_gain", "must be positive"),
        ("[grasp]\ncentring_gain_per_s = -5.0\n", "grasp.centring_gain_per_s", "must be zero or positive"),
        ("[grasp]\ngrip_safety_factor = -2.0\n", "grasp.grip_safety_factor", "must be positive"),
        ("[grasp]\nmin_grip_force_n = 30.0\n", "grasp.min_grip_force_n", "must not exceed max_grip_force_n"),
        ("[grasp]\ngrip_safety = 2.0\n", "grasp", "unknown field `grip_safety`"),
        ("[grasp]\nfingers = \"three\"\n", "grasp.fingers", "--fingers"),
        ("[grasp]\nhold_s = 2.0\n", "grasp.hold_s", "protocol.hold_s"),
    ] {
        let e = parse(extra).expect_err(extra);
        assert!(e.contains(key) && e.contains(what), "{extra}: {e}");
    }
    // A table changes the preset it names.
    let s = parse("[protocol]\nname = \"paper\"\nhold_s = 5.0\n").unwrap();
    assert_eq!((s.protocol.stages.len(), s.protocol.hold_s), (2, 5.0));
    let s = parse("[protocol]\nstages = [\"lift\", \"shake\"]\nshake_hz = 3.0\n").unwrap();
    assert_eq!(s.protocol.stages, [Stage::Lift, Stage::Shake]);
    // `[grasp]` changes the grip's settings and leaves the rest at their defaults.
    let s = parse("[grasp]\ngrip_safety_factor = 3.0\nslip_gain = 1.0\n").unwrap();
    assert_eq!((s.grasp.grip_safety_factor, s.grasp.slip_gain), (3.0, 1.0));
    assert_eq!(s.grasp.max_grip_force_n, grasp_testbed::grasp::GraspConfig::default().max_grip_force_n);
}

#[test]
fn a_wrist_shake_runs_as_a_stage_of_its_own() {
    let scenario =
        one_object("bottle", "[protocol]\nname = \"paper\"\nstages = [\"lift\", \"hold\", \"shake\"]\nshake_s = 0.5");
    assert_eq!(scenario.protocol.stages, [Stage::Lift, Stage::Hold, Stage::Shake]);
    let mut worker = TrialWorker::mujoco(&paper_scene("bottle")).with_protocol(&scenario.protocol);
    let r = oracle_trial(&scenario, &mut worker);
    // Passed or failed, the shake ran and was judged as its own stage.
    assert!(r.stages_passed.starts_with(&["lift".to_string(), "hold".to_string()]), "{:?}", r.detail);
    assert!(r.success == (r.stages_passed.len() == 3), "{:?} {:?}", r.stages_passed, r.failed_in);
    if !r.success {
        assert_eq!(r.failed_in.as_deref(), Some("shake"));
    }
    assert!(r.grip_force_n.contains_key("shake"), "the shake's steps were booked: {:?}", r.grip_force_n);
}
