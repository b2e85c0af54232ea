"""PARIS capture format (3dlg-hcvc/paris, ``datasets/blender_paris.py``) -> ``Scene``.

Layout read:
    {state}/camera_{train,val,test}.json   {"K": 3x3 intrinsics, "0000": 4x4 (or 3x4) c2w, ...}
    {state}/{split}/{key}.png              RGBA, alpha = foreground
    {state}/{split}/depth/{key}.png        OPTIONAL 16-bit mm depth (our extension; PARIS has none)
    {state}/{split}/mask/{key}.npy         OPTIONAL uint16 region ids (our extension)
States are the folders 'start' and 'end'. The c2w matrices are Blender / OpenGL axes (PARIS casts rays
along -z with y up) and are converted to OpenCV. Intrinsics come from K as stored (fx, fy, cx, cy).
Splits: 'train' -> train; 'test' -> test, or 'val' when there is no test file (recorded in notes).
PARIS captures carry no depth, so by default a missing depth map becomes all zeros ("no measurement")
and is recorded in ``Scene.notes``; pass ``require_depth=True`` to make it an error.
"""
from __future__ import annotations

import logging
import os

import numpy as np

from gear.io.decode import ViewPlan, decode_split, empty_views, plan_size
from gear.io.types import STATE_NAMES, Camera, Scene, StateData, opengl_to_opencv
from gear.io.validate import DEFAULT_MAX_PIXELS, Problems, check_rigid, read_json, safe_join

log = logging.getLogger(__name__)


def load_paris(root: str, *, max_pixels: int = DEFAULT_MAX_PIXELS, load_test: bool = True,
               require_depth: bool | None = None) -> Scene:
    """Load a PARIS-format capture folder (see module docstring). Raises SceneError listing every problem."""
    root = os.path.realpath(root)
    need_depth = bool(require_depth)
    problems, notes = Problems(root), []
    states = []
    for state in STATE_NAMES:
        if not os.path.isdir(os.path.join(root, state)):
            problems.add(f"state folder {state!r} missing: state {state!r} has no views")
            states.append(StateData(state, empty_views(), empty_views()))
            continue
        splits = {}
        for split in ("train", "test"):
            src = split
            if split == "test":
                if not load_test:
                    splits[split] = empty_views()
                    continue
                if not os.path.isfile(os.path.join(root, state, "camera_test.json")) and \
                        os.path.isfile(os.path.join(root, state, "camera_val.json")):
                    src = "val"
                    notes.append(f"{state}/camera_test.json missing: using camera_val.json as the test split")
            plans = _plan_split(root, state, src, split == "train", problems, notes, max_pixels, need_depth)
            views = decode_split(plans, problems, max_pixels, f"{state}/camera_{src}.json") if plans else None
            splits[split] = views if views is not None else empty_views()
        states.append(StateData(state, splits["train"], splits["test"]))
    problems.raise_if_any()
    for n in notes:
        log.warning("%s: %s", root, n)
    return Scene(root, (states[0], states[1]), "paris", tuple(notes))


def _intrinsics(K, what: str, problems: Problems) -> np.ndarray | None:
    try:
        K = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError):
        K = None
    if K is None or K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        problems.add(f"{what}: 'K' must be a finite 3x3 intrinsic matrix with positive focal lengths")
        return None
    return K


def _plan_split(root: str, state: str, split: str, required: bool, problems: Problems, notes: list[str],
                max_pixels: int, need_depth: bool) -> list[ViewPlan]:
    fname = f"{state}/camera_{split}.json"
    meta = read_json(os.path.join(root, fname), problems, required=required)
    if meta is None:
        if not required and not os.path.isfile(os.path.join(root, fname)):
            notes.append(f"{fname} missing: state {state!r} has no test views")
        return []
    K = _intrinsics(meta.get("K"), fname, problems)
    keys = [k for k in meta if k != "K"]
    if not keys:
        if required:
            problems.add(f"{fname}: state {state!r} has no {split} views")
        return []
    plans = []
    for key in keys:
        what = f"{fname} view {key!r}"
        image = safe_join(root, f"{state}/{split}/{key}.png")
        if image is None or os.path.basename(os.path.dirname(image)) != split:
            problems.add(f"{what}: view key {key!r} escapes the split folder; refused")
            continue
        c2w = check_rigid(meta[key], what, problems)
        size = plan_size(image, what, problems, max_pixels)
        if c2w is None or size is None or K is None:
            continue
        w, h = size
        if not (0 < K[0, 2] < w and 0 < K[1, 2] < h):
            problems.add(f"{what}: principal point ({K[0, 2]}, {K[1, 2]}) lies outside the {w}x{h} image")
            continue
        folder = os.path.dirname(image)
        depth = os.path.join(folder, "depth", f"{key}.png")
        if not os.path.isfile(depth) and not need_depth:
            depth = None
        mask = os.path.join(folder, "mask", f"{key}.npy")
        cam = Camera(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), opengl_to_opencv(c2w))
        plans.append(ViewPlan(what, key, image, depth, mask if os.path.isfile(mask) else None, cam))
    missing_depth = sum(p.depth is None for p in plans)
    if missing_depth:
        notes.append(f"{fname}: {missing_depth} of {len(plans)} views have no depth map; using zeros (no measurement)")
    return plans if len(plans) == len(keys) else []
