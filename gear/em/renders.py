"""Part-segmentation renders and the canonical surfels with labels, written beside a result."""
from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import torch
from PIL import Image

from gear.em.dualquat import dq_from_matrix, dq_to_qt
from gear.render import render, rigid_transform

PALETTE = np.array([[0.6, 0.6, 0.6], [0.90, 0.25, 0.20], [0.20, 0.55, 0.90], [0.25, 0.75, 0.30],
                    [0.95, 0.70, 0.15], [0.65, 0.35, 0.85], [0.15, 0.80, 0.80], [0.90, 0.45, 0.70]])


def part_colors(labels: np.ndarray) -> np.ndarray:
    """[N] part labels -> [N, 3] palette colours (static grey)."""
    return PALETTE[np.asarray(labels) % len(PALETTE)]


def segmentation_images(surfels, labels: np.ndarray, transforms: np.ndarray, cameras, moved: bool) -> list[np.ndarray]:
    """Rendered part colours [H, W, 3] per camera; ``moved``: surfels moved by their part motion first."""
    g = replace(surfels, colors=torch.from_numpy(part_colors(labels)).to(surfels.dtype))
    if moved:
        q, t = dq_to_qt(dq_from_matrix(torch.from_numpy(transforms[labels])).to(surfels.dtype))
        g = rigid_transform(g, q, t)
    with torch.no_grad():
        return [render(g, cam, background=1.0).rgb.clamp(0, 1).numpy() for cam in cameras]


def write_segmentation(out_dir: str, scene, surfels, canonical: int, labels: np.ndarray, transforms: np.ndarray,
                       max_views: int = 4) -> list[str]:
    """renders/seg_{state}_{i}.png (observed | segmentation) for a few views of each state, and
    surfels.npz (canonical surfels + ``labels`` [N], part ``transforms`` [K+1, 4, 4] canonical -> other).
    Returns the written paths."""
    os.makedirs(os.path.join(out_dir, "renders"), exist_ok=True)
    paths = []
    for which, st in ((0, scene.states[canonical]), (1, scene.states[1 - canonical])):
        views = st.test if len(st.test) else st.train
        idx = np.linspace(0, len(views) - 1, min(max_views, len(views))).round().astype(int)
        imgs = segmentation_images(surfels, labels, transforms, [views.cameras[i] for i in idx], moved=which == 1)
        for j, (i, img) in enumerate(zip(idx, imgs)):
            obs = views.rgb[i] * views.alpha[i][..., None] + (1 - views.alpha[i][..., None])
            pair = np.concatenate([obs, img], axis=1)
            path = os.path.join(out_dir, "renders", f"seg_{st.name}_{j}.png")
            Image.fromarray((np.clip(pair, 0, 1) * 255).astype(np.uint8)).save(path)
            paths.append(path)
    np.savez_compressed(os.path.join(out_dir, "surfels.npz"), means=surfels.means.numpy(), quats=surfels.quats.numpy(),
                        scales=surfels.scales.numpy(), opacities=surfels.opacities.numpy(),
                        colors=surfels.colors.numpy(), labels=labels, transforms=transforms)
    return paths
