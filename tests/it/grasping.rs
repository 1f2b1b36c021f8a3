//! Scratch probe (to be replaced).
use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::table_pose;
use grasp_testbed::sim::Sim;
use grasp_testbed::sim::scene::PADS;
use crate::common::*;

#[test]
fn probe_geometry() {
    let scenario = paper_scenario();
    for name in ["box", "spoon", "bottle", "cup", "plate"] {
        let scene = paper_scene(name);
        let obj = &scene.spec.objects[0].0;
        let (lo, hi) = obj.bounds();
        println!("{name}: mass {:.3} kg, bounds {:?} {:?}, com {:?}", obj.mass, lo, hi, obj.center_of_mass);
        let mut sim = Sim::new(scene.clone());
        let p = table_pose(obj, &scenario.placement, &mut image_rng(scenario.seed, 0));
        sim.set_object_pose(0, &p);
        sim.forward();
        let t = sim.settle(1.5, 0.002).unwrap();
        let after = sim.object_pose(0);
        println!("  settle {t:.2}s placed {:?} -> {:?} rot {:?}", p.translation.vector, after.translation.vector, after.rotation.euler_angles());
    }
    let scene = paper_scene("box");
    let mut sim = Sim::new(scene.clone());
    sim.forward();
    let palm = sim.body_pose(scene.index.palm_body);
    println!("palm {:?} axes x {:?} y {:?} z {:?}", palm.translation.vector, palm.rotation * nalgebra::Vector3::x(), palm.rotation*nalgebra::Vector3::y(), palm.rotation*nalgebra::Vector3::z());
    println!("tcp {:?}", sim.site_pose(scene.index.tcp_site).translation.vector);
    sim.set_hand_q(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, -1.5, 0.0]);
    sim.forward();
    let inv = palm.inverse();
    for (i, &g) in scene.index.pad_geom.iter().enumerate() {
        let gp = grasp_testbed::geometry::pose::pose_from_mujoco(&sim.data().geom_xpos()[g], &sim.data().geom_xmat()[g]);
        let local = inv * gp;
        println!("pad {} centre(palm) {:?} normal(palm) {:?}", PADS[i], local.translation.vector, local.rotation * -nalgebra::Vector3::x());
    }
}
