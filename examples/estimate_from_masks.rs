//! Estimate an object's 6D pose from your own silhouettes.
//!
//! ```sh
//! cargo run --release --example estimate_from_masks                     # masks rendered here
//! cargo run --release --example estimate_from_masks -- cam1.png cam2.png # your masks (the paper rig)
//! ```
//!
//! The estimator takes masks, calibrated cameras and an object model, nothing else: no
//! simulator, no renderer of the scene. Without arguments, the example draws the cup's
//! silhouettes at a known pose with the project's rasterizer and checks the answer against it.

use std::path::Path;

use grasp_testbed::estimator::{CameraView, Estimator, EstimatorConfig, EstimatorModel};
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::geometry::{Camera, Pose};
use grasp_testbed::metrics::pose_error::{NearestNeighbours, adds};
use grasp_testbed::render::raster::{DrawItem, Lighting, Outputs, RenderMesh, rasterize};
use grasp_testbed::render::{io, seg};
use grasp_testbed::segmentation::Mask;
use nalgebra::{UnitQuaternion, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    // The paper's two calibrated cameras, and its cup.
    let scenario = Scenario::load(&repo.join("scenarios/paper.toml"))?;
    let cameras: Vec<Camera> = scenario.cameras.iter().map(|c| c.camera()).collect();
    let cup = setup::build_objects(&scenario)?.into_iter().find(|o| o.name == "cup").ok_or("no cup")?;

    let args: Vec<String> = std::env::args().skip(1).collect();
    let truth =
        Pose::from_parts(Vector3::new(0.03, -0.05, 0.0).into(), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7));
    let masks: Vec<Mask> = if args.is_empty() {
        // Stand-ins for a segmenter's output: the cup's silhouette in each camera.
        let mesh = RenderMesh::from(&cup.mesh);
        let item = DrawItem { mesh: &mesh, world_from_local: truth, seg_id: seg::object_id(0), color: [1.0; 3] };
        cameras
            .iter()
            .map(|cam| {
                let frame = rasterize(cam, std::slice::from_ref(&item), &Lighting::default(), Outputs::default());
                Mask::from_labels(&frame.seg, frame.width, frame.height, seg::object_id(0))
            })
            .collect::<Result<_, _>>()?
    } else {
        args.iter()
            .map(|path| {
                let (data, w, h) = io::read_mask(Path::new(path))?;
                Ok(Mask::new(w, h, data)?)
            })
            .collect::<Result<_, Box<dyn std::error::Error>>>()?
    };

    // Templates are rendered once per object and camera intrinsics, then cached on disk.
    let model = EstimatorModel::from_object(&cup);
    let estimator =
        Estimator::new(model, &cameras[0], EstimatorConfig::default(), Some(&repo.join(".cache/templates")))?;
    let views: Vec<CameraView> = cameras.iter().zip(&masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
    let estimate = estimator.estimate(&views)?;

    let t = estimate.world_from_model.translation.vector;
    println!("cup at ({:.4}, {:.4}, {:.4}) m in the world, confidence {:.3}", t.x, t.y, t.z, estimate.confidence);
    if args.is_empty() {
        let error = adds(&NearestNeighbours::new(&cup.points), &cup.points, &estimate.world_from_model, &truth);
        println!(
            "ADD-S against the pose the masks were drawn at: {:.2} mm ({:.1} % of the diameter)",
            error * 1e3,
            100.0 * error / cup.diameter
        );
    }
    Ok(())
}
