//! `Model`, `Estimator`, `Estimate` and `estimate()`: 6D pose from one or two binary masks.
//! The estimator knows nothing of MuJoCo, so any segmentation (a user's network) plugs in here.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use grasp_testbed::estimator::{
    CameraView, Estimate, Estimator, EstimatorConfig, EstimatorModel, Method, SupportPlane, TemplateParams,
};
use grasp_testbed::geometry::{Camera, TriMesh};
use grasp_testbed::metrics::NearestNeighbours;
use grasp_testbed::models::object::ObjectSpec;
use grasp_testbed::models::{ObjectModel, PaperObject, Symmetries};
use grasp_testbed::segmentation::Mask;

use crate::convert::{points_to_py, pose_to_py, poses_to_py};
use crate::errors::{EstimateError, SetupError, err, msg};
use crate::scenario::PyScenario;
use crate::sim::PyCamera;

type EstimatorKey = (Method, usize, [u64; 9], u32, u32, Option<PathBuf>, Option<[u64; 3]>, Option<[u64; 4]>);

/// A support plane from Python: (upward normal, height along it).
type PySupport = ([f64; 3], f64);

/// An object model for the estimator and the metrics: surface mesh, point cloud, diameter,
/// symmetries. Build it with `Model.paper(name)`, `Model.from_scenario(scenario, name)`,
/// `Model.from_mesh(path, ...)`, `bop.load_model(...)` or take `Sim.model`.
///
/// A Model keeps the estimators (templates) built for it, one per camera-1 intrinsics, method
/// and view count, so repeated `estimate()` calls pay for the templates once.
#[pyclass(name = "Model", module = "grasp_testbed", frozen)]
pub struct PyModel {
    pub model: Arc<EstimatorModel>,
    nn: OnceLock<Arc<NearestNeighbours>>,
    estimators: Mutex<Vec<(EstimatorKey, Arc<Estimator>)>>,
}

impl PyModel {
    pub fn new(model: EstimatorModel) -> Self {
        PyModel { model: Arc::new(model), nn: OnceLock::new(), estimators: Mutex::new(Vec::new()) }
    }

    pub fn from_object(object: &ObjectModel) -> Self {
        Self::new(EstimatorModel::from_object(object))
    }

    /// The model's nearest-neighbour tree (ADD-S), built once.
    pub fn nn(&self) -> Arc<NearestNeighbours> {
        self.nn.get_or_init(|| Arc::new(NearestNeighbours::new(&self.model.points))).clone()
    }

    /// The estimator for these settings, built (templates: cache or render) on first use.
    /// Call without the GIL.
    fn estimator(
        &self,
        camera1: &Camera,
        method: Method,
        views: usize,
        cache: Option<PathBuf>,
        up: Option<[f64; 3]>,
        support: Option<PySupport>,
    ) -> PyResult<Arc<Estimator>> {
        let k: Vec<u64> = camera1.k.iter().map(|v| v.to_bits()).collect();
        let up_bits = up.map(|u| u.map(f64::to_bits));
        let support_bits = support.map(|(n, h)| [n[0], n[1], n[2], h].map(f64::to_bits));
        let key: EstimatorKey = (
            method,
            views,
            k.try_into().expect("3x3"),
            camera1.width,
            camera1.height,
            cache.clone(),
            up_bits,
            support_bits,
        );
        if let Some((_, e)) = self.estimators.lock().expect("estimator cache").iter().find(|(k, _)| *k == key) {
            return Ok(e.clone());
        }
        let config = EstimatorConfig {
            method,
            templates: TemplateParams { views, ..Default::default() },
            up_prior: up.map(nalgebra::Vector3::from),
            support: support.map(|(n, height)| SupportPlane { up: nalgebra::Vector3::from(n), height }),
            ..Default::default()
        };
        let est = Arc::new(
            Estimator::new((*self.model).clone(), camera1, config, cache.as_deref())
                .map_err(|e| err::<EstimateError>(&e))?,
        );
        let mut cache = self.estimators.lock().expect("estimator cache");
        // Keep a handful (a model is rarely used with many intrinsics).
        if cache.len() >= 8 {
            cache.remove(0);
        }
        cache.push((key, est.clone()));
        Ok(est)
    }
}

pub fn parse_method(method: &str) -> PyResult<Method> {
    crate::run::named(method)
}

fn parse_symmetry(symmetry: Option<&str>, center: nalgebra::Point3<f64>) -> PyResult<Symmetries> {
    match symmetry.unwrap_or("none") {
        "none" => Ok(Symmetries::none()),
        "revolution_z" => Ok(Symmetries::revolution_z(center)),
        "box" => Ok(Symmetries::box_like(center)),
        other => Err(PyValueError::new_err(format!("symmetry '{other}': expected none, revolution_z or box"))),
    }
}

/// The template cache folder: None → the default (`.cache/templates` of the repository, as the
/// CLI run from it), False → no cache, a path → that folder.
pub fn cache_dir(cache: Option<&Bound<'_, PyAny>>) -> PyResult<Option<PathBuf>> {
    match cache {
        None => Ok(Some(crate::run::default_cache())),
        Some(c) if c.is_none() => Ok(Some(crate::run::default_cache())),
        Some(c) => {
            if let Ok(b) = c.extract::<bool>() {
                return Ok(b.then(crate::run::default_cache));
            }
            Ok(Some(c.extract::<PathBuf>().map_err(|_| PyTypeError::new_err("cache: a folder, None or False"))?))
        }
    }
}

#[pymethods]
impl PyModel {
    /// Model.paper(name) -> Model
    ///
    /// One of the paper's procedural objects: box, spoon, bottle, cup or plate.
    #[staticmethod]
    fn paper(py: Python<'_>, name: &str) -> PyResult<Self> {
        let object = PaperObject::from_name(name).ok_or_else(|| {
            PyValueError::new_err(format!("'{name}' is not a paper object (box, spoon, bottle, cup, plate)"))
        })?;
        let built = py.detach(|| ObjectModel::build(&ObjectSpec::paper(object))).map_err(|e| err::<SetupError>(&e))?;
        Ok(Self::from_object(&built))
    }

    /// Model.from_scenario(scenario, name) -> Model
    ///
    /// A scenario object (paper object or `[[mesh_object]]`), built as the scenario builds it.
    #[staticmethod]
    fn from_scenario(py: Python<'_>, scenario: &PyScenario, name: &str) -> PyResult<Self> {
        let spec = scenario.inner.objects.iter().find(|o| o.name == name).ok_or_else(|| {
            let names: Vec<&str> = scenario.inner.objects.iter().map(|o| o.name.as_str()).collect();
            PyValueError::new_err(format!("object '{name}' is not in the scenario (it has: {})", names.join(", ")))
        })?;
        let built = py.detach(|| ObjectModel::build(spec)).map_err(|e| err::<SetupError>(&e))?;
        Ok(Self::from_object(&built))
    }

    /// Model.from_mesh(path, scale=1.0, name=None, symmetry="none", points=2000) -> Model
    ///
    /// A mesh file (OBJ, STL or PLY); `scale` converts its units to metres (0.001 for mm);
    /// `symmetry` is none, revolution_z or box (about the bounding-box centre); `points`
    /// surface samples are used by the estimator and the metrics.
    #[staticmethod]
    #[pyo3(signature = (path, scale = 1.0, name = None, symmetry = None, points = 2000))]
    fn from_mesh(
        py: Python<'_>,
        path: PathBuf,
        scale: f64,
        name: Option<String>,
        symmetry: Option<&str>,
        points: usize,
    ) -> PyResult<Self> {
        let (mesh, _) = py.detach(|| TriMesh::load(&path, scale)).map_err(|e| err::<SetupError>(&e))?;
        let name =
            name.unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
        let cloud = mesh.sample_surface(points.max(1), 0x5eed);
        let mut model = EstimatorModel::from_mesh(&name, &mesh, cloud, Symmetries::none());
        model.symmetries = parse_symmetry(symmetry, model.center)?;
        Ok(Self::new(model))
    }

    /// Name.
    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }

    /// Diameter (largest distance between two surface points), metres.
    #[getter]
    fn diameter(&self) -> f64 {
        self.model.diameter
    }

    /// Surface point cloud, (N, 3) float64, model frame, metres.
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points_to_py(py, &self.model.points)
    }

    /// Bounding-box centre, model frame.
    #[getter]
    fn center(&self) -> [f64; 3] {
        let c = self.model.center;
        [c.x, c.y, c.z]
    }

    /// Symmetry label: none, discrete(N) or continuous(axis).
    #[getter]
    fn symmetry(&self) -> String {
        self.model.symmetries.label()
    }

    /// symmetry_transforms(steps=36) -> numpy.ndarray
    ///
    /// Every symmetry transform including the identity, continuous symmetries discretised into
    /// `steps` rotations, (K, 4, 4) float64 (BOP's get_symmetry_transformations; what MSSD and
    /// MSPD minimise over).
    #[pyo3(signature = (steps = 36))]
    fn symmetry_transforms<'py>(&self, py: Python<'py>, steps: usize) -> PyResult<Bound<'py, PyAny>> {
        poses_to_py(py, &self.model.symmetries.transforms(steps))
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(name={:?}, diameter={:.4} m, points={}, symmetry={})",
            self.model.name,
            self.model.diameter,
            self.model.points.len(),
            self.model.symmetries.label()
        )
    }
}

/// The result of `estimate()`.
#[pyclass(name = "Estimate", module = "grasp_testbed", frozen)]
pub struct PyEstimate {
    inner: Estimate,
    templates_cached: bool,
}

#[pymethods]
impl PyEstimate {
    /// The object's world-from-model pose, (4, 4) float64, metres (through camera 1's extrinsics).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pose_to_py(py, &self.inner.world_from_model)
    }

    /// The object's pose in camera 1's frame (the paper's P), (4, 4) float64.
    #[getter]
    fn camera_from_model<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pose_to_py(py, &self.inner.camera_from_model)
    }

    /// Score in [0, 1]: the silhouettes' mean IoU over the cameras (the confidence).
    #[getter]
    fn score(&self) -> f64 {
        self.inner.confidence
    }

    /// Same as `score`.
    #[getter]
    fn confidence(&self) -> f64 {
        self.inner.confidence
    }

    /// The deciding cost of the chosen hypothesis (lower is better).
    #[getter]
    fn cost(&self) -> f64 {
        self.inner.cost
    }

    /// (template index, θ1, θ2, θ3): the template view and in-plane angle, radians.
    #[getter]
    fn view(&self) -> (usize, f64, f64, f64) {
        self.inner.view
    }

    /// Whether the pose was settled on the `support` plane (on the model's nearest stable rest).
    #[getter]
    fn settled(&self) -> bool {
        self.inner.settled
    }

    /// The views it was estimated from, 0-based (camera 1 is 0): all of them, unless one's
    /// mask showed too little of the object and was left out.
    #[getter]
    fn cameras(&self) -> Vec<usize> {
        self.inner.cameras.clone()
    }

    /// Reasons to trust the result less (empty when none).
    #[getter]
    fn low_confidence(&self) -> Vec<String> {
        self.inner.low_confidence.clone()
    }

    /// Wall times, seconds: {"observe_s", "match_s", "refine_s", "polish_s", "total_s"} (Rust side only).
    #[getter]
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = &self.inner.timings;
        let d = PyDict::new(py);
        d.set_item("observe_s", t.observe_s)?;
        d.set_item("match_s", t.match_s)?;
        d.set_item("refine_s", t.refine_s)?;
        d.set_item("polish_s", t.polish_s)?;
        d.set_item("total_s", t.total_s)?;
        Ok(d)
    }

    /// Whether the templates came from the disk cache (when this estimator was built).
    #[getter]
    fn templates_cached(&self) -> bool {
        self.templates_cached
    }

    fn __repr__(&self) -> String {
        format!(
            "Estimate(score={:.3}, cost={:.4}, total={:.2} ms)",
            self.inner.confidence,
            self.inner.cost,
            self.inner.timings.total_s * 1e3
        )
    }
}

/// Masks as Rust masks: a 2-D bool array, or a list/tuple of 1 or 2 of them (camera 1 first).
/// Bool C-contiguous arrays are read in place (one memcpy into the mask); other dtypes are
/// converted with `numpy.asarray(m, dtype=bool)`.
fn masks_from_py(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Mask>> {
    let items: Vec<Bound<'_, PyAny>> = if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        obj.try_iter()?.collect::<PyResult<_>>()?
    } else {
        vec![obj.clone()]
    };
    items
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let arr: PyReadonlyArray2<bool> = match m.extract() {
                Ok(a) => a,
                Err(_) => {
                    let np = m.py().import("numpy")?;
                    np.call_method1("asarray", (m, "bool"))?
                        .extract()
                        .map_err(|_| PyTypeError::new_err(format!("masks[{i}]: expected a 2-D bool array (H, W)")))?
                }
            };
            let (h, w) = (arr.shape()[0], arr.shape()[1]);
            let data = match arr.as_slice() {
                Ok(s) => s.to_vec(),
                Err(_) => arr.as_array().iter().copied().collect(),
            };
            Mask::new(w, h, data).map_err(|e| err::<EstimateError>(&e))
        })
        .collect()
}

fn cameras_from_py(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Camera>> {
    if let Ok(c) = obj.cast::<PyCamera>() {
        return Ok(vec![c.get().inner.clone()]);
    }
    obj.try_iter()
        .map_err(|_| PyTypeError::new_err("cameras: a Camera or a list of 1 or 2 Cameras"))?
        .map(|c| {
            let c = c?;
            let cam = c.cast::<PyCamera>().map_err(|_| PyTypeError::new_err("cameras: expected Camera objects"))?;
            Ok(cam.get().inner.clone())
        })
        .collect()
}

fn run_estimate(est: &Estimator, masks: &[Mask], cameras: &[Camera]) -> PyResult<Estimate> {
    if masks.len() != cameras.len() {
        return Err(msg::<EstimateError>(format!(
            "{} masks for {} cameras: give one mask per camera (camera 1 first)",
            masks.len(),
            cameras.len()
        )));
    }
    if masks.is_empty() || masks.len() > 2 {
        return Err(msg::<EstimateError>(format!("{} cameras given: the estimator takes 1 or 2", masks.len())));
    }
    let views: Vec<CameraView> = cameras.iter().zip(masks).map(|(camera, mask)| CameraView { camera, mask }).collect();
    est.estimate(&views).map_err(|e| err::<EstimateError>(&e))
}

/// estimate(masks, cameras, model, method="refined", views=200, cache=None, up=None, support=None) -> Estimate
///
/// Estimates the object's 6D pose from its binary silhouette in one or two calibrated cameras.
/// `masks`: an (H, W) bool array, or a list of one per camera (camera 1 first), e.g. from your
/// own segmentation network; `cameras`: a Camera or a list (the same order); `model`: a Model.
/// `method` is "refined" (hypotheses, flips, 6-DoF contour refinement) or "paper" (the paper's
/// method). Templates (`views` view-sphere samples) are built for camera 1's intrinsics on the
/// first call and kept by the Model; `cache` is the template cache folder (None: the default,
/// False: none). `up`: the world direction the model's +z is known to point (an object standing
/// as modelled on a table, e.g. (0, 0, 1)); with it, the refined method prefers the upright pose
/// among poses whose silhouettes agree equally well (a plate and its upside-down twin).
/// `support`: ((nx, ny, nz), height), a plane the object is known to rest on (its upward
/// normal and its offset along it, metres; the testbed's table: ((0, 0, 1), 0.0005), its top
/// plus the objects' contact margin); with it, the refined method turns its pose onto the
/// model's nearest stable rest on the plane and refines it there, which mends the height and
/// the roll that a biased mask costs (`Estimate.settled` says whether it did); with one
/// camera, it also tries the model's rests on the plane. A camera whose mask is empty or under
/// 30 px is left out while another's is usable (`Estimate.cameras`). The GIL is released while
/// estimating. Raises EstimateError on unusable input.
#[pyfunction]
#[pyo3(signature = (masks, cameras, model, method = "refined", views = None, cache = None, up = None, support = None))]
#[allow(clippy::too_many_arguments)]
pub fn estimate(
    py: Python<'_>,
    masks: &Bound<'_, PyAny>,
    cameras: &Bound<'_, PyAny>,
    model: &PyModel,
    method: &str,
    views: Option<usize>,
    cache: Option<&Bound<'_, PyAny>>,
    up: Option<[f64; 3]>,
    support: Option<PySupport>,
) -> PyResult<PyEstimate> {
    let method = parse_method(method)?;
    let views = views.unwrap_or(TemplateParams::default().views);
    let cache = cache_dir(cache)?;
    let masks = masks_from_py(masks)?;
    let cameras = cameras_from_py(cameras)?;
    let cam1 = cameras.first().ok_or_else(|| msg::<EstimateError>("no camera given"))?;
    py.detach(|| {
        let est = model.estimator(cam1, method, views, cache, up, support)?;
        let inner = run_estimate(&est, &masks, &cameras)?;
        Ok(PyEstimate { inner, templates_cached: est.templates_cached })
    })
}

/// An estimator bound to one model, camera-1 intrinsics and method (its templates built once).
///
/// `Estimator(model, camera, method="refined", views=200, cache=None, up=None, support=None)`; then
/// `est.estimate(masks, cameras)`. `estimate()` does the same with an estimator kept by the Model.
#[pyclass(name = "Estimator", module = "grasp_testbed", frozen)]
pub struct PyEstimator {
    inner: Arc<Estimator>,
}

#[pymethods]
impl PyEstimator {
    #[new]
    #[pyo3(signature = (model, camera, method = "refined", views = None, cache = None, up = None, support = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyModel,
        camera: &PyCamera,
        method: &str,
        views: Option<usize>,
        cache: Option<&Bound<'_, PyAny>>,
        up: Option<[f64; 3]>,
        support: Option<PySupport>,
    ) -> PyResult<Self> {
        let method = parse_method(method)?;
        let views = views.unwrap_or(TemplateParams::default().views);
        let cache = cache_dir(cache)?;
        let cam = camera.inner.clone();
        let inner = py.detach(|| model.estimator(&cam, method, views, cache, up, support))?;
        Ok(PyEstimator { inner })
    }

    /// estimate(masks, cameras) -> Estimate
    ///
    /// As the module's `estimate()`, with this estimator's model, method and templates.
    fn estimate(&self, py: Python<'_>, masks: &Bound<'_, PyAny>, cameras: &Bound<'_, PyAny>) -> PyResult<PyEstimate> {
        let masks = masks_from_py(masks)?;
        let cameras = cameras_from_py(cameras)?;
        let est = self.inner.clone();
        py.detach(|| {
            let inner = run_estimate(&est, &masks, &cameras)?;
            Ok(PyEstimate { inner, templates_cached: est.templates_cached })
        })
    }

    /// Number of templates.
    #[getter]
    fn templates(&self) -> usize {
        self.inner.templates.templates.len()
    }

    /// Whether the templates came from the disk cache.
    #[getter]
    fn templates_cached(&self) -> bool {
        self.inner.templates_cached
    }

    /// "refined" or "paper".
    #[getter]
    fn method(&self) -> &'static str {
        grasp_testbed::names::Named::name(self.inner.config.method)
    }
}
