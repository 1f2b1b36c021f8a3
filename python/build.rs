//! Bakes MuJoCo's library folder into the extension's rpath (as the root crate's build.rs does
//! for the CLI), so `import grasp_testbed` finds libmujoco without LD_LIBRARY_PATH.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg-cdylib=-Wl,-rpath,{dir}");
    }
}
