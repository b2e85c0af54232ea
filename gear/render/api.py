"""One entry point: ``render(surfels, camera, ...) -> RenderOutput``.

Backends: ``"torch"`` (plain torch, any device, the reference), ``"cpp"`` (compiled CPU kernel with
hand-written backward, built on first use), ``"gsplat"`` (CUDA, ``pip install -e '.[cuda]'``).
``"auto"`` picks gsplat on CUDA tensors when importable, else cpp on CPU when it builds, else torch,
logging (once) why a faster backend was not used.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch

from gear.render import cpp_backend, gsplat_backend, torch_backend
from gear.render.project import RasterSettings, TorchCamera, project, to_torch_camera
from gear.render.surfels import Surfels

log = logging.getLogger(__name__)
BACKENDS = ("auto", "torch", "cpp", "gsplat")
DEGRADATIONS: list[str] = []
"""Human-readable notes of every automatic backend downgrade in this process (also logged)."""


@dataclass(frozen=True)
class RenderOutput:
    """Rendered images; composited front to back, w_i = alpha_i * T_i."""

    rgb: torch.Tensor
    """[H, W, 3] sum w_i c_i + (1 - alpha) * background."""
    alpha: torch.Tensor
    """[H, W, 1] accumulated opacity sum w_i = 1 - T_final."""
    depth: torch.Tensor
    """[H, W, 1] expected z-depth along the optical axis (sum w_i z_i / alpha; 0 where alpha = 0),
    z_i = depth of the ray-splat intersection, comparable to dataset depth where alpha ~ 1."""
    normal: torch.Tensor
    """[H, W, 3] sum w_i n_i, world-frame unit normals facing the camera (not renormalized: divide
    by alpha for a unit-length normal where alpha > 0)."""
    features: torch.Tensor | None
    """[H, W, C] sum w_i f_i (no background, no normalization; a per-part one-hot/softmax feature
    renders soft part masks that sum to alpha), or None when no features were given."""
    visible: torch.Tensor
    """[N] bool: the surfel touched at least one tile of this view."""
    backend: str
    """Backend that produced this output ('torch', 'cpp' or 'gsplat')."""


def _degrade(msg: str) -> None:
    if msg not in DEGRADATIONS:
        DEGRADATIONS.append(msg)
        log.warning(msg)


def resolve_backend(backend: str, device: torch.device) -> str:
    """Concrete backend for ``backend`` ('auto' or a name) on ``device``; raises if unusable."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown render backend {backend!r}; choose one of {BACKENDS}")
    if backend == "auto":
        if device.type == "cuda":
            ok, why = gsplat_backend.available()
            if ok:
                return "gsplat"
            _degrade(f"render backend auto: gsplat unusable ({why}); using torch on {device}")
            return "torch"
        if device.type == "cpu":
            ok, why = cpp_backend.available()
            if ok:
                return "cpp"
            _degrade(f"render backend auto: C++ CPU kernel unavailable ({why}); using the slower torch backend")
        return "torch"
    if backend == "cpp" and device.type != "cpu":
        raise ValueError(f"render backend 'cpp' needs CPU tensors, got {device}")
    if backend == "gsplat" and device.type != "cuda":
        raise ValueError(f"render backend 'gsplat' needs CUDA tensors, got {device}")
    return backend


def _default_near(surfels: Surfels, cam: TorchCamera) -> float:
    """1% of the median centre depth of surfels in front of the camera (scale-free default)."""
    with torch.no_grad():
        w = cam.w2c[2].detach()
        if surfels.device.type == "cpu":  # numpy: no intra-op thread hand-offs for this small reduction
            z = surfels.means.detach().numpy() @ w[:3].numpy() + float(w[3])
            z = z[z > 0]
            return 0.01 * float(np.median(z)) if z.size else 1e-6
        z = surfels.means.detach() @ w[:3] + w[3]
        z = z[z > 0]
        return 0.01 * float(z.median()) if z.numel() else 1e-6


def render(surfels: Surfels, camera, *, features: torch.Tensor | None = None,
           background: torch.Tensor | float | None = None, backend: str = "auto",
           near: float | None = None, settings: RasterSettings | None = None) -> RenderOutput:
    """Render ``surfels`` [N] from ``camera`` (gear.io.types.Camera, OpenCV c2w).

    features: optional [N, C] per-surfel channels composited like colour (differentiable).
    background: None (black), a float or a [3] tensor for rgb.
    near: near plane in scene units (default: 1% of the median surfel depth).
    settings: rasterizer constants; overrides ``near`` when given."""
    dev, dt = surfels.device, surfels.dtype
    cam = to_torch_camera(camera, dt, dev) if not isinstance(camera, TorchCamera) else camera
    if settings is None:
        settings = RasterSettings(near=near if near is not None else _default_near(surfels, cam))
    if features is not None and (features.dim() != 2 or features.shape[0] != len(surfels)):
        raise ValueError(f"features must be [N={len(surfels)}, C], got {tuple(features.shape)}")
    name = resolve_backend(backend, dev)
    bg = torch.zeros(3, dtype=dt, device=dev) if background is None else torch.as_tensor(background, dtype=dt, device=dev)
    bg = bg.expand(3)
    if name == "cpp":  # everything compiled, incl. the image finishing below
        return RenderOutput(*cpp_backend.render(surfels, cam, features, bg, settings), backend=name)
    if name == "gsplat":
        img, alpha, dsum, normal, feats, visible = gsplat_backend.render(surfels, cam, features, settings)
    else:
        img, alpha, dsum, normal, feats, visible = _render_torch(surfels, cam, features, settings)
    rgb = img + (1.0 - alpha) * bg
    depth = dsum / alpha.clamp_min(1e-10)
    return RenderOutput(rgb, alpha, depth, normal, feats, visible, name)


def _render_torch(surfels: Surfels, cam: TorchCamera, features: torch.Tensor | None, settings: RasterSettings):
    """The plain-torch path: (rgb without background [H, W, 3], alpha [H, W, 1], depth sum [H, W, 1],
    normal [H, W, 3], features [H, W, C] or None, visible [N])."""
    proj = project(surfels, cam, settings)
    parts = [surfels.colors] + ([features] if features is not None else []) + [proj.normals]
    vals = torch.cat([p.to(surfels.dtype) for p in parts], dim=1)  # [N, 3 + C + 3]
    v, dsum, alpha = torch_backend.rasterize(proj, surfels.opacities, vals, cam.width, cam.height, settings)
    C = 0 if features is None else features.shape[1]
    feats = v[..., 3:3 + C] if features is not None else None
    return v[..., :3], alpha[..., None], dsum[..., None], v[..., 3 + C:], feats, proj.visible
