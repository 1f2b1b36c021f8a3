//! Issue 3: cameras, the rasterizer and BOP datasets.

use std::sync::Arc;

use grasp_testbed::bop;
use grasp_testbed::experiment::dataset::{DatasetOptions, PoseMode, write_dataset};
use grasp_testbed::experiment::scenario::paper_rig;
use grasp_testbed::geometry::{Camera, Pose, TriMesh};
use grasp_testbed::models::procedural::cuboid;
use grasp_testbed::render::raster::{DrawItem, Lighting, Outputs, RenderMesh, rasterize};
use grasp_testbed::render::seg;
use grasp_testbed::sim::Physics;
use grasp_testbed::sim::SceneRenderer;
use grasp_testbed::sim::Sim;
use nalgebra::{Point3, Vector3};

use crate::common::*;

fn centroid(mask: &[bool], width: usize) -> (f64, f64, usize) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        sx += (i % width) as f64;
        sy += (i / width) as f64;
        n += 1;
    }
    (sx / n as f64, sy / n as f64, n)
}

/// Camera 2 looks straight down from 1.01 m with image-up = world +y.
fn cam2() -> Camera {
    paper_rig()[1].camera()
}

#[test]
fn known_points_project_to_expected_pixels() {
    let cam = cam2();
    let f = 1024.0 * 16.0 / 36.0;
    for (x, y, z) in [(0.0, 0.0, 0.0), (0.1, 0.05, 0.0), (-0.2, 0.13, 0.2), (0.31, -0.27, 0.05)] {
        let px = cam.project_world(&Point3::new(x, y, z)).unwrap();
        let depth = 1.01 - z;
        // OpenCV: x right = world +x, y down = world -y for a camera looking down.
        let (u, v) = (511.5 + f * x / depth, 367.5 - f * y / depth);
        assert!((px.x - u).abs() < 1e-9 && (px.y - v).abs() < 1e-9, "({x},{y},{z}) -> {px:?}, expected ({u},{v})");
    }
    // Camera 1 looks at the table centre from (-0.895, -0.910, 1.035): the origin projects near
    // the image centre, and a point behind the camera does not project.
    let cam1 = paper_rig()[0].camera();
    let o = cam1.project_world(&Point3::origin()).unwrap();
    assert!((o.x - 511.5).abs() < 40.0 && (o.y - 367.5).abs() < 40.0, "origin at {o:?}");
    assert!(cam1.project_world(&Point3::new(-2.0, -2.0, 1.5)).is_none());
    // Rendered: a 4 cm disc facing the camera (its image is only scaled and shifted, so the
    // silhouette's centroid is the projection of its centre; a disc averages out pixel steps).
    let cube = grasp_testbed::render::tessellate::cylinder(0.02, 1e-7);
    for p in [Point3::new(0.05, -0.03, 0.1), Point3::new(-0.2, 0.1, 0.0)] {
        let item =
            DrawItem { mesh: &cube, world_from_local: Pose::translation(p.x, p.y, p.z), seg_id: 7, color: [1.0; 3] };
        let frame = rasterize(&cam, &[item], &Lighting::default(), Outputs::default());
        let (cx, cy, n) = centroid(&frame.mask(7), frame.width);
        let px = cam.project_world(&p).unwrap();
        assert!(n > 4 && (cx - px.x).abs() < 0.25 && (cy - px.y).abs() < 0.25, "centroid ({cx},{cy}) vs {px:?}");
    }
}

#[test]
fn frontal_box_face_area_matches_analytic() {
    let cam = cam2();
    let (a, b, top_z) = (0.20, 0.15, 0.41);
    // Thin, so no side wall shows beside the face.
    let mesh = RenderMesh::from(&cuboid([a, b, 1e-6]));
    let item =
        DrawItem { mesh: &mesh, world_from_local: Pose::translation(0.03, -0.02, top_z), seg_id: 1, color: [1.0; 3] };
    let frame = rasterize(&cam, &[item], &Lighting::default(), Outputs::default());
    let area = frame.seg.iter().filter(|&&s| s == 1).count() as f64;
    let d = 1.01 - top_z;
    let expected = (cam.fx() * a / d) * (cam.fy() * b / d);
    assert!((area - expected).abs() < 0.01 * expected, "area {area} px vs analytic {expected} px");
}

#[test]
fn depth_of_the_table_is_exact() {
    let scene = paper_scene("bottle");
    let sim = Sim::new(scene.clone());
    let renderer = scene.renderer();
    let frame = renderer.render(&sim, 1, Outputs::default()).unwrap();
    let table: Vec<f32> =
        frame.seg.iter().zip(&frame.depth).filter(|(s, _)| **s == seg::TABLE).map(|(_, d)| *d).collect();
    assert!(table.len() > 50_000, "the table fills much of camera 2's view ({} px)", table.len());
    // The table top is at z = 0, camera 2 at 1.01 m looking straight down.
    let worst = table.iter().map(|d| (*d as f64 - 1.01).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-3, "table depth off by up to {worst} m");
    // A tilted camera sees a plane perpendicular to its optical axis at constant depth.
    let cam1 = paper_rig()[0].camera();
    let n = cam1.world_from_camera().rotation * Vector3::z();
    let centre = cam1.world_from_camera().translation.vector + 0.9 * n;
    let rot = nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &n).unwrap();
    let plane = RenderMesh::from(&cuboid([0.5, 0.5, 1e-6]));
    let item =
        DrawItem { mesh: &plane, world_from_local: Pose::from_parts(centre.into(), rot), seg_id: 1, color: [1.0; 3] };
    let f = rasterize(&cam1, &[item], &Lighting::default(), Outputs::default());
    let worst = f.depth.iter().filter(|d| **d > 0.0).map(|d| (*d as f64 - 0.9).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-3, "plane depth off by {worst} m");
}

#[test]
fn segmentation_ids_are_stable_across_frames() {
    let scene = paper_scene("cup");
    let mut sim = Sim::new(scene.clone());
    sim.set_object_pose(0, &Pose::translation(0.02, 0.03, 0.06));
    sim.forward();
    sim.settle(2.0, 1e-4).unwrap();
    let r1 = scene.renderer();
    let f1 = r1.render(&sim, 0, Outputs::default()).unwrap();
    sim.set_arm_target(&[0.3, 0.5, 0.0, 1.5, 0.0, -1.0, 0.0]);
    sim.step(400).unwrap();
    let r2 = scene.renderer();
    let f2 = r2.render(&sim, 0, Outputs::default()).unwrap();
    assert_eq!(r1.labels, r2.labels);
    let ids = |f: &grasp_testbed::render::Frame| f.seg.iter().copied().collect::<std::collections::BTreeSet<u16>>();
    let (a, b) = (ids(&f1), ids(&f2));
    assert!(a.contains(&seg::object_id(0)) && b.contains(&seg::object_id(0)));
    assert!(a.contains(&seg::TABLE) && a.contains(&seg::FLOOR));
    for id in a.iter().chain(&b) {
        assert!(r1.labels.iter().any(|(l, _)| l == id), "id {id} has a label");
    }
    // The robot moved, the object did not: same object pixels, different robot pixels.
    assert!(f1.mask(seg::object_id(0)) == f2.mask(seg::object_id(0)), "object pixels changed");
    assert!(f1.seg != f2.seg, "robot pixels did not change");
}

#[test]
fn unknown_camera_and_bad_resolution_are_errors() {
    let scene = paper_scene("bottle");
    let sim = Sim::new(scene.clone());
    let e = SceneRenderer::camera_index(&sim, "cam3").unwrap_err().to_string();
    assert!(e.contains("cam3") && e.contains("cam1, cam2"), "{e}");
    let r = scene.renderer();
    assert!(r.render(&sim, 5, Outputs::default()).is_err());
    let mut cam = cam2();
    cam.width = 0;
    assert!(cam.validate().unwrap_err().to_string().contains("resolution"));
    cam.width = 100_000;
    assert!(cam.validate().is_err());
    let text = "name = \"t\"\nseed = 1\ntrials_per_object = 1\nobjects = [\"box\"]\n[[cameras.camera]]\nname = \"c\"\nposition = [0, 0, 1]\nblender_euler_deg = [0, 0, 0]\nwidth = 0\n";
    let e = grasp_testbed::experiment::Scenario::parse(text, std::path::Path::new("s.toml")).unwrap_err().to_string();
    assert!(e.contains("cameras.camera[0].width") && e.contains("16..=8192"), "{e}");
}

#[test]
fn object_out_of_view_gives_an_empty_mask() {
    let scene = paper_scene("box");
    let mut sim = Sim::new(scene.clone());
    sim.park_objects_except(None);
    sim.forward();
    let r = scene.renderer();
    let cam = sim.camera(0);
    let full = r.render_object_only(&sim, &cam, 0);
    let frame = r.render_with(&sim, &cam, Outputs::default());
    let info = grasp_testbed::experiment::dataset::gt_info(
        &full.mask(seg::object_id(0)),
        &frame.mask(seg::object_id(0)),
        &frame,
    );
    assert_eq!((info.px_count_all, info.px_count_visib, info.visib_fract), (0, 0, 0.0));
    assert_eq!(info.bbox_visib, [-1, -1, -1, -1]);
}

#[test]
fn unwritable_output_folder_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not_a_folder");
    std::fs::write(&file, b"x").unwrap();
    let scenario = paper_scenario();
    let scene = paper_scene("box");
    let e = write_dataset(&scenario, scene, &opts(1, 0), &file.join("ds")).unwrap_err().to_string();
    assert!(e.contains("not_a_folder") && e.contains("cannot write"), "{e}");
}

#[test]
fn bop_dataset_round_trip_reprojects_onto_masks() {
    let scenario = paper_scenario();
    let objects = ["box", "cup", "spoon"].iter().map(|n| paper_scene(n).spec.objects[0].0.clone()).collect();
    let scene = Arc::new(scene_with(&scenario, objects));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let summary = write_dataset(&scenario, scene.clone(), &opts(3, 11), &out).unwrap();
    assert_eq!(summary.images, 9);
    let infos: bop::ModelsInfoFile = bop::load_json(&out.join("models/models_info.json")).unwrap();
    assert_eq!(infos.len(), 3);
    assert!((infos[&1].diameter - 1000.0 * scene.spec.objects[0].0.diameter).abs() < 1e-6, "diameter in mm");
    assert_eq!(infos[&1].symmetries_discrete.len(), 3, "the box's three half turns");
    for scene_id in [1u32, 2] {
        let sdir = out.join(format!("test/{scene_id:06}"));
        let cams: bop::SceneCameraFile = bop::load_json(&sdir.join("scene_camera.json")).unwrap();
        let gts: bop::SceneGtFile = bop::load_json(&sdir.join("scene_gt.json")).unwrap();
        let gt_infos: bop::SceneGtInfoFile = bop::load_json(&sdir.join("scene_gt_info.json")).unwrap();
        assert_eq!(cams.len(), 9);
        for (im_id, gt) in &gts {
            let cam_entry = &cams[im_id];
            let gt = &gt[0];
            let (model, _) = TriMesh::load(&out.join("models").join(bop::model_file_name(gt.obj_id)), 0.001).unwrap();
            let (mask, w, h) =
                grasp_testbed::render::io::read_mask(&sdir.join("mask").join(bop::mask_file_name(*im_id, 0))).unwrap();
            let cam = Camera {
                name: "c".into(),
                width: w as u32,
                height: h as u32,
                k: cam_entry.k(),
                camera_from_world: Pose::identity(),
            };
            // The model from the PLY, posed by the GT from the JSON, through K from the JSON.
            let mesh = RenderMesh::from(&model);
            let item = DrawItem { mesh: &mesh, world_from_local: gt.pose(), seg_id: 1, color: [1.0; 3] };
            let f = rasterize(&cam, &[item], &Lighting::default(), Outputs::default());
            let (px, py, pn) = centroid(&f.mask(1), w);
            let (mx, my, mn) = centroid(&mask, w);
            assert!(mn > 100, "object visible ({mn} px)");
            assert!(
                (px - mx).abs() < 1.0 && (py - my).abs() < 1.0,
                "scene {scene_id} im {im_id}: centroid ({px},{py}) vs mask ({mx},{my})"
            );
            assert!((pn as f64 - mn as f64).abs() < 0.02 * mn as f64);
            let info = &gt_infos[im_id][0];
            assert_eq!(info.px_count_all as usize, mn);
            assert!(info.visib_fract > 0.0 && info.visib_fract <= 1.0);
            // World-to-camera extrinsics of the two scenes relate the same instant: the object's
            // world pose agrees between cameras.
            let world = cam_entry.camera_from_world().unwrap().inverse() * gt.pose();
            let other = 3 - scene_id;
            let odir = out.join(format!("test/{other:06}"));
            let ocams: bop::SceneCameraFile = bop::load_json(&odir.join("scene_camera.json")).unwrap();
            let ogts: bop::SceneGtFile = bop::load_json(&odir.join("scene_gt.json")).unwrap();
            let oworld = ocams[im_id].camera_from_world().unwrap().inverse() * ogts[im_id][0].pose();
            assert!((world.translation.vector - oworld.translation.vector).norm() < 1e-6);
        }
    }
}

fn opts(scenes_per_object: usize, seed: u64) -> DatasetOptions {
    DatasetOptions { scenes_per_object, mode: PoseMode::Free, seed, ..Default::default() }
}
