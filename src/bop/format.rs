//! BOP file contents as plain data.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::geometry::Pose;
use crate::geometry::pose::pose_from_rt;
use crate::models::ObjectModel;

/// Errors reading or writing BOP files.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct BopError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub reason: String,
}

fn bop_err(path: &Path, e: impl std::fmt::Display) -> BopError {
    BopError { path: path.display().to_string(), reason: e.to_string() }
}

/// A continuous symmetry as in `models_info.json` (mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetryMm {
    /// Axis.
    pub axis: [f64; 3],
    /// A point on the axis, mm.
    pub offset: [f64; 3],
}

/// One entry of `models_info.json` (mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Diameter, mm.
    pub diameter: f64,
    /// Bounding box minimum x, mm.
    pub min_x: f64,
    /// Bounding box minimum y, mm.
    pub min_y: f64,
    /// Bounding box minimum z, mm.
    pub min_z: f64,
    /// Bounding box size x, mm.
    pub size_x: f64,
    /// Bounding box size y, mm.
    pub size_y: f64,
    /// Bounding box size z, mm.
    pub size_z: f64,
    /// Discrete symmetries, row-major 4×4 with translation in mm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetries_discrete: Vec<[f64; 16]>,
    /// Continuous symmetries.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetries_continuous: Vec<ContinuousSymmetryMm>,
}

impl ModelInfo {
    /// The info of an object model.
    pub fn of(model: &ObjectModel) -> Self {
        let (lo, hi) = model.bounds();
        let size = hi - lo;
        let discrete = model
            .symmetries
            .discrete
            .iter()
            .map(|s| {
                let m = s.to_homogeneous();
                let mut out = [0.0; 16];
                for r in 0..4 {
                    for c in 0..4 {
                        out[r * 4 + c] = if c == 3 && r < 3 { m[(r, c)] * 1000.0 } else { m[(r, c)] };
                    }
                }
                out
            })
            .collect();
        let continuous = model
            .symmetries
            .continuous
            .iter()
            .map(|c| ContinuousSymmetryMm { axis: c.axis.into(), offset: (c.offset.coords * 1000.0).into() })
            .collect();
        ModelInfo {
            diameter: model.diameter * 1000.0,
            min_x: lo.x * 1000.0,
            min_y: lo.y * 1000.0,
            min_z: lo.z * 1000.0,
            size_x: size.x * 1000.0,
            size_y: size.y * 1000.0,
            size_z: size.z * 1000.0,
            symmetries_discrete: discrete,
            symmetries_continuous: continuous,
        }
    }

    /// The symmetries in metres, as the metrics use them.
    pub fn symmetries(&self) -> crate::models::Symmetries {
        use crate::models::symmetry::ContinuousSymmetry;
        let discrete = self
            .symmetries_discrete
            .iter()
            .map(|m| {
                let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
                pose_from_rt(&r, &(Vector3::new(m[3], m[7], m[11]) / 1000.0))
            })
            .collect();
        let continuous = self
            .symmetries_continuous
            .iter()
            .map(|c| ContinuousSymmetry {
                axis: Vector3::from(c.axis).normalize(),
                offset: (Vector3::from(c.offset) / 1000.0).into(),
            })
            .collect();
        crate::models::Symmetries { discrete, continuous }
    }
}

/// One image's entry in `scene_camera.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SceneCamera {
    /// Row-major K.
    pub cam_K: [f64; 9],
    /// Multiply depth PNG values by this to get millimetres.
    pub depth_scale: f64,
    /// World-to-camera rotation, row-major.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_R_w2c: Option<[f64; 9]>,
    /// World-to-camera translation, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_t_w2c: Option<[f64; 3]>,
}

impl SceneCamera {
    /// K as a matrix.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.cam_K)
    }

    /// The world-to-camera pose (metres), when given.
    pub fn camera_from_world(&self) -> Option<Pose> {
        Some(pose_from_bop(self.cam_R_w2c.as_ref()?, self.cam_t_w2c.as_ref()?))
    }
}

/// One object instance in `scene_gt.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct GtPose {
    /// Object id (1-based, `models/obj_XXXXXX.ply`).
    pub obj_id: u32,
    /// Model-to-camera rotation, row-major.
    pub cam_R_m2c: [f64; 9],
    /// Model-to-camera translation, mm.
    pub cam_t_m2c: [f64; 3],
}

impl GtPose {
    /// The model-to-camera pose in metres.
    pub fn pose(&self) -> Pose {
        pose_from_bop(&self.cam_R_m2c, &self.cam_t_m2c)
    }
}

/// One object instance in `scene_gt_info.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GtInfo {
    /// Bounding box of the full silhouette (x, y, w, h); -1s when empty.
    pub bbox_obj: [i64; 4],
    /// Bounding box of the visible part.
    pub bbox_visib: [i64; 4],
    /// Pixels of the full silhouette.
    pub px_count_all: u64,
    /// Pixels of the full silhouette with valid depth.
    pub px_count_valid: u64,
    /// Visible pixels.
    pub px_count_visib: u64,
    /// `px_count_visib / px_count_all` (0 when nothing is in view).
    pub visib_fract: f64,
}

/// `scene_camera.json`: im_id → camera.
pub type SceneCameraFile = BTreeMap<u32, SceneCamera>;
/// `scene_gt.json`: im_id → instances.
pub type SceneGtFile = BTreeMap<u32, Vec<GtPose>>;
/// `scene_gt_info.json`: im_id → instances.
pub type SceneGtInfoFile = BTreeMap<u32, Vec<GtInfo>>;
/// `models_info.json`: obj_id → info.
pub type ModelsInfoFile = BTreeMap<u32, ModelInfo>;

/// Reads a JSON file.
pub fn load_json<T: DeserializeOwned>(path: &Path) -> Result<T, BopError> {
    let text = std::fs::read_to_string(path).map_err(|e| bop_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| bop_err(path, e))
}

/// Writes a JSON file (pretty, as BOP's own tools write them).
pub fn save_json<T: Serialize>(path: &Path, value: &T) -> Result<(), BopError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| bop_err(path, e))?;
    std::fs::write(path, text).map_err(|e| bop_err(path, e))
}

/// A pose to BOP's row-major R and t in mm.
pub fn pose_to_bop(pose: &Pose) -> ([f64; 9], [f64; 3]) {
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let mut rr = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            rr[i * 3 + j] = m[(i, j)];
        }
    }
    let t = pose.translation.vector * 1000.0;
    (rr, [t.x, t.y, t.z])
}

/// BOP's row-major R and t in mm to a pose in metres.
pub fn pose_from_bop(r: &[f64; 9], t_mm: &[f64; 3]) -> Pose {
    pose_from_rt(&Matrix3::from_row_slice(r), &(Vector3::from(*t_mm) / 1000.0))
}

/// K as BOP's row-major array.
pub fn k_to_bop(k: &Matrix3<f64>) -> [f64; 9] {
    let mut out = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            out[i * 3 + j] = k[(i, j)];
        }
    }
    out
}

/// One row of a BOP results CSV (`scene_id,im_id,obj_id,score,R,t,time`).
#[derive(Clone, Debug, PartialEq)]
pub struct ResultRow {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Confidence.
    pub score: f64,
    /// Estimated model-to-camera pose (metres).
    pub pose: Pose,
    /// Seconds spent on the image (-1 if unknown).
    pub time: f64,
}

/// Writes a BOP results CSV: R row-major and space separated, t in mm.
pub fn save_results_csv(path: &Path, rows: &[ResultRow]) -> Result<(), BopError> {
    let mut out = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    for r in rows {
        let (rr, t) = pose_to_bop(&r.pose);
        let join = |v: &[f64]| v.iter().map(|x| format!("{x:.9}")).collect::<Vec<_>>().join(" ");
        out += &format!(
            "{},{},{},{:.6},{},{},{:.6}\n",
            r.scene_id,
            r.im_id,
            r.obj_id,
            r.score,
            join(&rr),
            join(&t),
            r.time
        );
    }
    std::fs::write(path, out).map_err(|e| bop_err(path, e))
}

/// Reads a BOP results CSV.
pub fn load_results_csv(path: &Path) -> Result<Vec<ResultRow>, BopError> {
    let text = std::fs::read_to_string(path).map_err(|e| bop_err(path, e))?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |what: &str| bop_err(path, format!("line {}: {what}", n + 1));
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 {
            return Err(bad("expected 7 comma-separated fields: scene_id,im_id,obj_id,score,R,t,time"));
        }
        let nums = |s: &str| -> Result<Vec<f64>, BopError> {
            s.split_whitespace().map(|x| x.parse::<f64>().map_err(|_| bad("not a number"))).collect()
        };
        let (r, t) = (nums(f[4])?, nums(f[5])?);
        if r.len() != 9 || t.len() != 3 {
            return Err(bad("R needs 9 values and t 3"));
        }
        let parse_u = |s: &str| s.trim().parse::<u32>().map_err(|_| bad("id is not an integer"));
        rows.push(ResultRow {
            scene_id: parse_u(f[0])?,
            im_id: parse_u(f[1])?,
            obj_id: parse_u(f[2])?,
            score: f[3].trim().parse().map_err(|_| bad("score is not a number"))?,
            pose: pose_from_bop(&r.try_into().expect("9"), &t.try_into().expect("3")),
            time: f[6].trim().parse().map_err(|_| bad("time is not a number"))?,
        });
    }
    Ok(rows)
}

/// `IMID_GTID.png`, as BOP names masks.
pub fn mask_file_name(im_id: u32, gt_id: usize) -> String {
    format!("{im_id:06}_{gt_id:06}.png")
}

/// `obj_XXXXXX.ply`.
pub fn model_file_name(obj_id: u32) -> String {
    format!("obj_{obj_id:06}.ply")
}

/// The name of each object of a BOP dataset: its `dataset_info.json`'s `"objects"` (obj_id →
/// name) where it has one, else `obj_XXXXXX`. Evaluation and training name classes alike, so a
/// segmentation model trained on a dataset's models knows its objects.
pub fn object_names(dataset_dir: &Path, ids: impl IntoIterator<Item = u32>) -> BTreeMap<u32, String> {
    let declared: BTreeMap<u32, String> = load_json::<serde_json::Value>(&dataset_dir.join("dataset_info.json"))
        .ok()
        .and_then(|v| v.get("objects").cloned())
        .and_then(|o| serde_json::from_value::<BTreeMap<u32, String>>(o).ok())
        .unwrap_or_default();
    ids.into_iter().map(|id| (id, declared.get(&id).cloned().unwrap_or_else(|| format!("obj_{id:06}")))).collect()
}
