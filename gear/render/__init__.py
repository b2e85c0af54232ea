"""Differentiable 2D Gaussian surfel (2DGS) renderer: torch reference, compiled CPU kernel, gsplat CUDA.

Public API::

    from gear.render import Surfels, render
    out = render(surfels, camera, features=None, background=None, backend="auto")
    out.rgb [H, W, 3], out.alpha [H, W, 1], out.depth [H, W, 1], out.normal [H, W, 3], out.features

Import direction: a leaf package (imports only itself, gear.maths and gear.errors; gear.io cameras are
accepted duck-typed).
"""
from gear.render.api import BACKENDS, DEGRADATIONS, RenderOutput, render, resolve_backend
from gear.render.project import RasterSettings, TorchCamera, to_torch_camera
from gear.render.surfels import (Surfels, quat_multiply, quat_normalize, quat_to_rotmat, random_surfels,
                                 rigid_transform, rotmat_to_quat, transform_by_matrix)

__all__ = [
    "BACKENDS", "DEGRADATIONS", "RasterSettings", "RenderOutput", "Surfels", "TorchCamera", "quat_multiply",
    "quat_normalize", "quat_to_rotmat", "random_surfels", "render", "resolve_backend", "rigid_transform",
    "rotmat_to_quat", "to_torch_camera", "transform_by_matrix",
]
