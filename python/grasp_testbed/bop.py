"""BOP file I/O (thodan/bop_toolkit formats) and the evaluation of a results CSV.

Files are in millimetres; everything here is in metres (poses are 4×4 model-to-camera
transforms), as the metrics expect.

- :func:`load_results_csv` / :func:`save_results_csv` -- ``scene_id,im_id,obj_id,score,R,t,time``
- :func:`load_scene_gt`, :func:`load_scene_camera`, :func:`load_models_info`
- :func:`load_model` -- a dataset's ``models/obj_XXXXXX.ply`` as a :class:`grasp_testbed.Model`
- :func:`evaluate_results` -- ADD-S, MSSD and MSPD of every row of a results CSV
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Union

from ._native import (
    load_model,
    load_models_info,
    load_results_csv,
    load_scene_camera,
    load_scene_gt,
    save_results_csv,
)
from ._native import adds as _adds
from ._native import mspd as _mspd
from ._native import mssd as _mssd

__all__ = [
    "evaluate_results",
    "load_model",
    "load_models_info",
    "load_results_csv",
    "load_scene_camera",
    "load_scene_gt",
    "save_results_csv",
]

PathLike = Union[str, "os.PathLike[str]"]


def _split_dir(dataset: str, split: Optional[str]) -> str:
    if split is not None:
        return os.path.join(dataset, split)
    for s in ("test", "test_primesense", "val", "train"):
        p = os.path.join(dataset, s)
        if os.path.isdir(p):
            return p
    raise FileNotFoundError(f"{dataset}: no test/ (or val/, train/) split folder")


def evaluate_results(
    results_csv: PathLike,
    dataset: PathLike,
    split: Optional[str] = None,
    thresholds: tuple = (0.10, 0.15, 0.20),
) -> Dict[str, Any]:
    """Evaluate a BOP results CSV against a BOP dataset's ground truth.

    Each result row is matched with the first GT instance of its object in its image (the
    testbed's datasets have one instance per object). Returns ``{"rows": [...], "objects":
    {obj_id: {...}}}``: per row ADD-S and MSSD (metres, symmetry-aware with the models_info
    symmetries) and MSPD (pixels); per object the count and the fraction of rows with ADD-S
    and MSSD below each threshold × diameter.
    """
    dataset = os.fspath(dataset)
    split_dir = _split_dir(dataset, split)
    infos = load_models_info(os.path.join(dataset, "models", "models_info.json"))
    models: Dict[int, Any] = {}
    gts: Dict[int, Any] = {}
    cams: Dict[int, Any] = {}
    rows: List[Dict[str, Any]] = []
    for r in load_results_csv(os.fspath(results_csv)):
        sid, im, oid = r["scene_id"], r["im_id"], r["obj_id"]
        if sid not in gts:
            sdir = os.path.join(split_dir, f"{sid:06d}")
            gts[sid] = load_scene_gt(os.path.join(sdir, "scene_gt.json"))
            cams[sid] = load_scene_camera(os.path.join(sdir, "scene_camera.json"))
        if oid not in models:
            models[oid] = load_model(dataset, oid)
        gt = next((g for g in gts[sid].get(im, []) if g["obj_id"] == oid), None)
        if gt is None:
            continue
        model, syms = models[oid], infos[oid]["symmetries"]
        K = cams[sid][im]["K"]
        rows.append(
            {
                **{k: r[k] for k in ("scene_id", "im_id", "obj_id", "score", "time")},
                "adds_m": _adds(model, r["pose"], gt["pose"]),
                "mssd_m": _mssd(model, r["pose"], gt["pose"], syms),
                "mspd_px": _mspd(model, r["pose"], gt["pose"], K, syms),
                "diameter_m": infos[oid]["diameter"],
            }
        )
    objects: Dict[int, Dict[str, Any]] = {}
    for oid in sorted({row["obj_id"] for row in rows}):
        mine = [row for row in rows if row["obj_id"] == oid]
        d = infos[oid]["diameter"]
        summary: Dict[str, Any] = {"n": len(mine)}
        for t in thresholds:
            summary[f"adds<{t:g}d"] = sum(row["adds_m"] < t * d for row in mine) / len(mine)
            summary[f"mssd<{t:g}d"] = sum(row["mssd_m"] < t * d for row in mine) / len(mine)
        objects[oid] = summary
    return {"rows": rows, "objects": objects}
