//! Project tasks: provision MuJoCo from the PyPI wheel, then run the main job or the tests.
//!
//! `cargo xtask setup`  – make `.mujoco/3.17.0/lib/libmujoco.so` available (idempotent).
//! `cargo xtask run`    – setup, then the main job on `scenarios/paper.toml`, with ground-truth
//!                        and then learned masks.
//! `cargo xtask test`   – setup, then every test the project has (Rust, then the Python package's).
//! `cargo xtask bench`  – setup, then the benchmarks quoted in the README.

use std::env;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

const MUJOCO_VERSION: &str = "3.17.0";
const LINK_DIR_VAR: &str = "MUJOCO_DYNAMIC_LINK_DIR";

fn main() -> ExitCode {
    let args: Vec<String> = env::args().skip(1).collect();
    let (task, rest) = match args.split_first() {
        Some((t, r)) => (t.as_str(), r.to_vec()),
        None => ("help", Vec::new()),
    };
    let result = match task {
        "setup" => setup().map(|dir| println!("MuJoCo {MUJOCO_VERSION}: {}", dir.display())),
        "run" => setup().and_then(|_| run_main_job(&rest)),
        "test" => setup().and_then(|_| run_tests(&rest)),
        "bench" => setup().and_then(|_| run_bench(&rest)),
        _ => {
            eprintln!("usage: cargo xtask <setup|run|test|bench> [args]");
            return if task == "help" { ExitCode::SUCCESS } else { ExitCode::from(2) };
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("xtask: {message}");
            ExitCode::FAILURE
        }
    }
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

fn project_link_dir() -> PathBuf {
    workspace_root().join(".mujoco").join(MUJOCO_VERSION).join("lib")
}

/// Returns the directory holding `libmujoco.so`, provisioning the project-local copy if needed.
fn setup() -> Result<PathBuf, String> {
    let own = project_link_dir();
    // `.cargo/config.toml` sets the variable to the project-local folder unless the user set it.
    let wanted = env::var_os(LINK_DIR_VAR).map(PathBuf::from).unwrap_or_else(|| own.clone());
    if wanted != own {
        let lib = wanted.join("libmujoco.so");
        return if lib.exists() {
            Ok(wanted)
        } else {
            Err(format!(
                "{LINK_DIR_VAR}={} has no libmujoco.so; unset it to use the project's own MuJoCo",
                wanted.display()
            ))
        };
    }
    if own.join("libmujoco.so").exists() && own.join(format!("libmujoco.so.{MUJOCO_VERSION}")).exists() {
        return Ok(own);
    }
    provision(&own)?;
    Ok(own)
}

fn find_python() -> Result<String, String> {
    for candidate in ["python3", "python"] {
        let ok = Command::new(candidate)
            .args(["-m", "pip", "--version"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if ok {
            return Ok(candidate.to_string());
        }
    }
    Err("MuJoCo is provisioned from its PyPI wheel: install python3 with pip (e.g. `apt-get install python3-pip`) and run this again.".into())
}

fn provision(link_dir: &Path) -> Result<(), String> {
    let python = find_python()?;
    let root = link_dir.parent().expect("lib has a parent");
    let wheel_dir = root.join("wheel");
    fs::create_dir_all(&wheel_dir).map_err(|e| format!("cannot create {}: {e}", wheel_dir.display()))?;
    eprintln!("xtask: downloading mujoco=={MUJOCO_VERSION} from PyPI into {}", wheel_dir.display());
    let status = Command::new(&python)
        .args(["-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:"])
        .arg(format!("mujoco=={MUJOCO_VERSION}"))
        .arg("-d")
        .arg(&wheel_dir)
        .status()
        .map_err(|e| format!("cannot run {python} -m pip: {e}"))?;
    if !status.success() {
        return Err(format!("pip could not download mujoco=={MUJOCO_VERSION} (is PyPI reachable?)"));
    }
    let wheel = fs::read_dir(&wheel_dir)
        .map_err(|e| e.to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl") && p.to_string_lossy().contains(MUJOCO_VERSION))
        .ok_or_else(|| format!("no mujoco {MUJOCO_VERSION} wheel in {}", wheel_dir.display()))?;
    // The wheel is a zip: take the shared library and the headers, nothing else.
    let script = r#"
import sys, zipfile, os, shutil
wheel, root, version = sys.argv[1], sys.argv[2], sys.argv[3]
lib = os.path.join(root, "lib"); inc = os.path.join(root, "include")
os.makedirs(lib, exist_ok=True)
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name == f"mujoco/libmujoco.so.{version}":
            with z.open(name) as src, open(os.path.join(lib, os.path.basename(name)), "wb") as dst:
                shutil.copyfileobj(src, dst)
        elif name.startswith("mujoco/include/") and not name.endswith("/"):
            out = os.path.join(inc, name[len("mujoco/include/"):])
            os.makedirs(os.path.dirname(out), exist_ok=True)
            with z.open(name) as src, open(out, "wb") as dst:
                shutil.copyfileobj(src, dst)
"#;
    let status = Command::new(&python)
        .arg("-c")
        .arg(script)
        .arg(&wheel)
        .arg(root)
        .arg(MUJOCO_VERSION)
        .status()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    let real = link_dir.join(format!("libmujoco.so.{MUJOCO_VERSION}"));
    if !status.success() || !real.exists() {
        return Err(format!("the wheel {} holds no libmujoco.so.{MUJOCO_VERSION}", wheel.display()));
    }
    let link = link_dir.join("libmujoco.so");
    let _ = fs::remove_file(&link);
    std::os::unix::fs::symlink(format!("libmujoco.so.{MUJOCO_VERSION}"), &link)
        .map_err(|e| format!("cannot link {}: {e}", link.display()))?;
    let _ = fs::remove_dir_all(&wheel_dir);
    Ok(())
}

fn cargo() -> Command {
    let mut cmd = Command::new(env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(workspace_root());
    cmd
}

fn check(mut cmd: Command, what: &str) -> Result<(), String> {
    let status = cmd.status().map_err(|e| format!("cannot start {what}: {e}"))?;
    if status.success() { Ok(()) } else { Err(format!("{what} failed ({status})")) }
}

/// The paper's protocol twice: masks from the renderer's ids (`out/paper`), then from the RGB
/// frames through the shipped segmenter (`out/paper_rgb`).
fn run_main_job(extra: &[String]) -> Result<(), String> {
    let run = |out: &str, sets: &[&str], what: &str| {
        let mut cmd = cargo();
        cmd.args(["run", "--release", "-p", "grasp-testbed-cli", "--bin", "grasp-testbed", "--", "run"]);
        cmd.args(["scenarios/paper.toml", "--out", out, "--overwrite"]);
        for s in sets {
            cmd.args(["--set", s]);
        }
        cmd.args(extra);
        check(cmd, what)
    };
    run("out/paper", &[], "the main job")?;
    run(
        "out/paper_rgb",
        &["perception.segmenter=learned", "perception.segmenter_model=../models/segmentation/paper"],
        "the main job through the learned segmenter",
    )
}

fn run_tests(extra: &[String]) -> Result<(), String> {
    // Release: the simulation, rasterizer and estimator tests are hot loops.
    let mut cmd = cargo();
    cmd.args(["test", "--release", "--workspace"]);
    cmd.args(extra);
    check(cmd, "cargo test")?;
    run_python_tests()
}

/// The Python tools the Python tests need, pinned (all have CPython 3.9–3.13 wheels); mypy
/// checks the type stubs against the extension (stubtest).
const PYTHON_TEST_DEPS: [&str; 6] =
    ["maturin==1.16.0", "pytest==9.0.3", "numpy==2.3.5", "ray==2.61.0", "mypy==1.19.0", "pandas==2.3.3"];

/// The Python package's tests: a venv at `.venv` (reused), the pinned tools, `pip install
/// ./python` (maturin reuses the release artifacts `cargo test --release` just built, so only
/// the extension itself is compiled), then pytest on `python/tests`.
fn run_python_tests() -> Result<(), String> {
    let root = workspace_root();
    let venv = root.join(".venv");
    let python = venv.join("bin").join("python");
    if !python.exists() {
        let system = find_python()?;
        eprintln!("xtask: creating the Python test environment {}", venv.display());
        let mut cmd = Command::new(&system);
        cmd.args(["-m", "venv"]).arg(&venv);
        check(cmd, "python3 -m venv (on Debian/Ubuntu: apt-get install python3-venv)")?;
    }
    // The venv's bin first on PATH: pip's build backend calls the venv's `maturin`.
    let bin = venv.join("bin");
    let path = env::var_os("PATH").unwrap_or_default();
    let path = env::join_paths(std::iter::once(bin).chain(env::split_paths(&path))).map_err(|e| e.to_string())?;
    let pip = |args: &[&str], what: &str| {
        let mut cmd = Command::new(&python);
        cmd.current_dir(&root).env("PATH", &path).args(["-m", "pip", "--disable-pip-version-check"]).args(args);
        check(cmd, what)
    };
    pip(
        &["install", "--quiet"].iter().copied().chain(PYTHON_TEST_DEPS).collect::<Vec<_>>(),
        "pip install (test tools)",
    )?;
    eprintln!("xtask: pip install ./python");
    pip(
        &["install", "--quiet", "--no-build-isolation", "--no-deps", "--force-reinstall", "./python"],
        "pip install ./python",
    )?;
    let mut cmd = Command::new(&python);
    cmd.current_dir(&root).env("PATH", &path).args(["-m", "pytest", "python/tests", "-q"]);
    // The CLI the tests compare with: the release binary `cargo test --release` built.
    cmd.env("GRASP_TESTBED_CLI", root.join("target").join("release").join("grasp-testbed"));
    check(cmd, "pytest python/tests")
}

fn run_bench(extra: &[String]) -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["run", "--release", "-p", "grasp-testbed-cli", "--bin", "grasp-testbed", "--", "bench"]);
    cmd.args(extra);
    check(cmd, "the benchmarks")
}
