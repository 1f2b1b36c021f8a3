//! Scenarios: one experiment per TOML file. Raw TOML is parsed strictly (unknown keys are
//! errors), then checked into a [`Scenario`] whose errors name the file, the key, its line
//! and what is allowed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::geometry::pose::rotation_from_blender_euler_xyz;
use crate::grasp::config::GraspConfig;
use crate::grasp::protocol::{Protocol, Stage};
use crate::models::object::{CollisionMode, ObjectSource, ObjectSpec};
use crate::models::{PaperObject, Symmetries};
use crate::names::Named;
use crate::sim::CameraSpec;

/// A scenario error: file, key (dotted path), line when known, and what is wrong or allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{}: {message}", file.display(), location(key, *line))]
pub struct ScenarioError {
    /// The scenario file.
    pub file: PathBuf,
    /// Dotted key, empty when the error is about the whole file.
    pub key: String,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// What is wrong and what is allowed.
    pub message: String,
}

fn location(key: &str, line: Option<usize>) -> String {
    match (key.is_empty(), line) {
        (true, Some(l)) => format!(":{l}"),
        (true, None) => String::new(),
        (false, Some(l)) => format!(":{l}: key `{key}`"),
        (false, None) => format!(": key `{key}`"),
    }
}

/// How objects are set down on the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RestMode {
    /// As modelled: +z up (bottles, cups and plates standing, the spoon lying, the box on its base).
    Upright,
    /// A random stable face of the convex hull.
    Stable,
}

/// Where and how objects are placed for each trial.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Placement {
    /// x range of the object centre on the table, metres.
    pub x: [f64; 2],
    /// y range, metres.
    pub y: [f64; 2],
    /// Yaw range about the table normal, radians.
    pub yaw: [f64; 2],
    /// Rest orientation.
    pub rest: RestMode,
    /// Longest settling time before a trial starts, seconds.
    pub settle_s: f64,
}

/// Which engine simulates a trial's world.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// MuJoCo (the reference).
    #[default]
    Mujoco,
    /// Rapier, built from the same scene ([`crate::sim::rapier`]).
    Rapier,
}

crate::names::named_enum!(Engine, "physics engine", {
    Engine::Mujoco => "mujoco",
    Engine::Rapier => "rapier",
});

/// Physics settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Physics {
    /// The engine (`physics.engine`).
    pub engine: Engine,
    /// Timestep, seconds.
    pub timestep: f64,
    /// Noslip solver iterations (MuJoCo).
    pub noslip_iterations: u32,
    /// Substeps per step (rapier).
    pub rapier_substeps: u32,
    /// Range of object sliding friction, sampled per trial.
    pub friction: [f64; 2],
    /// Range of object mass scale, sampled per trial.
    pub mass_scale: [f64; 2],
}

/// A checked scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The file it came from.
    pub path: PathBuf,
    /// Short name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Base seed; trial seeds derive from it.
    pub seed: u64,
    /// Trials per object.
    pub trials_per_object: usize,
    /// Objects, in order.
    pub objects: Vec<ObjectSpec>,
    /// Placement distribution.
    pub placement: Placement,
    /// Cameras.
    pub cameras: Vec<CameraSpec>,
    /// Physics.
    pub physics: Physics,
    /// Perception.
    pub perception: Perception,
    /// The success protocol (`protocol`; default the full one).
    pub protocol: Protocol,
    /// Grasp settings from `[grasp]` (defaults elsewhere); the run sets orientation and fingers.
    pub grasp: GraspConfig,
    /// The `--set` overrides applied on top of the file, in order.
    pub overrides: Vec<Override>,
    /// Every effective setting (file, defaults and overrides; not the sweep) as JSON: what a
    /// results folder records, and what `--resume` and `compare` check.
    pub config: serde_json::Value,
    /// The `[sweep]` grids: one for a `[sweep]` table, one per `[[sweep]]` table (their
    /// points are run one grid after another).
    pub sweep: Vec<SweepGrid>,
}

/// One sweep grid: dotted keys and the values each takes, in key order (first key slowest).
pub type SweepGrid = Vec<(String, Vec<toml::Value>)>;

/// `[sweep]` (one grid) or `[[sweep]]` (several, run one after another), as written.
type RawSweep = Option<toml::Value>;

/// One grid as read: dotted key to its values.
type RawGrid = BTreeMap<String, Vec<toml::Value>>;

/// The grids of a raw `sweep` value, or the key and what is wrong with it.
fn sweep_grids(raw: RawSweep) -> Result<Vec<RawGrid>, (String, String)> {
    let grid = |t: toml::Table| -> Result<RawGrid, (String, String)> {
        t.into_iter()
            .map(|(k, v)| match v {
                toml::Value::Array(values) => Ok((k, values)),
                other => Err((
                    format!("sweep.{k}"),
                    format!("{other} is not a list: a sweep key takes the list of values it runs, e.g. [1, 2]"),
                )),
            })
            .collect()
    };
    match raw {
        None => Ok(Vec::new()),
        Some(toml::Value::Table(t)) if t.is_empty() => Ok(Vec::new()),
        Some(toml::Value::Table(t)) => Ok(vec![grid(t)?]),
        Some(toml::Value::Array(tables)) => tables
            .into_iter()
            .map(|t| match t {
                toml::Value::Table(t) => grid(t),
                other => Err(("sweep".into(), format!("{other} is not a table: write each grid as a [[sweep]] table"))),
            })
            .collect(),
        Some(other) => Err(("sweep".into(), format!("{other} is neither a [sweep] table nor [[sweep]] tables"))),
    }
}

/// One `--set key=value`: a dotted scenario key and a TOML value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Override {
    /// Dotted key, e.g. `perception.noise`.
    pub key: String,
    /// The value (TOML literal; bare words are strings).
    pub value: toml::Value,
}

impl Override {
    /// An override of `key` with `value`.
    pub fn new(key: impl Into<String>, value: toml::Value) -> Override {
        Override { key: key.into(), value }
    }

    /// Parses `key=value`; the value is a TOML literal (`2`, `0.5`, `[0.6, 1.0]`, `"x"`) or,
    /// failing that, a bare string (`realistic`).
    pub fn parse(text: &str) -> Result<Override, OverrideError> {
        let bad = |reason: &str| OverrideError { text: text.to_string(), reason: reason.to_string() };
        let (key, value) =
            text.split_once('=').ok_or_else(|| bad("expected key=value, e.g. perception.noise=realistic"))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
            return Err(bad("the key must be a dotted name such as perception.views"));
        }
        let value = value.trim();
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}")).ok().and_then(|mut t| t.remove("v"));
        Ok(Override::new(key, parsed.unwrap_or_else(|| toml::Value::String(value.to_string()))))
    }

    /// `key=value` as typed on the command line.
    pub fn label(&self) -> String {
        match &self.value {
            toml::Value::String(s) => format!("{}={s}", self.key),
            v => format!("{}={v}", self.key),
        }
    }

    fn apply(&self, table: &mut toml::Table) -> Result<(), NotATable> {
        let parts: Vec<&str> = self.key.split('.').map(str::trim).collect();
        let (leaf, path) = parts.split_last().expect("keys are non-empty");
        let mut t = table;
        for (depth, part) in path.iter().enumerate() {
            let entry = t.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = entry
                .as_table_mut()
                .ok_or_else(|| NotATable { prefix: parts[..=depth].join("."), key: self.key.clone() })?;
        }
        t.insert(leaf.to_string(), self.value.clone());
        Ok(())
    }
}

/// Smallest image side a camera may have, pixels (a silhouette needs pixels to have a shape).
pub const MIN_IMAGE_SIDE: u32 = 16;

/// Most trials per object a scenario (or `--trials`) may ask for.
pub const MAX_TRIALS_PER_OBJECT: usize = 100_000;

/// A `--set` text that is not `key=value`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{text}`: {reason}")]
pub struct OverrideError {
    /// What was given.
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

/// An override that would set a key below a value that is not a table.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{prefix}` is not a table, so `{key}` cannot be set")]
struct NotATable {
    prefix: String,
    key: String,
}

/// Camera calibration error: the estimator sees cameras perturbed by zero-mean Gaussian noise
/// with these standard deviations, drawn per trial and camera; rendering uses the true ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CalibrationError {
    /// Rotation error about a random axis, radians.
    pub rotation_rad: f64,
    /// Position error per axis, metres.
    pub translation_m: f64,
    /// Relative focal length error (fx and fy independently).
    pub focal_rel: f64,
    /// Principal point error per axis, pixels.
    pub principal_px: f64,
}

impl CalibrationError {
    /// Whether any error is set.
    pub fn is_zero(&self) -> bool {
        self.rotation_rad == 0.0 && self.translation_m == 0.0 && self.focal_rel == 0.0 && self.principal_px == 0.0
    }
}

/// How the estimated perception mode sees the object.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Perception {
    /// Estimator method.
    pub method: crate::estimator::Method,
    /// Cameras used (1 or 2).
    pub cameras: usize,
    /// Template views on the sphere.
    pub views: usize,
    /// Segmentation noise preset name.
    pub noise_name: String,
    /// The noise model (the preset scaled by `perception.noise_scale`).
    pub noise: crate::segmentation::NoiseModel,
    /// Camera calibration error seen by the estimator.
    pub calibration: CalibrationError,
    /// Let the estimator prefer the upright pose among silhouette-equivalent ones (only
    /// when `placement.rest` is `upright`, where that is what the scenario promises).
    pub upright_prior: bool,
    /// Whether the refined estimator settles its pose on the table (`perception.rest_prior`).
    pub rest_prior: RestPrior,
    /// Where the grasp's belief comes from when the run does not say (`--perception`).
    pub mode: super::trial::PerceptionMode,
    /// The error `perturbed` perception injects.
    pub error: super::perturb::PoseErrorSpec,
    /// Which segmenter makes the estimator's masks (`perception.segmenter`).
    pub segmenter: SegmenterKind,
    /// Its model (`perception.segmenter_model`, relative to the scenario file), for `learned`
    /// and `onnx`.
    pub segmenter_model: Option<std::path::PathBuf>,
}

/// Whether the refined estimator settles a trial's pose on the table, where the object lies
/// at rest ([`crate::estimator::EstimatorConfig::support`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RestPrior {
    /// On for masks a segmenter predicted or noise disturbed, or cameras whose calibration
    /// is disturbed; off for exact masks from exact cameras.
    Auto,
    /// Always.
    On,
    /// Never.
    Off,
}

crate::names::named_enum!(RestPrior, "rest prior", {
    RestPrior::Auto => "auto",
    RestPrior::On => "on",
    RestPrior::Off => "off",
});

impl Perception {
    /// How many of a scene's `available` cameras a trial estimates from: the first
    /// [`Perception::cameras`] of them.
    pub fn cameras_used(&self, available: usize) -> usize {
        self.cameras.min(available)
    }

    /// Whether the estimator settles its pose on the table. `auto`: the renderer's exact masks
    /// in exact cameras fix a pose better than a rest does (a scanned face's hull is only
    /// nearly flat, and the engine's soft contacts tilt a body on it by tenths of a degree),
    /// while a predicted mask's boundary bias of about a pixel, or a camera a little off its
    /// calibration, costs the free fit millimetres of height and degrees of roll (README,
    /// "The rest prior").
    pub fn settles_on_table(&self) -> bool {
        match self.rest_prior {
            RestPrior::On => true,
            RestPrior::Off => false,
            RestPrior::Auto => {
                self.segmenter != SegmenterKind::GroundTruth
                    || self.noise != Default::default()
                    || !self.calibration.is_zero()
            }
        }
    }
}

/// The segmenter of estimated perception.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmenterKind {
    /// The renderer's ids (with `perception.noise`).
    GroundTruth,
    /// The project's network ([`crate::segmentation::learned`]) on the RGB frame.
    Learned,
    /// A user's ONNX network ([`crate::segmentation::onnx`]) on the RGB frame.
    Onnx,
}

crate::names::named_enum!(SegmenterKind, "segmenter", {
    SegmenterKind::GroundTruth => "ground_truth",
    SegmenterKind::Learned => "learned",
    SegmenterKind::Onnx => "onnx",
});

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
struct RawPerception {
    method: crate::estimator::Method,
    cameras: usize,
    views: usize,
    noise: String,
    noise_scale: f64,
    calibration: RawCalibration,
    upright_prior: bool,
    rest_prior: String,
    mode: String,
    error: RawPoseError,
    segmenter: String,
    segmenter_model: Option<std::path::PathBuf>,
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
struct RawPoseError {
    translation_m: f64,
    translation_axis: String,
    rotation_deg: f64,
    rotation_axis: String,
}

impl Default for RawPoseError {
    fn default() -> Self {
        RawPoseError {
            translation_m: 0.0,
            translation_axis: "random".into(),
            rotation_deg: 0.0,
            rotation_axis: "random".into(),
        }
    }
}

impl Default for RawPerception {
    fn default() -> Self {
        RawPerception {
            method: crate::estimator::Method::Refined,
            cameras: 2,
            views: 200,
            noise: "perfect".into(),
            noise_scale: 1.0,
            calibration: RawCalibration::default(),
            upright_prior: true,
            rest_prior: "auto".into(),
            mode: "estimated".into(),
            error: RawPoseError::default(),
            segmenter: "ground_truth".into(),
            segmenter_model: None,
        }
    }
}

#[derive(Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawCalibration {
    rotation_deg: f64,
    translation_m: f64,
    focal_rel: f64,
    principal_px: f64,
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    seed: u64,
    trials_per_object: usize,
    #[serde(default)]
    objects: Vec<String>,
    #[serde(default)]
    mesh_object: Vec<RawMeshObject>,
    #[serde(default)]
    placement: RawPlacement,
    #[serde(default)]
    cameras: RawCameras,
    #[serde(default)]
    physics: RawPhysics,
    #[serde(default)]
    perception: RawPerception,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    protocol: Option<RawProtocol>,
    /// Grasp settings ([`GraspConfig`]'s keys; `orientation` and `fingers` come from the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    grasp: Option<toml::Table>,
    #[serde(default, skip_serializing)]
    sweep: RawSweep,
}

/// `protocol = "paper" | "full"`, or a `[protocol]` table.
#[derive(Serialize)]
#[serde(untagged)]
enum RawProtocol {
    Named(String),
    Table(RawProtocolTable),
}

// By hand, not untagged: an untagged enum would hide the table's own error (an unknown key).
impl<'de> Deserialize<'de> for RawProtocol {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match toml::Value::deserialize(d)? {
            toml::Value::String(name) => Ok(RawProtocol::Named(name)),
            table @ toml::Value::Table(_) => {
                RawProtocolTable::deserialize(table).map(RawProtocol::Table).map_err(D::Error::custom)
            }
            other => Err(D::Error::custom(format!(
                "protocol must be \"full\", \"paper\" or a [protocol] table, not a {}",
                other.type_str()
            ))),
        }
    }
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawProtocolTable {
    /// The preset the other keys change (default "full").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stages: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    lift_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hold_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    transport_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    disturbance_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    disturbance_scale: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shake_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shake_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shake_s: Option<f64>,
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawMeshObject {
    name: String,
    path: PathBuf,
    #[serde(default = "one")]
    scale: f64,
    #[serde(default)]
    density: Option<f64>,
    /// Measured mass, kg (as YCB publishes them); `mass` is the same key.
    #[serde(default, alias = "mass")]
    mass_kg: Option<f64>,
    #[serde(default = "default_symmetry")]
    symmetry: String,
    /// A point on the symmetry axis (revolution_z) or the centre (box), metres, mesh frame.
    #[serde(default)]
    symmetry_centre: [f64; 3],
    #[serde(default)]
    collision: Option<CollisionMode>,
    #[serde(default = "default_rgba")]
    rgba: [f32; 4],
    #[serde(default)]
    material: Option<String>,
    #[serde(default)]
    grasp: Vec<RawGrasp>,
}

/// A `[[mesh_object.grasp]]` table.
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawGrasp {
    name: String,
    point: [f64; 3],
    #[serde(default = "straight_down")]
    approach: [f64; 3],
    closing: [f64; 3],
    #[serde(default = "default_tip_depth")]
    tip_depth_m: f64,
    #[serde(default)]
    fingers: Option<String>,
}

fn straight_down() -> [f64; 3] {
    [0.0, 0.0, -1.0]
}
fn default_tip_depth() -> f64 {
    0.03
}

fn one() -> f64 {
    1.0
}
fn default_symmetry() -> String {
    "none".into()
}
fn default_rgba() -> [f32; 4] {
    [0.7, 0.7, 0.7, 1.0]
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
struct RawPlacement {
    x: [f64; 2],
    y: [f64; 2],
    yaw_deg: [f64; 2],
    rest: RestMode,
    settle_s: f64,
}

impl Default for RawPlacement {
    fn default() -> Self {
        RawPlacement {
            x: [-0.10, 0.15],
            y: [-0.15, 0.15],
            yaw_deg: [-180.0, 180.0],
            rest: RestMode::Upright,
            settle_s: 1.5,
        }
    }
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
struct RawCameras {
    rig: String,
    camera: Vec<RawCamera>,
}

impl Default for RawCameras {
    fn default() -> Self {
        RawCameras { rig: "paper".into(), camera: vec![] }
    }
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: String,
    position: [f64; 3],
    blender_euler_deg: [f64; 3],
    #[serde(default = "default_width")]
    width: u32,
    #[serde(default = "default_height")]
    height: u32,
    #[serde(default = "default_focal")]
    focal_mm: f64,
    #[serde(default = "default_sensor")]
    sensor_width_mm: f64,
}

fn default_width() -> u32 {
    1024
}
fn default_height() -> u32 {
    736
}
fn default_focal() -> f64 {
    16.0
}
fn default_sensor() -> f64 {
    36.0
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
struct RawPhysics {
    engine: Engine,
    timestep: f64,
    noslip_iterations: u32,
    rapier_substeps: u32,
    friction: [f64; 2],
    mass_scale: [f64; 2],
}

impl Default for RawPhysics {
    fn default() -> Self {
        RawPhysics {
            engine: Engine::Mujoco,
            timestep: 0.002,
            noslip_iterations: 2,
            rapier_substeps: 2,
            friction: [0.8, 0.8],
            mass_scale: [1.0, 1.0],
        }
    }
}

/// The paper's two cameras (its Blender rig, 1 Blender unit = 0.1 m): 1024 × 736 px,
/// 16 mm lens on a 36 mm-wide sensor.
pub fn paper_rig() -> Vec<CameraSpec> {
    let cam = |name: &str, pos: [f64; 3], euler_deg: [f64; 3]| {
        let q = rotation_from_blender_euler_xyz(
            euler_deg[0].to_radians(),
            euler_deg[1].to_radians(),
            euler_deg[2].to_radians(),
        );
        CameraSpec::from_lens(name, Vector3::from(pos), q, 1024, 736, 16.0, 36.0)
    };
    vec![cam("cam1", [-0.895, -0.910, 1.035], [50.0, 0.0, -45.0]), cam("cam2", [0.0, 0.0, 1.01], [0.0, 0.0, 0.0])]
}

/// Half extents of the table top, metres (see `models/testbed/scene.xml`).
pub const TABLE_HALF: [f64; 2] = [0.45, 0.40];

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        Self::load_with(path, &[])
    }

    /// Reads a scenario file, applies `overrides` (`--set`) and checks the result.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: path.into(),
            key: String::new(),
            line: None,
            message: format!("cannot read scenario: {e}"),
        })?;
        Self::parse_with(&text, path, overrides)
    }

    /// Parses scenario text; `path` names it in errors and anchors relative mesh paths.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        Self::parse_with(text, path, &[])
    }

    /// Parses scenario text with `overrides` applied; errors in an overridden key name the
    /// override instead of a line. Every sweep value is checked too.
    pub fn parse_with(text: &str, path: &Path, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
        let scenario = Self::parse_one(text, path, overrides)?;
        for (key, values) in scenario.sweep.iter().flatten() {
            for v in values {
                let mut point = overrides.to_vec();
                point.push(Override::new(key.clone(), v.clone()));
                Self::parse_one(text, path, &point).map_err(|e| ScenarioError {
                    key: format!("sweep.{key}"),
                    message: format!("value {v}: {}", e.message),
                    line: find_key_line(text, &format!("sweep.{key}")).or(e.line),
                    ..e
                })?;
            }
        }
        Ok(scenario)
    }

    /// The sweep's points: each grid's cartesian product (first key slowest), one grid after
    /// another, each point as the overrides that make it; one empty point when there is no sweep.
    pub fn sweep_points(&self) -> Vec<Vec<Override>> {
        if self.sweep.is_empty() {
            return vec![Vec::new()];
        }
        let mut seen = std::collections::BTreeSet::new();
        self.sweep
            .iter()
            .flat_map(grid_points)
            .filter(|p| {
                let mut labels: Vec<String> = p.iter().map(Override::label).collect();
                labels.sort();
                seen.insert(labels)
            })
            .collect()
    }

    fn parse_one(text: &str, path: &Path, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
        let mut raw: RawScenario = toml::from_str(text).map_err(|e| {
            let line_at = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
            // toml spans an unknown field's whole table; point at the field itself.
            let unknown = e.message().strip_prefix("unknown field `").and_then(|m| m.split('`').next());
            let line = match (e.span(), unknown) {
                (Some(span), Some(field)) => text[span.start.min(text.len())..]
                    .lines()
                    .position(|l| l.split('=').next().is_some_and(|k| k.trim() == field))
                    .map(|k| line_at(span.start) + k)
                    .or(Some(line_at(span.start))),
                (span, _) => span.map(|s| line_at(s.start)),
            };
            // Name the key: the unknown or missing field (with its table), or the key on the
            // error's line.
            let missing = e.message().strip_prefix("missing field `").and_then(|m| m.split('`').next());
            let at = line.and_then(|l| key_at_line(text, l));
            let on_header = line.and_then(|l| text.lines().nth(l - 1)).is_some_and(|l| l.trim_start().starts_with('['));
            let key = match (unknown.or(missing), at) {
                (Some(field), Some(at)) if at.ends_with(field) => at,
                (Some(field), Some(table)) if on_header => format!("{table}.{field}"),
                (Some(field), _) => field.to_string(),
                (None, at) => at.unwrap_or_default(),
            };
            ScenarioError { file: path.into(), key, line, message: e.message().to_string() }
        })?;
        let overridden =
            |key: &str| overrides.iter().rev().find(|o| o.key == key || key.starts_with(&format!("{}.", o.key)));
        if !overrides.is_empty() {
            let labels = overrides.iter().map(Override::label).collect::<Vec<_>>().join(" ");
            let set_err = |message: String| ScenarioError {
                file: path.into(),
                key: String::new(),
                line: None,
                message: format!("{message} (after --set {labels})"),
            };
            let mut table: toml::Table = toml::from_str(text).map_err(|e| set_err(e.message().to_string()))?;
            for o in overrides {
                o.apply(&mut table).map_err(|e| set_err(e.to_string()))?;
            }
            let sweep = std::mem::take(&mut raw.sweep);
            raw = RawScenario::deserialize(toml::Value::Table(table)).map_err(|e| set_err(e.message().to_string()))?;
            raw.sweep = sweep;
        }
        let err = |key: &str, message: String| match overridden(key) {
            Some(o) => ScenarioError {
                file: path.into(),
                key: key.into(),
                line: None,
                message: format!("{message} (set by --set {})", o.label()),
            },
            None => ScenarioError { file: path.into(), key: key.into(), line: find_key_line(text, key), message },
        };
        let mut grids = sweep_grids(std::mem::take(&mut raw.sweep)).map_err(|(key, message)| err(&key, message))?;
        if !overrides.is_empty() {
            // An overridden key is fixed for every point; a grid left without keys goes.
            for g in &mut grids {
                g.retain(|k, _| overridden(k).is_none());
            }
            grids.retain(|g| !g.is_empty());
        }
        for key in grids.iter().flat_map(|g| g.keys()) {
            if key.trim().is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
                return Err(err(
                    &format!("sweep.{key}"),
                    "sweep keys are dotted scenario keys, e.g. \"perception.noise\"".into(),
                ));
            }
            if key.starts_with("sweep") {
                return Err(err(&format!("sweep.{key}"), "a sweep cannot sweep itself".into()));
            }
        }
        if let Some((key, _)) = grids.iter().flatten().find(|(_, v)| v.is_empty()) {
            return Err(err(&format!("sweep.{key}"), "give at least one value".into()));
        }
        if grids.iter().any(|g| g.is_empty()) {
            return Err(err("sweep", "a [[sweep]] table without keys; give each at least one key".into()));
        }
        for (key, values) in grids.iter().flatten() {
            if let Some(v) = values.iter().enumerate().find_map(|(i, v)| values[..i].contains(v).then_some(v)) {
                return Err(err(&format!("sweep.{key}"), format!("the value {v} appears twice; each point runs once")));
            }
        }
        let sweep: Vec<SweepGrid> = grids.into_iter().map(|g| g.into_iter().collect()).collect();
        let mut seen = std::collections::BTreeSet::new();
        // With overrides, fixed keys leave grids that overlap; sweep_points runs those once.
        for point in sweep.iter().flat_map(grid_points).filter(|_| overrides.is_empty()) {
            let mut labels: Vec<String> = point.iter().map(Override::label).collect();
            labels.sort();
            if !seen.insert(labels.clone()) {
                return Err(err(
                    "sweep",
                    format!("the point {} appears in two [[sweep]] grids; each point runs once", labels.join(",")),
                ));
            }
        }
        if raw.name.trim().is_empty() {
            return Err(err("name", "must not be empty".into()));
        }
        if raw.trials_per_object == 0 || raw.trials_per_object > MAX_TRIALS_PER_OBJECT {
            return Err(err(
                "trials_per_object",
                format!("{} is outside 1..={MAX_TRIALS_PER_OBJECT}", raw.trials_per_object),
            ));
        }
        let objects = objects_of(&raw, path, &err)?;
        let placement = placement_of(&raw.placement, &err)?;
        let cameras = cameras_of(&raw.cameras, &err)?;
        let ph = &raw.physics;
        check_physics(ph, &err)?;
        let perception = perception_of(&raw.perception, cameras.len(), placement.rest, path, &err)?;
        let protocol = protocol_of(raw.protocol.as_ref(), &err)?;
        let grasp = grasp_of(raw.grasp.as_ref(), &err)?;
        let config = serde_json::to_value(&raw).expect("scenario settings serialize");
        Ok(Scenario {
            path: path.into(),
            name: raw.name,
            description: raw.description,
            seed: raw.seed,
            trials_per_object: raw.trials_per_object,
            objects,
            placement,
            cameras,
            physics: Physics {
                engine: ph.engine,
                timestep: ph.timestep,
                noslip_iterations: ph.noslip_iterations,
                rapier_substeps: ph.rapier_substeps,
                friction: ph.friction,
                mass_scale: ph.mass_scale,
            },
            perception,
            protocol,
            grasp,
            overrides: overrides.to_vec(),
            config,
            sweep,
        })
    }
}

/// The cartesian product of one grid's values (first key slowest), as overrides.
fn grid_points(grid: &SweepGrid) -> Vec<Vec<Override>> {
    let mut points = vec![Vec::new()];
    for (key, values) in grid {
        points = points
            .into_iter()
            .flat_map(|p| {
                values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(Override::new(key.clone(), v.clone()));
                    q
                })
            })
            .collect();
    }
    points
}

/// Builds a [`ScenarioError`] for a key (its line found in the file, or the override named).
type KeyError<'a> = dyn Fn(&str, String) -> ScenarioError + 'a;

/// The paper objects and mesh objects, checked.
fn objects_of(raw: &RawScenario, path: &Path, err: &KeyError<'_>) -> Result<Vec<ObjectSpec>, ScenarioError> {
    let base_dir = path.parent().unwrap_or(Path::new("."));
    let mut objects = Vec::new();
    for name in &raw.objects {
        let obj = PaperObject::from_name(name).ok_or_else(|| {
            err(
                "objects",
                format!("unknown object '{name}' (allowed: box, spoon, bottle, cup, plate; or add a [[mesh_object]])"),
            )
        })?;
        objects.push(ObjectSpec::paper(obj));
    }
    for (i, m) in raw.mesh_object.iter().enumerate() {
        let key = |k: &str| format!("mesh_object[{i}].{k}");
        check_file_name(&m.name).map_err(|reason| err(&key("name"), reason))?;
        let mesh_path = if m.path.is_absolute() { m.path.clone() } else { base_dir.join(&m.path) };
        if !mesh_path.is_file() {
            return Err(err(&key("path"), format!("mesh file {} does not exist", mesh_path.display())));
        }
        if !(m.scale.is_finite() && m.scale > 0.0) {
            return Err(err(
                &key("scale"),
                format!("{} must be a positive number (1 for metres, 0.001 for millimetres)", m.scale),
            ));
        }
        let density = match (m.density, m.mass_kg) {
            (Some(d), None) if d.is_finite() && (1.0..=25_000.0).contains(&d) => d,
            (Some(d), None) => return Err(err(&key("density"), format!("{d} kg/m³ is outside 1..=25000"))),
            // Replaced by mass / volume when the object is built.
            (None, Some(kg)) if kg.is_finite() && (1e-4..=100.0).contains(&kg) => 1000.0,
            (None, Some(kg)) => return Err(err(&key("mass_kg"), format!("{kg} kg is outside 0.0001..=100"))),
            (Some(_), Some(_)) => {
                return Err(err(&key("mass_kg"), "give `density` (kg/m³) or `mass_kg` (kg), not both".into()));
            }
            (None, None) => {
                return Err(err(
                    &key("density"),
                    "missing: give `density` (kg/m³) or a measured `mass_kg` (kg)".into(),
                ));
            }
        };
        if !m.symmetry_centre.iter().all(|v| v.is_finite()) {
            return Err(err(
                &key("symmetry_centre"),
                format!("{:?} must be three finite numbers (metres)", m.symmetry_centre),
            ));
        }
        let centre = nalgebra::Point3::from(m.symmetry_centre);
        let symmetries = match m.symmetry.as_str() {
            "none" => Symmetries::none(),
            "revolution_z" => Symmetries::revolution_z(centre),
            "box" => Symmetries::box_like(centre),
            other => {
                return Err(err(
                    &key("symmetry"),
                    format!("unknown symmetry '{other}' (allowed: none, revolution_z, box)"),
                ));
            }
        };
        let mut grasps = Vec::new();
        for (j, g) in m.grasp.iter().enumerate() {
            let gkey = |k: &str| key(&format!("grasp[{j}].{k}"));
            let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
            for (k, v) in [("point", &g.point), ("approach", &g.approach), ("closing", &g.closing)] {
                if !finite(v) {
                    return Err(err(&gkey(k), format!("{v:?} must be three finite numbers")));
                }
            }
            let (a, c) = (nalgebra::Vector3::from(g.approach), nalgebra::Vector3::from(g.closing));
            if a.norm() < 1e-9 {
                return Err(err(&gkey("approach"), "must not be zero".into()));
            }
            if (c - a * (c.dot(&a) / a.norm_squared())).norm() < 1e-6 * c.norm().max(1e-9) || c.norm() < 1e-9 {
                return Err(err(&gkey("closing"), "must not be zero or parallel to the approach".into()));
            }
            if !(0.0..=0.15).contains(&g.tip_depth_m) {
                return Err(err(&gkey("tip_depth_m"), format!("{} m is outside 0..=0.15", g.tip_depth_m)));
            }
            if let Some(name) = g.fingers.as_deref() {
                crate::grasp::FingerSet::from_name(name).map_err(|e| err(&gkey("fingers"), e.to_string()))?;
            }
            let fingers = g.fingers.clone();
            grasps.push(crate::models::object::GraspSpec {
                name: g.name.clone(),
                point: g.point,
                approach: g.approach,
                closing: g.closing,
                tip_depth_m: g.tip_depth_m,
                fingers,
            });
        }
        objects.push(ObjectSpec {
            grasps,
            name: m.name.clone(),
            source: ObjectSource::File { path: mesh_path, scale: m.scale },
            density,
            mass: m.mass_kg,
            symmetries: Some(symmetries),
            collision: m.collision,
            rgba: m.rgba,
            material: match &m.material {
                None => crate::models::Material::default(),
                Some(name) => name.parse().map_err(|e| err(&key("material"), format!("{e}")))?,
            },
        });
    }
    if objects.is_empty() {
        return Err(err("objects", "no objects: list paper objects in `objects` or add [[mesh_object]] tables".into()));
    }
    let mut seen = std::collections::BTreeSet::new();
    for o in &objects {
        if !seen.insert(o.name.clone()) {
            return Err(err("objects", format!("object name '{}' appears twice; names must be unique", o.name)));
        }
    }
    Ok(objects)
}

/// The placement distribution, checked.
fn placement_of(p: &RawPlacement, err: &KeyError<'_>) -> Result<Placement, ScenarioError> {
    check_range(&err, "placement.x", p.x, -TABLE_HALF[0], TABLE_HALF[0], "m (the table top)")?;
    check_range(&err, "placement.y", p.y, -TABLE_HALF[1], TABLE_HALF[1], "m (the table top)")?;
    check_range(&err, "placement.yaw_deg", p.yaw_deg, -360.0, 360.0, "degrees")?;
    if !(0.0..=30.0).contains(&p.settle_s) {
        return Err(err("placement.settle_s", format!("{} s is outside 0..=30", p.settle_s)));
    }
    Ok(Placement {
        x: p.x,
        y: p.y,
        yaw: [p.yaw_deg[0].to_radians(), p.yaw_deg[1].to_radians()],
        rest: p.rest,
        settle_s: p.settle_s,
    })
}

/// The cameras: the paper's rig or the listed ones, checked.
fn cameras_of(raw: &RawCameras, err: &KeyError<'_>) -> Result<Vec<CameraSpec>, ScenarioError> {
    Ok(if raw.camera.is_empty() {
        match raw.rig.as_str() {
            "paper" => paper_rig(),
            other => {
                return Err(err(
                    "cameras.rig",
                    format!("unknown rig '{other}' (allowed: paper; or list [[cameras.camera]] tables)"),
                ));
            }
        }
    } else {
        let mut cams = Vec::new();
        for (i, c) in raw.camera.iter().enumerate() {
            let key = |k: &str| format!("cameras.camera[{i}].{k}");
            check_file_name(&c.name).map_err(|reason| err(&key("name"), reason))?;
            if raw.camera[..i].iter().any(|other| other.name == c.name) {
                return Err(err(&key("name"), format!("camera name '{}' appears twice; names must be unique", c.name)));
            }
            if c.width < MIN_IMAGE_SIDE || c.height < MIN_IMAGE_SIDE || c.width > 8192 || c.height > 8192 {
                return Err(err(
                    &key("width"),
                    format!("resolution {}×{} is outside {MIN_IMAGE_SIDE}..=8192 per side", c.width, c.height),
                ));
            }
            let lens_ok = |v: f64| v.is_finite() && v > 0.0;
            if !(lens_ok(c.focal_mm) && lens_ok(c.sensor_width_mm)) {
                return Err(err(&key("focal_mm"), "focal_mm and sensor_width_mm must be positive and finite".into()));
            }
            for (name, v) in [("position", c.position), ("blender_euler_deg", c.blender_euler_deg)] {
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(err(&key(name), format!("{v:?} must be finite")));
                }
            }
            let e = c.blender_euler_deg;
            let q = rotation_from_blender_euler_xyz(e[0].to_radians(), e[1].to_radians(), e[2].to_radians());
            let spec = CameraSpec::from_lens(
                &c.name,
                Vector3::from(c.position),
                q,
                c.width,
                c.height,
                c.focal_mm,
                c.sensor_width_mm,
            );
            // A camera must see the table from above: its centre (the world origin) inside the image.
            let camera = spec.camera();
            if c.position[2] <= 0.0 {
                return Err(err(
                    &key("position"),
                    format!(
                        "camera '{}' at {:?} is under the table top (z = 0): it cannot see the table",
                        c.name, c.position
                    ),
                ));
            }
            if !camera.project_world(&nalgebra::Point3::origin()).is_some_and(|px| camera.contains(&px)) {
                return Err(err(
                    &key("blender_euler_deg"),
                    format!(
                        "camera '{}' at {:?} does not see the table's centre (the world origin): it looks away \
                         or from under the table",
                        c.name, c.position
                    ),
                ));
            }
            cams.push(spec);
        }
        cams
    })
}

/// The `[grasp]` table over the default grasp settings, checked.
fn grasp_of(raw: Option<&toml::Table>, err: &KeyError<'_>) -> Result<GraspConfig, ScenarioError> {
    let Some(table) = raw else { return Ok(GraspConfig::default()) };
    let elsewhere = [
        ("orientation", "set by the run: use --orientation"),
        ("fingers", "set by the run: use --fingers"),
        ("lift_m", "set by the protocol: use protocol.lift_m"),
        ("hold_s", "set by the protocol: use protocol.hold_s"),
        ("record", "set by the run"),
    ];
    for (key, why) in elsewhere {
        if table.contains_key(key) {
            return Err(err(&format!("grasp.{key}"), why.into()));
        }
    }
    let config: GraspConfig = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| err("grasp", e.message().to_string()))?;
    config.validate().map_err(|e| err(&format!("grasp.{}", e.key), e.reason))?;
    Ok(config)
}

/// The success protocol: a preset by name, changed by the table's keys, checked.
fn protocol_of(raw: Option<&RawProtocol>, err: &KeyError<'_>) -> Result<Protocol, ScenarioError> {
    let preset = |name: &str, key: &str| match name {
        "full" => Ok(Protocol::full()),
        "paper" => Ok(Protocol::paper()),
        other => Err(err(key, format!("unknown protocol '{other}' (allowed: full, paper)"))),
    };
    let t = match raw {
        None => return Ok(Protocol::full()),
        Some(RawProtocol::Named(name)) => return preset(name, "protocol"),
        Some(RawProtocol::Table(t)) => t,
    };
    let mut p = preset(t.name.as_deref().unwrap_or("full"), "protocol.name")?;
    if let Some(names) = &t.stages {
        let mut stages = Vec::new();
        for (i, name) in names.iter().enumerate() {
            let stage = Stage::from_name(name).map_err(|e| err(&format!("protocol.stages[{i}]"), e.to_string()))?;
            if stages.contains(&stage) {
                return Err(err(&format!("protocol.stages[{i}]"), format!("'{name}' appears twice")));
            }
            stages.push(stage);
        }
        if stages.first() != Some(&Stage::Lift) {
            return Err(err(
                "protocol.stages",
                "the first stage must be \"lift\" (the object leaves the table)".into(),
            ));
        }
        p.stages = stages;
    }
    let number = |key: &str, v: Option<f64>, lo: f64, hi: f64, unit: &str, into: &mut f64| {
        let Some(v) = v else { return Ok(()) };
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(err(
                &format!("protocol.{key}"),
                format!("{v} {unit} is outside {lo}..={hi}").replace("  ", " "),
            ));
        }
        *into = v;
        Ok(())
    };
    number("lift_m", t.lift_m, 0.02, 0.4, "m", &mut p.lift_m)?;
    number("hold_s", t.hold_s, 0.0, 60.0, "s", &mut p.hold_s)?;
    number("transport_m", t.transport_m, 0.0, 0.5, "m", &mut p.transport_m)?;
    number("disturbance_s", t.disturbance_s, 0.0, 10.0, "s", &mut p.disturbance_s)?;
    number("disturbance_scale", t.disturbance_scale, 0.0, 10.0, "× m·g", &mut p.disturbance_scale)?;
    number("shake_deg", t.shake_deg, 0.0, 45.0, "°", &mut p.shake_deg)?;
    number("shake_hz", t.shake_hz, 0.0, 10.0, "Hz", &mut p.shake_hz)?;
    number("shake_s", t.shake_s, 0.0, 10.0, "s", &mut p.shake_s)?;
    Ok(p)
}

/// The physics settings' ranges.
fn check_physics(ph: &RawPhysics, err: &KeyError<'_>) -> Result<(), ScenarioError> {
    if !(0.0002..=0.01).contains(&ph.timestep) {
        return Err(err("physics.timestep", format!("{} s is outside 0.0002..=0.01", ph.timestep)));
    }
    if ph.noslip_iterations > 100 {
        return Err(err("physics.noslip_iterations", format!("{} is outside 0..=100", ph.noslip_iterations)));
    }
    if !(1..=16).contains(&ph.rapier_substeps) {
        return Err(err("physics.rapier_substeps", format!("{} is outside 1..=16", ph.rapier_substeps)));
    }
    check_range(&err, "physics.friction", ph.friction, 0.0, 3.0, "")?;
    check_range(&err, "physics.mass_scale", ph.mass_scale, 0.1, 10.0, "")?;
    Ok(())
}

/// The perception settings, checked against the rig's camera count.
fn perception_of(
    pc: &RawPerception,
    n_cameras: usize,
    rest: RestMode,
    scenario_path: &Path,
    err: &KeyError<'_>,
) -> Result<Perception, ScenarioError> {
    let segmenter = SegmenterKind::from_name(&pc.segmenter).map_err(|e| err("perception.segmenter", e.to_string()))?;
    let base_dir = scenario_path.parent().unwrap_or(Path::new("."));
    let segmenter_model =
        pc.segmenter_model.as_ref().map(|m| if m.is_absolute() { m.clone() } else { base_dir.join(m) });
    match (segmenter, &segmenter_model) {
        (SegmenterKind::GroundTruth, Some(_)) => {
            return Err(err(
                "perception.segmenter_model",
                "is only read by perception.segmenter = \"learned\" or \"onnx\"; remove it or choose one".into(),
            ));
        }
        (SegmenterKind::Learned | SegmenterKind::Onnx, None) => {
            return Err(err(
                "perception.segmenter_model",
                format!(
                    "is required with perception.segmenter = \"{}\" (a model folder from `grasp-testbed train-seg`, or an .onnx file)",
                    segmenter.name()
                ),
            ));
        }
        (SegmenterKind::Learned | SegmenterKind::Onnx, Some(_)) if pc.noise != "perfect" => {
            return Err(err(
                "perception.noise",
                format!(
                    "'{}' degrades ground-truth masks only; with a learned segmenter the network makes the errors (use \"perfect\")",
                    pc.noise
                ),
            ));
        }
        _ => {}
    }
    if !(1..=2).contains(&pc.cameras) || pc.cameras > n_cameras {
        return Err(err(
            "perception.cameras",
            format!("{} is not allowed: 1 or 2, at most the rig's {} cameras", pc.cameras, n_cameras),
        ));
    }
    if !(20..=5000).contains(&pc.views) {
        return Err(err("perception.views", format!("{} is outside 20..=5000", pc.views)));
    }
    let noise = crate::segmentation::NoiseModel::from_name(&pc.noise).ok_or_else(|| {
        err("perception.noise", format!("unknown noise preset '{}' (allowed: perfect, realistic)", pc.noise))
    })?;
    if !(pc.noise_scale.is_finite() && (0.0..=10.0).contains(&pc.noise_scale)) {
        return Err(err("perception.noise_scale", format!("{} is outside 0..=10", pc.noise_scale)));
    }
    let cal = &pc.calibration;
    for (key, v, hi) in [
        ("perception.calibration.rotation_deg", cal.rotation_deg, 10.0),
        ("perception.calibration.translation_m", cal.translation_m, 0.1),
        ("perception.calibration.focal_rel", cal.focal_rel, 0.2),
        ("perception.calibration.principal_px", cal.principal_px, 100.0),
    ] {
        if !(v.is_finite() && (0.0..=hi).contains(&v)) {
            return Err(err(key, format!("{v} is outside 0..={hi} (a standard deviation)")));
        }
    }
    use crate::names::Named;
    let mode = super::trial::PerceptionMode::from_name(&pc.mode).map_err(|e| err("perception.mode", e.to_string()))?;
    let pe = &pc.error;
    let axis = |key: &str, name: &str| super::perturb::ErrorAxis::from_name(name).map_err(|e| err(key, e.to_string()));
    if !(pe.translation_m.is_finite() && (0.0..=0.5).contains(&pe.translation_m)) {
        return Err(err(
            "perception.error.translation_m",
            format!("{} is outside 0..=0.5 (a magnitude in metres; the axis sets the direction)", pe.translation_m),
        ));
    }
    if !(pe.rotation_deg.is_finite() && (0.0..=180.0).contains(&pe.rotation_deg)) {
        return Err(err(
            "perception.error.rotation_deg",
            format!("{} is outside 0..=180 (a magnitude in degrees; the axis sets the direction)", pe.rotation_deg),
        ));
    }
    let error = super::perturb::PoseErrorSpec {
        translation_m: pe.translation_m,
        translation_axis: axis("perception.error.translation_axis", &pe.translation_axis)?,
        rotation_rad: pe.rotation_deg.to_radians(),
        rotation_axis: axis("perception.error.rotation_axis", &pe.rotation_axis)?,
    };
    Ok(Perception {
        mode,
        error,
        method: pc.method,
        cameras: pc.cameras,
        views: pc.views,
        noise_name: pc.noise.clone(),
        noise: noise.scaled(pc.noise_scale),
        calibration: CalibrationError {
            rotation_rad: cal.rotation_deg.to_radians(),
            translation_m: cal.translation_m,
            focal_rel: cal.focal_rel,
            principal_px: cal.principal_px,
        },
        upright_prior: pc.upright_prior && rest == RestMode::Upright,
        rest_prior: RestPrior::from_name(&pc.rest_prior).map_err(|e| err("perception.rest_prior", e.to_string()))?,
        segmenter,
        segmenter_model,
    })
}

/// Names that become parts of file names (`cam1_rgb.png`, `cam1_mask_cup.png`): never a
/// path, never empty.
/// A name that may name files: 1 to 64 of A–Z, a–z, 0–9, '_', '-', '.', not starting with '.'.
pub(crate) fn check_file_name(name: &str) -> Result<(), String> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || "_-.".contains(c);
    if name.is_empty() || name.len() > 64 || name.starts_with('.') || !name.chars().all(ok_char) {
        return Err(format!(
            "'{name}' is not allowed: 1 to 64 of A–Z, a–z, 0–9, '_', '-', '.', not starting with '.' (it names files)"
        ));
    }
    Ok(())
}

fn check_range(err: &KeyError<'_>, key: &str, r: [f64; 2], lo: f64, hi: f64, unit: &str) -> Result<(), ScenarioError> {
    if r.iter().all(|v| v.is_finite()) && lo <= r[0] && r[0] <= r[1] && r[1] <= hi {
        Ok(())
    } else {
        Err(err(
            key,
            format!("range [{}, {}] must satisfy {lo} ≤ min ≤ max ≤ {hi} {unit}", r[0], r[1]).trim_end().to_string(),
        ))
    }
}

/// The dotted key set on 1-based line `line` of TOML text: the line's own key under the last
/// `[table]` header above it (`perception.views`), or the header itself.
fn key_at_line(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let here = lines.get(line.checked_sub(1)?)?.trim();
    fn header(l: &str) -> Option<&str> {
        l.strip_prefix('[').and_then(|l| l.trim_start_matches('[').split(']').next()).map(str::trim)
    }
    if let Some(h) = header(here) {
        return Some(h.to_string());
    }
    let own = here.split('=').next()?.trim().trim_matches('"');
    if own.is_empty() {
        return None;
    }
    let table = lines[..line - 1].iter().rev().find_map(|l| header(l.trim()));
    Some(match table {
        Some(t) => format!("{t}.{own}"),
        None => own.to_string(),
    })
}

/// Best-effort line of a dotted key (`placement.x`, `mesh_object[1].path`) in TOML text.
fn find_key_line(text: &str, key: &str) -> Option<usize> {
    let parts: Vec<&str> = key.split('.').collect();
    let (leaf, sections) = parts.split_last()?;
    let strip_index = |s: &str| -> (String, usize) {
        match s.split_once('[') {
            Some((name, rest)) => (name.to_string(), rest.trim_end_matches(']').parse().unwrap_or(0)),
            None => (s.to_string(), 0),
        }
    };
    let header: Vec<(String, usize)> = sections.iter().map(|s| strip_index(s)).collect();
    let header_name = header.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(".");
    let wanted_index = header.last().map(|(_, i)| *i).unwrap_or(0);
    let mut in_section = sections.is_empty();
    let mut seen = 0usize;
    let (leaf, _) = strip_index(leaf);
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            let name = t.trim_matches(|c| c == '[' || c == ']').trim();
            in_section = false;
            if name == header_name {
                if t.starts_with("[[") {
                    in_section = seen == wanted_index;
                    seen += 1;
                } else {
                    in_section = true;
                }
            }
            continue;
        }
        if in_section {
            if let Some((k, _)) = t.split_once('=') {
                if k.trim() == leaf {
                    return Some(i + 1);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines() {
        let t = "name = \"a\"\n[placement]\nx = [0, 1]\n[[mesh_object]]\npath = \"a\"\n[[mesh_object]]\npath = \"b\"\n";
        assert_eq!(find_key_line(t, "placement.x"), Some(3));
        assert_eq!(find_key_line(t, "mesh_object[1].path"), Some(7));
        assert_eq!(find_key_line(t, "name"), Some(1));
    }

    #[test]
    fn the_rest_prior_is_on_for_predicted_or_noisy_masks_and_named_in_errors() {
        let path = Path::new("s.toml");
        let with = |perception: &str| {
            Scenario::parse(
                &format!(
                    "name = \"s\"\nseed = 1\ntrials_per_object = 1\nobjects = [\"box\"]\n[perception]\n{perception}"
                ),
                path,
            )
        };
        let settles = |perception: &str| with(perception).unwrap().perception.settles_on_table();
        assert!(!settles(""), "exact masks: off");
        assert!(settles("noise = \"realistic\"\n"));
        assert!(settles("segmenter = \"learned\"\nsegmenter_model = \"m\"\n"));
        assert!(settles("[perception.calibration]\nrotation_deg = 0.5\n"));
        assert!(settles("rest_prior = \"on\"\n"));
        assert!(!settles("noise = \"realistic\"\nrest_prior = \"off\"\n"));
        let e = with("rest_prior = \"maybe\"\n").unwrap_err().to_string();
        assert!(e.contains("perception.rest_prior") && e.contains("s.toml") && e.contains("auto"), "{e}");
    }
}
