//! Offline templates: the silhouette of the model from each view of the view sphere, at a
//! known distance, through the camera's intrinsics; cached on disk so a second run starts at once.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use rustfft::num_complex::Complex;

use super::model::{EstimatorModel, fnv1a};
use super::shape::{Shape, shape_of};
use super::views::{ViewSample, fibonacci_views};
use crate::geometry::{Camera, Pose};
use crate::render::silhouette::silhouette;
use crate::segmentation::Mask;

/// How templates are made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemplateParams {
    /// Number of views on the sphere (the paper: 200).
    pub views: usize,
    /// Distance z_m of the template camera to the model centre, metres (the paper: 0.8 m).
    pub distance: f64,
    /// Samples of the polar signature (angular resolution 360°/samples).
    pub samples: usize,
}

impl Default for TemplateParams {
    fn default() -> Self {
        TemplateParams { views: 200, distance: 0.8, samples: 360 }
    }
}

/// One template.
#[derive(Clone, Debug)]
pub struct Template {
    /// Its viewpoint (θ1, θ2, R_s).
    pub view: ViewSample,
    /// Silhouette area N_m, pixels.
    pub area: f64,
    /// Silhouette centroid minus the projected model centre, pixels.
    pub centroid_offset: (f64, f64),
    /// Normalised polar signature.
    pub signature: Vec<f64>,
    /// Spread of r(φ) (std / mean).
    pub spread: f64,
    /// Conjugate spectrum of the signature (for FFT correlation).
    pub(crate) spectrum: Vec<Complex<f64>>,
}

/// All templates of one model for one camera.
#[derive(Clone, Debug)]
pub struct TemplateSet {
    /// Parameters.
    pub params: TemplateParams,
    /// Intrinsics the templates were rendered with.
    pub k: Matrix3<f64>,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Model hash.
    pub model_hash: u64,
    /// The templates, in view order.
    pub templates: Vec<Template>,
}

/// Errors with the template cache.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct TemplateCacheError {
    /// Cache file.
    pub path: PathBuf,
    /// Why.
    pub reason: String,
}

const MAGIC: &[u8; 8] = b"GTTMPL02";

/// The pose that puts the model centre at `distance` on the optical axis, seen from `view`.
pub fn template_pose(model: &EstimatorModel, view: &ViewSample, distance: f64) -> Pose {
    let r = view.rotation;
    let t = Vector3::new(0.0, 0.0, distance) - r * model.center.coords;
    Pose::from_parts(Translation3::from(t), r)
}

fn spectrum_of(signature: &[f64]) -> Vec<Complex<f64>> {
    let mut buf: Vec<Complex<f64>> = signature.iter().map(|&x| Complex::new(x, 0.0)).collect();
    rustfft::FftPlanner::new().plan_fft_forward(buf.len()).process(&mut buf);
    buf.into_iter().map(|c| c.conj()).collect()
}

impl TemplateSet {
    /// Renders the templates of `model` through `camera`'s intrinsics (in parallel).
    pub fn build(model: &EstimatorModel, camera: &Camera, params: TemplateParams) -> TemplateSet {
        let cam = Camera { camera_from_world: Pose::identity(), ..camera.clone() };
        let templates = fibonacci_views(params.views)
            .into_par_iter()
            .filter_map(|view| {
                let pose = template_pose(model, &view, params.distance);
                let sil = silhouette(&cam, model.render_mesh(super::Detail::Search), &pose, false, 2);
                let mask = Mask { width: sil.width, height: sil.height, data: sil.inside };
                let shape: Shape = shape_of(&mask, sil.x0, sil.y0, params.samples)?;
                Some(Template {
                    view,
                    area: shape.area,
                    centroid_offset: (shape.centroid.0 - cam.cx(), shape.centroid.1 - cam.cy()),
                    spectrum: spectrum_of(&shape.signature),
                    spread: shape.spread,
                    signature: shape.signature,
                })
            })
            .collect();
        TemplateSet {
            params,
            k: camera.k,
            width: camera.width,
            height: camera.height,
            model_hash: model.hash,
            templates,
        }
    }

    /// The cache key of a model, camera and parameters.
    pub fn key(model: &EstimatorModel, camera: &Camera, params: &TemplateParams) -> u64 {
        let mut bytes: Vec<u8> = Vec::new();
        bytes.extend(model.hash.to_le_bytes());
        for v in camera.k.iter() {
            bytes.extend(v.to_le_bytes());
        }
        bytes.extend(camera.width.to_le_bytes());
        bytes.extend(camera.height.to_le_bytes());
        bytes.extend((params.views as u64).to_le_bytes());
        bytes.extend((params.samples as u64).to_le_bytes());
        bytes.extend(params.distance.to_le_bytes());
        fnv1a(bytes, 1)
    }

    /// Loads the templates from `cache_dir` or builds and stores them there. Returns the set
    /// and whether it came from the cache. A corrupt cache file is rebuilt, not trusted; a
    /// cache folder that cannot be written is reported once and costs only time; an empty set
    /// is never stored.
    pub fn load_or_build(
        model: &EstimatorModel,
        camera: &Camera,
        params: TemplateParams,
        cache_dir: Option<&Path>,
    ) -> (TemplateSet, bool) {
        let Some(dir) = cache_dir else { return (Self::build(model, camera, params), false) };
        let key = Self::key(model, camera, &params);
        let path = dir.join(format!("{}-{key:016x}.tpl", sanitize(&model.name)));
        if let Ok(set) = Self::read(&path) {
            if set.model_hash == model.hash && set.params == params && set.k == camera.k {
                return (set, true);
            }
        }
        let set = Self::build(model, camera, params);
        // An empty set is an error for the caller, never something to find again next time.
        if set.templates.is_empty() {
            return (set, false);
        }
        let written = std::fs::create_dir_all(dir)
            .map_err(|e| TemplateCacheError { path: dir.into(), reason: e.to_string() })
            .and_then(|_| set.write(&path));
        if let Err(e) = written {
            warn_unwritable_cache(dir, &e);
        }
        (set, false)
    }

    /// Writes the set to a file (written to a temporary name, then renamed: never half a file).
    /// An empty set is refused.
    pub fn write(&self, path: &Path) -> Result<(), TemplateCacheError> {
        let err = |e: std::io::Error| TemplateCacheError { path: path.into(), reason: e.to_string() };
        if self.templates.is_empty() {
            return Err(TemplateCacheError { path: path.into(), reason: "an empty template set is not cached".into() });
        }
        let mut b: Vec<u8> = Vec::new();
        b.extend(MAGIC);
        b.extend(self.model_hash.to_le_bytes());
        b.extend((self.params.views as u64).to_le_bytes());
        b.extend((self.params.samples as u64).to_le_bytes());
        b.extend(self.params.distance.to_le_bytes());
        for v in self.k.iter() {
            b.extend(v.to_le_bytes());
        }
        b.extend(self.width.to_le_bytes());
        b.extend(self.height.to_le_bytes());
        b.extend((self.templates.len() as u64).to_le_bytes());
        for t in &self.templates {
            let q = t.view.rotation.quaternion();
            for v in [
                t.view.theta1,
                t.view.theta2,
                q.w,
                q.i,
                q.j,
                q.k,
                t.area,
                t.centroid_offset.0,
                t.centroid_offset.1,
                t.spread,
            ] {
                b.extend(v.to_le_bytes());
            }
            for v in &t.signature {
                b.extend(v.to_le_bytes());
            }
        }
        let tmp = path.with_extension("tmp");
        let mut f = std::fs::File::create(&tmp).map_err(err)?;
        f.write_all(&b).map_err(err)?;
        std::fs::rename(&tmp, path).map_err(err)
    }

    /// Reads a set written by [`TemplateSet::write`].
    pub fn read(path: &Path) -> Result<TemplateSet, TemplateCacheError> {
        let bad = |reason: &str| TemplateCacheError { path: path.into(), reason: reason.into() };
        let mut bytes = Vec::new();
        std::fs::File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)).map_err(|e| bad(&e.to_string()))?;
        let mut r = Reader { b: &bytes, at: 0 };
        if r.take(8).ok_or_else(|| bad("truncated"))? != MAGIC {
            return Err(bad("not a template cache file"));
        }
        let model_hash = r.u64().ok_or_else(|| bad("truncated"))?;
        let views = r.u64().ok_or_else(|| bad("truncated"))? as usize;
        let samples = r.u64().ok_or_else(|| bad("truncated"))? as usize;
        let distance = r.f64().ok_or_else(|| bad("truncated"))?;
        let mut k = [0.0; 9];
        for v in &mut k {
            *v = r.f64().ok_or_else(|| bad("truncated"))?;
        }
        let width = r.u32().ok_or_else(|| bad("truncated"))?;
        let height = r.u32().ok_or_else(|| bad("truncated"))?;
        let n = r.u64().ok_or_else(|| bad("truncated"))? as usize;
        if n > views || samples > 1 << 16 {
            return Err(bad("inconsistent header"));
        }
        let mut templates = Vec::with_capacity(n);
        for _ in 0..n {
            let mut f = [0.0; 10];
            for v in &mut f {
                *v = r.f64().ok_or_else(|| bad("truncated"))?;
            }
            let signature: Vec<f64> =
                (0..samples).map(|_| r.f64()).collect::<Option<_>>().ok_or_else(|| bad("truncated"))?;
            // Stored as built (unit); renormalising would move the last bits, and a cached run
            // must equal a fresh one bit for bit.
            let rotation = UnitQuaternion::new_unchecked(Quaternion::new(f[2], f[3], f[4], f[5]));
            templates.push(Template {
                view: ViewSample { theta1: f[0], theta2: f[1], rotation },
                area: f[6],
                centroid_offset: (f[7], f[8]),
                spread: f[9],
                spectrum: spectrum_of(&signature),
                signature,
            });
        }
        if r.at != bytes.len() {
            return Err(bad("trailing bytes"));
        }
        Ok(TemplateSet {
            params: TemplateParams { views, distance, samples },
            // K was written column-major (nalgebra's storage order).
            k: Matrix3::from_column_slice(&k),
            width,
            height,
            model_hash,
            templates,
        })
    }
}

fn sanitize(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.b.get(self.at..self.at + n)?;
        self.at += n;
        Some(s)
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn f64(&mut self) -> Option<f64> {
        Some(f64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}
/// Says once per folder that the template cache cannot be written (every later estimator
/// for it rebuilds its templates).
fn warn_unwritable_cache(dir: &Path, e: &TemplateCacheError) {
    static WARNED: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());
    let mut warned = WARNED.lock().unwrap_or_else(|p| p.into_inner());
    if !warned.iter().any(|d| d == dir) {
        warned.push(dir.to_path_buf());
        eprintln!("warning: template cache {} is not writable ({e}); templates are rebuilt every run", dir.display());
    }
}
