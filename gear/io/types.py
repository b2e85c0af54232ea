"""Typed, frozen containers for captures: cameras, views, states, scenes.

Conventions (used everywhere in gear, twin and sim_checks):
- ``Camera.c2w`` is a 4x4 camera-to-world rigid transform in the **OpenCV** convention:
  camera x right, y down, z forward (into the scene). The dataset files store OpenGL/Blender
  axes (y up, z backward); ``gear.io`` converts on load and save (``opengl_to_opencv``).
- Depth is **z-depth** along the camera's optical axis (not ray length), in scene units
  (the dataset stores 16-bit millimetres, value / 1000). 0 means "no measurement".
- Images are float32 in [0, 1]; alpha is the foreground in [0, 1].
- Pixel centres are at integer + 0.5; the principal point (cx, cy) is in pixels.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STATE_NAMES = ("start", "end")
"""Dataset names of articulation states 0 and 1 (files ``transforms_*_start.json`` / ``_end``)."""

# diag(1, -1, -1): flips y and z between OpenGL/Blender camera axes and OpenCV camera axes.
GL_CV_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_to_opencv(c2w_gl: np.ndarray) -> np.ndarray:
    """[4, 4] OpenGL/Blender camera-to-world -> [4, 4] OpenCV camera-to-world (same for inverse)."""
    return np.asarray(c2w_gl, dtype=np.float64) @ GL_CV_FLIP


opencv_to_opengl = opengl_to_opencv  # the flip is its own inverse


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. ``c2w`` is OpenCV convention (see module docstring)."""

    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    fx: float
    """Focal length along x in pixels."""
    fy: float
    """Focal length along y in pixels."""
    cx: float
    """Principal point x in pixels (image centre for the ArtGS format: width / 2)."""
    cy: float
    """Principal point y in pixels (height / 2 for the ArtGS format)."""
    c2w: np.ndarray = field(repr=False)
    """[4, 4] float64 camera-to-world rigid transform, OpenCV axes."""

    @property
    def K(self) -> np.ndarray:
        """[3, 3] intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def w2c(self) -> np.ndarray:
        """[4, 4] world-to-camera transform (rigid inverse of c2w)."""
        R, t = self.c2w[:3, :3], self.c2w[:3, 3]
        out = np.eye(4)
        out[:3, :3] = R.T
        out[:3, 3] = -R.T @ t
        return out

    @property
    def center(self) -> np.ndarray:
        """[3] camera centre in world coordinates."""
        return self.c2w[:3, 3].copy()

    def scaled(self, factor: float) -> "Camera":
        """The same camera for an image resized by ``factor`` (e.g. 0.5 halves the resolution)."""
        w, h = max(1, round(self.width * factor)), max(1, round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return Camera(w, h, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, self.c2w.copy())

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """[H, W] z-depth -> [H, W, 3] world points (pixels with depth 0 give the camera centre)."""
        h, w = depth.shape
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        x = (u - self.cx) / self.fx * depth
        y = (v - self.cy) / self.fy * depth
        pts = np.stack([x, y, depth], axis=-1)  # [H, W, 3] camera frame
        return pts @ self.c2w[:3, :3].T + self.c2w[:3, 3]


@dataclass(frozen=True)
class Views:
    """All views of one split (train or test) of one state, stacked."""

    cameras: tuple[Camera, ...]
    """One camera per view."""
    rgb: np.ndarray = field(repr=False)
    """[N, H, W, 3] float32 in [0, 1]."""
    alpha: np.ndarray = field(repr=False)
    """[N, H, W] float32 foreground in [0, 1]."""
    depth: np.ndarray = field(repr=False)
    """[N, H, W] float32 z-depth in scene units; 0 = no measurement."""
    regions: np.ndarray | None = field(default=None, repr=False)
    """[N, H, W] int32 region ids (GEAR/SAM region maps), or None when the capture has none."""
    names: tuple[str, ...] = ()
    """Per-view file stem (e.g. '0000'), used when saving."""

    def __len__(self) -> int:
        return len(self.cameras)


@dataclass(frozen=True)
class StateData:
    """One articulation state of the capture."""

    name: str
    """Dataset state name: 'start' or 'end'."""
    train: Views
    """Views used for fitting."""
    test: Views
    """Held-out views (model selection, evaluation). May be empty (len 0)."""


@dataclass(frozen=True)
class Scene:
    """A two-state capture as loaded from disk (no ground truth in here)."""

    root: str
    """Folder the scene was loaded from ('' when built in memory)."""
    states: tuple[StateData, StateData]
    """(start, end), in dataset order. The canonical state is chosen later by coarse init."""
    format: str = "artgs"
    """'artgs' (GEAR/ArtGS transforms json) or 'paris'."""
    notes: tuple[str, ...] = ()
    """Degradations noticed while loading (missing test split, no depth, ...): never silent."""

    def state(self, s: int) -> StateData:
        return self.states[s]
