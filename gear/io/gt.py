"""Ground truth of a synthetic / benchmark capture (``<obj>/gt/``). Read ONLY by metrics, eval and tests.

On disk (ArtGS layout):
    gt/trans.json   {"trans_info": [{"axis": {"o": [3], "d": [3]}, "type": "rotate" | "translate",
                                      "rotate" | "translate": {"l": start, "r": end}}, ...]}
                    values in degrees (rotate) or scene units (translate); entry i = movable part i+1.
    gt/{state}/{state}_static_rotate.ply        part 0 in that state
    gt/{state}/{state}_dynamic_rotate.ply       the movable part when there is exactly one (ArtGS)
    gt/{state}/{state}_dynamic_{i}_rotate.ply   movable part i+1 (i = 0..K-1) when there are several
    gt/{state}/{state}_rotate.ply               the whole object
    gt/handles.json (optional) {"handles": [{"part": name, "gt_part": 1..K | null, "kind": "bar" | "knob" |
                    "recessed" | "none", "states": {state: {"position", "approach", "axis", "width",
                    "length", "standoff"}}}]}: the generator's true handles, posed in each state
                    (gt_part null: the part does not move and belongs to the static mesh)
The motion of a movable part from 'start' to 'end' is a rotation by (r - l) about the line (o, d),
or a translation by (r - l) * d — the same convention as ``twin.model.Joint`` state values.
"""
from __future__ import annotations

import json
import logging
import math
import os
import shutil
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import trimesh

from gear.io.types import STATE_NAMES

log = logging.getLogger(__name__)

_FILE_TYPE = {"revolute": "rotate", "prismatic": "translate"}
_OUR_TYPE = {v: k for k, v in _FILE_TYPE.items()}


@dataclass(frozen=True)
class GTJoint:
    """One ground-truth joint (the motion of movable part ``index + 1`` between the states)."""

    type: str
    """'revolute' or 'prismatic'."""
    axis: tuple[float, float, float]
    """Unit axis direction, world frame."""
    origin: tuple[float, float, float]
    """A point on the axis (pivot; any point for prismatic joints)."""
    start: float
    """Joint value in state 'start': radians (revolute) or scene units (prismatic)."""
    end: float
    """Joint value in state 'end'."""

    @property
    def motion(self) -> float:
        """Signed motion start -> end (radians or scene units)."""
        return self.end - self.start

    def to_file(self) -> dict:
        """The trans.json entry (degrees for revolute)."""
        k = (lambda v: math.degrees(v)) if self.type == "revolute" else float
        return {"axis": {"o": [float(x) for x in self.origin], "d": [float(x) for x in self.axis]},
                "type": _FILE_TYPE[self.type], _FILE_TYPE[self.type]: {"l": k(self.start), "r": k(self.end)}}

    @staticmethod
    def from_file(d: dict) -> "GTJoint":
        """Parse one trans.json entry (raises ValueError / KeyError on malformed input)."""
        ftype = d["type"]
        if ftype not in _OUR_TYPE:
            raise ValueError(f"unknown joint type {ftype!r} (expected 'rotate' or 'translate')")
        axis = np.asarray(d["axis"]["d"], dtype=np.float64).reshape(3)
        n = float(np.linalg.norm(axis))
        if not np.isfinite(n) or n < 1e-12:
            raise ValueError(f"degenerate axis direction {axis.tolist()}")
        origin = np.asarray(d["axis"]["o"], dtype=np.float64).reshape(3)
        lo, hi = float(d[ftype]["l"]), float(d[ftype]["r"])
        if ftype == "rotate":
            lo, hi = math.radians(lo), math.radians(hi)
        return GTJoint(_OUR_TYPE[ftype], tuple((axis / n).tolist()), tuple(origin.tolist()), lo, hi)


@dataclass(frozen=True)
class GTGrasp:
    """A true handle's grasp frame in one state (world frame; see twin.model.Handle)."""

    position: tuple[float, float, float]
    """The handle's centre: a bar's middle, a knob's head, the groove or face point of a plain front."""
    approach: tuple[float, float, float]
    """Unit direction into the part's outer face."""
    axis: tuple[float, float, float]
    """Unit in-face direction across the handle (along which fingers close)."""
    width: float
    """Thickness across ``axis`` (scene units)."""
    length: float
    """Long extent, perpendicular to ``axis`` and ``approach`` (scene units)."""
    standoff: float
    """Height of the handle's outer side above the face (scene units)."""

    def segment(self) -> tuple[np.ndarray, np.ndarray]:
        """The handle's centre line: its two ends [3] each, ``length`` apart through ``position``."""
        along = np.cross(np.asarray(self.approach, np.float64), np.asarray(self.axis, np.float64))
        half = 0.5 * self.length * along / max(float(np.linalg.norm(along)), 1e-12)
        c = np.asarray(self.position, np.float64)
        return c - half, c + half


@dataclass(frozen=True)
class GTHandle:
    """One true handle of a movable part (``gt/handles.json``)."""

    part: str
    """Name of the part in the generator's object."""
    gt_part: int | None
    """Movable part index 1..K of the GT meshes and trans.json; None for a part that does not move."""
    kind: str
    """'bar', 'knob', 'recessed' (a groove) or 'none' (a plain front: the point a pull would use)."""
    states: dict[str, GTGrasp]
    """State name -> grasp frame posed in that state."""

    def to_file(self) -> dict:
        return {"part": self.part, "gt_part": self.gt_part, "kind": self.kind,
                "states": {k: {f: (list(map(float, v)) if isinstance(v, tuple) else float(v))
                               for f, v in vars(g).items()} for k, g in self.states.items()}}

    @staticmethod
    def from_file(d: dict) -> "GTHandle":
        states = {k: GTGrasp(**{f: (tuple(map(float, v)) if isinstance(v, list) else float(v)) for f, v in g.items()})
                  for k, g in d["states"].items()}
        gt_part = d.get("gt_part")
        return GTHandle(str(d["part"]), None if gt_part is None else int(gt_part), str(d["kind"]), states)


@dataclass(frozen=True)
class GroundTruth:
    """Joints and mesh paths of ``<obj>/gt``."""

    root: str
    """The gt folder."""
    joints: tuple[GTJoint, ...]
    """K joints; joint i moves movable part i + 1."""
    meshes: dict[str, dict[str, str]]
    """State -> {'static', 'dynamic_1'..'dynamic_K', 'whole'} -> absolute mesh path (existing files only)."""
    missing: tuple[str, ...] = ()
    """Expected GT mesh files that are absent (relative to ``root``); metrics report them as failures."""
    handles: tuple[GTHandle, ...] = ()
    """True handles (``handles.json``); empty when the capture has none recorded."""

    @property
    def num_movable(self) -> int:
        return len(self.joints)

    def mesh_path(self, state: str, part: int | str) -> str | None:
        """Path of part ``part`` (0 = static, i = dynamic_i, or 'whole') in ``state``; None if absent."""
        key = part if isinstance(part, str) else ("static" if part == 0 else f"dynamic_{part}")
        return self.meshes.get(state, {}).get(key)


def gt_mesh_relpaths(state: str, num_movable: int) -> dict[str, str]:
    """Part key -> path relative to gt/ for one state (ArtGS names; see module docstring)."""
    out = {"static": f"{state}/{state}_static_rotate.ply", "whole": f"{state}/{state}_rotate.ply"}
    for i in range(num_movable):
        tag = "" if num_movable == 1 else f"_{i}"
        out[f"dynamic_{i + 1}"] = f"{state}/{state}_dynamic{tag}_rotate.ply"
    return out


def save_gt(out_dir: str, trans_info: Sequence[GTJoint | dict], meshes: dict[str, Sequence], *,
            overwrite: bool = False, handles: Sequence[GTHandle] = ()) -> str:
    """Write ``out_dir/gt`` (trans.json + meshes, and handles.json when ``handles`` are given); returns
    the gt folder.

    ``trans_info``: one GTJoint (or an already-formatted trans.json entry) per movable part, in part order.
    ``meshes``: state name -> [static, dynamic_1, ..., dynamic_K] trimesh meshes in that state (world
    frame); the whole-object mesh is their concatenation. Raises FileExistsError if gt/ exists and
    ``overwrite`` is False.
    """
    gt_dir = os.path.join(out_dir, "gt")
    if os.path.exists(gt_dir):
        if not overwrite:
            raise FileExistsError(f"{gt_dir!r} exists; pass overwrite=True")
        shutil.rmtree(gt_dir)
    joints = [j if isinstance(j, GTJoint) else GTJoint.from_file(j) for j in trans_info]
    k = len(joints)
    missing = [s for s in STATE_NAMES if s not in meshes]
    bad = [s for s in STATE_NAMES if s in meshes and len(meshes[s]) != k + 1]
    if missing or bad:
        raise ValueError(f"save_gt: need {k + 1} meshes (static + {k} movable) for each of {STATE_NAMES}; "
                         f"missing states {missing}, wrong counts {bad}")
    for state in STATE_NAMES:
        os.makedirs(os.path.join(gt_dir, state), exist_ok=True)
        rel = gt_mesh_relpaths(state, k)
        parts = list(meshes[state])
        for p, mesh in enumerate(parts):
            mesh.export(os.path.join(gt_dir, rel["static" if p == 0 else f"dynamic_{p}"]))
        trimesh.util.concatenate(parts).export(os.path.join(gt_dir, rel["whole"]))
    with open(os.path.join(gt_dir, "trans.json"), "w") as f:
        json.dump({"trans_info": [j.to_file() for j in joints]}, f, indent=2)
    if handles:
        save_gt_handles(gt_dir, handles)
    return gt_dir


def save_gt_handles(gt_dir: str, handles: Sequence[GTHandle]) -> str:
    """Write ``gt_dir/handles.json``; returns its path."""
    path = os.path.join(gt_dir, "handles.json")
    with open(path, "w") as f:
        json.dump({"handles": [h.to_file() for h in handles]}, f, indent=2)
    return path


def load_gt_handles(gt_dir: str) -> tuple[GTHandle, ...]:
    """The true handles of ``gt_dir/handles.json`` (empty when the file is absent; ValueError when corrupt)."""
    path = os.path.join(gt_dir, "handles.json")
    if not os.path.isfile(path):
        return ()
    try:
        with open(path) as f:
            return tuple(GTHandle.from_file(h) for h in json.load(f)["handles"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: corrupt ground-truth handles ({e!r})") from e


def load_gt(obj_dir: str) -> GroundTruth:
    """Read ``obj_dir/gt`` (or ``obj_dir`` itself when it is the gt folder). Raises FileNotFoundError
    without trans.json and ValueError listing every malformed joint; absent meshes are logged and
    listed in ``GroundTruth.missing``."""
    gt_dir = obj_dir if os.path.isfile(os.path.join(obj_dir, "trans.json")) else os.path.join(obj_dir, "gt")
    path = os.path.join(gt_dir, "trans.json")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no ground truth: {path!r} is missing")
    try:
        with open(path) as f:
            info = json.load(f)["trans_info"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: corrupt ground truth ({e!r})") from e
    if isinstance(info, dict):  # ArtGS writes a bare entry for single-joint objects
        info = [info]
    problems, joints, missing = [], [], []
    for i, entry in enumerate(info):
        try:
            joints.append(GTJoint.from_file(entry))
        except (KeyError, TypeError, ValueError) as e:
            problems.append(f"trans_info[{i}]: {e!r}")
    meshes: dict[str, dict[str, str]] = {}
    for state in STATE_NAMES:
        meshes[state] = {}
        for key, rel in gt_mesh_relpaths(state, len(info)).items():
            full = os.path.join(gt_dir, rel)
            if len(info) == 1 and key == "dynamic_1" and not os.path.isfile(full):
                full = os.path.join(gt_dir, f"{state}/{state}_dynamic_0_rotate.ply")  # tolerate indexed name
            if os.path.isfile(full):
                meshes[state][key] = full
            else:
                missing.append(os.path.relpath(full, gt_dir))
    if problems:
        raise ValueError(f"invalid ground truth {gt_dir!r}:\n  - " + "\n  - ".join(problems))
    if missing:
        log.warning("ground truth %s lacks meshes: %s", gt_dir, ", ".join(missing))
    return GroundTruth(gt_dir, tuple(joints), meshes, tuple(missing), load_gt_handles(gt_dir))
