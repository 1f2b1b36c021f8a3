fn main() {
    let m = mujoco_rs::prelude::MjModel::from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>").unwrap();
    println!("ngeom {}", m.ffi().ngeom);
}
