//! Issue 16 (in part): BOP datasets as other tools write them: one camera per image unless a
//! pair is declared, BOP's targets, and no silent empty evaluations.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use grasp_testbed::experiment::dataset::{DatasetOptions, PoseMode, write_dataset};
use grasp_testbed::experiment::evaluate::{declared_camera_pair, load_bop};
use grasp_testbed::models::ObjectModel;
use grasp_testbed::segmentation::NoiseModel;

use crate::common::*;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn save(path: &Path, v: &serde_json::Value) {
    std::fs::write(path, serde_json::to_string_pretty(v).unwrap()).unwrap();
}

/// Rewrites this tool's two-object, two-camera dataset as a LINEMOD-like one: a single scene
/// (camera 1), both objects in image 0, no dataset_info.json.
fn single_scene_two_objects(dir: &Path) -> PathBuf {
    let out = dir.join("ds");
    let scenario = paper_scenario();
    let objects: Vec<ObjectModel> = ["box", "bottle"]
        .iter()
        .map(|n| ObjectModel::build(scenario.objects.iter().find(|o| &o.name == n).unwrap()).unwrap())
        .collect();
    let scene = Arc::new(scene_with(&scenario, objects));
    let opts = DatasetOptions { scenes_per_object: 1, mode: PoseMode::Free, seed: 5, ..Default::default() };
    write_dataset(&scenario, scene, &opts, &out).unwrap();
    let s1 = out.join("test/000001");
    // Image 1 holds the bottle: make it instance 1 of image 0.
    for file in ["scene_gt.json", "scene_gt_info.json"] {
        let mut v = json(&s1.join(file));
        let second = v["1"][0].clone();
        v["0"].as_array_mut().unwrap().push(second);
        v.as_object_mut().unwrap().remove("1");
        save(&s1.join(file), &v);
    }
    let mut cams = json(&s1.join("scene_camera.json"));
    cams.as_object_mut().unwrap().remove("1");
    save(&s1.join("scene_camera.json"), &cams);
    for sub in ["mask", "mask_visib"] {
        std::fs::rename(s1.join(sub).join("000001_000000.png"), s1.join(sub).join("000000_000001.png")).unwrap();
    }
    std::fs::remove_dir_all(out.join("test/000002")).unwrap();
    std::fs::remove_file(out.join("dataset_info.json")).unwrap();
    // Its target list named the images before the merge; the rule from scene_gt_info.json
    // (visib_fract) applies without one.
    std::fs::remove_file(out.join("test_targets_bop19.json")).unwrap();
    out
}

#[test]
fn a_single_scene_dataset_with_two_objects_per_image_evaluates_with_one_camera() {
    let dir = tempfile::tempdir().unwrap();
    let ds = single_scene_two_objects(dir.path());
    assert_eq!(declared_camera_pair(&ds), None);
    let (samples, objects) = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).unwrap();
    assert_eq!(objects.len(), 2);
    let ids: Vec<(u32, u32)> = samples.iter().map(|s| (s.im_id, s.obj_id)).collect();
    assert_eq!(ids, [(0, 1), (0, 2)]);
    assert!(samples.iter().all(|s| s.cameras.len() == 1));
    // Two cameras without a declared pair: refused with the way out.
    let e = load_bop(&ds, 2, None, None, true, &NoiseModel::perfect(), 0, None).err().unwrap().to_string();
    assert!(e.contains("--pair-scenes"), "{e}");
    // The CLI's default is one camera here, and it estimates both instances.
    let csv = dir.path().join("res.csv");
    let out = std::process::Command::new(cli_bin())
        .args(["eval", "--dataset", ds.to_str().unwrap(), "--json", "--results", csv.to_str().unwrap()])
        .current_dir(repo())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["objects"].as_object().unwrap().len(), 2, "{text}");
    // One time per image, as bop_toolkit requires: both rows of image 0 carry the same.
    let rows = grasp_testbed::bop::load_results_csv(&csv).unwrap();
    assert_eq!(rows.len(), 2);
    assert!(rows[0].time > 0.0 && rows[0].time == rows[1].time, "{} vs {}", rows[0].time, rows[1].time);
}

#[test]
fn targets_follow_bop_and_none_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let ds = single_scene_two_objects(dir.path());
    let info_path = ds.join("test/000001/scene_gt_info.json");
    let mut info = json(&info_path);
    // Under BOP's 10 % visibility, the bottle is no target.
    info["0"][1]["visib_fract"] = serde_json::json!(0.05);
    save(&info_path, &info);
    let (samples, _) = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).unwrap();
    assert_eq!(samples.iter().map(|s| s.obj_id).collect::<Vec<_>>(), [1]);
    // A target list overrides the rule: only what it names.
    save(
        &ds.join("test_targets_bop19.json"),
        &serde_json::json!([{"scene_id": 1, "im_id": 0, "obj_id": 2, "inst_count": 1}]),
    );
    let (samples, _) = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).unwrap();
    assert_eq!(samples.iter().map(|s| s.obj_id).collect::<Vec<_>>(), [2]);
    // Zero targets: an error naming why, not an empty success.
    save(&ds.join("test_targets_bop19.json"), &serde_json::json!([]));
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().unwrap().to_string();
    assert!(e.contains("nothing to evaluate") && e.contains("test_targets_bop19.json"), "{e}");
    std::fs::remove_file(ds.join("test_targets_bop19.json")).unwrap();
    info["0"][0]["visib_fract"] = serde_json::json!(0.0);
    save(&info_path, &info);
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().unwrap().to_string();
    assert!(e.contains("nothing to evaluate") && e.contains("visib_fract"), "{e}");
}

#[test]
fn this_tools_datasets_declare_their_camera_pair() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let opts = DatasetOptions { scenes_per_object: 1, mode: PoseMode::Free, seed: 2, ..Default::default() };
    write_dataset(&paper_scenario(), paper_scene("cup"), &opts, &out).unwrap();
    assert_eq!(declared_camera_pair(&out), Some((1, 2)));
    let (samples, _) = load_bop(&out, 2, None, None, true, &NoiseModel::perfect(), 0, None).unwrap();
    assert!(samples.iter().all(|s| s.cameras.len() == 2));
    // What bop_toolkit's scripts read besides: evaluation models and the target list.
    assert!(out.join("models_eval/obj_000001.ply").is_file() && out.join("models_eval/models_info.json").is_file());
    let targets = json(&out.join("test_targets_bop19.json"));
    let listed: Vec<(u64, u64)> = targets
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["scene_id"].as_u64().unwrap(), t["im_id"].as_u64().unwrap()))
        .collect();
    assert_eq!(listed, [(1, 0), (2, 0)]);
    // --results FOLDER: the file gets BOP's submission name.
    let status = std::process::Command::new(cli_bin())
        .args(["eval", "--dataset", out.to_str().unwrap(), "--results", dir.path().to_str().unwrap()])
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    assert!(dir.path().join("silhouette-refined_ds-test.csv").is_file());
}

#[test]
fn average_recall_of_known_errors_is_the_hand_computed_one() {
    use grasp_testbed::estimator::EstimatorModel;
    use grasp_testbed::experiment::evaluate::{EvalObject, SampleResult, summarize};
    let spec = paper_scenario().objects.into_iter().find(|o| o.name == "box").unwrap();
    let model = EstimatorModel::from_object(&ObjectModel::build(&spec).unwrap());
    let d = model.diameter;
    let objects = std::collections::BTreeMap::from([(1, EvalObject::new(model))]);
    // MSSD 7 % and 22 % of D and one refused image; MSPD 7 px and 22 px on a 1280-px image
    // (3.5 and 11 px at BOP's 640); VSD 0.02 at every τ, and 0.12 at τ ≤ 0.25 but 0.6 above.
    let result = |mssd: Option<f64>, mspd: Option<f64>, vsd: Option<Vec<f64>>| SampleResult {
        scene_id: 1,
        im_id: 0,
        obj_id: 1,
        adds_m: mssd.map(|m| m * d),
        add_m: None,
        mssd_m: mssd.map(|m| m * d),
        mspd_px: mspd,
        estimate: vsd.is_some().then(grasp_testbed::geometry::Pose::identity),
        vsd,
        width: 1280,
        te_m: None,
        re_rad: None,
        score: 1.0,
        time_s: 0.0,
        error: mssd.is_none().then(|| "refused".into()),
        partial: false,
    };
    let stepped: Vec<f64> = (0..10).map(|t| if t < 5 { 0.12 } else { 0.6 }).collect();
    let results = [
        result(Some(0.07), Some(7.0), Some(vec![0.02; 10])),
        result(Some(0.22), Some(22.0), Some(stepped)),
        result(None, None, None),
    ];
    let report = summarize(&results, &objects);
    let o = &report.objects.values().next().unwrap().recall;
    // MSSD: 0.07 passes 9 of the 10 thresholds 0.05…0.50, 0.22 passes 6, the refused none.
    assert!((o.ar_mssd - (9.0 + 6.0) / 30.0).abs() < 1e-12, "{}", o.ar_mssd);
    // MSPD: 3.5 px passes all 10 of 5…50, 11 px passes 8.
    assert!((o.ar_mspd - (10.0 + 8.0) / 30.0).abs() < 1e-12, "{}", o.ar_mspd);
    // VSD over 10 τ × 10 θ: the first passes all 100; the second 8 θ at 5 τ and 0 at the rest.
    let ar_vsd = (100.0 + 40.0) / 300.0;
    assert!((o.ar_vsd.unwrap() - ar_vsd).abs() < 1e-12, "{:?}", o.ar_vsd);
    assert!((o.ar.unwrap() - (ar_vsd + 0.5 + 0.6) / 3.0).abs() < 1e-12);
    assert_eq!(&report.dataset, o, "one object: the dataset's recalls are its own");
    // An estimate without test depth leaves VSD, and so AR, undefined rather than failed.
    let no_depth = [result(Some(0.07), Some(7.0), None)];
    let no_depth = [SampleResult { estimate: Some(grasp_testbed::geometry::Pose::identity()), ..no_depth[0].clone() }];
    let r = summarize(&no_depth, &objects);
    assert_eq!((r.dataset.ar_vsd, r.dataset.ar), (None, None));
}

#[test]
fn vsd_is_scored_from_the_datasets_depth_and_bad_files_are_named() {
    use grasp_testbed::estimator::EstimatorConfig;
    use grasp_testbed::experiment::evaluate::{EstimatorPool, evaluate, summarize};
    let dir = tempfile::tempdir().unwrap();
    let ds = single_scene_two_objects(dir.path());
    let (samples, objects) = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).unwrap();
    assert!(samples.iter().all(|s| s.depth.len() == 1 && s.depth[0].is_some()), "depth/ is read");
    let pool = EstimatorPool::new(EstimatorConfig::default(), None);
    let results = evaluate(&samples, &objects, &pool, 1);
    for r in &results {
        let v = r.vsd.as_ref().expect("an estimate with test depth has a VSD");
        assert_eq!(v.len(), 10);
        // A larger tolerance never costs more.
        assert!(v.windows(2).all(|w| w[1] <= w[0]), "{v:?}");
    }
    let report = summarize(&results, &objects);
    let d = &report.dataset;
    let ar_vsd = d.ar_vsd.expect("AR_VSD with depth");
    assert!(ar_vsd > 0.5, "box and bottle from perfect masks: AR_VSD {ar_vsd}");
    assert!((d.ar.unwrap() - (ar_vsd + d.ar_mssd + d.ar_mspd) / 3.0).abs() < 1e-12);
    // A depth image of another size is named.
    let depth = ds.join("test/000001/depth/000000.png");
    image::GrayImage::new(8, 8).save(&depth).unwrap();
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().unwrap().to_string();
    assert!(e.contains("depth/000000.png") && e.contains("8×8"), "{e}");
    // Without depth/, the evaluation runs and VSD is left out.
    std::fs::remove_dir_all(ds.join("test/000001/depth")).unwrap();
    let (samples, _) = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).unwrap();
    assert!(samples.iter().all(|s| s.depth.iter().all(Option::is_none)));
    // A missing scene_camera.json is named.
    std::fs::remove_file(ds.join("test/000001/scene_camera.json")).unwrap();
    let e = load_bop(&ds, 1, None, None, true, &NoiseModel::perfect(), 0, None).err().unwrap().to_string();
    assert!(e.contains("scene_camera.json"), "{e}");
}
