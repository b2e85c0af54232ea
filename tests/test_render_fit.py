"""Fitting: random surfels optimized through the renderer reproduce held-out views of a textured mesh.

The target is independent of our renderer: a trimesh object (box + sphere) ray-cast per pixel with a
procedural 3D colour texture."""
import math
import time

import numpy as np
import torch
import trimesh

from gear.io.types import Camera
from gear.render import Surfels, render

RES = 64


def _look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> np.ndarray:
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    c2w = np.eye(4)
    c2w[:3, :3] = np.stack([x, np.cross(f, x), f], axis=1)  # OpenCV: x right, y down, z forward
    c2w[:3, 3] = eye
    return c2w


def _cameras(n, elev_deg, offset, radius=3.2):
    f = 0.5 * RES / math.tan(math.radians(22))
    cams = []
    for k in range(n):
        az = 2 * math.pi * (k + offset) / n
        el = math.radians(elev_deg[k % len(elev_deg)])
        eye = radius * np.array([math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)])
        cams.append(Camera(RES, RES, f, f, RES / 2, RES / 2, _look_at(eye)))
    return cams


def _texture(p: np.ndarray) -> np.ndarray:
    """[M, 3] points -> [M, 3] colours (smooth 3D pattern)."""
    return 0.5 + 0.4 * np.stack([np.sin(2.5 * p[:, 0] + 0.3), np.sin(2.0 * p[:, 1] + 1.0),
                                 np.cos(2.2 * p[:, 2] - 0.5 * p[:, 0])], axis=1)


def _target_mesh():
    box = trimesh.creation.box(extents=(1.2, 0.8, 0.6))
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.45)
    ball.apply_translation((0.2, 0.0, 0.45))
    return trimesh.util.concatenate([box, ball])


def _ray_cast(mesh, cam: Camera, ss: int = 3):
    """rgb [H, W, 3], alpha [H, W] of the textured mesh on black, ss x ss rays per pixel (anti-aliased
    like a real camera)."""
    u, v = np.meshgrid(np.arange(cam.width * ss) / ss, np.arange(cam.height * ss) / ss)
    u, v = u + 0.5 / ss, v + 0.5 / ss  # sub-pixel sample centres
    d_cam = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1).reshape(-1, 3)
    dirs = d_cam @ cam.c2w[:3, :3].T
    origins = np.broadcast_to(cam.center, dirs.shape)
    locs, ray_idx, _ = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    rgb = np.zeros((len(dirs), 3))
    alpha = np.zeros(len(dirs))
    rgb[ray_idx] = _texture(locs)
    alpha[ray_idx] = 1.0
    pool = lambda x: x.reshape(cam.height, ss, cam.width, ss, -1).mean(axis=(1, 3))  # noqa: E731
    return pool(rgb), pool(alpha)[..., 0]


def _psnr(a, b):
    return float(-10 * torch.log10(((a - b) ** 2).mean()))


def test_random_surfels_fit_textured_mesh_heldout_psnr():
    t0, c0 = time.time(), time.process_time()
    torch.manual_seed(0)
    mesh = _target_mesh()
    train = _cameras(16, [25, -15, 50], 0.0)
    test = _cameras(4, [10, 35], 0.37)
    tgt = [[torch.tensor(x, dtype=torch.float32) for x in _ray_cast(mesh, c)] for c in train + test]
    n = 2000
    g = torch.Generator().manual_seed(0)
    params = {
        "means": ((torch.rand(n, 3, generator=g) * 2 - 1) * torch.tensor([0.7, 0.5, 0.7])).requires_grad_(True),
        "quats": torch.randn(n, 4, generator=g).requires_grad_(True),
        "log_scales": torch.full((n, 2), math.log(0.04)).requires_grad_(True),
        "opacity_logits": torch.zeros(n).requires_grad_(True),
        "colors": torch.full((n, 3), 0.5).requires_grad_(True),
    }
    lrs = {"means": 1e-2, "quats": 1e-2, "log_scales": 1e-2, "opacity_logits": 5e-2, "colors": 2e-2}
    opt = torch.optim.Adam([{"params": [p], "lr": lrs[k]} for k, p in params.items()])
    iters = 450
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda it: 0.1 ** (it / iters))  # 10x decay over the run

    def surfels():
        return Surfels(params["means"], params["quats"], params["log_scales"].exp(),
                       torch.sigmoid(params["opacity_logits"]), params["colors"])

    for it in range(iters):
        k = it % len(train)
        out = render(surfels(), train[k])
        rgb_t, a_t = tgt[k]
        loss = (out.rgb - rgb_t).abs().mean() + 0.5 * (out.alpha[..., 0] - a_t).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        psnr = [_psnr(render(surfels(), c).rgb.clamp(0, 1), tgt[len(train) + i][0]) for i, c in enumerate(test)]
    cpu = time.process_time() - c0
    print(f"held-out PSNR {psnr}, wall {time.time() - t0:.1f}s, cpu {cpu:.1f}s, backend {out.backend}")
    assert min(psnr) >= 28.0, psnr
    assert cpu < 60.0  # process CPU seconds (all threads): robust to other jobs sharing the machine
