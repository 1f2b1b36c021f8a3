//! Hostile and careless inputs: each case of the hardening issue, checked where it failed.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use grasp_testbed::bop;
use grasp_testbed::experiment::Scenario;
use grasp_testbed::experiment::dataset::{DatasetOptions, PoseMode, write_dataset};
use grasp_testbed::experiment::evaluate::load_bop;
use grasp_testbed::experiment::run::{RunOptions, run};
use grasp_testbed::experiment::setup::SetupError;
use grasp_testbed::geometry::TriMesh;
use grasp_testbed::segmentation::NoiseModel;

use crate::common::*;

fn cli() -> Command {
    Command::new(crate::common::cli_bin())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs the CLI with `args` and expects exit code `code`; returns stdout and stderr.
fn expect_exit(args: &[&str], code: i32) -> (String, String) {
    let o = cli().args(args).output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout).into_owned(), stderr(&o));
    assert_eq!(o.status.code(), Some(code), "grasp-testbed {args:?}\nstdout:\n{out}\nstderr:\n{err}");
    (out, err)
}

fn parse(text: &str) -> Result<Scenario, String> {
    Scenario::parse(text, Path::new("case.toml")).map_err(|e| e.to_string())
}

const HEAD: &str = "name = \"case\"\nseed = 1\ntrials_per_object = 1\nobjects = [\"box\"]\n";

/// A camera table (inside `[[cameras.camera]]`) with one key replaced.
fn camera(name: &str, extra: &str) -> String {
    format!(
        "{HEAD}[perception]\ncameras = 1\n[[cameras.camera]]\nname = \"{name}\"\nposition = [0.0, -1.0, 0.8]\n\
         blender_euler_deg = [50.0, 0.0, 0.0]\nwidth = 320\nheight = 240\n{extra}"
    )
}

/// A one-object dataset of `images` images in `dir/ds`.
fn dataset(dir: &Path, images: usize) -> PathBuf {
    let out = dir.join("ds");
    let scenario = paper_scenario();
    let opts = DatasetOptions { scenes_per_object: images, mode: PoseMode::Free, seed: 3, ..Default::default() };
    write_dataset(&scenario, paper_scene("box"), &opts, &out).unwrap();
    out
}

#[test]
fn an_obj_id_missing_from_models_info_is_an_error_naming_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), 1);
    let gt_path = ds.join("test/000001/scene_gt.json");
    let text = std::fs::read_to_string(&gt_path).unwrap().replace("\"obj_id\": 1", "\"obj_id\": 99");
    std::fs::write(&gt_path, text).unwrap();
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().expect("an error").to_string();
    assert!(e.contains("scene_gt.json") && e.contains("models_info.json") && e.contains("99"), "{e}");
    let (_, err) = expect_exit(&["eval", "--dataset", ds.to_str().unwrap(), "--cameras", "1"], 1);
    assert!(err.contains("obj_id 99") && !err.contains("panicked"), "{err}");
}

#[test]
fn names_that_reach_file_names_are_checked_at_load() {
    for (name, what) in
        [("../../escaped", "not allowed"), ("/tmp/abs", "not allowed"), ("", "not allowed"), ("a/b", "not allowed")]
    {
        let e = parse(&camera(name, "")).unwrap_err();
        assert!(e.contains("cameras.camera[0].name") && e.contains(what), "{name}: {e}");
    }
    let twice = format!(
        "{}[[cameras.camera]]\nname = \"c\"\nposition = [0.0, -1.0, 0.8]\nblender_euler_deg = [50.0, 0.0, 0.0]\n",
        camera("c", "")
    );
    let e = parse(&twice).unwrap_err();
    assert!(e.contains("cameras.camera[1].name") && e.contains("twice"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("cube.obj");
    std::fs::write(&mesh, cube_obj(0.05)).unwrap();
    let text = format!("{HEAD}[[mesh_object]]\nname = \"../up\"\npath = \"{}\"\ndensity = 500.0\n", mesh.display());
    let e = parse(&text).unwrap_err();
    assert!(e.contains("mesh_object[0].name"), "{e}");
}

#[test]
fn trial_counts_are_capped_before_anything_is_allocated() {
    let t = std::time::Instant::now();
    let (_, err) = expect_exit(&["run", "scenarios/paper.toml", "--trials", "1000000000", "--out", "/tmp/never"], 2);
    assert!(err.contains("100000"), "{err}");
    let (_, err) = expect_exit(&["run", "scenarios/paper.toml", "--trials", "0"], 2);
    assert!(err.contains("1..=100000"), "{err}");
    let scenario = paper_scenario();
    let opts = RunOptions { trials_per_object: Some(1_000_000_000), ..Default::default() };
    let e = run(&scenario, &repo().join("models"), &opts).unwrap_err();
    assert!(matches!(e, SetupError::Input(_)) && e.to_string().contains("100000"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 30.0, "refused at once, not after allocating");
}

#[test]
fn duplicate_sweep_values_are_a_scenario_error() {
    let e = parse(&format!("{HEAD}[sweep]\n\"physics.friction\" = [[0.5, 0.5], [0.5, 0.5]]\n")).unwrap_err();
    assert!(e.contains("sweep.physics.friction") && e.contains("twice"), "{e}");
}

#[test]
fn thread_counts_are_checked_and_capped() {
    let dir = tempfile::tempdir().unwrap();
    let (_, err) = expect_exit(&["run", "scenarios/paper.toml", "--threads", "0"], 2);
    assert!(err.contains("--threads"), "{err}");
    let path = dir.path().join("one.toml");
    std::fs::write(&path, format!("{HEAD}")).unwrap();
    let out = dir.path().join("out");
    let args = ["run", path.to_str().unwrap(), "--perception", "oracle", "--threads", "10000", "--quiet"];
    let (_, err) = expect_exit(&[&args[..], &["--out", out.to_str().unwrap()]].concat(), 0);
    assert!(err.contains("per core; using"), "{err}");
}

#[test]
fn bench_durations_must_be_finite_and_positive() {
    for bad in ["inf", "0", "-1", "nan"] {
        let (_, err) = expect_exit(&["bench", "sim", &format!("--seconds={bad}")], 2);
        assert!(err.contains("--seconds"), "{bad}: {err}");
    }
}

#[test]
fn eval_counts_are_checked() {
    for args in [["--views", "0"], ["--views", "1"], ["--top-views", "0"], ["--scenes", "0"]] {
        let (_, err) = expect_exit(&[&["eval", "--synthetic"][..], &args[..]].concat(), 2);
        assert!(err.contains(args[0]), "{args:?}: {err}");
    }
}

#[test]
fn a_mask_of_the_wrong_size_is_an_error_naming_it_and_caches_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), 1);
    let mask = std::fs::read_dir(ds.join("test/000001/mask_visib")).unwrap().next().unwrap().unwrap().path();
    image::GrayImage::from_pixel(10, 10, image::Luma([255])).save(&mask).unwrap();
    let cache = dir.path().join("cache");
    let (_, err) = expect_exit(
        &["eval", "--dataset", ds.to_str().unwrap(), "--cameras", "1", "--cache", cache.to_str().unwrap()],
        1,
    );
    assert!(err.contains(mask.file_name().unwrap().to_str().unwrap()) && err.contains("10×10"), "{err}");
    let cached = std::fs::read_dir(&cache).map(|d| d.count()).unwrap_or(0);
    assert_eq!(cached, 0, "no template set was cached");
}

#[test]
fn refused_estimates_never_look_perfect() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), 2);
    // Empty every mask: the estimator refuses each image.
    for sub in ["000001/mask", "000001/mask_visib", "000002/mask", "000002/mask_visib"] {
        for f in std::fs::read_dir(ds.join("test").join(sub)).unwrap() {
            let p = f.unwrap().path();
            let img = image::open(&p).unwrap().to_luma8();
            image::GrayImage::new(img.width(), img.height()).save(&p).unwrap();
        }
    }
    let (out, _) = expect_exit(&["eval", "--dataset", ds.to_str().unwrap(), "--cameras", "1"], 0);
    println!("{out}");
    assert!(out.contains("all refused") && !out.contains("0.0 ±"), "{out}");
    assert!(out.contains("1 camera(s)"), "{out}");
    // The declared camera pair lost a scene: a clear error, not an empty table.
    std::fs::remove_dir_all(ds.join("test/000002")).unwrap();
    let (_, err) = expect_exit(&["eval", "--dataset", ds.to_str().unwrap()], 1);
    assert!(err.contains("scene 2 of the camera pair") && err.contains("--cameras 1"), "{err}");
}

#[test]
fn report_on_nothing_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("one.toml");
    std::fs::write(&path, HEAD).unwrap();
    let d = dir.path().join("r");
    expect_exit(&["run", path.to_str().unwrap(), "--perception", "oracle", "--quiet", "--out", d.to_str().unwrap()], 0);
    std::fs::write(d.join("trials.jsonl"), "").unwrap();
    let (_, err) = expect_exit(&["report", d.to_str().unwrap()], 1);
    assert!(err.contains("nothing to report") && !err.contains("0.0%"), "{err}");
}

#[test]
fn a_dataset_is_not_overwritten_silently_and_a_stop_keeps_the_files_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), 1);
    let scenario = paper_scenario();
    let again = DatasetOptions { scenes_per_object: 1, ..Default::default() };
    let e = write_dataset(&scenario, paper_scene("box"), &again, &ds).unwrap_err().to_string();
    assert!(e.contains("already holds a dataset") && e.contains("--overwrite"), "{e}");
    // Replacing removes the old images; a stop before the first image leaves no image and JSON
    // files that say so.
    std::fs::write(ds.join("test/000001/rgb/999999.png"), b"stale").unwrap();
    let stopped = DatasetOptions {
        scenes_per_object: 3,
        overwrite: true,
        stop: Some(Arc::new(AtomicBool::new(true))),
        ..Default::default()
    };
    let s = write_dataset(&scenario, paper_scene("box"), &stopped, &ds).unwrap();
    assert!(s.interrupted && s.images == 0);
    assert!(!ds.join("test/000001/rgb/999999.png").exists(), "stale images are gone");
    let gts: bop::SceneGtFile = bop::load_json(&ds.join("test/000001/scene_gt.json")).unwrap();
    assert_eq!(gts.len(), std::fs::read_dir(ds.join("test/000001/rgb")).unwrap().count());
}

#[test]
fn a_run_that_failed_before_its_first_trial_does_not_block_the_retry() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("one.toml");
    std::fs::write(&path, HEAD).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("run.json"), "{\"left\": \"by a failed setup\"}").unwrap();
    std::fs::write(out.join("trials.jsonl"), "").unwrap();
    expect_exit(
        &["run", path.to_str().unwrap(), "--perception", "oracle", "--quiet", "--out", out.to_str().unwrap()],
        0,
    );
    assert_eq!(std::fs::read_to_string(out.join("trials.jsonl")).unwrap().lines().count(), 1);
}

#[test]
fn nonsense_cameras_are_scenario_errors() {
    let cases = [
        ("position = [nan, 0.0, 1.0]\n", "cameras.camera[0].position"),
        ("focal_mm = inf\n", "cameras.camera[0].focal_mm"),
        ("width = 1\nheight = 1\n", "cameras.camera[0].width"),
    ];
    for (extra, key) in cases {
        let text = camera("c", extra).replace(
            "position = [0.0, -1.0, 0.8]\n",
            if extra.starts_with("position") { "" } else { "position = [0.0, -1.0, 0.8]\n" },
        );
        let text = if extra.starts_with("width") { text.replace("width = 320\nheight = 240\n", "") } else { text };
        let e = parse(&text).unwrap_err();
        assert!(e.contains(key), "{extra}: {e}");
    }
    // Looking up at the sky, and from under the table.
    let away = camera("c", "").replace("blender_euler_deg = [50.0, 0.0, 0.0]", "blender_euler_deg = [180.0, 0.0, 0.0]");
    let under = camera("c", "")
        .replace("position = [0.0, -1.0, 0.8]", "position = [0.0, -1.0, -0.8]")
        .replace("blender_euler_deg = [50.0, 0.0, 0.0]", "blender_euler_deg = [130.0, 0.0, 0.0]");
    let e = parse(&away).unwrap_err();
    assert!(e.contains("cameras.camera[0].blender_euler_deg") && e.contains("does not see the table"), "{e}");
    let e = parse(&under).unwrap_err();
    assert!(e.contains("cameras.camera[0].position") && e.contains("under the table"), "{e}");
    parse(&camera("c", "")).expect("a camera that sees the table loads");
}

#[test]
fn bop_ground_truth_must_be_a_rotation_and_diameters_positive() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), 1);
    let gt_path = ds.join("test/000001/scene_gt.json");
    let original = std::fs::read_to_string(&gt_path).unwrap();
    let mut gts: serde_json::Value = serde_json::from_str(&original).unwrap();
    for per_image in gts.as_object_mut().unwrap().values_mut() {
        per_image[0]["cam_R_m2c"] = serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }
    std::fs::write(&gt_path, gts.to_string()).unwrap();
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().expect("an error").to_string();
    assert!(e.contains("scene_gt.json") && e.contains("not a rotation"), "{e}");
    std::fs::write(&gt_path, original).unwrap();
    let info_path = ds.join("models/models_info.json");
    let mut info: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    info["1"]["diameter"] = serde_json::json!(-5.0);
    std::fs::write(&info_path, info.to_string()).unwrap();
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().expect("an error").to_string();
    assert!(e.contains("models_info.json") && e.contains("diameter"), "{e}");
}

#[test]
fn bad_compare_arguments_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    for bad in ["nan", "-1"] {
        let (_, err) = expect_exit(&["compare", d, d, &format!("--adds-margin-pct={bad}")], 2);
        assert!(err.contains("--adds-margin-pct"), "{bad}: {err}");
    }
}

#[test]
fn an_unwritable_cache_and_a_dead_viewer_are_said_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, b"x").unwrap();
    let cache = file.join("cache");
    let (_, err) = expect_exit(&["eval", "--synthetic", "--scenes", "1", "--cache", cache.to_str().unwrap()], 0);
    assert_eq!(err.matches("template cache").count(), 1, "one warning for the folder: {err}");
    let t = std::time::Instant::now();
    let path = dir.path().join("one.toml");
    std::fs::write(&path, HEAD).unwrap();
    let (_, err) = expect_exit(
        &[
            "run",
            path.to_str().unwrap(),
            "--connect",
            "rerun+http://127.0.0.1:1/proxy",
            "--out",
            dir.path().join("o").to_str().unwrap(),
        ],
        1,
    );
    assert!(err.contains("no rerun viewer answers"), "{err}");
    assert!(!dir.path().join("o/trials.jsonl").exists(), "no trial ran");
    assert!(t.elapsed().as_secs_f64() < 60.0);
}

#[test]
fn default_scenario_paths_work_from_any_folder() {
    let dir = tempfile::tempdir().unwrap();
    let o = cli().current_dir(dir.path()).args(["eval", "--synthetic", "--scenes", "1"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A closed cube of side `s` metres as OBJ text.
fn cube_obj(s: f64) -> String {
    let m = grasp_testbed::geometry::shapes::cuboid([s, s, s]);
    let mut t = String::new();
    for v in &m.vertices {
        t.push_str(&format!("v {} {} {}\n", v.x, v.y, v.z));
    }
    for f in &m.triangles {
        t.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
    }
    t
}

#[test]
fn a_nan_vertex_is_named_and_mesh_errors_print_once() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("bad.obj");
    // The third vertex (index 2) has a NaN coordinate.
    let text: Vec<String> = cube_obj(0.05)
        .lines()
        .enumerate()
        .map(|(k, l)| if k == 2 { "v nan 0.0 0.0".to_string() } else { l.to_string() })
        .collect();
    std::fs::write(&mesh, text.join("\n")).unwrap();
    let e = TriMesh::load(&mesh, 1.0).unwrap_err().to_string();
    assert!(e.contains("line 3") && e.contains("NaN"), "{e}");
    let path = dir.path().join("m.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"m\"\nseed = 1\ntrials_per_object = 1\nobjects = []\n[[mesh_object]]\nname = \"bad\"\npath = \"{}\"\ndensity = 500.0\n",
            mesh.display()
        ),
    )
    .unwrap();
    let (_, err) = expect_exit(&["scene", "--scenario", path.to_str().unwrap()], 1);
    assert_eq!(err.matches("line 3").count(), 1, "{err}");
}

#[test]
fn the_summary_table_stays_aligned_for_long_names() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("box.obj");
    std::fs::write(&mesh, cube_obj(0.05)).unwrap();
    let path = dir.path().join("long.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"long\"\nseed = 2\ntrials_per_object = 1\nobjects = [\"box\"]\n[[mesh_object]]\n\
             name = \"021_bleach_cleanser\"\npath = \"{}\"\ndensity = 400.0\n",
            mesh.display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let (stdout, _) = expect_exit(
        &["run", path.to_str().unwrap(), "--perception", "oracle", "--quiet", "--out", out.to_str().unwrap()],
        0,
    );
    let lines: Vec<&str> =
        stdout.lines().filter(|l| l.starts_with("object") || l.starts_with("box") || l.starts_with("021_")).collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    // The trials column ends at the same character in the header and both rows.
    let end = |l: &str, what: &str| l.find(what).map(|i| i + what.len());
    let header_end = end(lines[0], "trials").unwrap();
    for row in &lines[1..] {
        let cells: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(end(row, &format!(" {}", cells[1])), Some(header_end), "{stdout}");
    }
}
