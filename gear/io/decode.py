"""Format-independent second half of loading: decode the planned files of one split into ``Views``.

A reader (ArtGS, PARIS) first turns its json into ``ViewPlan``s — paths already checked to stay in the
scene folder, camera already checked rigid, image size read from the header. ``decode_split`` then
reads pixels, checks sizes / alpha / foreground / depth, and stacks the views.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from PIL import Image

from gear.io.types import Camera, Views
from gear.io.validate import Problems, decode_image, image_header, load_region_map

ALPHA_FG = 0.5
"""Alpha at or above which a pixel is foreground (depth elsewhere is zeroed)."""


@dataclass(frozen=True)
class ViewPlan:
    """Everything known about one view before its pixels are decoded."""

    what: str
    """Human label for messages, e.g. 'transforms_train_start.json frame 3'."""
    name: str
    """File stem, kept as ``Views.names``."""
    rgba: str
    """Absolute path of the colour image (alpha = foreground)."""
    depth: str | None
    """Absolute path of the 16-bit millimetre depth PNG, or None when the capture has none."""
    mask: str | None
    """Absolute path of the region-id ``.npy``, or None."""
    camera: Camera
    """Camera (OpenCV c2w) with intrinsics for the header size."""


def empty_views() -> Views:
    """A split with no views (e.g. a capture without a test split)."""
    z = np.zeros((0, 0, 0), np.float32)
    return Views((), np.zeros((0, 0, 0, 3), np.float32), z, z.copy())


def plan_size(path: str, what: str, problems: Problems, max_pixels: int) -> tuple[int, int] | None:
    """(width, height) from the image header, or None (problem recorded)."""
    hdr = image_header(path, what, problems, max_pixels)
    return None if hdr is None else hdr[:2]


def decode_split(plans: list[ViewPlan], problems: Problems, max_pixels: int, split_label: str) -> Views | None:
    """Decode and stack one split; None when any view of it had a problem (all are recorded)."""
    n_before = len(problems.items)
    sizes = {(p.camera.width, p.camera.height) for p in plans}
    if len(sizes) > 1:
        problems.add(f"{split_label}: views have different image sizes {sorted(sizes)}")
        return None
    with_mask = sum(p.mask is not None for p in plans)
    if 0 < with_mask < len(plans):
        problems.add(f"{split_label}: region maps present for only {with_mask} of {len(plans)} views")
    rgbs, alphas, depths, regions = [], [], [], []
    for p in plans:
        out = _decode_view(p, problems, max_pixels)
        if out is not None:
            rgbs.append(out[0])
            alphas.append(out[1])
            depths.append(out[2])
            regions.append(out[3])
    if len(problems.items) > n_before:
        return None
    reg = np.stack(regions) if with_mask == len(plans) and plans else None
    return Views(tuple(p.camera for p in plans), np.stack(rgbs), np.stack(alphas), np.stack(depths),
                 reg, tuple(p.name for p in plans))


def _decode_view(p: ViewPlan, problems: Problems, max_pixels: int):
    """(rgb [H, W, 3], alpha [H, W], depth [H, W], regions [H, W] | None) float32, or None."""
    w, h = p.camera.width, p.camera.height
    img = _decode_rgba(p.rgba, p.what, problems)
    depth = None
    if p.depth is not None:
        dsize = plan_size(p.depth, p.what + " depth", problems, max_pixels)
        if dsize is not None and dsize != (w, h):
            problems.add(f"{p.what}: depth is {dsize[0]}x{dsize[1]} but the image is {w}x{h}")
        elif dsize is not None:
            depth = _decode_depth(p.depth, p.what, problems)
    reg = load_region_map(p.mask, p.what, problems, (h, w)) if p.mask is not None else None
    if img is None or (p.depth is not None and depth is None) or (p.mask is not None and reg is None):
        return None
    rgb, alpha = img
    if not np.any(alpha >= ALPHA_FG):
        problems.add(f"{p.what}: empty foreground (no pixel with alpha >= {ALPHA_FG}) in {os.path.basename(p.rgba)}")
        return None
    if depth is None:
        depth = np.zeros((h, w), np.float32)
    depth[alpha < ALPHA_FG] = 0.0
    return rgb, alpha, depth, reg


def _decode_rgba(path: str, what: str, problems: Problems):
    """(rgb [H, W, 3], alpha [H, W]) float32 in [0, 1] from an image with an alpha channel."""
    try:
        with Image.open(path) as im:
            has_alpha = im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info
            if not has_alpha:
                problems.add(f"{what}: {os.path.basename(path)} has no alpha channel (mode {im.mode}); "
                             "the foreground must be stored as alpha")
                return None
            arr = np.asarray(im.convert("RGBA"))  # [H, W, 4] uint8
    except Exception as e:
        problems.add(f"{what}: corrupt image {os.path.relpath(path, problems.root)} ({e})")
        return None
    arr = arr.astype(np.float32) / 255.0
    return np.ascontiguousarray(arr[..., :3]), np.ascontiguousarray(arr[..., 3])


def _decode_depth(path: str, what: str, problems: Problems) -> np.ndarray | None:
    """[H, W] float32 depth in scene units from a 16-bit millimetre PNG."""
    arr = decode_image(path, what + " depth", problems)
    if arr is None:
        return None
    if arr.ndim != 2 or arr.dtype.kind not in "ui" or arr.dtype.itemsize < 2:
        problems.add(f"{what}: depth {os.path.basename(path)} must be a single-channel 16-bit PNG "
                     f"(got dtype {arr.dtype}, shape {arr.shape})")
        return None
    if arr.min() < 0 or arr.max() > 65535:
        problems.add(f"{what}: depth {os.path.basename(path)} has values outside [0, 65535] mm")
        return None
    return arr.astype(np.float32) / 1000.0
