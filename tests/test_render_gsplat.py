"""gsplat (CUDA) vs our torch reference: rgb / alpha / depth agree (skipped without CUDA + gsplat).

When this runs on a CUDA machine, record its printed numbers in docs/BENCHMARKS.md."""
import numpy as np
import pytest
import torch

from gear.io.types import Camera
from gear.render import render
from gear_twin.bench.render import sphere_scene

gsplat_ok = torch.cuda.is_available()
try:
    import gsplat  # noqa: F401
except ImportError:
    gsplat_ok = False

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not gsplat_ok, reason="needs CUDA and gsplat")]


def test_gsplat_matches_torch_reference():
    S = sphere_scene(4000, dtype=torch.float32)
    cam = Camera(96, 96, 110.0, 110.0, 48.0, 48.0, np.eye(4))
    ref = render(S, cam, backend="torch", near=0.05)
    out = render(S.to(device="cuda"), cam, backend="gsplat", near=0.05)
    assert out.backend == "gsplat"
    errs = {k: float((getattr(ref, k) - getattr(out, k).cpu()).abs().mean()) for k in ("rgb", "alpha", "depth")}
    fg = ref.alpha[..., 0] > 0.99
    rel_depth = float(((ref.depth - out.depth.cpu()).abs()[fg] / ref.depth[fg]).mean())
    print(f"gsplat parity mean abs: {errs}, depth relative (alpha > 0.99): {rel_depth:.2e}")
    assert errs["rgb"] < 1e-3 and errs["alpha"] < 1e-3
    assert rel_depth < 1e-3  # gsplat composites centre depths; small tangent surfels make it close
