"""Compiled CPU kernel vs the torch reference: bins, images and gradients; build-failure reporting."""
import numpy as np
import pytest
import torch

from gear.io.types import Camera
from gear.render import Surfels, api, cpp_backend, random_surfels, render
from gear.render.project import RasterSettings, project, to_torch_camera

pytestmark = pytest.mark.skipif(not cpp_backend.available()[0], reason=f"C++ kernel: {cpp_backend.available()[1]}")


def _scene(n, seed, dtype):
    S = random_surfels(n, [0, 0, 3.0], 1.0, seed=seed, dtype=dtype)
    # a few awkward ones: crossing the near plane, edge-on, behind the camera, tiny
    S.means[0] = torch.tensor([0.0, 0.0, 0.05], dtype=dtype)
    S.scales[0] = 0.5
    S.quats[1] = torch.tensor([0.7071, 0.0, 0.7071, 0.0], dtype=dtype)
    S.means[1] = torch.tensor([0.0, 0.0, 2.0], dtype=dtype)
    S.means[2] = torch.tensor([0.0, 0.0, -1.0], dtype=dtype)
    S.scales[3] = 1e-4
    return S


def _cam(w=32, h=24):
    return Camera(w, h, 32.0, 32.0, w / 2, h / 2, np.eye(4))


def test_cpp_bins_equal_torch_bins():
    S = _scene(400, 0, torch.float64)
    cam = to_torch_camera(_cam(), torch.float64, "cpu")
    st = RasterSettings(near=0.03)
    a, b = project(S, cam, st), cpp_backend.project(S, cam, st)
    assert torch.equal(a.pix_bbox, b.pix_bbox)
    assert torch.equal(a.tile_offsets, b.tile_offsets)
    assert torch.equal(a.flat_ids, b.flat_ids)
    assert torch.equal(a.visible, b.visible)
    assert not a.visible[2] and a.visible[0]  # behind the camera culled; near-plane crosser kept


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-10), (torch.float32, 2e-4)])
def test_cpp_matches_torch_images_and_gradients(dtype, tol):
    S = _scene(150, 1, dtype)
    feats = torch.rand(150, 2, dtype=dtype, generator=torch.Generator().manual_seed(0))
    res = {}
    for backend in ("torch", "cpp"):
        P = [t.clone().requires_grad_(True) for t in (S.means, S.quats, S.scales, S.opacities, S.colors, feats)]
        out = render(Surfels(*P[:5]), _cam(), features=P[5], backend=backend, background=0.3, near=0.03)
        assert out.backend == backend
        g = torch.Generator().manual_seed(1)
        imgs = (out.rgb, out.alpha, out.depth, out.normal, out.features)
        sum((torch.randn(im.shape, generator=g, dtype=dtype) * im).sum() for im in imgs).backward()
        res[backend] = ([im.detach() for im in imgs], [p.grad for p in P])
    assert float(res["torch"][0][1].mean()) > 0.3
    for a, b in zip(res["torch"][0], res["cpp"][0]):
        assert (a - b).abs().max() <= tol * max(1.0, float(a.abs().max()))
    for a, b in zip(res["torch"][1], res["cpp"][1]):
        assert torch.isfinite(b).all()
        assert (a - b).abs().max() <= 10 * tol * float(a.abs().max())


def test_auto_prefers_cpp_on_cpu():
    out = render(random_surfels(50, [0, 0, 3.0], 1.0), _cam())
    assert out.backend == "cpp"


def test_build_failure_is_reported_and_auto_falls_back(tmp_path, monkeypatch):
    bad = tmp_path / "broken.cpp"
    bad.write_text("this is not C++\n")
    monkeypatch.setattr(cpp_backend, "_SRC", [str(bad)])
    monkeypatch.setenv("GEAR_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(cpp_backend, "_state", {})
    monkeypatch.setattr(api, "DEGRADATIONS", [])
    ok, why = cpp_backend.available()
    assert not ok and "failed" in why and "broken.cpp" in why
    out = render(random_surfels(20, [0, 0, 3.0], 1.0), _cam())
    assert out.backend == "torch"
    assert any("C++ CPU kernel unavailable" in d for d in api.DEGRADATIONS)
    with pytest.raises(RuntimeError, match="unavailable"):
        render(random_surfels(20, [0, 0, 3.0], 1.0), _cam(), backend="cpp")


def test_bench_render_cli_prints_a_row_per_configuration():
    from typer.testing import CliRunner

    from gear_twin.cli import app

    res = CliRunner().invoke(app, ["bench", "render", "--surfels", "200,400", "--res", "32", "--repeats", "1",
                                   "-b", "cpp"])
    assert res.exit_code == 0, res.output
    rows = [ln.split() for ln in res.output.splitlines() if ln.startswith("cpp")]
    assert [(r[1], r[2]) for r in rows] == [("200", "32"), ("400", "32")]
    assert all(float(r[5]) > 0 for r in rows)  # fwd+bwd ms


def test_cpp_gradients_bitwise_repeatable_with_threads():
    """Tiles are assigned to threads statically, so float32 gradient sums do not depend on scheduling."""
    S = _scene(3000, 4, torch.float32)
    prev = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        grads = []
        for _ in range(3):
            P = [t.clone().requires_grad_(True) for t in (S.means, S.quats, S.scales, S.opacities, S.colors)]
            out = render(Surfels(*P), _cam(96, 80), backend="cpp", near=0.03)
            (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()
            grads.append([p.grad.clone() for p in P])
    finally:
        torch.set_num_threads(prev)
    for other in grads[1:]:
        for a, b in zip(grads[0], other):
            assert torch.equal(a, b)
