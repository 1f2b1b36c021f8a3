"""Type stubs of grasp_testbed._native (the Rust extension). Import `grasp_testbed` instead."""

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "GraspTestbedError",
    "ScenarioError",
    "SetupError",
    "SimulationError",
    "RenderError",
    "EstimateError",
    "BopError",
    "RunError",
    "Scenario",
    "Camera",
    "Sim",
    "Model",
    "Estimator",
    "Estimate",
    "estimate",
    "run",
    "write_records",
    "summarize",
    "tolerance",
    "tolerance_against",
    "trial_seed",
    "default_models_dir",
    "default_cache_dir",
    "add",
    "adds",
    "mssd",
    "mspd",
    "rotation_error",
    "translation_error",
    "load_results_csv",
    "save_results_csv",
    "load_scene_gt",
    "load_scene_camera",
    "load_models_info",
    "load_model",
    "__version__",
]

_PathLike = Union[str, os.PathLike[str]]
_Pose = npt.ArrayLike  # (4, 4)
_Record = Dict[str, Any]

__version__: str

class GraspTestbedError(Exception):
    """Base class of every error raised by grasp_testbed; the message is the Rust library's."""

class ScenarioError(GraspTestbedError):
    """A scenario file or override is invalid."""

    file: str
    """The scenario file."""
    key: str
    """Dotted key ("" when the error is about the whole file)."""
    line: Optional[int]
    """1-based line, when known."""
    reason: str
    """What is wrong and what is allowed."""

class SetupError(GraspTestbedError):
    """A scenario's objects or scene could not be built (mesh, MuJoCo compilation)."""

class SimulationError(GraspTestbedError):
    """MuJoCo raised a warning or the state became non-finite while stepping."""

class RenderError(GraspTestbedError):
    """A camera is unknown or unusable."""

class EstimateError(GraspTestbedError):
    """The estimator cannot estimate from its input (no camera's mask usable, a mis-sized mask, a bad camera, ...)."""

class BopError(GraspTestbedError):
    """A BOP file could not be read or written."""

class RunError(GraspTestbedError):
    """A run could not be set up or its results written."""

@final
class Scenario:
    """A scenario: one experiment, read from a TOML file and checked strictly."""

    @staticmethod
    def load(path: _PathLike, overrides: Union[Mapping[str, Any], Sequence[str], None] = None) -> Scenario:
        """Read and check a scenario file; overrides use the keys of the CLI's `--set`."""
    @staticmethod
    def parse(
        text: str, path: _PathLike = ..., overrides: Union[Mapping[str, Any], Sequence[str], None] = None
    ) -> Scenario:
        """Parse scenario TOML text; `path` (default "<string>") names it in errors and anchors relative mesh paths."""
    def with_overrides(self, overrides: Union[Mapping[str, Any], Sequence[str]]) -> Scenario:
        """The same file re-read with more overrides applied after this scenario's own."""
    @property
    def path(self) -> str:
        """The scenario file."""
    @property
    def name(self) -> str:
        """Name."""
    @property
    def description(self) -> str:
        """Description."""
    @property
    def seed(self) -> int:
        """The scenario's seed (used by `run` when `seed` is None)."""
    @property
    def trials_per_object(self) -> int:
        """Trials per object."""
    @property
    def objects(self) -> List[str]:
        """Object names, in order (trial index = object * trials_per_object + t)."""
    @property
    def cameras(self) -> List[str]:
        """Camera names, in order."""
    @property
    def config(self) -> Dict[str, Any]:
        """Every effective setting (file, defaults and overrides) as a dict."""
    @property
    def overrides(self) -> Dict[str, Any]:
        """The overrides applied on top of the file."""
    @property
    def sweep(self) -> List[List[Tuple[str, List[Any]]]]:
        """The sweep's grids (`[sweep]` or each `[[sweep]]`): (dotted key, values), first key slowest."""
    def sweep_points(self) -> List[Dict[str, Any]]:
        """The sweep's grid points, each as an overrides dict; `[{}]` without a sweep."""
    def sweep_grid(self) -> List[Dict[str, Any]]:
        """Grid points as the CLI lays them out: {"label", "dir", "overrides", "override_labels"}."""
    def write_sweep_index(self, out: Union[str, "os.PathLike[str]"]) -> None:
        """Write `out/sweep.json`, the index of the grid points that `report` and `compare` read."""
    def source(self) -> str:
        """The scenario file's text (re-read from `path`)."""

@final
class Camera:
    """A calibrated pinhole camera (OpenCV convention: x right, y down, z forward)."""

    def __new__(
        cls,
        K: npt.ArrayLike,
        width: int,
        height: int,
        camera_from_world: Optional[_Pose] = None,
        name: str = ...,  # "camera"
    ) -> Camera: ...
    @property
    def name(self) -> str:
        """Name."""
    @property
    def width(self) -> int:
        """Image width, pixels."""
    @property
    def height(self) -> int:
        """Image height, pixels."""
    @property
    def K(self) -> npt.NDArray[np.float64]:
        """Intrinsics, (3, 3)."""
    @property
    def camera_from_world(self) -> npt.NDArray[np.float64]:
        """World-to-camera transform, (4, 4)."""
    @property
    def world_from_camera(self) -> npt.NDArray[np.float64]:
        """Camera-to-world transform, (4, 4)."""
    @property
    def shape(self) -> Tuple[int, int]:
        """(height, width)."""

@final
class Sim:
    """A simulation of one object of a scenario on the testbed's table."""

    def __new__(
        cls,
        scenario: Scenario,
        seed: Optional[int] = None,
        object: Union[str, int, None] = None,
        models: Optional[_PathLike] = None,
    ) -> Sim: ...
    def reset(self, seed: Optional[int] = None, settle: bool = True) -> None:
        """Reset, place the object on the table (placement drawn from `seed`), let it settle."""
    def step(self, n: int = 1) -> None:
        """Advance `n` physics steps (GIL released); raises SimulationError on instability."""
    def forward(self) -> None:
        """Run mj_forward after positions were changed."""
    @property
    def time(self) -> float:
        """Simulation time, seconds."""
    @property
    def timestep(self) -> float:
        """Physics timestep, seconds."""
    qpos: npt.NDArray[np.float64]
    """Joint positions (a copy); setting it runs mj_forward."""
    qvel: npt.NDArray[np.float64]
    """Joint velocities (a copy)."""
    ctrl: npt.NDArray[np.float64]
    """Actuator controls (7 arm position servos, then the hand) (a copy)."""
    @property
    def arm_q(self) -> List[float]:
        """The 7 arm joint angles, radians."""
    @property
    def hand_q(self) -> List[float]:
        """The hand's joint angles, radians."""
    def render(self, camera: Union[int, str, None] = None, rgb: bool = True) -> Dict[str, Any]:
        """{"rgb": (H, W, 3) uint8 or None, "depth": (H, W) float32 m, "seg": (H, W) uint16}."""
    def object_mask(self, camera: Union[int, str, None] = None) -> npt.NDArray[np.bool_]:
        """The object's visible silhouette, (H, W) bool."""
    @property
    def object_id(self) -> int:
        """The object's segmentation id in `render()["seg"]`."""
    @property
    def labels(self) -> Dict[int, str]:
        """Segmentation labels {id: name}."""
    def tactile(self) -> npt.NDArray[np.float64]:
        """Taxel pressures, pascal, (6, 6, 14): [pad][row][col]."""
    def pad_forces(self) -> npt.NDArray[np.float64]:
        """Normal force per pad, newton, (6,)."""
    def object_pose(self) -> npt.NDArray[np.float64]:
        """The object's world-from-model pose, (4, 4), metres."""
    def set_object_pose(self, pose: _Pose) -> None:
        """Move the object and run mj_forward."""
    def camera(self, camera: Union[int, str, None] = None) -> Camera:
        """A scene camera by index or name."""
    @property
    def cameras(self) -> List[Camera]:
        """Every scene camera."""
    @property
    def model(self) -> Model:
        """The simulated object's model."""
    @property
    def object(self) -> str:
        """The simulated object's name."""

@final
class Model:
    """An object model for the estimator and the metrics."""

    @staticmethod
    def paper(name: str) -> Model:
        """One of the paper's objects: box, spoon, bottle, cup or plate."""
    @staticmethod
    def from_scenario(scenario: Scenario, name: str) -> Model:
        """A scenario object, built as the scenario builds it."""
    @staticmethod
    def from_mesh(
        path: _PathLike, scale: float = 1.0, name: Optional[str] = None, symmetry: Optional[str] = None, points: int = 2000
    ) -> Model:
        """A mesh file (OBJ, STL, PLY); symmetry none, revolution_z or box."""
    @property
    def name(self) -> str:
        """Name."""
    @property
    def diameter(self) -> float:
        """Diameter, metres."""
    @property
    def points(self) -> npt.NDArray[np.float64]:
        """Surface point cloud, (N, 3), model frame, metres."""
    @property
    def center(self) -> List[float]:
        """Bounding-box centre."""
    @property
    def symmetry(self) -> str:
        """Symmetry label."""
    def symmetry_transforms(self, steps: int = 36) -> npt.NDArray[np.float64]:
        """Every symmetry transform including the identity, (K, 4, 4)."""

@final
class Estimate:
    """The result of `estimate()`."""

    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """World-from-model pose, (4, 4), metres."""
    @property
    def camera_from_model(self) -> npt.NDArray[np.float64]:
        """Pose in camera 1's frame, (4, 4)."""
    @property
    def score(self) -> float:
        """Silhouette agreement (mean IoU over the cameras it came from), in [0, 1]."""
    @property
    def confidence(self) -> float:
        """Same as `score`."""
    @property
    def cost(self) -> float:
        """Deciding cost of the chosen hypothesis."""
    @property
    def view(self) -> Tuple[int, float, float, float]:
        """(template, θ1, θ2, θ3)."""
    @property
    def settled(self) -> bool:
        """Whether the pose was settled on the `support` plane."""
    @property
    def cameras(self) -> List[int]:
        """The views it was estimated from, 0-based (a camera whose mask showed too little is left out)."""
    @property
    def low_confidence(self) -> List[str]:
        """Reasons to trust the result less."""
    @property
    def timings(self) -> Dict[str, float]:
        """{"observe_s", "match_s", "refine_s", "polish_s", "total_s"}."""
    @property
    def templates_cached(self) -> bool:
        """Whether the templates came from the disk cache."""

@final
class Estimator:
    """An estimator bound to one model, camera-1 intrinsics and method."""

    def __new__(
        cls,
        model: Model,
        camera: Camera,
        method: str = "refined",
        views: Optional[int] = None,
        cache: Union[None, bool, _PathLike] = None,
        up: Optional[Tuple[float, float, float]] = None,
        support: Optional[Tuple[Tuple[float, float, float], float]] = None,
    ) -> Estimator: ...
    def estimate(self, masks: Union[npt.ArrayLike, Sequence[npt.ArrayLike]], cameras: Union[Camera, Sequence[Camera]]) -> Estimate:
        """As `estimate()`, with this estimator."""
    @property
    def templates(self) -> int:
        """Number of templates."""
    @property
    def templates_cached(self) -> bool:
        """Whether the templates came from the disk cache."""
    @property
    def method(self) -> str:
        """"refined" or "paper"."""

def estimate(
    masks: Union[npt.ArrayLike, Sequence[npt.ArrayLike]],
    cameras: Union[Camera, Sequence[Camera]],
    model: Model,
    method: str = "refined",
    views: Optional[int] = None,
    cache: Union[None, bool, _PathLike] = None,
    up: Optional[Tuple[float, float, float]] = None,
    support: Optional[Tuple[Tuple[float, float, float], float]] = None,
) -> Estimate:
    """6D pose from binary masks in one or two cameras (camera 1 first); `up`: the world
    direction the model's +z is known to point, to settle silhouette-equivalent flips;
    `support`: ((nx, ny, nz), height), a plane the object rests on, to settle the pose on the
    model's nearest stable rest there."""

def run(
    scenario: Scenario,
    trials: Optional[int] = None,
    perception: Optional[str] = None,
    seed: Optional[int] = None,
    out: Optional[_PathLike] = None,
    threads: Optional[int] = None,
    progress: Optional[Callable[[_Record], Any]] = None,
    indices: Optional[Sequence[int]] = None,
    resume: bool = False,
    overwrite: bool = False,
    orientation: str = "estimated",
    fingers: str = "auto",
    models: Optional[_PathLike] = None,
    cache: Union[None, bool, _PathLike] = None,
) -> List[_Record]:
    """Grasp trials; one dict per trial, equal to the lines of trials.jsonl."""

def write_records(
    out: _PathLike,
    scenario: Scenario,
    records: Sequence[_Record],
    trials: Optional[int] = None,
    perception: Optional[str] = None,
    seed: Optional[int] = None,
    orientation: str = "estimated",
    fingers: str = "auto",
) -> Dict[str, Any]:
    """Write a results folder from records gathered elsewhere; returns the summary."""

def tolerance(dir: _PathLike) -> Dict[str, Any]:
    """Tolerance curves of a sweep folder's perturbed trials (report.json's `tolerance`)."""

def tolerance_against(sweep: _PathLike, run: _PathLike) -> Dict[str, Any]:
    """A run placed on a sweep's tolerance curves; writes run/against.json."""

def summarize(records: Sequence[_Record]) -> Dict[str, Any]:
    """Success per object with 95 % Wilson intervals and failure reasons."""

def trial_seed(seed: int, trial: int) -> int:
    """The seed of trial `trial` of a run seeded with `seed`."""

def default_models_dir() -> str:
    """The robot and scene model folder the CLI uses by default."""

def default_cache_dir() -> str:
    """The template cache folder used when `cache=None`."""

def add(model: Union[Model, npt.ArrayLike], est: _Pose, gt: _Pose) -> float:
    """ADD, metres."""

def adds(model: Union[Model, npt.ArrayLike], est: _Pose, gt: _Pose) -> float:
    """ADD-S, metres."""

def mssd(model: Union[Model, npt.ArrayLike], est: _Pose, gt: _Pose, symmetries: Optional[npt.ArrayLike] = None) -> float:
    """MSSD, metres (symmetry-aware)."""

def mspd(
    model: Union[Model, npt.ArrayLike], est: _Pose, gt: _Pose, K: npt.ArrayLike, symmetries: Optional[npt.ArrayLike] = None
) -> float:
    """MSPD, pixels (symmetry-aware)."""

def rotation_error(est: _Pose, gt: _Pose) -> float:
    """Rotation error, radians."""

def translation_error(est: _Pose, gt: _Pose) -> float:
    """Translation error, metres."""

def load_results_csv(path: _PathLike) -> List[Dict[str, Any]]:
    """BOP results CSV rows: scene_id, im_id, obj_id, score, pose (4×4, m), time."""

def save_results_csv(path: _PathLike, rows: Sequence[Mapping[str, Any]]) -> None:
    """Write a BOP results CSV."""

def load_scene_gt(path: _PathLike) -> Dict[int, List[Dict[str, Any]]]:
    """scene_gt.json: im_id → [{"obj_id", "pose"}]."""

def load_scene_camera(path: _PathLike) -> Dict[int, Dict[str, Any]]:
    """scene_camera.json: im_id → {"K", "depth_scale", "camera_from_world"}."""

def load_models_info(path: _PathLike) -> Dict[int, Dict[str, Any]]:
    """models_info.json: obj_id → {"diameter", "min", "size", "symmetries"} (metres)."""

def load_model(dataset: _PathLike, obj_id: int, name: Optional[str] = None) -> Model:
    """A BOP dataset's object model."""
