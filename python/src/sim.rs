//! `Camera` and `Sim`: a running MuJoCo simulation of one scenario object, its CPU renderer and
//! tactile pads.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use numpy::ndarray::{Ix1, Ix2, Ix3};
use pyo3::exceptions::{PyIndexError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use grasp_testbed::experiment::dataset::image_rng;
use grasp_testbed::experiment::placement::table_pose;
use grasp_testbed::experiment::{Scenario, setup};
use grasp_testbed::geometry::Camera;
use grasp_testbed::models::ObjectModel;
use grasp_testbed::render::{Outputs, seg};
use grasp_testbed::sim::{Physics, SceneRenderer};
use grasp_testbed::sim::{Scene, Sim};

use crate::convert::{array, mat3_from_py, mat3_to_py, pose_from_py, pose_to_py};
use crate::errors::{RenderError, SetupError, SimulationError, err};
use crate::estimate::PyModel;
use crate::scenario::PyScenario;

/// A calibrated pinhole camera (OpenCV convention: x right, y down, z forward).
///
/// `Camera(K, width, height, camera_from_world=None, name="camera")`: K is 3×3, the pose is
/// the 4×4 world-to-camera transform (identity when None). Sim cameras come from `Sim.camera()`.
#[pyclass(name = "Camera", module = "grasp_testbed", frozen)]
#[derive(Clone)]
pub struct PyCamera {
    pub inner: Camera,
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(signature = (K, width, height, camera_from_world = None, name = "camera".to_string()))]
    #[allow(non_snake_case)]
    fn new(
        K: &Bound<'_, PyAny>,
        width: u32,
        height: u32,
        camera_from_world: Option<&Bound<'_, PyAny>>,
        name: String,
    ) -> PyResult<Self> {
        let k = mat3_from_py(K, "K")?;
        let camera_from_world = match camera_from_world {
            Some(p) if !p.is_none() => pose_from_py(p, "camera_from_world")?,
            _ => grasp_testbed::geometry::Pose::identity(),
        };
        let inner = Camera { name, width, height, k, camera_from_world };
        inner.validate().map_err(|e| PyValueError::new_err(format!("camera: {e}")))?;
        Ok(PyCamera { inner })
    }

    /// Name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }

    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }

    /// Intrinsics, (3, 3) float64.
    #[getter(K)]
    #[allow(non_snake_case)]
    fn K<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        mat3_to_py(py, &self.inner.k)
    }

    /// World-to-camera transform, (4, 4) float64.
    #[getter]
    fn camera_from_world<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pose_to_py(py, &self.inner.camera_from_world)
    }

    /// Camera-to-world transform (the camera's pose in the world), (4, 4) float64.
    #[getter]
    fn world_from_camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pose_to_py(py, &self.inner.world_from_camera())
    }

    /// Image shape as numpy orders it: (height, width).
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.inner.height as usize, self.inner.width as usize)
    }

    fn __repr__(&self) -> String {
        format!(
            "Camera(name={:?}, {}x{}, fx={:.2}, fy={:.2}, cx={:.2}, cy={:.2})",
            self.inner.name,
            self.inner.width,
            self.inner.height,
            self.inner.fx(),
            self.inner.fy(),
            self.inner.cx(),
            self.inner.cy()
        )
    }
}

pub struct SimInner {
    sim: Sim,
    renderer: SceneRenderer,
    model: ObjectModel,
    scenario: Scenario,
    seed: u64,
}

/// A simulation of one object of a scenario on the testbed's table (arm, hand, tactile pads,
/// cameras), as a grasp trial sees it.
///
/// `Sim(scenario, seed=None, object=None, models=None)`: `object` is a name or index in
/// `scenario.objects` (default: the first); `seed` (default: the scenario's) draws the object's
/// placement on `reset()`. `models` is the robot/scene model folder (default: the CLI's).
/// `Sim.reset(grasp_testbed.trial_seed(seed, i))` reproduces the placement of trial `i`.
#[pyclass(name = "Sim", module = "grasp_testbed")]
pub struct PySim {
    inner: Mutex<SimInner>,
    scene: Arc<Scene>,
    object_name: String,
}

impl PySim {
    fn lock(&self) -> PyResult<MutexGuard<'_, SimInner>> {
        self.inner.try_lock().map_err(|_| PyRuntimeError::new_err("this Sim is in use by another thread"))
    }

    fn camera_index(&self, camera: &Bound<'_, PyAny>) -> PyResult<usize> {
        let cams = self.scene.cameras();
        if let Ok(i) = camera.extract::<usize>() {
            if i >= cams.len() {
                return Err(PyIndexError::new_err(format!("camera {i}: the scene has {} cameras", cams.len())));
            }
            return Ok(i);
        }
        if let Ok(name) = camera.extract::<String>() {
            return self.scene.camera_index(&name).ok_or_else(|| {
                let names: Vec<&str> = cams.iter().map(|c| c.name.as_str()).collect();
                RenderError::new_err(format!("unknown camera '{name}' (the scene has: {})", names.join(", ")))
            });
        }
        Err(PyTypeError::new_err("camera: an index or a name"))
    }
}

#[pymethods]
impl PySim {
    #[new]
    #[pyo3(signature = (scenario, seed = None, object = None, models = None))]
    fn new(
        py: Python<'_>,
        scenario: &PyScenario,
        seed: Option<u64>,
        object: Option<&Bound<'_, PyAny>>,
        models: Option<PathBuf>,
    ) -> PyResult<Self> {
        let scenario = scenario.inner.clone();
        let index = match object {
            None => 0,
            Some(o) if o.is_none() => 0,
            Some(o) => {
                if let Ok(i) = o.extract::<usize>() {
                    i
                } else {
                    let name: String = o.extract().map_err(|_| PyTypeError::new_err("object: a name or an index"))?;
                    scenario.objects.iter().position(|s| s.name == name).ok_or_else(|| {
                        let names: Vec<&str> = scenario.objects.iter().map(|s| s.name.as_str()).collect();
                        PyValueError::new_err(format!(
                            "object '{name}' is not in the scenario (it has: {})",
                            names.join(", ")
                        ))
                    })?
                }
            }
        };
        if index >= scenario.objects.len() {
            return Err(PyIndexError::new_err(format!(
                "object {index}: the scenario has {} objects",
                scenario.objects.len()
            )));
        }
        let models = models.unwrap_or_else(grasp_testbed::sim::spec::default_models_dir);
        let seed = seed.unwrap_or(scenario.seed);
        let built = py.detach(|| -> Result<_, PyErr> {
            let mut one = scenario.clone();
            one.objects = vec![scenario.objects[index].clone()];
            let objects = setup::build_objects(&one).map_err(|e| err::<SetupError>(&e))?;
            let scene = Arc::new(setup::build_scene(&one, objects, &models).map_err(|e| err::<SetupError>(&e))?);
            // The scene's copy (mass scaled), exactly what a trial places.
            let model = scene.spec.objects[0].0.clone();
            let renderer = scene.renderer();
            let sim = Sim::new(scene.clone());
            Ok((scene, SimInner { sim, renderer, model, scenario, seed }))
        })?;
        let (scene, mut inner) = built;
        let object_name = inner.model.name.clone();
        // Start as a trial does: the object placed on the table (not yet settled).
        place(&mut inner, seed);
        Ok(PySim { inner: Mutex::new(inner), scene, object_name })
    }

    /// reset(seed=None, settle=True) -> None
    ///
    /// Resets MuJoCo's state (arm at home, hand open), places the object on the table with the
    /// placement drawn from `seed` (default: the Sim's seed), and lets it settle as a trial does
    /// (`settle=True`). `reset(trial_seed(run_seed, i))` reproduces trial i's scene.
    #[pyo3(signature = (seed = None, settle = true))]
    fn reset(&self, py: Python<'_>, seed: Option<u64>, settle: bool) -> PyResult<()> {
        py.detach(|| {
            let mut g = self.lock()?;
            let inner = &mut *g;
            let seed = seed.unwrap_or(inner.seed);
            place(inner, seed);
            if settle {
                let settle_s = inner.scenario.placement.settle_s;
                inner.sim.settle(settle_s, 2e-3).map_err(|e| err::<SimulationError>(&e))?;
            }
            Ok(())
        })
    }

    /// step(n=1) -> None
    ///
    /// Advances `n` physics steps (GIL released). Raises SimulationError at the first MuJoCo
    /// warning or non-finite state.
    #[pyo3(signature = (n = 1))]
    fn step(&self, py: Python<'_>, n: usize) -> PyResult<()> {
        py.detach(|| {
            let mut g = self.lock()?;
            g.sim.step(n).map_err(|e| err::<SimulationError>(&e))
        })
    }

    /// forward() -> None
    ///
    /// Runs mj_forward (kinematics, contacts, sensors) after positions were changed.
    fn forward(&self) -> PyResult<()> {
        self.lock()?.sim.forward();
        Ok(())
    }

    /// Simulation time, seconds.
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.lock()?.sim.time())
    }

    /// Physics timestep, seconds.
    #[getter]
    fn timestep(&self) -> PyResult<f64> {
        Ok(self.lock()?.sim.timestep())
    }

    /// Joint positions (MuJoCo's qpos), a float64 array (a copy). Setting it runs mj_forward.
    #[getter]
    fn get_qpos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock()?.sim.data().qpos().to_vec();
        Ok(array(py, Ix1(v.len()), v)?.into_any())
    }

    #[setter]
    fn set_qpos(&self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut g = self.lock()?;
        let n = g.sim.data().qpos().len();
        let (v, _) = crate::convert::floats(value, "qpos", &[Some(n)])?;
        g.sim.data_mut().qpos_mut().copy_from_slice(&v);
        g.sim.forward();
        Ok(())
    }

    /// Joint velocities (MuJoCo's qvel), a float64 array (a copy).
    #[getter]
    fn get_qvel<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock()?.sim.data().qvel().to_vec();
        Ok(array(py, Ix1(v.len()), v)?.into_any())
    }

    #[setter]
    fn set_qvel(&self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut g = self.lock()?;
        let n = g.sim.data().qvel().len();
        let (v, _) = crate::convert::floats(value, "qvel", &[Some(n)])?;
        g.sim.data_mut().qvel_mut().copy_from_slice(&v);
        Ok(())
    }

    /// Actuator controls (MuJoCo's ctrl: 7 arm position servos, then the hand), float64 (a copy).
    #[getter]
    fn get_ctrl<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock()?.sim.data().ctrl().to_vec();
        Ok(array(py, Ix1(v.len()), v)?.into_any())
    }

    #[setter]
    fn set_ctrl(&self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut g = self.lock()?;
        let n = g.sim.data().ctrl().len();
        let (v, _) = crate::convert::floats(value, "ctrl", &[Some(n)])?;
        g.sim.data_mut().ctrl_mut().copy_from_slice(&v);
        Ok(())
    }

    /// The 7 arm joint angles, radians.
    #[getter]
    fn arm_q(&self) -> PyResult<[f64; 7]> {
        Ok(self.lock()?.sim.arm_q())
    }

    /// The hand's joint angles, radians.
    #[getter]
    fn hand_q(&self) -> PyResult<[f64; 8]> {
        Ok(self.lock()?.sim.hand_q())
    }

    /// render(camera=0, rgb=True) -> dict
    ///
    /// Renders a scene camera (index or name) with the CPU rasterizer, GIL released. Returns
    /// `{"rgb": (H, W, 3) uint8 or None, "depth": (H, W) float32 metres (0 = nothing),
    /// "seg": (H, W) uint16 ids}`; the object's id is `Sim.object_id`, so its mask is
    /// `frame["seg"] == sim.object_id`.
    #[pyo3(signature = (camera = None, rgb = true))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        camera: Option<&Bound<'py, PyAny>>,
        rgb: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let index = match camera {
            Some(c) => self.camera_index(c)?,
            None => 0,
        };
        let frame = py.detach(|| {
            let g = self.lock()?;
            g.renderer.render(&g.sim, index, Outputs { rgb }).map_err(|e| err::<RenderError>(&e))
        })?;
        let (w, h) = (frame.width, frame.height);
        let out = PyDict::new(py);
        match frame.rgb {
            Some(rgb) => out.set_item("rgb", array(py, Ix3(h, w, 3), rgb)?)?,
            None => out.set_item("rgb", py.None())?,
        }
        out.set_item("depth", array(py, Ix2(h, w), frame.depth)?)?;
        out.set_item("seg", array(py, Ix2(h, w), frame.seg)?)?;
        Ok(out)
    }

    /// object_mask(camera=0) -> numpy.ndarray
    ///
    /// The object's visible silhouette in a camera, an (H, W) bool array (ground-truth
    /// segmentation of a depth + segmentation render).
    #[pyo3(signature = (camera = None))]
    fn object_mask<'py>(&self, py: Python<'py>, camera: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyAny>> {
        let index = match camera {
            Some(c) => self.camera_index(c)?,
            None => 0,
        };
        let (mask, w, h) = py.detach(|| {
            let g = self.lock()?;
            let frame = g.renderer.render(&g.sim, index, Outputs::default()).map_err(|e| err::<RenderError>(&e))?;
            Ok::<_, PyErr>((frame.mask(seg::object_id(0)), frame.width, frame.height))
        })?;
        Ok(array(py, Ix2(h, w), mask)?.into_any())
    }

    /// The segmentation id of the object in `render()["seg"]`.
    #[getter]
    fn object_id(&self) -> u16 {
        seg::object_id(0)
    }

    /// Segmentation labels: a dict {id: name} (background, table, robot links, the object).
    #[getter]
    fn labels(&self) -> PyResult<std::collections::BTreeMap<u16, String>> {
        Ok(self.lock()?.renderer.labels.iter().cloned().collect())
    }

    /// tactile() -> numpy.ndarray
    ///
    /// Taxel pressures of the six finger pads, pascal, shape (6, 6, 14): [pad][row][col]
    /// (rows across the pad, columns from the joint towards the tip).
    fn tactile<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = self.lock()?.sim.tactile();
        Ok(array(py, Ix3(6, 6, 14), t.flat())?.into_any())
    }

    /// pad_forces() -> numpy.ndarray
    ///
    /// Normal force per pad, newton, shape (6,) (the sum over each pad's taxels).
    fn pad_forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = self.lock()?.sim.tactile();
        Ok(array(py, Ix1(6), t.pad_force.to_vec())?.into_any())
    }

    /// object_pose() -> numpy.ndarray
    ///
    /// The object's world-from-model pose, (4, 4) float64, metres.
    fn object_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pose = self.lock()?.sim.object_pose(0);
        pose_to_py(py, &pose)
    }

    /// set_object_pose(pose) -> None
    ///
    /// Moves the object (a 4×4 world-from-model pose) and runs mj_forward.
    fn set_object_pose(&self, pose: &Bound<'_, PyAny>) -> PyResult<()> {
        let pose = pose_from_py(pose, "pose")?;
        let mut g = self.lock()?;
        g.sim.set_object_pose(0, &pose);
        g.sim.forward();
        Ok(())
    }

    /// camera(camera=0) -> Camera
    ///
    /// A scene camera (index or name) with its current intrinsics and extrinsics.
    #[pyo3(signature = (camera = None))]
    fn camera(&self, camera: Option<&Bound<'_, PyAny>>) -> PyResult<PyCamera> {
        let index = match camera {
            Some(c) => self.camera_index(c)?,
            None => 0,
        };
        Ok(PyCamera { inner: self.lock()?.sim.camera(index) })
    }

    /// Every scene camera, in order.
    #[getter]
    fn cameras(&self) -> PyResult<Vec<PyCamera>> {
        let g = self.lock()?;
        Ok((0..self.scene.cameras().len()).map(|i| PyCamera { inner: g.sim.camera(i) }).collect())
    }

    /// The simulated object's model (for `estimate` and the metrics).
    #[getter]
    fn model(&self) -> PyResult<PyModel> {
        let g = self.lock()?;
        Ok(PyModel::from_object(&g.model))
    }

    /// The simulated object's name.
    #[getter]
    fn object(&self) -> String {
        self.object_name.clone()
    }

    fn __repr__(&self) -> String {
        format!("Sim(object={:?}, cameras={})", self.object_name, self.scene.cameras().len())
    }
}

/// Reset and place the object as a trial does (before settling).
fn place(inner: &mut SimInner, seed: u64) {
    let mut rng = image_rng(seed, 0);
    inner.sim.reset();
    let pose = table_pose(&inner.model, &inner.scenario.placement, &mut rng);
    inner.sim.set_object_pose(0, &pose);
    inner.sim.forward();
}
