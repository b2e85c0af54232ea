"""2DGS renderer: analytic footprints, depth, compositing order and float64 gradchecks (torch reference and
compiled cpp backend)."""
import math

import numpy as np
import pytest
import torch

from gear.io.types import Camera
from gear.render import Surfels, cpp_backend, render, rigid_transform
from gear.render.surfels import quat_multiply, quat_to_rotmat, rotmat_to_quat

F = 50.0
_CPP_OK, _CPP_WHY = cpp_backend.available()
# the reference and the compiled kernel must both pass every check
BACKENDS = ["torch", pytest.param("cpp", marks=pytest.mark.skipif(not _CPP_OK, reason=f"C++ kernel: {_CPP_WHY}"))]


def _cam(w=64, h=48, c2w=None):
    return Camera(w, h, F, F, w / 2, h / 2, np.eye(4) if c2w is None else c2w)


def _surfels(means, quats, scales, opac, colors, dtype=torch.float64):
    t = lambda x: torch.tensor(x, dtype=dtype)  # noqa: E731
    return Surfels(t(means), t(quats), t(scales), t(opac), t(colors))


def _quat_axis_angle(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    h = math.radians(deg) / 2
    return [math.cos(h), *(math.sin(h) * a)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_head_on_surfel_matches_analytic_gaussian_and_depth(backend):
    d, s, o, off = 2.0, 0.2, 0.8, (0.1, -0.05)
    S = _surfels([[off[0], off[1], d]], [[1, 0, 0, 0]], [[s, 1.5 * s]], [o], [[1.0, 0.5, 0.25]])
    out = render(S, _cam(), backend=backend)
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)
    X, Y = (u - 32) / F * d - off[0], (v - 24) / F * d - off[1]
    G = o * np.exp(-0.5 * (X ** 2 / s ** 2 + Y ** 2 / (1.5 * s) ** 2))
    G[G < 1 / 255] = 0
    a = out.alpha[..., 0].numpy()
    assert np.abs(a - G).max() < 1e-6
    assert np.allclose(out.rgb.numpy(), G[..., None] * np.array([1.0, 0.5, 0.25]), atol=1e-6)
    covered = a > 0
    assert covered.sum() > 100
    assert np.allclose(out.depth[..., 0].numpy()[covered], d, rtol=1e-9)
    assert (out.depth[..., 0].numpy()[~covered] == 0).all()
    # normal faces the camera (-z here), weighted by alpha
    assert np.allclose(out.normal.numpy(), G[..., None] * np.array([0, 0, -1.0]), atol=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_edge_on_surfel_vanishes_to_lowpass_floor_without_nan(backend):
    d, s, o = 2.0, 0.3, 0.8
    head = render(_surfels([[0, 0, d]], [[1, 0, 0, 0]], [[s, s]], [o], [[1, 1, 1]]), _cam(), backend=backend)
    floor = o * math.pi  # sum over pixels of o * exp(-|x - c|^2): the 2DGS screen-space low-pass
    for deg in (90.0, 89.99):
        S = _surfels([[0, 0, d]], [_quat_axis_angle([0, 1, 0], deg)], [[s, s]], [o], [[1, 1, 1]])
        for name in ("means", "quats", "scales", "opacities"):
            getattr(S, name).requires_grad_(True)
        out = render(S, _cam(), backend=backend)
        for img in (out.rgb, out.alpha, out.depth, out.normal):
            assert torch.isfinite(img).all()
        mass = float(out.alpha.sum())
        assert mass <= 1.05 * floor, mass
        assert mass < 0.03 * float(head.alpha.sum())
        (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()
        for name in ("means", "quats", "scales", "opacities"):
            assert torch.isfinite(getattr(S, name).grad).all(), name


def _plane_surfels(n_side, spacing, centre, R, dtype=torch.float64):
    g = (np.arange(n_side) - (n_side - 1) / 2) * spacing
    uu, vv = np.meshgrid(g, g)
    pts = centre + uu.reshape(-1, 1) * R[:, 0] + vv.reshape(-1, 1) * R[:, 1]
    q = rotmat_to_quat(torch.tensor(R)).numpy()
    n = len(pts)
    return _surfels(pts, np.tile(q, (n, 1)), np.full((n, 2), spacing), np.full(n, 0.95), np.full((n, 3), 0.5), dtype)


@pytest.mark.parametrize("backend", BACKENDS)
def test_tiled_plane_renders_true_depth(backend):
    ang = math.radians(35)
    R = quat_to_rotmat(torch.tensor(_quat_axis_angle([1, 0.3, 0], 35.0), dtype=torch.float64)).numpy()
    centre = np.array([0.0, 0.0, 3.0])
    S = _plane_surfels(56, 0.08, centre, R)
    cam = _cam()
    out = render(S, cam, backend=backend)
    a = out.alpha[..., 0].numpy()
    inner = a > 0.99
    assert inner.sum() > 0.5 * a.size, inner.mean()
    n = R[:, 2]
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)
    rays = np.stack([(u - 32) / F, (v - 24) / F, np.ones_like(u)], -1)  # z = 1
    z_true = (centre @ n) / (rays @ n)  # ray-plane intersection z-depth
    rel = np.abs(out.depth[..., 0].numpy() - z_true) / z_true
    assert rel[inner].max() < 1e-3, rel[inner].max()
    assert ang > 0  # the plane is tilted, so centre depths alone would not pass


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_overlapping_surfels_composite_in_depth_order(backend):
    near = ([0, 0, 2.0], [1.0, 0, 0])
    far = ([0, 0, 3.0], [0, 0, 1.0])
    for order in ((near, far), (far, near)):
        S = _surfels([order[0][0], order[1][0]], [[1, 0, 0, 0]] * 2, [[0.3, 0.3]] * 2, [0.9, 0.9],
                     [order[0][1], order[1][1]])
        out = render(S, _cam(), backend=backend)
        c = out.rgb[24, 32].numpy()  # pixel centre (32.5, 24.5): tiny offset from both centres
        a_near = 0.9 * math.exp(-0.5 * ((0.5 / F * 2) ** 2 * 2) / 0.09)
        a_far = 0.9 * math.exp(-0.5 * ((0.5 / F * 3) ** 2 * 2) / 0.09)
        assert np.allclose(c, [a_near, 0, (1 - a_near) * a_far], atol=1e-9)
        w = np.array([a_near, (1 - a_near) * a_far])
        assert np.isclose(float(out.depth[24, 32]), (w @ [2.0, 3.0]) / w.sum(), rtol=1e-9)
        assert np.isclose(float(out.alpha[24, 32]), 1 - (1 - a_near) * (1 - a_far), rtol=1e-9)


def _tiny_scene(seed=0):
    g = torch.Generator().manual_seed(seed)
    n = 4
    means = torch.tensor([[0.0, 0.0, 2.0]]) + torch.randn(n, 3, generator=g) * torch.tensor([0.08, 0.08, 0.3])
    quats = torch.tensor([[1.0, 0, 0, 0]]) + 0.4 * torch.randn(n, 4, generator=g)
    scales = 0.05 + 0.05 * torch.rand(n, 2, generator=g)
    opac = 0.4 + 0.5 * torch.rand(n, generator=g)
    colors = torch.rand(n, 3, generator=g)
    feats = torch.rand(n, 2, generator=g)
    return [t.double() for t in (means, quats, scales, opac, colors, feats)]


def _loss_fn(backend, cam, weights):
    def f(means, quats, scales, opac, colors, feats):
        out = render(Surfels(means, quats, scales, opac, colors), cam, features=feats, backend=backend,
                     background=torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64))
        imgs = (out.rgb, out.alpha, out.depth, out.normal, out.features)
        return sum((w * im).sum() for w, im in zip(weights, imgs))
    return f


def _weights(cam, seed=1):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(cam.height, cam.width, c, generator=g, dtype=torch.float64) for c in (3, 1, 1, 3, 2)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_gradcheck_all_parameters(backend):
    cam = _cam(16, 12)
    inputs = [t.requires_grad_(True) for t in _tiny_scene()]
    f = _loss_fn(backend, cam, _weights(cam))
    assert float(render(Surfels(*[t.detach() for t in inputs[:5]]), cam, backend=backend).alpha.sum()) > 5
    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gradcheck_through_rigid_transform(backend):
    cam = _cam(20, 16)
    means, quats, scales, opac, colors, feats = _tiny_scene(3)
    means = means - torch.tensor([0, 0, 0.5], dtype=torch.float64)
    S0 = Surfels(means, quats, scales, opac, colors)
    w = _weights(cam, 2)

    def f(q, t):
        out = render(rigid_transform(S0, q, t), cam, features=feats, backend=backend)
        return (w[0] * out.rgb).sum() + (w[2] * out.depth).sum() + (w[4] * out.features).sum()

    q = torch.tensor(_quat_axis_angle([0.2, 1, 0.1], 10.0), dtype=torch.float64, requires_grad=True)
    t = torch.tensor([0.02, -0.01, 0.3], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(f, (q, t), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_quaternion_helpers_roundtrip():
    g = torch.Generator().manual_seed(0)
    q = torch.randn(200, 4, generator=g, dtype=torch.float64)
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[:, :1] < 0, -q, q)
    assert torch.allclose(rotmat_to_quat(quat_to_rotmat(q)), q, atol=1e-10)
    a, b = q[:100], q[100:]
    assert torch.allclose(quat_to_rotmat(quat_multiply(a, b)), quat_to_rotmat(a) @ quat_to_rotmat(b), atol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_rigid_transform_moves_render_like_the_camera_inverse(backend):
    """Rendering moved surfels == rendering the original from the inversely moved camera."""
    means, quats, scales, opac, colors, _ = _tiny_scene(5)
    S = Surfels(means, quats, scales, opac, colors)
    q = torch.tensor(_quat_axis_angle([0, 1, 0.3], 20.0), dtype=torch.float64)
    t = torch.tensor([0.1, 0.0, 0.2], dtype=torch.float64)
    moved = render(rigid_transform(S, q, t), _cam(), backend=backend)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = quat_to_rotmat(q).numpy(), t.numpy()
    ref = render(S, _cam(c2w=np.linalg.inv(T)), backend=backend)
    assert torch.allclose(moved.rgb, ref.rgb, atol=1e-9)
    assert torch.allclose(moved.depth, ref.depth, atol=1e-9)
