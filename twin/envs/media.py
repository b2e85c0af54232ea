"""Save rendered frames as an image strip (PNG) and a short animation (GIF) with imageio.

Why here: the examples and the benchmark all save what they did the same way; imageio is part of the
``envs`` extra, as gymnasium is.
"""
from __future__ import annotations

import os

import imageio.v3 as iio
import numpy as np


def pick(frames: list[np.ndarray], n: int) -> list[np.ndarray]:
    """``n`` frames evenly spread over ``frames`` (first and last included)."""
    if len(frames) <= n:
        return list(frames)
    idx = np.linspace(0, len(frames) - 1, n).round().astype(int)  # [n]
    return [frames[i] for i in idx]


def save_strip(frames: list[np.ndarray], path: str, n: int = 6) -> str:
    """Write ``n`` of ``frames`` ([H, W, 3] uint8 each) side by side as one PNG at ``path``; returns it."""
    if not frames:
        raise ValueError("no frames to save")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    iio.imwrite(path, np.concatenate(pick(frames, n), axis=1))  # [H, n W, 3]
    return path


def save_gif(frames: list[np.ndarray], path: str, fps: float = 10.0, n: int = 40) -> str:
    """Write up to ``n`` of ``frames`` as an animated GIF at ``fps`` frames per second; returns ``path``."""
    if not frames:
        raise ValueError("no frames to save")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    iio.imwrite(path, np.stack(pick(frames, n)), duration=1000.0 / fps, loop=0)  # [n, H, W, 3]
    return path
