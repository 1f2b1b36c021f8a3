"""Trials and sweeps across machines with Ray.

A scenario's trials (or every grid point of its ``[sweep]``) are split into chunks of global
trial indices; each chunk runs as one Ray task (``grasp_testbed.run(..., indices=chunk)``).
A trial's record depends only on the run seed and its index (its own random streams, from
``trial_seed(seed, index)``), so the gathered records are identical to a local run with the
same seed, whatever the number of workers or chunks. They are written once, sorted by trial,
as the same results folder (``run.json``, ``trials.jsonl``, ``summary.json``; a sweep adds
``sweep.json`` and one sub-folder per point) that ``grasp-testbed report`` and ``compare`` read.

Local Ray::

    import ray, grasp_testbed.ray as gr
    ray.init(num_cpus=4)
    records = gr.run_trials("scenarios/paper.toml", perception="oracle", seed=1, out="out/ray")

A cluster: the same script after ``ray.init(address="auto")`` (on a cluster node) or
``ray.init(address="ray://head:10001")``. Every node needs ``grasp_testbed`` installed and
the models folder (pass ``models=`` if it is elsewhere than on the driver); the scenario's
text is shipped with each task, mesh files it names must be readable on the workers.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import ray as _ray

from . import Scenario, _native, _progress_callback, as_scenario

__all__ = ["plan_chunks", "run_sweep", "run_trials"]

PathLike = Union[str, "os.PathLike[str]"]
Record = Dict[str, Any]


def plan_chunks(indices: Sequence[int], chunks: int) -> List[List[int]]:
    """Split trial indices into ``chunks`` contiguous, nearly equal chunks (none empty).

    Contiguous chunks keep a task on few objects, so it compiles few scenes and templates.
    """
    indices = list(indices)
    chunks = max(1, min(int(chunks), len(indices))) if indices else 1
    base, extra = divmod(len(indices), chunks)
    out, at = [], 0
    for c in range(chunks):
        n = base + (1 if c < extra else 0)
        out.append(indices[at : at + n])
        at += n
    return [c for c in out if c]


def _run_chunk(spec: Dict[str, Any], indices: List[int], kwargs: Dict[str, Any]) -> List[Record]:
    """A Ray task: rebuild the scenario from its text and run the given trials."""
    scenario = Scenario.parse(spec["text"], spec["path"], spec["overrides"] or None)
    return _native.run(scenario, indices=indices, **kwargs)


_remote_cache: Dict[str, Any] = {}


def _remote() -> Any:
    if "run_chunk" not in _remote_cache:
        _remote_cache["run_chunk"] = _ray.remote(_run_chunk)
    return _remote_cache["run_chunk"]


def _spec(scenario: Scenario, extra: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    overrides = dict(scenario.overrides)
    if extra:
        overrides.update(extra)
    return {"text": scenario.source(), "path": os.fspath(scenario.path), "overrides": overrides}


def _default_chunks(threads_per_task: int) -> int:
    cpus = _ray.available_resources().get("CPU") or _ray.cluster_resources().get("CPU", 1)
    return max(1, int(cpus // max(1, threads_per_task)))


def _task_kwargs(
    trials: Optional[int],
    perception: Optional[str],
    seed: int,
    threads_per_task: int,
    orientation: str,
    fingers: str,
    models: Optional[PathLike],
    cache: Union[None, bool, PathLike],
) -> Dict[str, Any]:
    return {
        "trials": trials,
        "perception": perception,
        "seed": seed,
        "threads": threads_per_task,
        "orientation": orientation,
        "fingers": fingers,
        "models": os.fspath(models) if models is not None else None,
        "cache": cache if cache is None or isinstance(cache, bool) else os.fspath(cache),
    }


def _gather(refs: List[Any], on_record: Optional[Callable[[Record], None]]) -> List[List[Record]]:
    """Results of `refs` in submission order, reporting each chunk's records as it finishes."""
    results: Dict[Any, List[Record]] = {}
    pending = list(refs)
    while pending:
        done, pending = _ray.wait(pending, num_returns=1)
        for ref in done:
            records = _ray.get(ref)
            results[ref] = records
            if on_record is not None:
                for r in records:
                    on_record(r)
    return [results[r] for r in refs]


def run_trials(
    scenario: Union[Scenario, PathLike],
    trials: Optional[int] = None,
    perception: Optional[str] = None,
    seed: Optional[int] = None,
    out: Optional[PathLike] = None,
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    chunks: Optional[int] = None,
    threads_per_task: int = 1,
    progress: Any = None,
    orientation: str = "estimated",
    fingers: str = "auto",
    models: Optional[PathLike] = None,
    cache: Union[None, bool, PathLike] = None,
) -> List[Record]:
    """Run a scenario's trials as Ray tasks; the records equal ``grasp_testbed.run``'s.

    Args:
        scenario, trials, perception, seed, overrides, orientation, fingers, models, cache:
            as :func:`grasp_testbed.run` (seed None: the scenario's).
        out: results folder to write once every chunk is back (run.json, trials.jsonl,
            summary.json), readable by ``grasp-testbed report`` and ``compare``.
        chunks: number of Ray tasks (default: the cluster's CPUs / threads_per_task).
        threads_per_task: threads each task runs trials on (its ``num_cpus``).
        progress: a callable per record, a tqdm-compatible bar, or True (updated per chunk).

    Ray must be initialised (``ray.init(...)``) before calling this.
    """
    sc = as_scenario(scenario, overrides)
    seed = sc.seed if seed is None else int(seed)
    n = trials if trials is not None else sc.trials_per_object
    indices = list(range(len(sc.objects) * n))
    callback, owned = _progress_callback(progress, len(indices))
    kwargs = _task_kwargs(trials, perception, seed, threads_per_task, orientation, fingers, models, cache)
    task = _remote().options(num_cpus=threads_per_task)
    spec = _spec(sc)
    try:
        parts = plan_chunks(indices, chunks or _default_chunks(threads_per_task))
        refs = [task.remote(spec, part, kwargs) for part in parts]
        records = [r for chunk in _gather(refs, callback) for r in chunk]
    finally:
        if owned is not None:
            owned.close()
    records.sort(key=lambda r: r["trial"])
    if out is not None:
        _native.write_records(
            os.fspath(out),
            sc,
            records,
            trials=trials,
            perception=perception,
            seed=seed,
            orientation=orientation,
            fingers=fingers,
        )
    return records


def run_sweep(
    scenario: Union[Scenario, PathLike],
    trials: Optional[int] = None,
    perception: Optional[str] = None,
    seed: Optional[int] = None,
    out: Optional[PathLike] = None,
    *,
    overrides: Optional[Mapping[str, Any]] = None,
    chunks: Optional[int] = None,
    threads_per_task: int = 1,
    progress: Any = None,
    orientation: str = "estimated",
    fingers: str = "auto",
    models: Optional[PathLike] = None,
    cache: Union[None, bool, PathLike] = None,
) -> Dict[str, List[Record]]:
    """Run every grid point of a scenario's ``[sweep]`` as Ray tasks, all points at once.

    Returns ``{label: records}`` (label ``key=value,...`` as the CLI prints it; ``""`` for a
    scenario without a sweep). With ``out``, writes the CLI's sweep layout: one results folder
    per point (``out/<label>/``) and ``out/sweep.json``, which ``report`` and ``compare`` read.
    Each point's records equal ``grasp_testbed.run(scenario, overrides=point, seed=seed)``.
    ``chunks`` is the number of tasks per point. Other arguments as :func:`run_trials`.
    """
    base = as_scenario(scenario, overrides)
    grid = base.sweep_grid()
    if not grid:
        records = run_trials(
            base,
            trials,
            perception,
            seed,
            out,
            chunks=chunks,
            threads_per_task=threads_per_task,
            progress=progress,
            orientation=orientation,
            fingers=fingers,
            models=models,
            cache=cache,
        )
        return {"": records}
    points = [(g, base.with_overrides(g["overrides"])) for g in grid]
    totals = [len(sc.objects) * (trials if trials is not None else sc.trials_per_object) for _, sc in points]
    callback, owned = _progress_callback(progress, sum(totals))
    task = _remote().options(num_cpus=threads_per_task)
    per_point = chunks or _default_chunks(threads_per_task)
    submitted = []
    try:
        for (g, sc), total in zip(points, totals):
            point_seed = sc.seed if seed is None else int(seed)
            kwargs = _task_kwargs(trials, perception, point_seed, threads_per_task, orientation, fingers, models, cache)
            spec = _spec(base, g["overrides"])
            refs = [task.remote(spec, part, kwargs) for part in plan_chunks(range(total), per_point)]
            submitted.append((g, sc, point_seed, refs))
        all_refs = [r for _, _, _, refs in submitted for r in refs]
        gathered = dict(zip(all_refs, _gather(all_refs, callback)))
    finally:
        if owned is not None:
            owned.close()
    results: Dict[str, List[Record]] = {}
    for g, sc, point_seed, refs in submitted:
        records = sorted((r for ref in refs for r in gathered[ref]), key=lambda r: r["trial"])
        results[g["label"]] = records
        if out is not None:
            _native.write_records(
                os.path.join(os.fspath(out), g["dir"]),
                sc,
                records,
                trials=trials,
                perception=perception,
                seed=point_seed,
                orientation=orientation,
                fingers=fingers,
            )
    if out is not None:
        base.write_sweep_index(os.fspath(out))
    return results
