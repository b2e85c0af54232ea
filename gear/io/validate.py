"""Checks for untrusted capture folders: collect every problem, then raise one ``SceneError``.

Inputs are treated as hostile: paths from json must stay inside the scene folder, image sizes are
read from the file header and refused before any pixel buffer is allocated, region maps are loaded
with ``allow_pickle=False`` after their ``.npy`` header has been checked.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np
from PIL import Image

from gear.errors import InputError

DEFAULT_MAX_PIXELS = 8192 * 8192
"""Largest image (width * height) ``load_scene`` accepts by default."""

RIGID_TOL = 1e-4
"""Tolerance on |R^T R - I|, |det R - 1| and the last row of a camera matrix (unitless)."""


class SceneError(InputError):
    """A capture folder that cannot be loaded; the message lists every problem found."""

    def __init__(self, root: str, problems: list[str]):
        self.root = root
        self.problems = list(problems)
        lines = "\n  - ".join(self.problems)
        super().__init__(f"invalid scene {root!r} ({len(self.problems)} problem(s)):\n  - {lines}")


@dataclass
class Problems:
    """Mutable collector used while reading one scene."""

    root: str
    items: list[str] = field(default_factory=list)

    def add(self, msg: str) -> None:
        self.items.append(msg)

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self) -> None:
        if self.items:
            raise SceneError(self.root, self.items)


def read_json(path: str, problems: Problems, *, required: bool = True) -> dict | None:
    """Parse a json object file; a missing / corrupt / non-object file is recorded, not raised."""
    rel = os.path.relpath(path, problems.root)
    if not os.path.isfile(path):
        if required:
            problems.add(f"{rel}: missing")
        return None
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        problems.add(f"{rel}: corrupt json ({e})")
        return None
    if not isinstance(data, dict):
        problems.add(f"{rel}: expected a json object, got {type(data).__name__}")
        return None
    return data


def safe_join(root: str, rel: str) -> str | None:
    """``root/rel`` resolved (symlinks included), or None when it would leave ``root``."""
    if not isinstance(rel, str) or not rel or os.path.isabs(rel) or "\x00" in rel:
        return None
    base = os.path.realpath(root)
    full = os.path.realpath(os.path.join(base, rel))
    if full != base and not full.startswith(base + os.sep):
        return None
    return full


def check_rigid(m, what: str, problems: Problems) -> np.ndarray | None:
    """[4, 4] float64 rigid transform from a nested list, or None (problem recorded)."""
    try:
        T = np.asarray(m, dtype=np.float64)
    except (TypeError, ValueError):
        problems.add(f"{what}: camera matrix is not numeric")
        return None
    if T.shape == (3, 4):
        T = np.concatenate([T, [[0.0, 0.0, 0.0, 1.0]]])
    if T.shape != (4, 4):
        problems.add(f"{what}: camera matrix has shape {T.shape}, expected 4x4")
        return None
    if not np.all(np.isfinite(T)):
        problems.add(f"{what}: camera matrix has non-finite entries")
        return None
    R = T[:3, :3]
    bad = []
    ortho = float(np.abs(R.T @ R - np.eye(3)).max())
    if ortho > RIGID_TOL:
        bad.append(f"rotation not orthonormal (max |R^T R - I| = {ortho:.3g})")
    det = float(np.linalg.det(R))
    if abs(det - 1.0) > RIGID_TOL:
        bad.append(f"det(R) = {det:.4g}, expected +1")
    if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > RIGID_TOL:
        bad.append(f"last row {T[3].tolist()} is not [0, 0, 0, 1]")
    if bad:
        problems.add(f"{what}: non-rigid camera matrix: " + "; ".join(bad))
        return None
    return T


def image_header(path: str, what: str, problems: Problems, max_pixels: int) -> tuple[int, int, str] | None:
    """(width, height, mode) read from the image header only (no pixel decode), or None."""
    if not os.path.isfile(path):
        problems.add(f"{what}: missing file {os.path.relpath(path, problems.root)}")
        return None
    try:
        with Image.open(path) as im:
            w, h = im.size
            mode = im.mode
    except Image.DecompressionBombError as e:
        problems.add(f"{what}: absurd image size refused ({e})")
        return None
    except Exception as e:  # PIL raises many types for corrupt files
        problems.add(f"{what}: unreadable image {os.path.relpath(path, problems.root)} ({e})")
        return None
    if w <= 0 or h <= 0 or w * h > max_pixels:
        problems.add(f"{what}: absurd image size {w}x{h} refused (max_pixels={max_pixels})")
        return None
    return w, h, mode


def decode_image(path: str, what: str, problems: Problems) -> np.ndarray | None:
    """Pixels of an image whose header was already checked; None when decoding fails."""
    try:
        with Image.open(path) as im:
            im.load()
            return np.array(im)
    except Exception as e:
        problems.add(f"{what}: corrupt image {os.path.relpath(path, problems.root)} ({e})")
        return None


def load_region_map(path: str, what: str, problems: Problems, shape: tuple[int, int]) -> np.ndarray | None:
    """[H, W] int32 region ids from an untrusted ``.npy`` (header checked first, no pickles)."""
    rel = os.path.relpath(path, problems.root)
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                hshape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                hshape, _, dtype = np.lib.format.read_array_header_2_0(f)
    except Exception as e:
        problems.add(f"{what}: unreadable region map {rel} ({e})")
        return None
    if dtype.hasobject:
        problems.add(f"{what}: region map {rel} holds pickled objects; refused (allow_pickle=False)")
        return None
    if tuple(hshape) != tuple(shape):
        problems.add(f"{what}: region map {rel} has shape {tuple(hshape)}, image is {tuple(shape)}")
        return None
    if dtype.kind not in "ui":
        problems.add(f"{what}: region map {rel} has dtype {dtype}, expected integer ids")
        return None
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as e:
        problems.add(f"{what}: corrupt region map {rel} ({e})")
        return None
    if arr.size and (arr.min() < 0 or arr.max() > np.iinfo(np.int32).max):
        problems.add(f"{what}: region map {rel} has ids outside [0, 2^31)")
        return None
    return arr.astype(np.int32)
