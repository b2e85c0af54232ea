"""Per-state surfel reconstruction (gear.recon): losses, depth initialisation, fitting — against
ground truth we generate (procedural objects rendered by benchgen.synth)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from gear.recon import (DensifySettings, LossSettings, ReconSettings, SurfelInitSettings, fit_state_report,
                        render_loss, render_loss_terms, ssim)
from gear.recon.init_from_depth import depth_points, surfels_from_depth


class _Out:  # the fields of gear.render.RenderOutput the loss reads
    def __init__(self, rgb, alpha, depth):
        self.rgb, self.alpha, self.depth = rgb, alpha, depth


def _img(seed=0, h=32, w=40):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(h, w, 3, generator=g, dtype=torch.float64)


def test_ssim_identity_and_noise():
    a = _img()
    assert abs(float(ssim(a, a)) - 1.0) < 1e-12
    s1 = float(ssim(a, (a + 0.05 * _img(1)).clamp(0, 1)))
    s2 = float(ssim(a, (a + 0.3 * _img(1)).clamp(0, 1)))
    assert 1.0 > s1 > s2


def test_render_loss_terms():
    rgb, alpha = _img(), torch.ones(32, 40, dtype=torch.float64)
    depth = 1.0 + _img(2)[..., 0]
    perfect = _Out(rgb.clone(), alpha[..., None].clone(), depth[..., None].clone())
    t = render_loss_terms(perfect, rgb, depth, alpha)
    assert float(t["total"]) < 1e-12
    # a depth error of 1% of the scale costs the same whatever the unit (scale-free depth term)
    off = _Out(rgb.clone(), alpha[..., None].clone(), depth[..., None] + 0.01)
    a = float(render_loss(off, rgb, depth, alpha, LossSettings(depth_scale=1.0)))
    off_k = _Out(rgb.clone(), alpha[..., None].clone(), 7.0 * (depth[..., None] + 0.01))
    b = float(render_loss(off_k, rgb, 7.0 * depth, alpha, LossSettings().for_scale(7.0)))
    assert abs(a - np.log1p(0.01)) < 1e-9 and abs(a - b) < 1e-9
    # a missing silhouette costs the alpha term and the colour terms; weights are the seed's
    empty = _Out(torch.zeros_like(rgb), torch.zeros(32, 40, 1, dtype=torch.float64), torch.zeros(32, 40, 1, dtype=torch.float64))
    t = render_loss_terms(empty, rgb, depth, alpha, LossSettings(w_alpha=0.5))
    assert abs(float(t["alpha"]) - 1.0) < 1e-12 and float(t["depth"]) == 0.0
    expect = 0.8 * t["l1"] + 0.2 * t["dssim"] + 0.5 * t["alpha"]
    assert abs(float(t["total"] - expect)) < 1e-12
    # gradients flow to the render
    r = rgb.clone().requires_grad_(True)
    render_loss(_Out(r * 0.9, alpha[..., None], depth[..., None]), rgb, depth, alpha).backward()
    assert torch.isfinite(r.grad).all() and r.grad.abs().sum() > 0


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    """cabinet_door at 64², 16 train + 3 test views, and its ground-truth object."""
    from gear.io import load_scene
    from benchgen.synth import SynthSettings, synthesize
    from benchgen.procedural import make

    out = str(tmp_path_factory.mktemp("recon") / "cabinet_door")
    synthesize("cabinet_door", out, SynthSettings(views=16, test_views=3, res=64))
    return load_scene(out), make("cabinet_door")


def test_surfels_from_depth_lie_on_the_mesh(tiny_scene):
    import trimesh

    scene, obj = tiny_scene
    surf, info = surfels_from_depth(scene.state(0).train, 0.01, 5000)
    assert 0 < len(surf) <= 5000 and info["surfels"] == len(surf)
    mesh = trimesh.util.concatenate(obj.posed_meshes("start"))
    pts = surf.means.double().numpy()
    closest, dist, tri = trimesh.proximity.closest_point(mesh, pts)
    diag = obj.diagonal()
    assert np.median(dist) < 0.005 * diag and np.mean(dist) < 0.01 * diag
    from gear.render import quat_to_rotmat

    n = quat_to_rotmat(surf.quats.double())[:, :, 2].numpy()
    agree = np.abs(np.sum(n * mesh.face_normals[tri], axis=1))
    assert np.median(agree) > 0.95
    assert torch.all(surf.scales > 0) and torch.all((surf.colors >= 0) & (surf.colors <= 1))
    dp = depth_points(scene.state(0).train)
    assert np.allclose(np.linalg.norm(dp.normals, axis=1), 1.0)


def test_fit_state_improves_and_reports(tiny_scene):
    scene, obj = tiny_scene
    s = ReconSettings(iterations=50, resolution_scale=1.0, max_surfels=4000, init=SurfelInitSettings(voxel_frac=0.01),
                      densify=DensifySettings(every=20, start=20), progress=False)
    surf, rep = fit_state_report(scene, 0, s)
    assert rep.state == "start" and rep.num_surfels == len(surf) <= 4000
    _, rep0 = fit_state_report(scene, 0, replace(s, iterations=0))  # the depth initialisation alone
    assert rep.test_psnr > rep0.test_psnr + 0.5, (rep0, rep)
    assert rep.test_psnr is not None and rep.test_psnr > 22.0, rep
    assert rep.test_depth_rel is not None and rep.test_depth_rel < 0.02, rep
    again, _ = surfels_from_depth(scene.state(0).train, 0.01, 4000)  # the initialisation is deterministic
    assert torch.equal(again.means, surfels_from_depth(scene.state(0).train, 0.01, 4000)[0].means)


def test_presets_fill_the_nested_recon_settings():
    """[recon.init] / [recon.densify] sub-tables and dotted --set keys reach the groups; the rest keeps
    its defaults (the loss weights are the render loss's own)."""
    from gear_twin.config import apply_overrides, load_preset, merge, parse_set

    def recon(preset, sets=()):
        return apply_overrides(ReconSettings(), merge(load_preset(preset), parse_set(sets)).get("recon"))

    fast, paper = recon("fast"), recon("paper")
    assert (fast.iterations, fast.max_surfels, fast.init.voxel_frac, fast.densify.every, fast.densify.start) == \
        (300, 20000, 0.006, 100, 100)
    assert (paper.init.voxel_frac, paper.densify.start, paper.densify.until_frac) == (0.003, 500, 0.5)
    assert fast.densify.until_frac == 0.6 and fast.lr.means == 2e-4 and fast.init.opacity == 0.9
    w = ReconSettings().loss
    assert (w.w_l1, w.w_dssim, w.w_depth, w.w_alpha) == (LossSettings().w_l1, LossSettings().w_dssim,
                                                         LossSettings().w_depth, LossSettings().w_alpha)
    assert w.loss_settings(3.0) == LossSettings().for_scale(3.0)
    s = recon("fast", ["recon.densify.every=50", "recon.lr.colors=0.02"])
    assert (s.densify.every, s.densify.start, s.lr.colors) == (50, 100, 0.02)


@pytest.mark.slow
def test_fast_preset_cabinet_door_defaults(tmp_path):
    """Issue 4 'must show': cabinet_door at the synth defaults, fast preset, CPU."""
    from gear_twin.config import apply_overrides, load_preset
    from gear.io import load_scene
    from benchgen.synth import SynthSettings, synthesize

    out = str(tmp_path / "cd")
    synthesize("cabinet_door", out, SynthSettings())
    s = replace(apply_overrides(ReconSettings(), load_preset("fast")["recon"]), progress=False)
    surf, rep = fit_state_report(load_scene(out), 0, s)
    assert rep.test_psnr >= 30.0 and rep.test_depth_rel <= 0.01, rep
