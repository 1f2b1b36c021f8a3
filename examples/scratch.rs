use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::geometry::Pose;
use grasp_testbed::render::*;
use grasp_testbed::sim::Sim;
use std::sync::Arc;
fn main() {
    let sc = Scenario::load(std::path::Path::new("scenarios/paper.toml")).unwrap();
    let objs = setup::build_objects(&sc).unwrap();
    let cup = objs.into_iter().find(|o| o.name == "cup").unwrap();
    let scene =
        Arc::new(setup::build_scene(&sc, vec![cup], &grasp_testbed::sim::compose::default_models_dir()).unwrap());
    let mut sim = Sim::new(scene.clone());
    sim.set_object_pose(0, &Pose::new(nalgebra::Vector3::new(0.0, 0.0, 0.048), nalgebra::Vector3::new(0.0, 0.0, 0.5)));
    sim.forward();
    let r = SceneRenderer::new(&scene);
    for cam in 0..2 {
        let t = std::time::Instant::now();
        let f = r.render(&sim, cam, Outputs { rgb: true }).unwrap();
        println!("rgb render {:?}", t.elapsed());
        let t = std::time::Instant::now();
        for _ in 0..10 {
            std::hint::black_box(r.render(&sim, cam, Outputs { rgb: false }).unwrap());
        }
        println!("depth+seg render {:?}", t.elapsed() / 10);
        io::write_rgb(&f, std::path::Path::new(&format!("/tmp/cam{}.png", cam + 1))).unwrap();
        let n = f.seg.iter().filter(|&&s| s == 100).count();
        println!("object pixels {n}");
    }
}
