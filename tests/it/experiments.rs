//! Issue 6: resumable runs, variation knobs, report, compare and rerun recordings.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::records::{assert_same_records, stable, stable_lines};
use grasp_testbed::experiment::Scenario;
use grasp_testbed::experiment::compare::{CompareOptions, compare_dirs};
use grasp_testbed::experiment::report::build_report;
use grasp_testbed::experiment::results::{self, load_dir, read_records};
use grasp_testbed::experiment::run::{RunOptions, run};
use grasp_testbed::experiment::scenario::Override;
use grasp_testbed::experiment::trial::{PerceptionMode, TrialRecord};

use crate::common::*;

fn cli() -> Command {
    Command::new(cli_bin())
}

/// A small scenario file: two objects, `trials` each, per-trial friction and mass ranges.
fn small_scenario(dir: &Path, trials: usize) -> PathBuf {
    let path = dir.join("small.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"small\"\nseed = 5\ntrials_per_object = {trials}\nobjects = [\"box\", \"bottle\"]\n\
             [physics]\nfriction = [0.6, 1.0]\nmass_scale = [0.8, 1.5]\n"
        ),
    )
    .unwrap();
    path
}

fn run_cmd(scenario: &Path, extra: &[&str]) -> Command {
    let mut c = cli();
    c.arg("run").arg(scenario).args(["--perception", "oracle", "--quiet", "--threads", "2"]).args(extra);
    c
}

fn wait_for_lines(path: &Path, n: usize, child: &mut Child) {
    let t0 = Instant::now();
    loop {
        let lines = std::fs::read_to_string(path).map(|t| t.lines().count()).unwrap_or(0);
        if lines >= n {
            return;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before {n} trials were written");
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn killed_or_interrupted_runs_resume_to_the_uninterrupted_result() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = small_scenario(tmp.path(), 6);
    let whole = tmp.path().join("whole");
    let st = run_cmd(&scenario, &["--out", whole.to_str().unwrap()]).status().unwrap();
    assert!(st.success());
    let expected = stable_lines(&whole);
    assert_eq!(expected.len(), 12);
    let trials: Vec<usize> = expected.iter().map(|v| v["trial"].as_u64().unwrap() as usize).collect();
    assert_eq!(trials, (0..12).collect::<Vec<_>>(), "sorted by trial once complete");

    // SIGKILL mid-run, then a torn last line as if the kill landed mid-write.
    let killed = tmp.path().join("killed");
    let mut child = run_cmd(&scenario, &["--out", killed.to_str().unwrap()]).stderr(Stdio::null()).spawn().unwrap();
    wait_for_lines(&killed.join("trials.jsonl"), 3, &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = read_records(&killed.join("trials.jsonl")).unwrap().records.len();
    assert!(partial < 12, "killed before the end ({partial} trials)");
    std::fs::OpenOptions::new()
        .append(true)
        .open(killed.join("trials.jsonl"))
        .and_then(|mut f| std::io::Write::write_all(&mut f, b"{\"trial\": 7, \"seed\": 12"))
        .unwrap();
    let out = run_cmd(&scenario, &["--resume", killed.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("half-written"), "the torn line is reported");
    assert_same_records(&stable_lines(&killed), &expected);

    // SIGINT: running trials finish, exit code 130, then resume.
    let interrupted = tmp.path().join("interrupted");
    let mut child =
        run_cmd(&scenario, &["--out", interrupted.to_str().unwrap()]).stderr(Stdio::piped()).spawn().unwrap();
    wait_for_lines(&interrupted.join("trials.jsonl"), 2, &mut child);
    Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(130) {
        assert!(stderr.contains("--resume"), "tells how to continue: {stderr}");
    } else {
        assert!(out.status.success(), "finished before the signal landed: {stderr}");
    }
    let out = run_cmd(&scenario, &["--resume", interrupted.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_same_records(&stable_lines(&interrupted), &expected);
}

#[test]
fn resume_refuses_another_run_and_damaged_files_without_touching_them() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = small_scenario(tmp.path(), 1);
    let dir = tmp.path().join("r");
    assert!(run_cmd(&scenario, &["--out", dir.to_str().unwrap()]).status().unwrap().success());
    let before = std::fs::read(dir.join("trials.jsonl")).unwrap();
    let manifest_before = std::fs::read(dir.join("run.json")).unwrap();

    let out =
        run_cmd(&scenario, &["--resume", dir.to_str().unwrap(), "--set", "perception.views=100"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("different run") && err.contains("config.perception.views"), "{err}");
    let out = run_cmd(&scenario, &["--out", dir.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--resume"));

    let mut damaged = before.clone();
    damaged.splice(0..1, b"#".iter().copied());
    std::fs::write(dir.join("trials.jsonl"), &damaged).unwrap();
    let out = run_cmd(&scenario, &["--resume", dir.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("trials.jsonl:1") && err.contains("not a trial record"), "{err}");
    assert_eq!(std::fs::read(dir.join("trials.jsonl")).unwrap(), damaged, "nothing overwritten");
    assert_eq!(std::fs::read(dir.join("run.json")).unwrap(), manifest_before);

    let out = cli().args(["report"]).arg(tmp.path()).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("run.json"));
}

#[test]
fn variation_knobs_change_trials_and_keep_them_thread_independent() {
    let tmp = tempfile::tempdir().unwrap();
    let path = small_scenario(tmp.path(), 2);
    let overrides = [
        Override::parse("perception.noise=realistic").unwrap(),
        Override::parse("perception.noise_scale=0.5").unwrap(),
        Override::parse("perception.calibration.rotation_deg=0.2").unwrap(),
        Override::parse("perception.calibration.focal_rel=0.005").unwrap(),
        Override::parse("perception.cameras=1").unwrap(),
        Override::parse("perception.views=60").unwrap(),
    ];
    let scenario = Scenario::load_with(&path, &overrides).unwrap();
    assert_eq!(scenario.perception.cameras, 1);
    assert_eq!(scenario.perception.views, 60);
    assert!((scenario.perception.noise.boundary_jitter_px - 1.0).abs() < 1e-12, "realistic 2 px × 0.5");
    let opts = |threads| RunOptions {
        perception: Some(PerceptionMode::Estimated),
        threads: Some(threads),
        ..Default::default()
    };
    let models = repo().join("models");
    let one = run(&scenario, &models, &opts(1)).unwrap();
    let two = run(&scenario, &models, &opts(2)).unwrap();
    let strip = |rs: &[TrialRecord]| -> Vec<serde_json::Value> { rs.iter().map(stable).collect() };
    assert_eq!(strip(&one), strip(&two));
    let frictions: Vec<f64> = one.iter().map(|r| r.friction).collect();
    assert!(frictions.iter().all(|f| (0.6..=1.0).contains(f)));
    assert!(frictions.windows(2).any(|w| w[0] != w[1]), "friction is drawn per trial: {frictions:?}");
    assert!(one.iter().all(|r| (0.8..=1.5).contains(&r.mass_scale)));

    // Very low friction and a heavy object must make the oracle's grasps slip. (Lift and hold:
    // under the full protocol the synthesised box and bottle grasps already drop in some
    // disturbances, README "Grasp synthesis".)
    let paper = || Override::parse("protocol=paper").unwrap();
    let slippery = Scenario::load_with(
        &path,
        &[
            Override::parse("physics.friction=[0.1, 0.1]").unwrap(),
            Override::parse("physics.mass_scale=[4, 4]").unwrap(),
            paper(),
        ],
    )
    .unwrap();
    let oracle = RunOptions { perception: Some(PerceptionMode::Oracle), ..Default::default() };
    let base = run(&Scenario::load_with(&path, &[paper()]).unwrap(), &models, &oracle).unwrap();
    let low = run(&slippery, &models, &oracle).unwrap();
    let rate = |rs: &[TrialRecord]| rs.iter().filter(|r| r.success).count();
    assert!(rate(&low) < rate(&base), "friction 0.1 and 4× mass: {} vs {} successes", rate(&low), rate(&base));
}

#[test]
fn set_and_sweep_errors_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let path = small_scenario(tmp.path(), 1);
    let e = Scenario::load_with(&path, &[Override::parse("perception.views=3").unwrap()]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("perception.views") && msg.contains("--set perception.views=3") && msg.contains("20..=5000"),
        "{msg}"
    );
    let e = Scenario::load_with(&path, &[Override::parse("perception.colour=1").unwrap()]).unwrap_err();
    assert!(e.to_string().contains("colour") && e.to_string().contains("--set"), "{e}");
    assert!(Override::parse("novalue").is_err());

    let mut text = std::fs::read_to_string(&path).unwrap();
    text.push_str("[sweep]\n\"perception.cameras\" = [1, 2]\n\"perception.noise\" = [\"perfect\", \"realistic\"]\n");
    std::fs::write(&path, &text).unwrap();
    let s = Scenario::load(&path).unwrap();
    let points: Vec<Vec<String>> = s.sweep_points().iter().map(|p| p.iter().map(|o| o.label()).collect()).collect();
    assert_eq!(points.len(), 4);
    assert_eq!(points[0], ["perception.cameras=1", "perception.noise=perfect"]);
    std::fs::write(&path, text.replace("\"realistic\"", "\"foggy\"")).unwrap();
    let e = Scenario::load(&path).unwrap_err().to_string();
    assert!(e.contains("sweep.perception.noise") && e.contains("foggy") && e.contains("perfect, realistic"), "{e}");
}

fn record(trial: usize, object: &str, adds: f64, success: bool) -> TrialRecord {
    let line = format!(
        "{{\"trial\":{trial},\"seed\":1,\"object\":\"{object}\",\"perception\":\"estimated\",\"friction\":0.8,\"mass_scale\":1.0,\
         \"true_pose\":[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]],\"estimated_pose\":null,\"adds_m\":{a},\"adds_over_diameter\":{adds},\
         \"confidence\":null,\"grasp\":null,\"success\":{success},\"reason\":{reason},\"detail\":null,\"height_gain_m\":0.0,\
         \"pads_in_contact\":0,\"timings_s\":{{\"settle\":0,\"render\":0,\"estimate\":0,\"plan\":0,\"execute\":0,\"total\":0}}}}",
        a = adds * 0.1,
        reason = if success { "null" } else { "\"slipped\"" }
    );
    serde_json::from_str(&line).unwrap()
}

/// Writes a results folder of `records` for the small scenario with `trials` per object.
fn results_dir(dir: &Path, scenario: &Path, records: &[TrialRecord]) {
    let s = Scenario::load(scenario).unwrap();
    results::write_records(dir, &s, &RunOptions::default(), records).unwrap();
}

#[test]
fn report_recovers_a_known_logistic_relation() {
    use rand::{Rng, SeedableRng};
    let tmp = tempfile::tempdir().unwrap();
    let scenario = small_scenario(tmp.path(), 3000);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    // P(success) = σ(4 − 50 x): 50 % at 8 % of the diameter.
    let records: Vec<TrialRecord> = (0..6000)
        .map(|t| {
            let x: f64 = rng.random_range(0.0..0.25);
            let p = 1.0 / (1.0 + (-(4.0 - 50.0 * x)).exp());
            record(t, if t < 3000 { "box" } else { "bottle" }, x, rng.random_bool(p))
        })
        .collect();
    let dir = tmp.path().join("synthetic");
    results_dir(&dir, &scenario, &records);
    let (m, loaded, _) = load_dir(&dir).unwrap();
    let report = build_report(&m, &loaded);
    let fit = report.logistic.as_ref().unwrap();
    assert!((fit.intercept - 4.0).abs() < 3.0 * fit.intercept_se, "β₀ {} ± {}", fit.intercept, fit.intercept_se);
    assert!((fit.slope + 50.0).abs() < 3.0 * fit.slope_se, "β₁ {} ± {}", fit.slope, fit.slope_se);
    assert!((fit.x50.unwrap() - 0.08).abs() < 0.01);
    let first = &report.bins[0];
    assert!(first.rate.unwrap() > 0.95, "below 2 % of the diameter almost all succeed");
    assert_eq!(report.bins.iter().map(|b| b.trials).sum::<usize>(), 6000);
    assert!(report.reasons["slipped"] > 0);
}

#[test]
fn compare_flags_an_injected_regression_and_passes_identical_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = small_scenario(tmp.path(), 40);
    let base: Vec<TrialRecord> = (0..80)
        .map(|t| record(t, if t < 40 { "box" } else { "bottle" }, 0.01 + 0.0001 * t as f64, t % 10 != 0))
        .collect();
    let (a, b, c, d) = (tmp.path().join("a"), tmp.path().join("b"), tmp.path().join("c"), tmp.path().join("d"));
    results_dir(&a, &scenario, &base);
    results_dir(&b, &scenario, &base);
    let same = compare_dirs(&a, &b, &CompareOptions::default()).unwrap();
    assert!(!same.regressed, "{same:?}");
    let st = cli().arg("compare").arg(&a).arg(&b).status().unwrap();
    assert_eq!(st.code(), Some(0));

    // Box success falls from 90 % to 50 %; bottle's pose error grows by 3 % of the diameter.
    let worse: Vec<TrialRecord> = base
        .iter()
        .map(|r| {
            let mut r = r.clone();
            if r.object == "box" && r.trial % 10 < 5 {
                r.success = false;
            }
            if r.object == "bottle" {
                r.adds_over_diameter = r.adds_over_diameter.map(|x| x + 0.03);
            }
            r
        })
        .collect();
    results_dir(&c, &scenario, &worse);
    let cmp = compare_dirs(&a, &c, &CompareOptions::default()).unwrap();
    assert!(cmp.regressed);
    let by = |o: &str| cmp.changes.iter().find(|c| c.object == o).unwrap();
    assert!(by("box").regressions.iter().any(|r| r.contains("success fell")), "{:?}", by("box"));
    assert!(by("bottle").regressions.iter().any(|r| r.contains("ADD-S")), "{:?}", by("bottle"));
    let out = cli().arg("compare").arg(&a).arg(&c).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("REGRESSION"));

    // A one-trial dip is noise, not a regression.
    let mut dip = base.clone();
    dip[1].success = false;
    results_dir(&d, &scenario, &dip);
    assert!(!compare_dirs(&a, &d, &CompareOptions::default()).unwrap().regressed);

    // Other objects: incompatible.
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, "name = \"o\"\nseed = 5\ntrials_per_object = 40\nobjects = [\"cup\", \"plate\"]\n").unwrap();
    let e = tmp.path().join("e");
    let cups: Vec<TrialRecord> = (0..80).map(|t| record(t, if t < 40 { "cup" } else { "plate" }, 0.01, true)).collect();
    results_dir(&e, &other, &cups);
    let err = compare_dirs(&a, &e, &CompareOptions::default()).unwrap_err().to_string();
    assert!(err.contains("objects differ"), "{err}");
    assert_eq!(cli().arg("compare").arg(&a).arg(&e).status().unwrap().code(), Some(2));
}
