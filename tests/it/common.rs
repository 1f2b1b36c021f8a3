//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::models::ObjectModel;
use grasp_testbed::models::object::ObjectSpec;
use grasp_testbed::sim::Scene;

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared/objects` beside the checkout, or `None` with a printed notice.
pub fn shared_objects() -> Option<PathBuf> {
    let dir = repo().join("..").join("shared").join("objects");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("SKIPPED: {} is absent; the YCB scan tests need it", dir.display());
        None
    }
}

/// The paper scenario.
pub fn paper_scenario() -> Scenario {
    Scenario::load(&repo().join("scenarios/paper.toml")).expect("paper scenario loads")
}

/// A scene holding only the named paper object (cached per object).
pub fn paper_scene(object: &str) -> Arc<Scene> {
    static CACHE: OnceLock<std::sync::Mutex<std::collections::BTreeMap<String, Arc<Scene>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(s) = cache.lock().unwrap().get(object) {
        return s.clone();
    }
    let scenario = paper_scenario();
    let spec = scenario.objects.iter().find(|o| o.name == object).expect("paper object").clone();
    let scene = Arc::new(scene_with(&scenario, vec![ObjectModel::build(&spec).unwrap()]));
    cache.lock().unwrap().insert(object.into(), scene.clone());
    scene
}

/// A scene of the paper rig with the given objects.
pub fn scene_with(scenario: &Scenario, objects: Vec<ObjectModel>) -> Scene {
    setup::build_scene(scenario, objects, &repo().join("models")).expect("scene compiles")
}

/// An object from a mesh file.
pub fn mesh_object(name: &str, path: &Path, scale: f64, density: f64) -> ObjectSpec {
    ObjectSpec::file(name, path, scale, density)
}

/// The `grasp-testbed` binary of this build (the workspace's `cli` package, built beside the
/// tests by `cargo test` at the root).
pub fn cli_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>/deps/");
    let bin = dir.join("grasp-testbed");
    assert!(bin.is_file(), "{} is missing: build it with `cargo build --release` at the workspace root", bin.display());
    bin
}
