"""Render timing: ms per forward + backward and peak memory on a synthetic object (used by
``gear-twin bench render``)."""
from __future__ import annotations

import ctypes
import math
import os
import time
from dataclasses import dataclass

import numpy as np
import torch

from gear.io.types import Camera
from gear.render import cpp_backend, gsplat_backend
from gear.render.api import render
from gear.render.surfels import Surfels, rotmat_to_quat


@dataclass(frozen=True)
class RenderBench:
    """One measured configuration."""

    backend: str
    """Backend that ran."""
    n_surfels: int
    """Number of surfels."""
    resolution: int
    """Square image edge in pixels."""
    forward_ms: float
    """Median forward time."""
    backward_ms: float
    """Median backward time."""
    total_ms: float
    """Median forward + backward time."""
    cpu_ms: float
    """Median process CPU time (all threads) per forward + backward: robust to a busy machine."""
    peak_mb: float
    """Peak memory above the pre-render baseline (CPU: resident set high-water mark; CUDA: allocator)."""
    coverage: float
    """Mean rendered alpha (how much of the image the object fills)."""


def sphere_scene(n: int, seed: int = 0, dtype=torch.float32, device="cpu") -> Surfels:
    """N surfels tangent to a unit sphere at z = 3 (a fitted object's surface), spaced to overlap."""
    g = torch.Generator().manual_seed(seed)
    nrm = torch.randn(n, 3, generator=g, dtype=torch.float64)
    nrm = nrm / nrm.norm(dim=1, keepdim=True)
    helper = torch.where(nrm[:, :1].abs() < 0.9, torch.tensor([[1.0, 0, 0]], dtype=torch.float64),
                         torch.tensor([[0, 1.0, 0]], dtype=torch.float64))
    tu = torch.linalg.cross(helper, nrm)
    tu = tu / tu.norm(dim=1, keepdim=True)
    R = torch.stack([tu, torch.linalg.cross(nrm, tu), nrm], dim=2)  # [N, 3, 3]
    spacing = math.sqrt(4 * math.pi / n)
    S = Surfels(nrm + torch.tensor([0.0, 0.0, 3.0], dtype=torch.float64), rotmat_to_quat(R),
                spacing * (0.5 + 0.5 * torch.rand(n, 2, generator=g, dtype=torch.float64)),
                0.5 + 0.5 * torch.rand(n, generator=g, dtype=torch.float64),
                torch.rand(n, 3, generator=g, dtype=torch.float64))
    return S.to(dtype=dtype, device=device)


def _bench_camera(res: int):
    f = 1.2 * res
    return Camera(res, res, f, f, res / 2, res / 2, np.eye(4))


def _rss_reset() -> int:
    """Reset the kernel's peak-RSS counter; return current RSS in kB (0 if unsupported)."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)  # hand freed heap pages back so reuse is not hidden
    except (OSError, AttributeError):
        pass
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return _status_kb("VmRSS")
    except OSError:
        return 0


def _status_kb(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def bench_render(n: int, res: int, backend: str, repeats: int = 5, device="cpu") -> RenderBench:
    """Median timings over ``repeats`` (after one warm-up) of render + backward of a full loss."""
    S0 = sphere_scene(n, device=device)
    cam = _bench_camera(res)
    feats = torch.rand(n, 2, device=device)
    cuda = torch.device(device).type == "cuda"
    fw, bw, cpu, cov = [], [], [], 0.0
    base = 0
    for rep in range(repeats + 1):
        params = [t.clone().requires_grad_(True) for t in (S0.means, S0.quats, S0.scales, S0.opacities, S0.colors)]
        f = feats.clone().requires_grad_(True)
        if rep == 0:  # peak over the first call (later calls reuse the allocator's pages)
            if cuda:
                torch.cuda.reset_peak_memory_stats()
                base = torch.cuda.memory_allocated()
            else:
                base = _rss_reset()
        if cuda:
            torch.cuda.synchronize()
        c0, t0 = time.process_time(), time.perf_counter()
        out = render(Surfels(*params), cam, features=f, backend=backend)
        loss = out.rgb.sum() + out.depth.sum() + out.alpha.sum() + out.normal.sum() + out.features.sum()
        if cuda:
            torch.cuda.synchronize()
        t1 = time.perf_counter()
        loss.backward()
        if cuda:
            torch.cuda.synchronize()
        t2, c2 = time.perf_counter(), time.process_time()
        if rep > 0:
            cpu.append(c2 - c0)
            fw.append(t1 - t0)
            bw.append(t2 - t1)
        cov = float(out.alpha.detach().mean())
    if cuda:
        peak = (torch.cuda.max_memory_allocated() - base) / 2**20
    else:
        peak = max(_status_kb("VmHWM") - base, 0) / 1024 if base else float("nan")
    med = lambda x: 1000 * float(np.median(x))  # noqa: E731
    return RenderBench(out.backend, n, res, med(fw), med(bw), med(np.add(fw, bw)), med(cpu), peak, cov)


def available_backends() -> list[str]:
    """Backends runnable here, fastest first ('gsplat' needs CUDA, 'cpp' a C++ compiler)."""
    names = []
    if gsplat_backend.available()[0]:
        names.append("gsplat")
    if cpp_backend.available()[0] and not os.environ.get("GEAR_RENDER_NO_CPP"):
        names.append("cpp")
    names.append("torch")
    return names
