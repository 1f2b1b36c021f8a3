//! The learned and ONNX segmenters: training, inference, model files, scenario keys, trials.

use std::path::Path;
use std::sync::Arc;

use grasp_testbed::experiment::seg_data::{FrameGenerator, Split};
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::segmentation::learned::train::{
    CHECKPOINT_DIR, TrainConfig, TrainSample, Trainer, constant_predictor_loss, mean_loss,
};
use grasp_testbed::segmentation::learned::{ClassMapModel, ClassMapSegmenter, LearnedModel, ModelError};
use grasp_testbed::segmentation::onnx::OnnxModel;
use grasp_testbed::segmentation::{FrameInput, Mask, Segmenter};
use prost::Message;
use rand::SeedableRng;
use tract_onnx::pb;

use super::common;

fn all_paper_objects_scene(scenario: &Scenario) -> Arc<grasp_testbed::sim::mujoco::Scene> {
    let objects = setup::build_objects(scenario).expect("paper objects");
    Arc::new(common::scene_with(scenario, objects))
}

const EPOCHS: usize = 6;

#[test]
fn a_tiny_network_trains_beats_a_constant_predictor_and_resumes_exactly() {
    let scenario = common::paper_scenario();
    let scene = all_paper_objects_scene(&scenario);
    let generator = FrameGenerator::new(&scenario, scene, 7);
    let classes = generator.classes();
    let n = classes.len() + 1;
    let frames = |split, count: u64| generator.frames(split, 0..count, None, &|| {}).frames;
    let to_samples = |f: &[grasp_testbed::experiment::seg_data::LabelledFrame]| -> Vec<TrainSample> {
        f.iter().map(|f| TrainSample::from_frame(&f.rgb, &f.labels, f.width, f.height, 4, n)).collect()
    };
    let training = to_samples(&frames(Split::Training, 24));
    let validation = to_samples(&frames(Split::Validation, 6));
    assert!(
        training
            .iter()
            .all(|s| s.target.len() == n * (s.width.next_multiple_of(8) / 2) * (s.height.next_multiple_of(8) / 2)),
        "targets on the padded output grid"
    );
    let config = tiny_frame_config(classes.clone(), EPOCHS);
    let mut straight = Trainer::new(config.clone()).unwrap();
    for _ in 0..EPOCHS {
        straight.train_epoch(&training, &validation, |_, _, _| {}).unwrap();
    }
    let after = mean_loss(straight.net(), &validation, n).unwrap();
    // Training starts from the constant predictor (the head's prior), so this is what it
    // learned from the images.
    let constant = constant_predictor_loss(&training, &validation, n);
    assert!(after < constant, "the network ({after}) beats the best constant predictor ({constant})");

    // All but one epoch, a checkpoint, then the last from the checkpoint: the same network.
    let dir = tempfile::tempdir().unwrap();
    let mut first = Trainer::new(config.clone()).unwrap();
    for _ in 0..EPOCHS - 1 {
        first.train_epoch(&training, &validation, |_, _, _| {}).unwrap();
    }
    first.save(dir.path(), serde_json::json!({})).unwrap();
    let mut resumed = Trainer::resume(dir.path(), &config).unwrap().expect("a checkpoint");
    assert_eq!(resumed.history.len(), EPOCHS - 1);
    resumed.train_epoch(&training, &validation, |_, _, _| {}).unwrap();
    let resumed_loss = mean_loss(resumed.net(), &validation, n).unwrap();
    assert!((resumed_loss - after).abs() < 1e-4 * after, "resumed {resumed_loss} against straight {after}");
    // A finished model without its checkpoint (as shipped) resumes with nothing to train;
    // asked for more epochs it is refused, not trained afresh over.
    let done = tempfile::tempdir().unwrap();
    resumed.save(done.path(), serde_json::json!({ "history": resumed.history })).unwrap();
    std::fs::remove_dir_all(done.path().join(CHECKPOINT_DIR)).unwrap();
    let finished = Trainer::resume(done.path(), &config).unwrap().expect("a finished model");
    assert_eq!(finished.history, resumed.history);
    assert_eq!(mean_loss(finished.net(), &validation, n).unwrap(), resumed_loss);
    let more = TrainConfig { epochs: EPOCHS + 1, ..config.clone() };
    let err = Trainer::resume(done.path(), &more).unwrap_err().to_string();
    assert!(err.contains("model.json") && err.contains("no checkpoint/"), "{err}");
    // Other settings than the checkpoint's are refused, naming the file.
    let other = TrainConfig { base_channels: 6, ..config };
    let err = Trainer::resume(dir.path(), &other).unwrap_err().to_string();
    assert!(err.contains("state.json") && err.contains("other settings"), "{err}");
    // The saved model loads and gives maps of the frame's grid.
    let model = LearnedModel::load(dir.path()).unwrap();
    let f = &frames(Split::Validation, 1)[0];
    let maps = model.class_maps(&f.rgb, f.width, f.height).unwrap();
    assert_eq!((maps.width, maps.height, maps.classes, maps.scale), (128, 92, n, 8.0));
}

#[test]
fn a_tiny_crop_refiner_trains_beats_a_constant_predictor_and_loads_beside_its_network() {
    use grasp_testbed::segmentation::learned::refine::{REFINER_DIR, REFINER_INPUTS, refiner_samples};
    let scenario = common::paper_scenario();
    let scene = all_paper_objects_scene(&scenario);
    let generator = FrameGenerator::new(&scenario, scene, 8);
    let side = 32;
    let crops = |split, count: u64, seed: u64| -> Vec<TrainSample> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        generator
            .frames(split, 0..count, None, &|| {})
            .frames
            .iter()
            .flat_map(|f| refiner_samples(&f.rgb, &f.labels, f.width, f.height, &f.placed, 8, side, 2, &mut rng))
            .collect()
    };
    let training = crops(Split::Training, 16, 1);
    let validation = crops(Split::Validation, 4, 2);
    assert!(training.len() >= 16 && !validation.is_empty(), "{} crops", training.len());
    for s in &training {
        assert_eq!((s.width, s.height, s.planes()), (side, side, REFINER_INPUTS));
        assert_eq!(s.target.len(), 2 * (side / 2) * (side / 2));
    }
    let config = TrainConfig {
        classes: vec!["object".into()],
        base_channels: 4,
        input_channels: REFINER_INPUTS,
        input_scale: 1,
        frame_size: [side, side],
        epochs: EPOCHS,
        batch: 8,
        learning_rate: 3e-3,
        crop: 0,
        seed: 5,
    };
    let mut refiner = Trainer::new(config).unwrap();
    let constant = constant_predictor_loss(&training, &validation, 2);
    for _ in 0..EPOCHS {
        refiner.train_epoch(&training, &validation, |_, _, _| {}).unwrap();
    }
    let after = mean_loss(refiner.net(), &validation, 2).unwrap();
    assert!(after < constant, "the refiner ({after}) beats the best constant predictor ({constant})");

    // Saved beside a frame network, it loads with it.
    let dir = tempfile::tempdir().unwrap();
    Trainer::new(tiny_frame_config(generator.classes(), 1)).unwrap().save(dir.path(), serde_json::json!({})).unwrap();
    assert!(LearnedModel::load(dir.path()).unwrap().refiner().is_none());
    refiner.save(&dir.path().join(REFINER_DIR), serde_json::json!({})).unwrap();
    let model = LearnedModel::load(dir.path()).unwrap();
    assert_eq!(model.refiner().map(|r| r.input_side()), Some(side));
    // A refiner folder is not a frame's segmenter, and a frame's network is not a refiner.
    let as_frame_model = LearnedModel::load(&dir.path().join(REFINER_DIR)).unwrap();
    let err = as_frame_model.class_maps(&[0; 3 * 64 * 64], 64, 64).unwrap_err().to_string();
    assert!(err.contains("refiner") && err.contains("model.json"), "{err}");
    std::fs::remove_dir_all(dir.path().join(REFINER_DIR)).unwrap();
    Trainer::new(TrainConfig { epochs: 1, ..refiner.config.clone() })
        .unwrap()
        .save(&dir.path().join(REFINER_DIR), serde_json::json!({}))
        .unwrap();
    let card_path = dir.path().join(REFINER_DIR).join("model.json");
    let card = std::fs::read_to_string(&card_path).unwrap().replace("\"object\"", "\"cup\"");
    std::fs::write(&card_path, card).unwrap();
    let err = LearnedModel::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("refiner/model.json") && err.contains("not a crop refiner"), "{err}");
}

#[test]
fn the_scene_check_shows_each_object_alone_as_a_trial_does_and_flags_what_a_model_misses() {
    use grasp_testbed::experiment::train_seg::{scene_check, scene_warnings};
    use grasp_testbed::render::raster::Outputs;
    use grasp_testbed::sim::Physics;
    let scenario = common::paper_scenario();
    let scene = all_paper_objects_scene(&scenario);
    let generator = FrameGenerator::new(&scenario, scene.clone(), 3);
    let mut sim = grasp_testbed::sim::mujoco::Sim::new(scene.clone());
    let spoon = 1;
    let frames = generator.scene_frames(&mut sim, spoon, 0).unwrap();
    assert_eq!(frames.len(), 2, "one frame per camera");
    let gap = sim.object_min_z(spoon) - sim.table_top_z();
    assert!(gap.abs() < 0.003, "the spoon rests on the table: lowest point {gap} m off it");
    // The scenario's own look, nothing randomised: what a trial's renderer gives in this state.
    let renderer = scene.renderer();
    for (c, f) in frames.iter().enumerate() {
        let plain = renderer.render_with(&sim, &sim.camera(c), Outputs { rgb: true });
        assert!(f.rgb == plain.rgb.unwrap(), "camera {}: the trial's image", c + 1);
        assert_eq!(f.placed, [2]);
        assert!(f.labels.contains(&2) && f.labels.iter().all(|&l| l == 0 || l == 2), "the spoon alone");
    }
    assert_eq!(generator.scene_frames(&mut sim, spoon, 0).unwrap(), frames, "the same placement again");
    assert_ne!(generator.scene_frames(&mut sim, spoon, 1).unwrap(), frames, "another placement");
    // The check's frames, per camera, are placement by placement and object by object.
    let (per_camera, skipped) = generator.scene_check_frames(2, None);
    assert!(skipped.is_empty(), "{skipped:?}");
    assert_eq!(per_camera.iter().map(Vec::len).collect::<Vec<_>>(), [10, 10]);
    for k in [1, 7] {
        let expected = generator.scene_frames(&mut sim, k % 5, (k / 5) as u64).unwrap();
        for (c, frame) in expected.iter().enumerate() {
            assert!(per_camera[c][k] == *frame, "camera {}, frame {k}", c + 1);
        }
    }

    // The shipped model finds the objects the trials find; an untrained network finds none,
    // and each object and camera is named.
    let shipped = LearnedModel::load(&common::repo().join("models/segmentation/paper")).unwrap();
    let (check, skipped) = scene_check(&shipped, &generator, 1, None);
    assert!(skipped.is_empty(), "{skipped:?}");
    assert_eq!(check.iter().map(|c| c.camera).collect::<Vec<_>>(), [1, 2]);
    for cam in &check {
        assert_eq!(cam.scores.len(), 5);
        // Not the spoon: one placement of a thin object can be lost (its camera-1 mean is 0.969
        // over ten, README).
        for s in cam.scores.iter().filter(|s| s.object != "spoon") {
            assert!(s.frames == 1 && s.mean_iou > 0.9, "camera {}: {s:?}", cam.camera);
        }
    }
    assert!(scene_warnings(&check).iter().all(|w| w.starts_with("spoon")), "{:?}", scene_warnings(&check));
    let dir = tempfile::tempdir().unwrap();
    Trainer::new(tiny_frame_config(generator.classes(), 1)).unwrap().save(dir.path(), serde_json::json!({})).unwrap();
    let untrained = LearnedModel::load(dir.path()).unwrap();
    let (check, _) = scene_check(&untrained, &generator, 1, None);
    let warnings = scene_warnings(&check);
    assert_eq!(warnings.len(), 10, "five objects, two cameras: {warnings:?}");
    assert!(
        warnings.iter().any(|w| w.starts_with("box in camera 2: 1 of 1 frames without a mask on it (")),
        "{warnings:?}"
    );
}

#[test]
fn free_frames_float_their_objects_in_view_and_leave_the_validation_frames_alone() {
    use grasp_testbed::sim::Physics;
    let scenario = common::paper_scenario();
    let scene = all_paper_objects_scene(&scenario);
    let resting = FrameGenerator::new(&scenario, scene.clone(), 9);
    let free = FrameGenerator::new(&scenario, scene.clone(), 9).with_free_fraction(1.0);
    let mut sim = grasp_testbed::sim::mujoco::Sim::new(scene);
    let table = sim.table_top_z();
    let lowest = |sim: &grasp_testbed::sim::mujoco::Sim, placed: &[u8]| {
        placed.iter().map(|&c| sim.object_min_z(c as usize - 1)).fold(f64::INFINITY, f64::min)
    };
    for index in 0..3 {
        let f = free.frame(&mut sim, Split::Training, index).unwrap();
        let gap = lowest(&sim, &f.placed) - table;
        // free_pose keeps every hull vertex 5 mm above the table's plane.
        assert!(gap > 0.004, "frame {index}: lowest point {gap} m above the table");
        for &c in &f.placed {
            assert!(f.labels.contains(&c), "frame {index}: class {c} placed but not seen");
        }
        let r = resting.frame(&mut sim, Split::Training, index).unwrap();
        let gap = lowest(&sim, &r.placed) - table;
        assert!(gap.abs() < 0.003, "frame {index}: a resting object {gap} m off the table");
        let (a, b) = (
            resting.frame(&mut sim, Split::Validation, index).unwrap(),
            free.frame(&mut sim, Split::Validation, index).unwrap(),
        );
        assert!(a.rgb == b.rgb && a.labels == b.labels, "validation frame {index} depends on the free share");
    }
}

/// The tiny frame network the training tests train: 4 base channels, 1024 × 736 frames.
fn tiny_frame_config(classes: Vec<String>, epochs: usize) -> TrainConfig {
    TrainConfig {
        classes,
        base_channels: 4,
        input_channels: 3,
        input_scale: 4,
        frame_size: [1024, 736],
        epochs,
        batch: 4,
        learning_rate: 3e-3,
        crop: 96,
        seed: 3,
    }
}

/// A 1024 × 736 frame of a magenta disc on grey, and its mask.
fn magenta_disc_frame() -> (Vec<u8>, Mask) {
    let (w, h) = (1024usize, 736usize);
    let truth = Mask::from_fn(w, h, |x, y| (x as f64 - 500.3).hypot(y as f64 - 371.8) <= 83.4);
    let rgb = truth.data.iter().flat_map(|&on| if on { [230u8, 20, 230] } else { [110, 112, 115] }).collect();
    (rgb, truth)
}

/// A dimension: its size, or (0) a named free one.
fn dim(v: i64, name: &str) -> pb::tensor_shape_proto::Dimension {
    use pb::tensor_shape_proto::dimension::Value;
    let value = if v > 0 { Value::DimValue(v) } else { Value::DimParam(name.into()) };
    pb::tensor_shape_proto::Dimension { value: Some(value), ..Default::default() }
}

/// A float tensor value; `dims` empty leaves its shape undeclared, a 0 is a free dimension.
fn tensor_value(name: &str, dims: &[i64]) -> pb::ValueInfoProto {
    let names = ["N", "C", "H", "W"];
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: 1,
                shape: (!dims.is_empty())
                    .then(|| pb::TensorShapeProto { dim: dims.iter().zip(names).map(|(&d, n)| dim(d, n)).collect() }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: 7, ints: v.to_vec(), ..Default::default() }
}

/// A two-class ONNX network: a 4×4 average pool, then a 1×1 convolution whose object score
/// is 10·(R + B − 2G) − 12 (saturated magenta, which nothing in the testbed's scene is) against a background score of 0. `metadata` are its
/// `metadata_props`; `input` its input's dims (0: free).
fn magenta_detector(metadata: &[(&str, &str)], input: &[i64]) -> Vec<u8> {
    let weights = pb::TensorProto {
        name: "w".into(),
        dims: vec![2, 3, 1, 1],
        data_type: 1,
        float_data: vec![0.0, 0.0, 0.0, 10.0, -20.0, 10.0],
        ..Default::default()
    };
    let bias = pb::TensorProto {
        name: "b".into(),
        dims: vec![2],
        data_type: 1,
        float_data: vec![0.0, -12.0],
        ..Default::default()
    };
    let pool = pb::NodeProto {
        input: vec!["image".into()],
        output: vec!["pooled".into()],
        op_type: "AveragePool".into(),
        attribute: vec![ints("kernel_shape", &[4, 4]), ints("strides", &[4, 4])],
        ..Default::default()
    };
    let conv = pb::NodeProto {
        input: vec!["pooled".into(), "w".into(), "b".into()],
        output: vec!["scores".into()],
        op_type: "Conv".into(),
        attribute: vec![ints("kernel_shape", &[1, 1])],
        ..Default::default()
    };
    let model = pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: 13 }],
        graph: Some(pb::GraphProto {
            node: vec![pool, conv],
            name: "red".into(),
            initializer: vec![weights, bias],
            input: vec![tensor_value("image", input)],
            output: vec![tensor_value("scores", &[])],
            ..Default::default()
        }),
        metadata_props: metadata
            .iter()
            .map(|(k, v)| pb::StringStringEntryProto { key: k.to_string(), value: v.to_string() })
            .collect(),
        ..Default::default()
    };
    model.encode_to_vec()
}

/// A one-box scenario in `dir` whose segmenter is the ONNX file `onnx`.
fn box_scenario_with_onnx(dir: &Path, onnx: &Path) -> Scenario {
    let path = dir.join("s.toml");
    let text = format!(
        "name = \"s\"\nseed = 1\ntrials_per_object = 1\nobjects = [\"box\"]\n[perception]\nsegmenter = \"onnx\"\nsegmenter_model = \"{}\"\n",
        onnx.display()
    );
    std::fs::write(&path, text).unwrap();
    Scenario::load(&path).unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn an_onnx_network_built_here_segments_through_the_contract() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, truth) = magenta_disc_frame();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for (file, meta, input) in [
        ("fixed.onnx", vec![("grasp_testbed.classes", "disc")], vec![1i64, 3, 736, 1024]),
        // Dynamic sides, a half-resolution input.
        ("dynamic.onnx", vec![("grasp_testbed.classes", "disc"), ("grasp_testbed.input_scale", "2")], vec![1, 3, 0, 0]),
    ] {
        let path = write(dir.path(), file, &magenta_detector(&meta, &input));
        let model = Arc::new(OnnxModel::load(&path).unwrap());
        assert_eq!(model.classes(), ["disc".to_string()]);
        let segmenter = ClassMapSegmenter::new(model.clone(), &["disc"], "onnx").unwrap();
        let frame =
            FrameInput { camera: 0, width: 1024, height: 736, rgb: Some(&rgb), depth: None, ids: None, shown: None };
        let found = segmenter.segment(&frame, 1, &mut rng).unwrap().remove(0).expect("the disc is found");
        let iou = found.mask.iou(&truth).unwrap();
        let boundary = grasp_testbed::segmentation::postprocess::boundary_error_px(&found.mask, &truth).unwrap();
        assert!(iou > 0.98 && boundary < 1.0, "{file}: IoU {iou}, boundary {boundary} px");
        assert!(found.score > 0.8, "{file}: confidence {}", found.score);
        // A frame with nothing magenta: not found, never a panic.
        let grey = vec![110u8; rgb.len()];
        let frame = FrameInput { rgb: Some(&grey), ..frame };
        let err = segmenter.segment(&frame, 1, &mut rng).unwrap().remove(0).unwrap_err().to_string();
        assert!(err.contains("no pixel of 'disc'"), "{err}");
        // The wrong channel count.
        let frame = FrameInput { rgb: Some(&grey[..grey.len() / 3 * 2]), ..frame };
        assert!(segmenter.segment(&frame, 1, &mut rng).is_err());
    }
    // A frame of another size than a fixed-size model takes.
    let path = dir.path().join("fixed.onnx");
    let model = OnnxModel::load(&path).unwrap();
    let big = vec![0u8; 3 * 1280 * 960];
    let err = model.class_maps(&big, 1280, 960).unwrap_err().to_string();
    assert!(err.contains("fixed.onnx") && err.contains("1024×736"), "{err}");
}

#[test]
fn bad_segmentation_models_are_errors_that_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let expect = |r: Result<OnnxModel, ModelError>, file: &str, words: &str| {
        let err = r.expect_err("a bad model").to_string();
        assert!(err.contains(file) && err.contains(words), "{err}");
    };
    expect(OnnxModel::load(&dir.path().join("absent.onnx")), "absent.onnx", "cannot read");
    expect(OnnxModel::load(&write(dir.path(), "junk.onnx", b"not a protobuf at all")), "junk.onnx", "ONNX");
    let unnamed = write(dir.path(), "unnamed.onnx", &magenta_detector(&[], &[1, 3, 736, 1024]));
    expect(OnnxModel::load(&unnamed), "unnamed.onnx", "grasp_testbed.classes");
    let bad_output = write(
        dir.path(),
        "output.onnx",
        &magenta_detector(&[("grasp_testbed.classes", "a"), ("grasp_testbed.output", "odds")], &[1, 3, 0, 0]),
    );
    expect(OnnxModel::load(&bad_output), "output.onnx", "logits, probabilities");

    let learned = |p: &Path| LearnedModel::load(p).expect_err("a bad model").to_string();
    let err = learned(&dir.path().join("nothing"));
    assert!(err.contains("model.json") && err.contains("cannot read"), "{err}");
    let folder = dir.path().join("m");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::write(folder.join("model.json"), "{\"format\": 1}").unwrap();
    let err = learned(&folder);
    assert!(err.contains("model.json") && err.contains("not a model card"), "{err}");
    let card = serde_json::json!({"format": 1, "classes": ["box"], "base_channels": 4, "input_scale": 4, "frame_size": [1024, 736]});
    std::fs::write(folder.join("model.json"), card.to_string()).unwrap();
    let err = learned(&folder);
    assert!(err.contains("weights.safetensors") && err.contains("cannot read"), "{err}");
    std::fs::write(folder.join("weights.safetensors"), b"garbage").unwrap();
    let err = learned(&folder);
    assert!(err.contains("weights.safetensors") && err.contains("safetensors"), "{err}");

    // A model for other objects than the scenario's.
    let onnx =
        write(dir.path(), "magenta.onnx", &magenta_detector(&[("grasp_testbed.classes", "disc")], &[1, 3, 0, 0]));
    let scenario = box_scenario_with_onnx(dir.path(), &onnx);
    let err = setup::load_segmentation_model(&scenario).err().expect("the model lacks the box").to_string();
    assert!(err.contains("magenta.onnx") && err.contains("'box'") && err.contains("disc"), "{err}");
}

#[test]
fn segmenter_keys_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let load = |perception: &str| {
        let p = dir.path().join("s.toml");
        std::fs::write(
            &p,
            format!("name = \"s\"\nseed = 1\ntrials_per_object = 1\nobjects = [\"box\"]\n[perception]\n{perception}\n"),
        )
        .unwrap();
        Scenario::load(&p).map(|_| ()).map_err(|e| e.to_string())
    };
    let err = load("segmenter = \"magic\"").unwrap_err();
    assert!(err.contains("perception.segmenter") && err.contains("ground_truth, learned, onnx"), "{err}");
    let err = load("segmenter = \"learned\"").unwrap_err();
    assert!(err.contains("perception.segmenter_model") && err.contains("required"), "{err}");
    let err = load("segmenter_model = \"m\"").unwrap_err();
    assert!(err.contains("perception.segmenter_model") && err.contains("only read"), "{err}");
    let err = load("segmenter = \"onnx\"\nsegmenter_model = \"m.onnx\"\nnoise = \"realistic\"").unwrap_err();
    assert!(err.contains("perception.noise"), "{err}");
    assert!(load("segmenter = \"learned\"\nsegmenter_model = \"m\"").is_ok(), "the model is read when a run starts");
}

#[test]
fn a_frame_where_the_network_finds_nothing_fails_the_trial_as_perception_failed() {
    let dir = tempfile::tempdir().unwrap();
    // Nothing in the testbed's scene is saturated magenta, so this network finds no box.
    let onnx = write(dir.path(), "magenta.onnx", &magenta_detector(&[("grasp_testbed.classes", "box")], &[1, 3, 0, 0]));
    let scenario = box_scenario_with_onnx(dir.path(), &onnx);
    let opts = grasp_testbed::experiment::run::RunOptions {
        perception: Some(grasp_testbed::experiment::trial::PerceptionMode::Estimated),
        ..Default::default()
    };
    let records = grasp_testbed::experiment::run::run(&scenario, &common::repo().join("models"), &opts).unwrap();
    let r = &records[0];
    assert!(!r.success);
    assert_eq!(r.reason.as_deref(), Some("perception_failed"), "{r:?}");
    assert!(r.detail.as_deref().unwrap_or("").contains("no pixel of 'box'"), "{:?}", r.detail);
    assert_eq!(r.segmentation.len(), 2);
    assert!(r.segmentation.iter().all(|c| c.segmenter == "onnx" && c.iou.is_none()));
}

#[test]
fn a_bop_models_folder_gives_coloured_objects_to_train_on() {
    use grasp_testbed::experiment::scenario::paper_rig;
    use grasp_testbed::experiment::train_seg::bop_model_objects;
    use grasp_testbed::geometry::Pose;
    use grasp_testbed::models::ObjectModel;
    use grasp_testbed::render::raster::{DrawItem, Lighting, Outputs, RenderMesh, rasterize};

    // A BOP dataset with one 60 × 50 × 40 mm block, red on top and blue below, in millimetres.
    let dataset = tempfile::tempdir().unwrap();
    let models = dataset.path().join("models");
    std::fs::create_dir(&models).unwrap();
    let mut block = grasp_testbed::models::procedural::cuboid([0.06, 0.05, 0.04]);
    block.colors = Some(block.vertices.iter().map(|v| if v.z > 0.0 { [220, 30, 30] } else { [30, 30, 220] }).collect());
    block.write_ply(&models.join("obj_000001.ply"), 1000.0).unwrap();
    let info = serde_json::json!({"1": {"diameter": 87.7, "min_x": -30.0, "min_y": -25.0, "min_z": -20.0,
        "size_x": 60.0, "size_y": 50.0, "size_z": 40.0}});
    std::fs::write(models.join("models_info.json"), info.to_string()).unwrap();
    std::fs::write(dataset.path().join("dataset_info.json"), r#"{"objects": {"1": "two_tone"}}"#).unwrap();

    let specs = bop_model_objects(&models).unwrap();
    assert_eq!(specs.len(), 1);
    assert_eq!(specs[0].name, "two_tone", "named as the dataset names it, as eval --dataset does");
    let object = ObjectModel::build(&specs[0]).unwrap();
    let (lo, hi) = object.mesh.bounds();
    assert!(((hi - lo) - nalgebra::Vector3::new(0.06, 0.05, 0.04)).norm() < 1e-6, "millimetres to metres");
    assert!(object.mesh.colors.is_some(), "the PLY's vertex colours reach the object");

    // Rendered from a paper camera (it looks down on the table), the block shows its red top.
    let mesh = RenderMesh::from(&object.mesh);
    let item = DrawItem { mesh: &mesh, world_from_local: Pose::translation(0.0, 0.0, 0.1), seg_id: 1, color: [1.0; 3] };
    let frame = rasterize(&paper_rig()[0].camera(), &[item], &Lighting::default(), Outputs { rgb: true });
    let rgb = frame.rgb.as_ref().unwrap();
    let (mut sum, mut n) = ([0u64; 3], 0u64);
    for (i, _) in frame.seg.iter().enumerate().filter(|(_, s)| **s == 1) {
        for k in 0..3 {
            sum[k] += rgb[3 * i + k] as u64;
        }
        n += 1;
    }
    assert!(n > 200, "{n} pixels of the block");
    assert!(sum[0] > 2 * sum[1] && sum[0] > sum[2], "mean colour {:?} is red-dominant", sum.map(|c| c / n));

    // Bad folders name the file.
    let empty = tempfile::tempdir().unwrap();
    let err = bop_model_objects(empty.path()).unwrap_err().to_string();
    assert!(err.contains("models_info.json"), "{err}");
    let info2 = serde_json::json!({"1": info["1"], "2": info["1"]});
    std::fs::write(models.join("models_info.json"), info2.to_string()).unwrap();
    let err = bop_model_objects(&models).unwrap_err().to_string();
    assert!(err.contains("obj_000002.ply"), "{err}");
}

#[test]
fn the_shipped_weights_segment_the_paper_scene_from_rgb() {
    use grasp_testbed::experiment::run::{RunOptions, run};
    use grasp_testbed::experiment::scenario::Override;
    use grasp_testbed::experiment::trial::PerceptionMode;

    let folder = common::repo().join("models/segmentation/paper");
    let model = LearnedModel::load(&folder).expect("the shipped model loads");
    assert_eq!(model.card.classes, ["box", "spoon", "bottle", "cup", "plate"], "the paper's five objects");
    assert!(model.refiner().is_some(), "the shipped model has its crop refiner");
    // The mean over both cameras of the mask's IoU against the renderer's, in the trial's own
    // RGB frames: above 0.9 for every object (0.976–1.000 over 50 trials each; README, "From
    // RGB to pose"), the spoon included, which the frame network alone misses (0.05–0.08).
    let sets = ["perception.segmenter=learned", "perception.segmenter_model=../models/segmentation/paper"];
    let overrides: Vec<Override> = sets.iter().map(|s| Override::parse(s).unwrap()).collect();
    let scenario = Scenario::load_with(&common::repo().join("scenarios/paper.toml"), &overrides).unwrap();
    let opts = RunOptions {
        trials_per_object: Some(1),
        perception: Some(PerceptionMode::Estimated),
        seed: Some(2026),
        ..Default::default()
    };
    let records = run(&scenario, &common::repo().join("models"), &opts).unwrap();
    assert_eq!(records.len(), 5);
    for r in &records {
        assert_eq!(r.segmentation.len(), 2, "{}: both cameras", r.object);
        assert!(r.segmentation.iter().all(|c| c.segmenter == "learned"));
        let ious: Vec<f64> = r.segmentation.iter().map(|c| c.iou.unwrap_or(0.0)).collect();
        let mean = ious.iter().sum::<f64>() / 2.0;
        assert!(mean > 0.9, "{}: IoU {ious:.3?}", r.object);
    }
}
