"""Capture noise for synthetic scenes: what a real RGB-D capture does to clean renders.

Every length is relative to the object (its bounding diagonal) so one preset means the same at
0.3 m and at 3 m. Effects (each off at 0):
- depth noise growing with distance, σ(z) = depth_sigma · diag · (z / z_ref)² (z_ref = the mean
  camera distance: structured-light / stereo sensors degrade quadratically with range);
- dropout of depth at depth edges (flying pixels removed by sensor filtering) and at random pixels;
- the foreground mask eroded or dilated by a pixel (a segmenter's boundary error);
- RGB sensor noise;
- small camera-pose error: the *written* poses are perturbed, the renders use the true ones;
- a lighting change between the two states (``RenderSettings`` of state 'end').
All draws come from the ``np.random.Generator`` passed in (synth seeds it), so noise is repeatable.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from benchgen.settings import NoiseSettings
from sim_checks.render import RenderSettings


def depth_noise(depth: np.ndarray, sigma_ref: float, z_ref: float, rng: np.random.Generator) -> np.ndarray:
    """[H, W] z-depth + N(0, (sigma_ref · (z / z_ref)²)²) on valid (> 0) pixels; zeros stay zero."""
    valid = depth > 0
    sigma = sigma_ref * (depth / z_ref) ** 2  # [H, W]
    noisy = depth + rng.standard_normal(depth.shape).astype(np.float32) * sigma
    return np.where(valid, np.maximum(noisy, 0.0), 0.0).astype(np.float32)


def depth_edges(depth: np.ndarray, rel_jump: float) -> np.ndarray:
    """[H, W] bool: valid pixels with a 4-neighbour that is invalid or differs by > rel_jump · z."""
    valid = depth > 0
    pad = np.pad(depth, 1, mode="edge")
    edge = np.zeros_like(valid)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        nb = pad[dy:dy + depth.shape[0], dx:dx + depth.shape[1]]
        edge |= (nb <= 0) | (np.abs(nb - depth) > rel_jump * np.maximum(depth, 1e-12))
    return edge & valid


def drop_depth(depth: np.ndarray, s: NoiseSettings, rng: np.random.Generator) -> np.ndarray:
    """Zero depth at edges (probability ``edge_dropout``) and at random pixels (``dropout``)."""
    drop = depth_edges(depth, s.edge_jump) & (rng.random(depth.shape) < s.edge_dropout)
    drop |= (depth > 0) & (rng.random(depth.shape) < s.dropout)
    return np.where(drop, 0.0, depth).astype(np.float32)


def jitter_mask(alpha: np.ndarray, max_px: int, rng: np.random.Generator) -> np.ndarray:
    """[H, W] alpha eroded or dilated by k pixels, k uniform in [-max_px, max_px] (0 = unchanged)."""
    k = int(rng.integers(-max_px, max_px + 1)) if max_px > 0 else 0
    if k == 0:
        return alpha
    fg = alpha >= 0.5
    op = ndimage.binary_dilation if k > 0 else ndimage.binary_erosion
    return op(fg, iterations=abs(k)).astype(np.float32)


def noisy_view(rgb: np.ndarray, alpha: np.ndarray, depth: np.ndarray, s: NoiseSettings, diag: float, z_ref: float,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply the image-space effects to one clean view -> (rgb [H, W, 3], alpha [H, W], depth [H, W]).
    Depth is zero wherever the (jittered) mask is below 0.5, as the dataset format requires."""
    if s.depth_sigma > 0:
        depth = depth_noise(depth, s.depth_sigma * diag, z_ref, rng)
    if s.edge_dropout > 0 or s.dropout > 0:
        depth = drop_depth(depth, s, rng)
    alpha = jitter_mask(alpha, s.mask_jitter_px, rng)
    depth = np.where(alpha >= 0.5, depth, 0.0).astype(np.float32)
    if s.rgb_sigma > 0:
        rgb = np.clip(rgb + rng.standard_normal(rgb.shape).astype(np.float32) * s.rgb_sigma, 0.0, 1.0)
    return rgb.astype(np.float32), alpha.astype(np.float32), depth


def perturb_pose(c2w: np.ndarray, rot_deg: float, trans: float, rng: np.random.Generator) -> np.ndarray:
    """[4, 4] c2w with a random rotation (std ``rot_deg`` about a random axis through the camera
    centre) and translation (std ``trans`` per axis, scene units)."""
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = np.radians(rot_deg) * rng.standard_normal()
    out = np.asarray(c2w, np.float64).copy()
    out[:3, :3] = Rotation.from_rotvec(axis * angle).as_matrix() @ out[:3, :3]
    out[:3, 3] += trans * rng.standard_normal(3)
    return out


def state_render_settings(base: RenderSettings, state_index: int, s: NoiseSettings) -> RenderSettings:
    """Render settings of a state: the base for state 0, the lighting change applied for state 1."""
    if state_index == 0:
        return base
    return dataclasses.replace(base, light_gain=base.light_gain * s.light_gain_end,
                               light_azimuth_deg=base.light_azimuth_deg + s.light_azimuth_end_deg)
