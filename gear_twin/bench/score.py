"""Scoring one built object of a benchmark suite: the metrics of ``gear-twin eval``, the success criteria of
the suite, and the build's own check verdict.

An object succeeds when every ground-truth joint is matched by a predicted joint of its type within the
bounds of ``Bounds`` (Axis Ang, Axis Pos, Geo Dist; a prismatic Geo Dist is compared with a fraction of the
object's diagonal) and no predicted part is spurious (as many moving parts predicted as there are).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from gear.io.gt import load_gt
from gear.maths import object_scale
from gear.metrics import evaluate


@dataclass(frozen=True)
class Bounds:
    """Success bounds of one joint (the suite's definition of "right")."""

    axis_ang_deg: float = 0.5
    """Axis Ang (degrees) at most this."""
    axis_pos: float = 0.05
    """Axis Pos (the line distance x 10, revolute only) at most this."""
    geo_deg: float = 0.5
    """Geo Dist of a revolute joint (degrees) at most this."""
    geo_frac: float = 0.005
    """Geo Dist of a prismatic joint at most this fraction of the object's diagonal."""


CLEAN = Bounds()
"""Bounds on clean captures."""
NOISY = Bounds(axis_ang_deg=1.0, axis_pos=0.05, geo_deg=1.0, geo_frac=0.01)
"""Bounds on captures with ``--noise realistic`` (the robustness bounds)."""


def gt_diagonal(obj_dir: str) -> float:
    """Exact bounding diagonal of the ground-truth object in its first state (gt/ meshes)."""
    gt = load_gt(obj_dir)
    state = sorted(gt.meshes)[0]
    # gt.meshes holds each mesh's path as found (joined to ``obj_dir``): relative when ``obj_dir`` is
    pts = np.concatenate([trimesh.load(p, process=False).vertices for k, p in gt.meshes[state].items() if k != "whole"])
    return object_scale(pts, trim=0.0)


def joint_ok(j: dict, b: Bounds, diag: float) -> bool:
    """One matched-joint record of ``gear.metrics.evaluate`` within the bounds."""
    if j["status"] != "matched":
        return False
    if j["axis_ang"] > b.axis_ang_deg:
        return False
    if j["type"] == "revolute":
        return (j["axis_pos"] or 0.0) <= b.axis_pos and j["geo_dist"] <= b.geo_deg
    return j["geo_dist"] <= b.geo_frac * diag


def score(result_dir: str, obj_dir: str, bounds: Bounds, samples: int = 10_000, seeds: int = 1) -> dict:
    """Metrics (``gear.metrics.evaluate``), written to RESULT_DIR/metrics.json, plus the suite's verdict:
    {'success', 'parts_true', 'parts_found', 'spurious', 'joints_ok', 'metrics', 'diagonal'}."""
    m = evaluate(result_dir, obj_dir, n_samples=samples, seeds=tuple(range(seeds)))
    with open(os.path.join(result_dir, "metrics.json"), "w") as f:
        json.dump(m, f, indent=2)
    diag = gt_diagonal(obj_dir)
    oks = [joint_ok(j, bounds, diag) for j in m["joints"]]
    spurious = max(0, m["num_joints_pred"] - m["num_joints_gt"])
    return {"success": bool(all(oks) and spurious == 0), "parts_true": m["num_joints_gt"],
            "parts_found": m["num_joints_pred"], "spurious": spurious, "joints_ok": int(sum(oks)),
            "metrics": m, "diagonal": diag, "bounds": asdict(bounds)}


def worst(values) -> float | None:
    """Largest finite value, None when there is none."""
    v = [x for x in values if x is not None and math.isfinite(x)]
    return max(v) if v else None
