//! Issue 2, bad input: every malformed scenario gets one clear error naming the file, the key,
//! the line where known, and what is allowed.

use std::path::Path;

use grasp_testbed::experiment::{Scenario, setup};

const BASE: &str = "name = \"t\"\nseed = 1\ntrials_per_object = 2\nobjects = [\"box\"]\n";

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn load_err(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.toml", text);
    let e = Scenario::load(&p).expect_err("must be rejected");
    let msg = e.to_string();
    assert!(msg.contains("bad.toml"), "names the file: {msg}");
    msg
}

#[test]
fn malformed_toml_names_file_and_line() {
    let msg = load_err(&format!("{BASE}[placement\nx = [0, 1]\n"));
    assert!(msg.contains(":5"), "line 5: {msg}");
}

#[test]
fn unknown_key_is_an_error() {
    let msg = load_err(&format!("{BASE}[placement]\nx = [0.0, 0.1]\nz = [0.0, 0.1]\n"));
    assert!(msg.contains("unknown field `z`") && msg.contains(":7"), "{msg}");
    let msg = load_err(&format!("{BASE}colour = \"red\"\n"));
    assert!(msg.contains("unknown field `colour`"), "{msg}");
}

#[test]
fn unknown_object_lists_the_allowed_ones() {
    let msg = load_err("name = \"t\"\nseed = 1\ntrials_per_object = 2\nobjects = [\"box\", \"teapot\"]\n");
    assert!(
        msg.contains("key `objects`")
            && msg.contains("teapot")
            && msg.contains("allowed: box, spoon, bottle, cup, plate"),
        "{msg}"
    );
    assert!(msg.contains(":4"), "{msg}");
}

#[test]
fn out_of_range_values_say_what_is_allowed() {
    let msg = load_err(&format!("{BASE}[placement]\nx = [0.3, 0.9]\n"));
    assert!(msg.contains("key `placement.x`") && msg.contains(":6") && msg.contains("0.45"), "{msg}");
    let msg = load_err("name = \"t\"\nseed = 1\ntrials_per_object = 0\nobjects = [\"box\"]\n");
    assert!(msg.contains("key `trials_per_object`") && msg.contains("1..=100000"), "{msg}");
    let msg = load_err(&format!("{BASE}[physics]\ntimestep = 0.5\n"));
    assert!(msg.contains("key `physics.timestep`"), "{msg}");
    let msg = load_err(&format!("{BASE}[cameras]\nrig = \"stereo\"\n"));
    assert!(msg.contains("key `cameras.rig`") && msg.contains("allowed: paper"), "{msg}");
}

#[test]
fn missing_mesh_file_names_key_and_path() {
    let msg = load_err(&format!("{BASE}[[mesh_object]]\nname = \"m\"\npath = \"nowhere/mug.obj\"\ndensity = 500.0\n"));
    assert!(
        msg.contains("key `mesh_object[0].path`") && msg.contains("nowhere/mug.obj") && msg.contains("does not exist"),
        "{msg}"
    );
    assert!(msg.contains(":7"), "{msg}");
}

fn build_err(mesh_name: &str, bytes: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join(mesh_name), bytes).unwrap();
    let p = write(
        dir.path(),
        "s.toml",
        &format!("{BASE}[[mesh_object]]\nname = \"m\"\npath = \"{mesh_name}\"\ndensity = 500.0\n"),
    );
    let scenario = Scenario::load(&p).expect("the scenario itself is valid");
    let e = setup::build_objects(&scenario).expect_err("the mesh must be rejected");
    let msg = e.to_string();
    assert!(msg.contains("s.toml") && msg.contains("object 'm'") && msg.contains(mesh_name), "{msg}");
    msg
}

#[test]
fn unreadable_and_empty_meshes_are_clear_errors() {
    let msg = build_err("garbage.stl", b"this is not an STL file");
    assert!(msg.contains("cannot read mesh"), "{msg}");
    let msg = build_err("empty.obj", b"");
    assert!(msg.contains("no usable triangles"), "{msg}");
    let msg = build_err("mesh.xyz", b"1 2 3");
    assert!(msg.contains("unsupported mesh format") && msg.contains("obj, stl, ply"), "{msg}");
}

#[test]
fn scale_mistakes_are_caught() {
    // A 2 cm cube declared in millimetres: 0.02 mm across is no graspable object.
    let dir = tempfile::tempdir().unwrap();
    grasp_testbed::models::procedural::cuboid([0.02, 0.02, 0.02]).write_stl(&dir.path().join("c.stl")).unwrap();
    let p = write(
        dir.path(),
        "s.toml",
        &format!("{BASE}[[mesh_object]]\nname = \"c\"\npath = \"c.stl\"\nscale = 0.001\ndensity = 500.0\n"),
    );
    let scenario = Scenario::load(&p).unwrap();
    let msg = setup::build_objects(&scenario).unwrap_err().to_string();
    assert!(msg.contains("check the mesh scale"), "{msg}");
}

#[test]
fn repo_scenarios_all_load() {
    for entry in std::fs::read_dir(crate::common::repo().join("scenarios")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
        }
    }
}
