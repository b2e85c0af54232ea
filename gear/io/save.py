"""Write a ``Scene`` in the ArtGS / GEAR format (see DESIGN.md "Dataset format").

Layout written under ``out_dir``:
    transforms_{train,test}_{start,end}.json   camera_angle_x/y + frames (OpenGL c2w)
    {state}/{split}/rgba/{name}.png            8-bit RGBA, alpha = foreground
    {state}/{split}/depth/{name}.png           16-bit millimetres (0 = no measurement)
    {state}/{split}/mask/{name}.npy            uint16 region ids (only when the views have them)
``load_scene(save_scene(x))`` gives back ``x`` up to 8-bit colour and 1 mm depth quantisation.
"""
from __future__ import annotations

import json
import logging
import math
import os
import shutil

import numpy as np
from PIL import Image

from gear.io.types import STATE_NAMES, Scene, Views, opencv_to_opengl

log = logging.getLogger(__name__)

SPLITS = ("train", "test")
MAX_DEPTH_MM = 65535
"""Largest depth a 16-bit millimetre PNG holds (65.535 scene units)."""
PNG_COMPRESS_LEVEL = 3
"""zlib level for written PNGs: ~2x faster than PIL's default 6 for ~25% larger files (lossless either way)."""


def transforms_name(split: str, state: str) -> str:
    """File name of one split/state transforms json."""
    return f"transforms_{split}_{state}.json"


def view_relpaths(state: str, split: str, name: str) -> dict[str, str]:
    """Relative paths of one view's files (rgba / depth / mask)."""
    base = f"{state}/{split}"
    return {"rgba": f"{base}/rgba/{name}.png", "depth": f"{base}/depth/{name}.png", "mask": f"{base}/mask/{name}.npy"}


def save_scene(scene: Scene, out_dir: str, *, overwrite: bool = False) -> str:
    """Write ``scene`` to ``out_dir`` in the ArtGS format; returns ``out_dir``.

    Raises FileExistsError when ``out_dir`` already holds a scene and ``overwrite`` is False; with
    ``overwrite`` only the scene's own files (transforms_*.json, start/, end/) are replaced — a
    ``gt/`` folder beside them is left alone. Raises ValueError for scenes the format cannot hold
    (off-centre principal point, differing intrinsics inside one split, depth beyond 65.535).
    """
    _check_representable(scene)
    owned = [os.path.join(out_dir, transforms_name(sp, st)) for sp in SPLITS for st in STATE_NAMES]
    owned += [os.path.join(out_dir, st) for st in STATE_NAMES]
    existing = [p for p in owned if os.path.exists(p)]
    if existing and not overwrite:
        raise FileExistsError(f"{out_dir!r} already holds a scene ({os.path.basename(existing[0])}); pass overwrite=True")
    for p in existing:
        shutil.rmtree(p) if os.path.isdir(p) else os.remove(p)
    os.makedirs(out_dir, exist_ok=True)
    for s, state in enumerate(scene.states):
        name = STATE_NAMES[s]
        if state.name != name:
            log.warning("state %d is named %r; writing it as %r", s, state.name, name)
        for split in SPLITS:
            _save_views(getattr(state, split), out_dir, name, split, time=float(s))
    return out_dir


def _check_representable(scene: Scene) -> None:
    problems = []
    for state in scene.states:
        for split in SPLITS:
            views: Views = getattr(state, split)
            cams = views.cameras
            for i, c in enumerate(cams):
                if abs(c.cx - c.width / 2) > 1e-6 * c.width or abs(c.cy - c.height / 2) > 1e-6 * c.height:
                    problems.append(f"{state.name}/{split} view {i}: principal point ({c.cx}, {c.cy}) is not the image centre")
                if (c.fx, c.fy, c.width, c.height) != (cams[0].fx, cams[0].fy, cams[0].width, cams[0].height):
                    problems.append(f"{state.name}/{split} view {i}: intrinsics differ from view 0 (one set per json)")
            if len(views) and np.nanmax(views.depth) * 1000.0 > MAX_DEPTH_MM + 0.5:
                problems.append(f"{state.name}/{split}: depth {np.nanmax(views.depth):.3f} exceeds 16-bit mm range")
            if views.regions is not None and len(views) and (views.regions.min() < 0 or views.regions.max() > 65535):
                problems.append(f"{state.name}/{split}: region ids outside uint16")
    if problems:
        raise ValueError("scene cannot be written in the ArtGS format:\n  - " + "\n  - ".join(problems))


def _save_views(views: Views, out_dir: str, state: str, split: str, time: float) -> None:
    frames = []
    names = views.names if len(views.names) == len(views) else tuple(f"{i:04d}" for i in range(len(views)))
    for i, (cam, name) in enumerate(zip(views.cameras, names)):
        paths = view_relpaths(state, split, name)
        for kind in ("rgba", "depth") + (("mask",) if views.regions is not None else ()):
            os.makedirs(os.path.join(out_dir, os.path.dirname(paths[kind])), exist_ok=True)
        rgba = np.concatenate([views.rgb[i], views.alpha[i][..., None]], axis=-1)  # [H, W, 4]
        rgba8 = np.clip(np.rint(rgba * 255.0), 0, 255).astype(np.uint8)
        Image.fromarray(rgba8, "RGBA").save(os.path.join(out_dir, paths["rgba"]), compress_level=PNG_COMPRESS_LEVEL)
        depth_mm = np.rint(np.nan_to_num(views.depth[i], nan=0.0) * 1000.0)  # [H, W]
        Image.fromarray(np.clip(depth_mm, 0, MAX_DEPTH_MM).astype(np.uint16)).save(
            os.path.join(out_dir, paths["depth"]), compress_level=PNG_COMPRESS_LEVEL)
        if views.regions is not None:
            np.save(os.path.join(out_dir, paths["mask"]), views.regions[i].astype(np.uint16), allow_pickle=False)
        frames.append({"file_path": paths["rgba"], "time": time, "transform_matrix": opencv_to_opengl(cam.c2w).tolist()})
    meta: dict = {"frames": frames}
    if len(views):
        c = views.cameras[0]
        meta = {"camera_angle_x": 2.0 * math.atan(0.5 * c.width / c.fx),
                "camera_angle_y": 2.0 * math.atan(0.5 * c.height / c.fy), "frames": frames}
    with open(os.path.join(out_dir, transforms_name(split, state)), "w") as f:
        json.dump(meta, f, indent=2)
