"""``load_scene``: read a two-state capture (ArtGS / GEAR or PARIS format) into a ``Scene``.

ArtGS / GEAR layout (see DESIGN.md): ``transforms_{train,test}_{start,end}.json`` with
``camera_angle_x`` / ``camera_angle_y`` and frames {file_path, time, transform_matrix (OpenGL c2w)};
principal point at the image centre, fx = 0.5 W / tan(angle_x / 2), fy = 0.5 H / tan(angle_y / 2).
Depth for ``<state>/<split>/rgba/NNNN.png`` is ``<state>/<split>/depth/NNNN.png`` (16-bit mm), region
maps ``<state>/<split>/mask/NNNN.npy`` (optional). Cameras are converted to OpenCV axes.
Every problem of the whole folder is collected and raised as one ``SceneError``.
"""
from __future__ import annotations

import logging
import math
import os

from gear.io.decode import ViewPlan, decode_split, empty_views, plan_size
from gear.io.paris import load_paris
from gear.io.save import transforms_name
from gear.io.types import STATE_NAMES, Camera, Scene, StateData, opengl_to_opencv
from gear.io.validate import DEFAULT_MAX_PIXELS, Problems, SceneError, check_rigid, read_json, safe_join

log = logging.getLogger(__name__)

IMAGE_EXTS = (".png", ".jpg", ".jpeg")


def detect_format(root: str) -> str:
    """'artgs' or 'paris' from the files present; raises SceneError when neither matches."""
    if any(os.path.isfile(os.path.join(root, transforms_name(sp, st))) for sp in ("train", "test") for st in STATE_NAMES):
        return "artgs"
    if any(os.path.isfile(os.path.join(root, st, f"camera_{sp}.json")) for st in STATE_NAMES for sp in ("train", "val", "test")):
        return "paris"
    raise SceneError(root, ["no capture found: expected transforms_train_start.json / transforms_train_end.json "
                            "(ArtGS / GEAR format) or start/camera_train.json (PARIS format)"])


def load_scene(path: str, *, max_pixels: int = DEFAULT_MAX_PIXELS, load_test: bool = True,
               require_depth: bool | None = None, format: str = "auto") -> Scene:
    """Load a capture folder. ``format``: 'auto', 'artgs' or 'paris'.

    ``max_pixels``: images larger than this (width * height, read from the header) are refused before
    any allocation. ``load_test``: also read the held-out split. ``require_depth``: a missing depth map
    is an error (True) or becomes an all-zero map recorded in ``Scene.notes`` (False); None = the
    format's default (ArtGS: True; PARIS, which carries no depth: False). Raises SceneError listing
    every problem.
    """
    root = os.path.realpath(path)
    if not os.path.isdir(root):
        raise SceneError(root, ["not a folder"])
    fmt = detect_format(root) if format == "auto" else format
    if fmt == "paris":
        return load_paris(root, max_pixels=max_pixels, load_test=load_test, require_depth=require_depth)
    if fmt != "artgs":
        raise ValueError(f"unknown format {format!r}: use 'auto', 'artgs' or 'paris'")
    require_depth = True if require_depth is None else require_depth
    problems, notes = Problems(root), []
    states = []
    for s, state in enumerate(STATE_NAMES):
        splits = {}
        for split in ("train", "test"):
            if split == "test" and not load_test:
                splits[split] = empty_views()
                continue
            plans = _plan_artgs_split(root, split, state, s, problems, notes, max_pixels, require_depth)
            views = decode_split(plans, problems, max_pixels, transforms_name(split, state)) if plans else None
            splits[split] = views if views is not None else empty_views()
        states.append(StateData(state, splits["train"], splits["test"]))
    problems.raise_if_any()
    for n in notes:
        log.warning("%s: %s", root, n)
    return Scene(root, (states[0], states[1]), "artgs", tuple(notes))


def _plan_artgs_split(root: str, split: str, state: str, s: int, problems: Problems, notes: list[str],
                      max_pixels: int, require_depth: bool) -> list[ViewPlan]:
    """Parse one transforms json and check every frame's files and camera (no pixel decode)."""
    fname = transforms_name(split, state)
    meta = read_json(os.path.join(root, fname), problems, required=split == "train")
    if meta is None:
        if split == "test" and not os.path.isfile(os.path.join(root, fname)):
            notes.append(f"{fname} missing: state {state!r} has no test views")
        return []
    frames = meta.get("frames")
    if not isinstance(frames, list) or not frames:
        if split == "train" or not isinstance(frames, list):
            problems.add(f"{fname}: state {state!r} has no {split} views (empty or missing 'frames')")
        return []
    angles = _angles(meta, fname, problems, notes)
    plans = []
    for i, frame in enumerate(frames):
        plan = _plan_frame(root, frame, f"{fname} frame {i}", s, angles, problems, notes, max_pixels, require_depth)
        if plan is not None:
            plans.append(plan)
    return plans if len(plans) == len(frames) else []


def _angles(meta: dict, fname: str, problems: Problems, notes: list[str]) -> tuple[float, float | None] | None:
    ax, ay = meta.get("camera_angle_x"), meta.get("camera_angle_y")
    ok = lambda a: isinstance(a, (int, float)) and not isinstance(a, bool) and 0.0 < a < math.pi
    if not ok(ax):
        problems.add(f"{fname}: camera_angle_x must be a number in (0, pi), got {ax!r}")
        return None
    if ay is None:
        notes.append(f"{fname}: no camera_angle_y; assuming square pixels (fy = fx)")
    elif not ok(ay):
        problems.add(f"{fname}: camera_angle_y must be a number in (0, pi), got {ay!r}")
        return None
    return float(ax), (None if ay is None else float(ay))


def _resolve_image(root: str, rel, what: str, problems: Problems) -> str | None:
    """Absolute image path for a frame's file_path (extension optional), kept inside ``root``."""
    if not isinstance(rel, str) or not rel:
        problems.add(f"{what}: file_path missing or not a string")
        return None
    full = safe_join(root, rel)
    if full is None:
        problems.add(f"{what}: file_path {rel!r} escapes the scene folder; refused")
        return None
    stem, ext = os.path.splitext(full)
    candidates = [full] if ext.lower() in IMAGE_EXTS else [full + ".png", full]
    if ext.lower() in (".jpg", ".jpeg"):
        candidates.append(stem + ".png")  # ArtGS keeps rgba PNGs beside json entries naming jpgs
    for c in candidates:
        if os.path.isfile(c):
            return c
    problems.add(f"{what}: missing image {os.path.relpath(candidates[0], root)}")
    return None


def sibling_path(image: str, kind: str, ext: str) -> str:
    """``.../rgba/NNNN.png`` -> ``.../{kind}/NNNN{ext}`` (the last 'rgba' folder is replaced; without
    one, ``{kind}/`` sits beside the image's folder)."""
    folder, base = os.path.split(image)
    stem = os.path.splitext(base)[0]
    parent, leaf = os.path.split(folder)
    return os.path.join(parent if leaf == "rgba" else folder, kind, stem + ext)


def _plan_frame(root: str, frame, what: str, s: int, angles, problems: Problems, notes: list[str],
                max_pixels: int, require_depth: bool) -> ViewPlan | None:
    if not isinstance(frame, dict):
        problems.add(f"{what}: frame is not a json object")
        return None
    image = _resolve_image(root, frame.get("file_path"), what, problems)
    c2w = check_rigid(frame.get("transform_matrix"), what, problems)
    t = frame.get("time")
    if isinstance(t, (int, float)) and abs(float(t) - s) > 1e-6:
        notes.append(f"{what}: time {t} differs from the state's index {s} (file name decides the state)")
    size = plan_size(image, what, problems, max_pixels) if image is not None else None
    if image is None or c2w is None or size is None or angles is None:
        return None
    w, h = size
    fx = 0.5 * w / math.tan(0.5 * angles[0])
    fy = fx if angles[1] is None else 0.5 * h / math.tan(0.5 * angles[1])
    depth = sibling_path(image, "depth", ".png")
    if safe_join(root, os.path.relpath(depth, root)) is None:
        problems.add(f"{what}: depth path escapes the scene folder; refused")
        return None
    if not os.path.isfile(depth) and not require_depth:
        notes.append(f"{what}: no depth map {os.path.relpath(depth, root)}; using zeros (no measurement)")
        depth = None
    mask = sibling_path(image, "mask", ".npy")
    mask = mask if os.path.isfile(mask) and safe_join(root, os.path.relpath(mask, root)) else None
    cam = Camera(w, h, fx, fy, 0.5 * w, 0.5 * h, opengl_to_opencv(c2w))
    return ViewPlan(what, os.path.splitext(os.path.basename(image))[0], image, depth, mask, cam)

