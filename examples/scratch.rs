use std::sync::Arc;
use grasp_testbed::experiment::{Scenario, setup, evaluate::synthetic_samples};
use grasp_testbed::estimator::*;
use grasp_testbed::segmentation::NoiseModel;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let want: u32 = args[1].parse().unwrap();
    let sc = Scenario::load(std::path::Path::new("scenarios/paper.toml")).unwrap();
    let scene = Arc::new(setup::build_scene(&sc, setup::build_objects(&sc).unwrap(), &grasp_testbed::sim::compose::default_models_dir()).unwrap());
    let samples = synthetic_samples(&scene, 20, 1, &NoiseModel::perfect()).unwrap();
    let s = samples.iter().find(|s| s.im_id == want).unwrap();
    let obj = scene.spec.objects[(s.obj_id - 1) as usize].0.clone();
    let model = EstimatorModel::from_object(&obj);
    for (c, m) in s.masks.iter().enumerate() {
        println!("cam{} area {} bbox {:?} centroid {:?}", c+1, m.area(), m.bbox(), m.centroid());
        grasp_testbed::render::io::write_mask(&m.data, m.width, m.height, std::path::Path::new(&format!("/tmp/dbg_mask{}.png", c+1))).unwrap();
    }
    println!("gt cam1 {:?}", s.gt_cam1_from_model.translation.vector.transpose());
    let est = Estimator::new(model, &s.cameras[0], EstimatorConfig::default(), None).unwrap();
    let cams: Vec<_> = s.cameras.iter().collect();
    let obs: Vec<_> = s.masks.iter().zip(&s.cameras).enumerate().map(|(i,(m,c))| observe::observe(m, c, 360, i).unwrap()).collect();
    let hyps = refine::hypotheses(&est, &cams, &obs);
    for h in hyps.iter().take(8) {
        let p = s.cameras[0].camera_from_world * h.world_from_model;
        println!("hyp tmpl {} theta3 {:.2} cost {:.3} t {:?}", h.template, h.theta3, h.cost, p.translation.vector.transpose());
    }
}
