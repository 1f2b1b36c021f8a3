//! Issue 4: the pose estimator, stage by stage and end to end.

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use grasp_testbed::estimator::location::{depth_from_area, paper_pose, perspective_correction};
use grasp_testbed::estimator::matching::{circular_correlation, match_templates};
use grasp_testbed::estimator::shape::shape_of;
use grasp_testbed::estimator::templates::template_pose;
use grasp_testbed::estimator::{
    CameraView, Detail, EstimateError, Estimator, EstimatorConfig, EstimatorModel, Method, TemplateSet,
};
use grasp_testbed::experiment::evaluate::{EstimatorPool, evaluate, scene_objects, summarize, synthetic_samples};
use grasp_testbed::experiment::scenario::paper_rig;
use grasp_testbed::geometry::{Camera, Pose, TriMesh};
use grasp_testbed::metrics::mssd;
use grasp_testbed::models::{ObjectModel, PaperObject, Symmetries};
use grasp_testbed::render::silhouette::silhouette;
use grasp_testbed::segmentation::{Mask, NoiseModel};
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

use crate::common::*;

fn model(obj: PaperObject) -> EstimatorModel {
    EstimatorModel::from_object(&ObjectModel::build(&grasp_testbed::models::object::ObjectSpec::paper(obj)).unwrap())
}

fn cam1() -> Camera {
    paper_rig()[0].camera()
}

/// The full-image mask of `model` at `cam_from_model`.
fn render_mask(cam: &Camera, m: &EstimatorModel, cam_from_model: &Pose) -> Mask {
    let sil = silhouette(cam, &m.mesh, cam_from_model, false, 0);
    Mask::from_fn(cam.width as usize, cam.height as usize, |x, y| sil.contains(x as i32, y as i32))
}

#[test]
fn in_plane_rotation_is_recovered_within_one_sample() {
    let m = model(PaperObject::Cup);
    let cam = cam1();
    let set = TemplateSet::build(&m, &cam, Default::default());
    let n = set.params.samples;
    for (view, theta) in [(17usize, 0.7f64), (60, 2.9), (133, 5.0)] {
        let t = &set.templates[view];
        let pose = template_pose(&m, &t.view, set.params.distance);
        // Turn the object about the optical axis (through its centre) by θ.
        let c = (pose * m.center).coords;
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
        let turned = Pose::from_parts(Translation3::from(c - r * c), r) * pose;
        let mask = render_mask(&cam, &m, &turned);
        let shape = shape_of(&mask, 0, 0, n).unwrap();
        let corr = circular_correlation(&shape.signature, &t_spectrum(&set, view));
        let best = (0..n).max_by(|&a, &b| corr[a].total_cmp(&corr[b])).unwrap();
        let expected = theta / std::f64::consts::TAU * n as f64;
        let diff = ((best as f64 - expected).rem_euclid(n as f64)).min((expected - best as f64).rem_euclid(n as f64));
        assert!(diff <= 1.0, "view {view}: shift {best}, expected {expected:.1}");
        assert!(corr[best] > 0.97, "correlation {}", corr[best]);
    }
}

fn t_spectrum(set: &TemplateSet, view: usize) -> Vec<rustfft::num_complex::Complex<f64>> {
    // The template's conjugate spectrum, recomputed from its public signature.
    let mut buf: Vec<_> =
        set.templates[view].signature.iter().map(|&x| rustfft::num_complex::Complex::new(x, 0.0)).collect();
    rustfft::FftPlanner::new().plan_fft_forward(buf.len()).process(&mut buf);
    buf.into_iter().map(|c| c.conj()).collect()
}

#[test]
fn depth_from_area_ratio_on_rendered_views() {
    let m = model(PaperObject::Bottle);
    let cam = cam1();
    let set = TemplateSet::build(&m, &cam, Default::default());
    for view in [5usize, 80, 150] {
        let t = &set.templates[view];
        for d in [0.6, 1.0, 1.4] {
            let mask = render_mask(&cam, &m, &template_pose(&m, &t.view, d));
            let z = depth_from_area(mask.area() as f64, t.area, set.params.distance);
            assert!((z - d).abs() < 0.015 * d, "view {view}: depth {z} vs {d}");
        }
    }
}

#[test]
fn perspective_correction_for_an_off_axis_object() {
    let m = model(PaperObject::Box);
    let cam = cam1();
    let set = TemplateSet::build(&m, &cam, Default::default());
    let t = &set.templates[40];
    // The true pose: the template view turned onto a ray 30° off the optical axis.
    let ray = Vector3::new(0.45, -0.3, 1.0).normalize();
    let rc = perspective_correction(&ray);
    assert!((rc * Vector3::z() - ray).norm() < 1e-12, "R_c takes the optical axis onto the ray");
    let rotation = rc * t.view.rotation;
    let centre = ray * 0.9;
    let truth = Pose::from_parts(Translation3::from(centre - rotation * m.center.coords), rotation);
    let mask = render_mask(&cam, &m, &truth);
    let shape = shape_of(&mask, 0, 0, set.params.samples).unwrap();
    // Matching finds the same view with no in-plane turn; the paper's pose then carries R_c.
    let best = match_templates(&shape.signature, &set).into_iter().find(|mm| mm.template == 40).unwrap();
    let theta3 = if best.theta3 > std::f64::consts::PI { best.theta3 - std::f64::consts::TAU } else { best.theta3 };
    // Perspective distorts the off-axis image a little, so θ3 is off by a few degrees.
    assert!(theta3.abs() < 0.1, "θ3 = {theta3}");
    let est = paper_pose(&m, &cam, &set.params, t, best.theta3, shape.area, shape.centroid);
    let err_with = est.rotation.angle_to(&truth.rotation).to_degrees();
    let without = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), best.theta3) * t.view.rotation;
    let err_without = without.angle_to(&truth.rotation).to_degrees();
    assert!(err_with < 6.0, "with R_c the rotation error is {err_with}°");
    assert!(err_without > 25.0, "without R_c it would be {err_without}° (the ray's angle, ~31°)");
}

fn samples_for(
    objects: &[&str],
    per_object: usize,
    noise: &NoiseModel,
) -> (Vec<grasp_testbed::experiment::evaluate::Sample>, Arc<grasp_testbed::sim::Scene>) {
    let scenario = paper_scenario();
    let objs = objects.iter().map(|n| paper_scene(n).spec.objects[0].0.clone()).collect();
    let scene = Arc::new(scene_with(&scenario, objs));
    (
        synthetic_samples(
            &scene,
            per_object,
            3,
            &grasp_testbed::segmentation::GroundTruthSegmenter { noise: noise.clone() },
        )
        .unwrap(),
        scene,
    )
}

#[test]
fn refined_two_cameras_end_to_end_for_each_object() {
    let (samples, scene) = samples_for(&["box", "spoon", "bottle", "cup", "plate"], 6, &NoiseModel::perfect());
    let objects = scene_objects(&scene);
    let pool = EstimatorPool::new(EstimatorConfig::default(), None);
    let results = evaluate(&samples, &objects, &pool, 2);
    let report = summarize(&results, &objects);
    for (name, s) in &report.objects {
        assert_eq!(s.refused, 0, "{name}");
        assert_eq!(s.success_10, 1.0, "{name}: ADD-S < 10 % D in {} of {}", s.success_10, s.n);
        let te = s.median_te_m.expect("estimates");
        assert!(te < 0.005, "{name}: median translation error {te} m");
    }
    // The handle and the bowl come out the right way round (symmetry-aware MSSD).
    assert!(report.objects["cup"].mssd_success_10 >= 5.0 / 6.0, "cup MSSD {}", report.objects["cup"].mssd_success_10);
    assert!(
        report.objects["spoon"].mssd_success_10 >= 5.0 / 6.0,
        "spoon MSSD {}",
        report.objects["spoon"].mssd_success_10
    );
}

#[test]
fn paper_method_is_a_working_baseline() {
    let (samples, scene) = samples_for(&["bottle", "cup"], 8, &NoiseModel::perfect());
    let objects = scene_objects(&scene);
    let pool = EstimatorPool::new(EstimatorConfig { method: Method::Paper, ..Default::default() }, None);
    for cams in [1, 2] {
        let report = summarize(&evaluate(&samples, &objects, &pool, cams), &objects);
        // The paper reports 100 % (bottle) and 75 % (cup) at 15 % D.
        assert!(
            report.objects["bottle"].success_15 >= 0.75,
            "{cams} cam(s): bottle {}",
            report.objects["bottle"].success_15
        );
        assert!(report.objects["cup"].success_15 >= 0.6, "{cams} cam(s): cup {}", report.objects["cup"].success_15);
    }
}

#[test]
fn realistic_segmentation_noise_keeps_refined_accurate() {
    let (samples, scene) = samples_for(&["bottle", "cup", "box"], 6, &NoiseModel::realistic());
    let objects = scene_objects(&scene);
    let pool = EstimatorPool::new(EstimatorConfig::default(), None);
    let report = summarize(&evaluate(&samples, &objects, &pool, 2), &objects);
    for (name, s) in &report.objects {
        assert!(s.success_10 >= 5.0 / 6.0, "{name}: {}", s.success_10);
    }
}

#[test]
fn bad_masks_are_errors_or_flagged() {
    let m = model(PaperObject::Bottle);
    let cam = cam1();
    let est = Estimator::new(m.clone(), &cam, EstimatorConfig::default(), None).unwrap();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let view = |mask: &Mask| est.estimate(&[CameraView { camera: &cam, mask }]);
    assert!(matches!(view(&Mask::empty(w, h)), Err(EstimateError::EmptyMask { camera: 0 })));
    let tiny = Mask::from_fn(w, h, |x, y| (500..504).contains(&x) && (300..304).contains(&y));
    assert!(matches!(view(&tiny), Err(EstimateError::SegmentTooSmall { .. })));
    let huge = Mask::from_fn(w, h, |x, _| x > 10);
    assert!(matches!(view(&huge), Err(EstimateError::SegmentTooLarge { .. })));
    let wrong_size = Mask::empty(w / 2, h);
    assert!(matches!(view(&wrong_size), Err(EstimateError::MaskSize { .. })));
    // A real silhouette plus a second blob: estimated, flagged.
    let pose = Pose::from_parts(Translation3::new(0.0, 0.0, 0.9), UnitQuaternion::from_euler_angles(1.2, 0.3, 0.5));
    let good = render_mask(&cam, &m, &pose);
    let mut two = good.clone();
    for y in 100..130 {
        for x in 100..130 {
            two.set(x, y, true);
        }
    }
    let e = view(&two).unwrap();
    assert!(e.low_confidence.iter().any(|f| f.contains("blobs")), "{:?}", e.low_confidence);
    // Cut by the image border: flagged.
    let edge_pose = Pose::from_parts(Translation3::new(-1.0, 0.0, 0.9), pose.rotation);
    let cut = render_mask(&cam, &m, &edge_pose);
    assert!(cut.touches_border() && cut.area() > 100);
    let e = view(&cut).unwrap();
    assert!(e.low_confidence.iter().any(|f| f.contains("border")), "{:?}", e.low_confidence);
    // Other intrinsics than the templates were made for: the mask is resampled into the
    // templates' grid, so a camera with another focal length and principal point that really
    // took the mask gives the same pose; one 3× the focal length is refused.
    let mut other = cam.clone();
    other.k[(0, 0)] *= 1.1;
    other.k[(1, 1)] *= 1.08;
    other.k[(0, 2)] += 7.0;
    let seen_by_other = render_mask(&other, &m, &pose);
    let e = est.estimate(&[CameraView { camera: &other, mask: &seen_by_other }]).unwrap();
    let moved = grasp_testbed::geometry::pose::pose_difference(&e.camera_from_model, &pose);
    assert!(moved.0 < 0.02 * m.diameter, "{moved:?}");
    let mut far = cam.clone();
    far.k[(0, 0)] *= 3.0;
    assert!(matches!(
        est.estimate(&[CameraView { camera: &far, mask: &good }]),
        Err(EstimateError::InconsistentCamera { .. })
    ));
    assert!(matches!(est.estimate(&[]), Err(EstimateError::NoViews)));
}

#[test]
fn templates_are_cached_and_a_corrupt_cache_is_rebuilt() {
    let m = model(PaperObject::Spoon);
    let cam = cam1();
    let dir = tempfile::tempdir().unwrap();
    let first = Estimator::new(m.clone(), &cam, EstimatorConfig::default(), Some(dir.path())).unwrap();
    assert!(!first.templates_cached);
    let t = std::time::Instant::now();
    let second = Estimator::new(m.clone(), &cam, EstimatorConfig::default(), Some(dir.path())).unwrap();
    println!("cached load: {:?}", t.elapsed());
    assert!(second.templates_cached);
    assert_eq!(first.templates.templates.len(), second.templates.templates.len());
    for (a, b) in first.templates.templates.iter().zip(&second.templates.templates) {
        assert_eq!(a.signature, b.signature);
        assert_eq!(a.area, b.area);
        assert_eq!((a.centroid_offset, a.spread), (b.centroid_offset, b.spread));
        // Bit for bit: a cached run must give the same poses as a fresh one.
        assert_eq!(a.view.rotation.coords, b.view.rotation.coords);
    }
    let file = std::fs::read_dir(dir.path()).unwrap().next().unwrap().unwrap().path();
    let len = std::fs::metadata(&file).unwrap().len();
    std::fs::write(&file, vec![0u8; (len / 2) as usize]).unwrap();
    let third = Estimator::new(m, &cam, EstimatorConfig::default(), Some(dir.path())).unwrap();
    assert!(!third.templates_cached, "a corrupt cache is rebuilt, not trusted");
}

#[test]
fn ycb_mug_scan_estimated_from_two_views() {
    let Some(dir) = shared_objects() else { return };
    let (mesh, _) = TriMesh::load(&dir.join("025_mug/textured.obj"), 1.0).unwrap();
    let points = mesh.sample_surface(2000, 1);
    let m = EstimatorModel::from_mesh("mug", &mesh, points, Symmetries::none());
    let rig = paper_rig();
    let (c1, c2) = (rig[0].camera(), rig[1].camera());
    let est = Estimator::new(m.clone(), &c1, EstimatorConfig::default(), None).unwrap();
    let world =
        Pose::from_parts(Translation3::new(0.05, -0.03, 0.12), UnitQuaternion::from_euler_angles(0.4, -0.9, 2.0));
    let m1 = render_mask(&c1, &m, &(c1.camera_from_world * world));
    let m2 = render_mask(&c2, &m, &(c2.camera_from_world * world));
    let e = est.estimate(&[CameraView { camera: &c1, mask: &m1 }, CameraView { camera: &c2, mask: &m2 }]).unwrap();
    let nn = grasp_testbed::metrics::pose_error::NearestNeighbours::new(&m.points);
    let adds = grasp_testbed::metrics::pose_error::adds(&nn, &m.points, &e.world_from_model, &world);
    assert!(adds < 0.1 * m.diameter, "ADD-S {adds} m, diameter {}", m.diameter);
    assert!(e.confidence > 0.9, "confidence {}", e.confidence);
    let _ = Point3::<f64>::origin();
}

#[test]
fn a_camera_that_sees_too_little_is_left_out_and_the_others_estimate() {
    let m = model(PaperObject::Bottle);
    let rig = paper_rig();
    let (c1, c2) = (rig[0].camera(), rig[1].camera());
    let est = Estimator::new(m.clone(), &c1, EstimatorConfig::default(), None).unwrap();
    let world =
        Pose::from_parts(Translation3::new(0.03, 0.02, 0.15), UnitQuaternion::from_euler_angles(0.3, -1.1, 0.8));
    let m1 = render_mask(&c1, &m, &(c1.camera_from_world * world));
    let m2 = render_mask(&c2, &m, &(c2.camera_from_world * world));
    let empty = Mask::empty(c1.width as usize, c1.height as usize);
    let speck = Mask::from_fn(c2.width as usize, c2.height as usize, |x, y| x / 4 == 100 && y / 4 == 80);
    let nn = grasp_testbed::metrics::pose_error::NearestNeighbours::new(&m.points);
    let adds = |e: &grasp_testbed::estimator::Estimate| {
        grasp_testbed::metrics::pose_error::adds(&nn, &m.points, &e.world_from_model, &world)
    };

    // Camera 1 sees nothing: camera 2 alone, and the pose still in camera 1's frame.
    let e = est.estimate(&[CameraView { camera: &c1, mask: &empty }, CameraView { camera: &c2, mask: &m2 }]).unwrap();
    assert_eq!(e.cameras, vec![1]);
    assert!(adds(&e) < 0.1 * m.diameter, "from camera 2 alone: ADD-S {} m", adds(&e));
    let in_cam1 = c1.camera_from_world * e.world_from_model;
    assert!((in_cam1.to_homogeneous() - e.camera_from_model.to_homogeneous()).norm() < 1e-9);
    assert!(
        e.low_confidence.iter().any(|f| f.contains("camera 1: empty mask") && f.contains("from camera 2 alone")),
        "{:?}",
        e.low_confidence
    );

    // Camera 2's mask is a 16-pixel speck: camera 1 alone, as if camera 2 were not given.
    let e = est.estimate(&[CameraView { camera: &c1, mask: &m1 }, CameraView { camera: &c2, mask: &speck }]).unwrap();
    let alone = est.estimate(&[CameraView { camera: &c1, mask: &m1 }]).unwrap();
    assert_eq!(e.cameras, vec![0]);
    assert_eq!(e.world_from_model, alone.world_from_model);
    assert!(e.low_confidence.iter().any(|f| f.contains("camera 2: segment of 16 px")), "{:?}", e.low_confidence);

    // Both: nothing to estimate from, and the error names camera 1.
    let none = est.estimate(&[CameraView { camera: &c1, mask: &empty }, CameraView { camera: &c2, mask: &speck }]);
    assert!(matches!(none, Err(EstimateError::EmptyMask { camera: 0 })), "{none:?}");
    // Both cameras seen: both used.
    let both = est.estimate(&[CameraView { camera: &c1, mask: &m1 }, CameraView { camera: &c2, mask: &m2 }]).unwrap();
    assert_eq!(both.cameras, vec![0, 1]);
    assert!(adds(&both) < 0.1 * m.diameter);
}

/// IoU of two silhouettes in image coordinates.
fn silhouette_iou(
    a: &grasp_testbed::render::silhouette::Silhouette,
    b: &grasp_testbed::render::silhouette::Silhouette,
) -> f64 {
    let (x0, y0) = (a.x0.min(b.x0), a.y0.min(b.y0));
    let (x1, y1) =
        ((a.x0 + a.width as i32).max(b.x0 + b.width as i32), (a.y0 + a.height as i32).max(b.y0 + b.height as i32));
    let (mut both, mut either) = (0usize, 0usize);
    for y in y0..y1 {
        for x in x0..x1 {
            let (p, q) = (a.contains(x, y), b.contains(x, y));
            both += (p && q) as usize;
            either += (p || q) as usize;
        }
    }
    both as f64 / either.max(1) as f64
}

#[test]
fn simplified_scan_silhouettes_match_the_full_mesh() {
    use grasp_testbed::render::RenderMesh;
    use rand::{Rng, SeedableRng};
    let Some(dir) = shared_objects() else { return };
    let cams: Vec<Camera> = paper_rig().iter().map(|c| c.camera()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    let mut folders: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    folders.sort();
    for folder in folders.iter().filter(|p| p.join("textured.obj").is_file()) {
        let name = folder.file_name().unwrap().to_string_lossy().into_owned();
        let (mesh, _) = TriMesh::load(&folder.join("textured.obj"), 1.0).unwrap();
        let m = EstimatorModel::from_mesh("scan", &mesh, mesh.sample_surface(500, 1), Symmetries::none());
        let full = RenderMesh::from(&mesh);
        let search = m.render_mesh(Detail::Search);
        assert!(full.closed && m.mesh.closed && search.closed, "{name}: simplification keeps the scan closed");
        assert!(m.mesh.triangles.len() <= mesh.triangles.len());
        assert!(
            search.triangles.len() * 8 < mesh.triangles.len(),
            "{name}: search mesh of {} faces",
            search.triangles.len()
        );
        // (worst, sum) of the IoU with the full mesh: exact mesh, search mesh.
        let (mut exact, mut coarse, mut n) = ((1.0f64, 0.0), (1.0f64, 0.0), 0);
        for _ in 0..10 {
            let t = Translation3::new(
                rng.random_range(-0.15..0.1),
                rng.random_range(-0.15..0.15),
                rng.random_range(0.03..0.2),
            );
            let q = UnitQuaternion::from_euler_angles(
                rng.random_range(-3.1..3.1),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.1..3.1),
            );
            let world = Pose::from_parts(t, q);
            for cam in &cams {
                let pose = cam.camera_from_world * world;
                let truth = silhouette(cam, &full, &pose, false, 0);
                let e = silhouette_iou(&truth, &m.silhouette(cam, &pose, 0));
                let c = silhouette_iou(&truth, &silhouette(cam, search, &pose, false, 0));
                exact = (exact.0.min(e), exact.1 + e);
                coarse = (coarse.0.min(c), coarse.1 + c);
                n += 1;
            }
        }
        let n = n as f64;
        println!(
            "{name}: {} faces; exact {} faces, IoU mean {:.5} worst {:.5}; search {} faces, IoU mean {:.5} worst {:.5}",
            mesh.triangles.len(),
            m.mesh.triangles.len(),
            exact.1 / n,
            exact.0,
            search.triangles.len(),
            coarse.1 / n,
            coarse.0
        );
        assert!(exact.0 >= 0.999, "{name}: worst silhouette IoU of the exact mesh {}", exact.0);
        // The search mesh only has to lead the polish into the right basin.
        assert!(coarse.1 / n >= 0.97, "{name}: mean silhouette IoU of the search mesh {}", coarse.1 / n);
    }
}

#[test]
fn eval_cli_on_a_written_dataset_and_synthetic() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    let bin = crate::common::cli_bin();
    let scenario = repo().join("scenarios/paper.toml");
    let ok = std::process::Command::new(&bin)
        .args(["dataset", "--scenes", "2", "--pose-mode", "free", "--seed", "5", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&ds)
        .status()
        .unwrap();
    assert!(ok.success());
    let csv = dir.path().join("res.csv");
    let out = std::process::Command::new(&bin)
        .args(["eval", "--cameras", "2", "--json", "--dataset"])
        .arg(&ds)
        .arg("--results")
        .arg(&csv)
        .arg("--cache")
        .arg(dir.path().join("cache"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for name in ["box", "spoon", "bottle", "cup", "plate"] {
        let o = &v["objects"][name];
        // Two instants, each scored in both cameras' images (as BOP scores every image).
        assert_eq!(o["n"], 4, "{name}");
        for key in [
            "adds_mean_m",
            "adds_std_m",
            "success_10",
            "success_15",
            "success_20",
            "mssd_success_10",
            "median_te_m",
            "median_re_deg",
        ] {
            assert!(o[key].is_number(), "{name}.{key}");
        }
    }
    assert!(v["mean"]["success_10"].as_f64().unwrap() >= 0.8);
    assert!(v["time_per_image_s"].as_f64().unwrap() > 0.0);
    let rows = grasp_testbed::bop::load_results_csv(&csv).unwrap();
    assert_eq!(rows.len(), 20);
    assert!(
        rows.iter().all(|r| (r.scene_id == 1 || r.scene_id == 2) && r.obj_id >= 1 && r.obj_id <= 5 && r.time > 0.0)
    );
    // Camera 2's row is camera 1's estimate seen from camera 2, with the same time.
    for (a, b) in rows.iter().filter(|r| r.scene_id == 1).zip(rows.iter().filter(|r| r.scene_id == 2)) {
        assert_eq!((a.im_id, a.obj_id, a.time), (b.im_id, b.obj_id, b.time));
        assert!((a.pose.translation.vector - b.pose.translation.vector).norm() > 0.1, "another camera's frame");
    }
    // Single camera, as on LINEMOD-style datasets.
    let out = std::process::Command::new(&bin)
        .args(["eval", "--cameras", "1", "--method", "paper", "--dataset"])
        .arg(&ds)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("ADD-S"));
    // A folder that is no dataset: a clear error.
    let out = std::process::Command::new(&bin).args(["eval", "--dataset"]).arg(dir.path()).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("models_info.json"));
}

/// Without the prior, 5 of these 8 plates come out upside down with the same silhouettes.
#[test]
fn upright_prior_settles_the_plates_upside_down_twin() {
    use grasp_testbed::estimator::UPRIGHT_TIE_IOU;
    let object = ObjectModel::build(&grasp_testbed::models::object::ObjectSpec::paper(PaperObject::Plate)).unwrap();
    let m = EstimatorModel::from_object(&object);
    let rig: Vec<Camera> = paper_rig().iter().map(|c| c.camera()).collect();
    let symmetries = object.symmetries.transforms(72);
    let (lo, _) = object.bounds();
    let estimator = |up_prior| {
        let config = EstimatorConfig { up_prior, ..Default::default() };
        Estimator::new(m.clone(), &rig[0], config, None).unwrap()
    };
    let (plain, upright) = (estimator(None), estimator(Some(Vector3::z())));
    for k in 0..8 {
        let yaw = 0.7 * k as f64;
        let truth = Pose::from_parts(
            Translation3::new(-0.08 + 0.03 * k as f64, 0.1 - 0.025 * k as f64, -lo.z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        let masks: Vec<Mask> = rig.iter().map(|c| render_mask(c, &m, &(c.camera_from_world * truth))).collect();
        let views: Vec<CameraView> = rig.iter().zip(&masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
        let with = upright.estimate(&views).unwrap();
        let without = plain.estimate(&views).unwrap();
        let up = (with.world_from_model.rotation * Vector3::z()).z;
        assert!(up > 0.9, "pose {k}: the prior picks the upright plate (model z · up = {up:.2})");
        let err = mssd(&object.points, &with.world_from_model, &truth, &symmetries) / object.diameter;
        assert!(err < 0.1, "pose {k}: MSSD {:.1} % of the diameter", err * 100.0);
        assert!(
            with.confidence >= without.confidence - UPRIGHT_TIE_IOU - 1e-9,
            "pose {k}: the prior only breaks ties ({} vs {})",
            with.confidence,
            without.confidence
        );
    }
}

/// One camera straight above a box on the table: its rectangle alone also fits the box lying
/// on another face deeper down, and the table's plane decides (`Estimator::rest_on_plane`),
/// on a table at any height.
#[test]
fn one_camera_above_a_table_places_a_box_on_it() {
    use grasp_testbed::estimator::SupportPlane;
    let object = ObjectModel::build(&grasp_testbed::models::object::ObjectSpec::paper(PaperObject::Box)).unwrap();
    let m = EstimatorModel::from_object(&object);
    let overhead = paper_rig()[1].camera();
    let nn = grasp_testbed::metrics::pose_error::NearestNeighbours::new(&m.points);
    for height in [0.0, 0.1] {
        let plane = SupportPlane { up: Vector3::z(), height };
        let config = EstimatorConfig { support: Some(plane), up_prior: Some(Vector3::z()), ..Default::default() };
        let est = Estimator::new(m.clone(), &overhead, config, None).unwrap();
        for k in 0..6 {
            // Standing as modelled, and lying on its side, turned and moved about the table.
            let lying = k % 2 == 1;
            let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), if lying { FRAC_PI_2 } else { 0.0 });
            let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.9 * k as f64) * tilt;
            let low = object.mesh.vertices.iter().map(|v| (rotation * v).z).fold(f64::INFINITY, f64::min);
            let at = Translation3::new(-0.06 + 0.03 * k as f64, 0.08 - 0.03 * k as f64, height - low);
            let truth = Pose::from_parts(at, rotation);
            let mask = render_mask(&overhead, &m, &(overhead.camera_from_world * truth));
            let e = est.estimate(&[CameraView { camera: &overhead, mask: &mask }]).unwrap();
            let adds = grasp_testbed::metrics::pose_error::adds(&nn, &m.points, &e.world_from_model, &truth);
            let case = format!("table at {height} m, pose {k} (lying {lying})");
            assert!(adds < 0.1 * m.diameter, "{case}: ADD-S {:.1} % of the diameter", 100.0 * adds / m.diameter);
            assert!(e.settled, "{case}: on the table");
        }
    }
}

/// A box leaning on something at 25° from its rest (beyond the 20° a settle turns), its lowest
/// edge on the table, seen by one camera: the free fit stands on the table tilted from every
/// rest, and is kept, not put on a rest.
#[test]
fn one_camera_keeps_a_leaning_box_leaning() {
    use grasp_testbed::estimator::SupportPlane;
    let object = ObjectModel::build(&grasp_testbed::models::object::ObjectSpec::paper(PaperObject::Box)).unwrap();
    let m = EstimatorModel::from_object(&object);
    let cam = cam1();
    let plane = SupportPlane { up: Vector3::z(), height: 0.0 };
    let config = EstimatorConfig { support: Some(plane), up_prior: Some(Vector3::z()), ..Default::default() };
    let est = Estimator::new(m.clone(), &cam, config, None).unwrap();
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.6)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 25f64.to_radians());
    let low = object.mesh.vertices.iter().map(|v| (rotation * v).z).fold(f64::INFINITY, f64::min);
    let truth = Pose::from_parts(Translation3::new(0.02, -0.03, -low), rotation);
    let mask = render_mask(&cam, &m, &(cam.camera_from_world * truth));
    let e = est.estimate(&[CameraView { camera: &cam, mask: &mask }]).unwrap();
    let nn = grasp_testbed::metrics::pose_error::NearestNeighbours::new(&m.points);
    let adds = grasp_testbed::metrics::pose_error::adds(&nn, &m.points, &e.world_from_model, &truth);
    assert!(!e.settled, "a leaning box is not put on a rest");
    assert!(adds < 0.1 * m.diameter, "ADD-S {:.1} % of the diameter", 100.0 * adds / m.diameter);
}

/// The spoon at rest on the table, camera 1's mask missing its lower boundary row (where the
/// learned segmenter lost the shadowed side before the guided filter's ε was 1e-4): the free
/// fit pays for the bias in height and roll, and settling on the table's plane takes both back.
#[test]
fn a_rest_on_the_table_mends_the_height_and_roll_a_biased_mask_costs() {
    use grasp_testbed::estimator::SupportPlane;
    let object = ObjectModel::build(&grasp_testbed::models::object::ObjectSpec::paper(PaperObject::Spoon)).unwrap();
    let m = EstimatorModel::from_object(&object);
    assert!(!m.rests.is_empty());
    let rig: Vec<Camera> = paper_rig().iter().map(|c| c.camera()).collect();
    let plane = SupportPlane { up: Vector3::z(), height: 0.0 };
    let estimator = |support| {
        let config = EstimatorConfig { support, up_prior: Some(Vector3::z()), ..Default::default() };
        Estimator::new(m.clone(), &rig[0], config, None).unwrap()
    };
    let (free, resting) = (estimator(None), estimator(Some(plane)));
    // Which way the model lies on its widest rest, and how tilted that is from the true pose.
    let rest = &m.rests[0];
    let tilt_of = |pose: &Pose| (pose.rotation * rest.down.into_inner()).angle(&-Vector3::z());
    let height_of = |pose: &Pose| m.points.iter().map(|p| (pose * p).z).fold(f64::INFINITY, f64::min);
    let (mut free_sum, mut rest_sum) = (0.0, 0.0);
    for k in 0..4 {
        let onto = UnitQuaternion::rotation_between(&rest.down.into_inner(), &-Vector3::z()).unwrap();
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.9 * k as f64 + 0.3) * onto;
        let placed =
            Pose::from_parts(Translation3::new(-0.05 + 0.04 * k as f64, 0.08 - 0.05 * k as f64, 0.0), rotation);
        let truth =
            Pose::from_parts(Translation3::new(0.0, 0.0, -height_of(&placed)), UnitQuaternion::identity()) * placed;
        let mut masks: Vec<Mask> = rig.iter().map(|c| render_mask(c, &m, &(c.camera_from_world * truth))).collect();
        let full = masks[0].clone();
        masks[0] =
            Mask::from_fn(full.width, full.height, |x, y| full.get(x, y) && y + 1 < full.height && full.get(x, y + 1));
        let views: Vec<CameraView> = rig.iter().zip(&masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
        let (a, b) = (free.estimate(&views).unwrap(), resting.estimate(&views).unwrap());
        assert!(!a.settled && b.settled, "pose {k}");
        let error = |e: &grasp_testbed::estimator::Estimate| {
            let dz = (height_of(&e.world_from_model) - height_of(&truth)).abs();
            (dz, tilt_of(&e.world_from_model))
        };
        let ((fz, ft), (rz, rt)) = (error(&a), error(&b));
        println!(
            "pose {k}: free {:.2} mm {:.2}°, settled {:.2} mm {:.2}°",
            fz * 1e3,
            ft.to_degrees(),
            rz * 1e3,
            rt.to_degrees()
        );
        // On the plane by construction, and on the true rest.
        assert!(rz < 1e-6 && rt < 1e-6, "pose {k}: {rz} m, {rt} rad");
        free_sum += fz / 1e-3 + ft.to_degrees();
        rest_sum += rz / 1e-3 + rt.to_degrees();
    }
    assert!(free_sum > 1.0, "the biased masks should cost the free fit something: {free_sum}");
    assert!(rest_sum < 0.01, "{rest_sum}");
}

/// A spoon held tilted in the air lies on no rest: the estimate stays the silhouettes'.
#[test]
fn a_pose_no_rest_explains_is_not_settled() {
    use grasp_testbed::estimator::SupportPlane;
    let object = ObjectModel::build(&grasp_testbed::models::object::ObjectSpec::paper(PaperObject::Spoon)).unwrap();
    let m = EstimatorModel::from_object(&object);
    let rig: Vec<Camera> = paper_rig().iter().map(|c| c.camera()).collect();
    let config =
        EstimatorConfig { support: Some(SupportPlane { up: Vector3::z(), height: 0.0 }), ..Default::default() };
    let resting = Estimator::new(m.clone(), &rig[0], config, None).unwrap();
    let free = Estimator::new(m.clone(), &rig[0], EstimatorConfig::default(), None).unwrap();
    let truth = Pose::from_parts(
        Translation3::new(0.02, -0.03, 0.12),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.8)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
    );
    let masks: Vec<Mask> = rig.iter().map(|c| render_mask(c, &m, &(c.camera_from_world * truth))).collect();
    let views: Vec<CameraView> = rig.iter().zip(&masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
    let (a, b) = (free.estimate(&views).unwrap(), resting.estimate(&views).unwrap());
    assert!(!b.settled);
    assert_eq!(a.world_from_model, b.world_from_model);
}
