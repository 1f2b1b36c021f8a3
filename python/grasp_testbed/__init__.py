"""grasp_testbed: simulated grasp experiments from Python.

A MuJoCo testbed (Kuka LWR 4+ arm, SDH-style hand with 6 × 14 tactile pads, two calibrated
cameras), a CPU renderer, a silhouette-based 6D pose estimator, grasp trials and runs. The
Rust library does all the work; arrays cross as numpy arrays and long calls release the GIL.

Main entry points:

- :class:`Scenario` -- ``Scenario.load(path, overrides)``, overrides as the CLI's ``--set``.
- :class:`Sim` -- step, render (rgb/depth/seg), tactile pads, object pose.
- :func:`estimate` -- 6D pose from your own masks (one or two cameras).
- :func:`run` -- grasp trials; records equal the lines of ``trials.jsonl``.
- :func:`add`, :func:`adds`, :func:`mssd`, :func:`mspd` -- pose-error metrics.
- :mod:`grasp_testbed.bop` -- BOP files (results CSV, scene GT, models info).
- :mod:`grasp_testbed.report` -- tolerance curves and a run placed on them.
- :mod:`grasp_testbed.ray` -- trials and sweeps as Ray tasks.

Every error from Rust is a :class:`GraspTestbedError` (subclasses: ScenarioError, SetupError,
SimulationError, RenderError, EstimateError, BopError, RunError) with the library's message.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

# As the CLI does: the library spreads trials and training half-batches over the cores itself,
# and candle's pool of elementwise threads (one lock for every caller) would serialise them.
# candle reads this once, when its pool starts, so it is set before the extension runs.
os.environ.setdefault("CANDLE_NUM_THREADS", "1")


def _keep_freed_memory() -> None:
    """As the CLI does (`keep_freed_memory` in cli/src/main.rs): glibc's malloc would hand the
    network's freed tensors back to the system and page-fault them in again on every pass.
    A user's own `GLIBC_TUNABLES` malloc settings win; elsewhere than glibc nothing is done."""
    if "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # only glibc has it; mallopt's parameters are glibc's
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
    mallopt(m_mmap_threshold, 32 << 20)
    mallopt(m_trim_threshold, 1 << 30)


_keep_freed_memory()

from . import _native  # noqa: E402
from ._native import (  # noqa: E402
    BopError,
    Camera,
    Estimate,
    EstimateError,
    Estimator,
    GraspTestbedError,
    Model,
    RenderError,
    RunError,
    Scenario,
    ScenarioError,
    SetupError,
    Sim,
    SimulationError,
    add,
    adds,
    default_cache_dir,
    default_models_dir,
    estimate,
    mspd,
    mssd,
    rotation_error,
    summarize,
    translation_error,
    trial_seed,
    write_records,
)

__version__: str = _native.__version__

__all__ = [
    "BopError",
    "Camera",
    "Estimate",
    "EstimateError",
    "Estimator",
    "GraspTestbedError",
    "Model",
    "RenderError",
    "RunError",
    "Scenario",
    "ScenarioError",
    "SetupError",
    "Sim",
    "SimulationError",
    "add",
    "adds",
    "as_scenario",
    "default_cache_dir",
    "default_models_dir",
    "estimate",
    "load_records",
    "mspd",
    "mssd",
    "rotation_error",
    "run",
    "summarize",
    "translation_error",
    "trial_seed",
    "write_records",
]

PathLike = Union[str, "os.PathLike[str]"]
Record = Dict[str, Any]


def as_scenario(scenario: Union[Scenario, PathLike], overrides: Optional[Mapping[str, Any]] = None) -> Scenario:
    """A Scenario from a Scenario or a path, with optional extra overrides (``--set`` keys)."""
    if isinstance(scenario, Scenario):
        return scenario.with_overrides(dict(overrides)) if overrides else scenario
    return Scenario.load(os.fspath(scenario), dict(overrides) if overrides else None)


def _progress_callback(progress: Any, total: int) -> "tuple[Optional[Callable[[Record], None]], Optional[Any]]":
    """A per-record callable for ``progress`` and the bar to close afterwards (if we made it).

    ``progress`` may be None, a callable taking the record dict, an object with ``update(n)``
    (a ``tqdm`` bar, or anything tqdm-compatible), or True (a new ``tqdm.auto.tqdm`` bar).
    """
    if progress is None or progress is False:
        return None, None
    owned = None
    if progress is True:
        try:
            from tqdm.auto import tqdm
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("progress=True needs tqdm (pip install tqdm); or pass a callable") from e
        progress = owned = tqdm(total=total, unit="trial")
    if hasattr(progress, "update") and not callable(progress):
        bar = progress
        if getattr(bar, "total", 0) is None:
            try:
                bar.total = total
                bar.refresh()
            except Exception:  # a bar without refresh is fine
                pass
        return (lambda record: bar.update(1)), owned
    if callable(progress):
        return progress, owned
    raise TypeError("progress: None, True, a callable taking the record dict, or a tqdm-compatible bar")


def run(
    scenario: Union[Scenario, PathLike],
    trials: Optional[int] = None,
    perception: Optional[str] = None,
    seed: Optional[int] = None,
    out: Optional[PathLike] = None,
    threads: Optional[int] = None,
    progress: Any = None,
    *,
    indices: Optional[Sequence[int]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    resume: bool = False,
    overwrite: bool = False,
    orientation: str = "estimated",
    fingers: str = "auto",
    models: Optional[PathLike] = None,
    cache: Union[None, bool, PathLike] = None,
) -> List[Record]:
    """Run a scenario's grasp trials, as ``grasp-testbed run`` does.

    Returns one dict per trial, in trial order, equal to the lines of ``trials.jsonl`` (the
    wall-clock ``timings_s`` aside). Records depend only on the seed and the trial index, so
    they do not depend on ``threads`` (nor on how trials are split across machines).

    Args:
        scenario: a :class:`Scenario`, or the path of a scenario file.
        trials: trials per object (default: the scenario's ``trials_per_object``).
        perception: ``"estimated"`` (cameras, segmentation, estimator), ``"oracle"`` or
            ``"perturbed"`` (the truth with ``[perception.error]``); default: the scenario's
            ``perception.mode``.
        seed: run seed (default: the scenario's, as the CLI).
        out: write a results folder (``run.json``, ``trials.jsonl``, ``summary.json``) that
            ``grasp-testbed report`` and ``compare`` read. A folder with results is refused
            unless ``resume`` (continue it) or ``overwrite``.
        threads: worker threads (default: all cores).
        progress: a callable called with each record dict as its trial finishes, a
            tqdm-compatible bar (its ``update(1)`` is called), or True for a new tqdm bar.
        indices: run only these global trial indices (``object * trials + t``).
        overrides: extra ``--set`` overrides applied to the scenario.
        orientation: ``"estimated"`` or ``"fixed"`` hand orientation (the CLI's --orientation).
        fingers: ``"auto"`` (the planner chooses), or only ``"two"``, ``"three"`` or ``"cylindrical"`` (the CLI's --fingers).
        models: robot and scene model folder (default: the CLI's).
        cache: template cache folder (None: the default, False: none).

    Raises:
        ScenarioError, SetupError, RunError; KeyboardInterrupt on Ctrl-C (running trials
        finish first; with ``out`` the finished ones are saved, continue with ``resume=True``).
    """
    sc = as_scenario(scenario, overrides)
    n = len(indices) if indices is not None else len(sc.objects) * (trials if trials is not None else sc.trials_per_object)
    callback, owned = _progress_callback(progress, n)
    try:
        return _native.run(
            sc,
            trials=trials,
            perception=perception,
            seed=seed,
            out=os.fspath(out) if out is not None else None,
            threads=threads,
            progress=callback,
            indices=list(indices) if indices is not None else None,
            resume=resume,
            overwrite=overwrite,
            orientation=orientation,
            fingers=fingers,
            models=os.fspath(models) if models is not None else None,
            cache=cache if cache is None or isinstance(cache, bool) else os.fspath(cache),
        )
    finally:
        if owned is not None:
            owned.close()


def load_records(path: PathLike) -> List[Record]:
    """Read a ``trials.jsonl`` (or the results folder holding it) into a list of dicts."""
    import json

    p = os.fspath(path)
    if os.path.isdir(p):
        p = os.path.join(p, "trials.jsonl")
    with open(p, encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]


from . import bop  # noqa: E402  (needs the names above)
from . import report  # noqa: E402
