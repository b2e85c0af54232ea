"""gear.em.pivot: a door's pivot fitted again against both states' depth, on the final parts."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud
from gear.em.pivot import fit_both_ways, own_landing, refit_pivots
from gear.em.settings import EMSettings
from gear.em.snap import fit_on_axis
from gear.maths import joint_from_transform, rotation_about_line

H = 0.005  # grid step of the synthetic clouds


def _grid(lo, hi):
    """[N, 3] grid points of the axis-aligned rectangle from ``lo`` to ``hi`` (one coordinate equal)."""
    axes = [np.arange(a, b + 1e-9, H) if b > a else np.array([a]) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _face(lo, hi, normal):
    p = _grid(lo, hi)
    return p, np.tile(np.asarray(normal, float), (len(p), 1))


def _cloud(faces):
    p = np.concatenate([a for a, _ in faces])
    n = np.concatenate([b for _, b in faces])
    return DepthCloud(p, n, cKDTree(p), H, None)


def _moved(face, T):
    p, n = face
    return p @ T[:3, :3].T + T[:3, 3], n @ T[:3, :3].T


def _door_scene():
    """A 2.5 m front (plane y = 0, facing -y) with a 0.5 m inset door hinged at x = 0, z up, and a bar handle
    (a 4 x 3 x 10 cm box, 3 cm in front of the door near its free edge). Shut into the front in the other
    state; open 90° in the canonical one (the door then in the plane x = 0, y from -0.5 to 0). Returns the
    canonical door points and normals, both clouds, the static points and the true motion (canonical ->
    other)."""
    ny = [0.0, -1.0, 0.0]
    front = [_face((-1.0, 0.0, 0.0), (-0.005, 0.0, 0.6), ny), _face((0.505, 0.0, 0.0), (1.5, 0.0, 0.6), ny)]
    shut = [_face((0.0, 0.0, 0.0), (0.5, 0.0, 0.6), ny),  # the door's front and its handle's faces
            _face((0.40, -0.03, 0.25), (0.44, -0.03, 0.35), ny),
            _face((0.40, -0.03, 0.25), (0.40, 0.0, 0.35), [-1.0, 0.0, 0.0]),
            _face((0.44, -0.03, 0.25), (0.44, 0.0, 0.35), [1.0, 0.0, 0.0]),
            _face((0.40, -0.03, 0.35), (0.44, 0.0, 0.35), [0.0, 0.0, 1.0])]
    T = rotation_about_line(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.radians(-90.0))  # open -> shut
    opened = [_moved(f, np.linalg.inv(T)) for f in shut]
    src = (np.concatenate([p for p, _ in opened]), np.concatenate([n for _, n in opened]))
    static = np.concatenate([p for p, _ in front])
    return src, _cloud(front + opened), _cloud(front + shut), static, T


def _slid(T, dx):
    """``T`` followed by a slide of ``dx`` along x: the same turn about a pivot moved along the front."""
    S = np.eye(4)
    S[0, 3] = dx
    return S @ T


def _pivot_error(fit, true):
    return float(np.linalg.norm(np.cross(fit.origin - true.origin, true.axis)))


def test_both_ways_brings_a_pivot_moved_along_the_front_back():
    (src, src_n), cloud_c, cloud_o, static, T = _door_scene()
    true = joint_from_transform(T, src.mean(0), np.radians(10.0), "revolute")
    est = joint_from_transform(_slid(T, 0.03), src.mean(0), np.radians(10.0), "revolute")
    assert _pivot_error(est, true) > 0.02
    radii = (0.02, 0.01, 0.005)
    # the forward fit alone leaves it more than 1 cm off; the points carried back bring it home
    assert _pivot_error(fit_on_axis(src, src_n, cloud_o, est, est.axis, 2.5, radii), true) > 0.01
    fit = fit_both_ways(src, src_n, cloud_o, cloud_c, est, cKDTree(static), 2.5, radii)
    assert _pivot_error(fit, true) < 0.002, _pivot_error(fit, true)
    assert abs(np.degrees(fit.amount - true.amount)) < 0.2
    assert np.allclose(fit.axis, est.axis)  # the axis stays where it was


def test_own_landing_leaves_out_points_another_part_puts_nearer():
    cloud = _cloud([_face((0.0, 0.0, 0.0), (1.0, 0.0, 0.1), [0.0, -1.0, 0.0])])
    x = cloud.points[:, 0]
    landed = cloud.points[x <= 0.6 + 1e-9]  # the part lands on x <= 0.6; another part on x >= 0.62
    others = cKDTree(cloud.points[x >= 0.62 - 1e-9])
    mine = own_landing(cloud, landed, others, 0.02)
    assert np.array_equal(mine, x <= 0.61 + 1e-9)  # the gap's points up to halfway (a tie is the part's)
    # without the others, the points just past the part's landing are its own too (closer than the radius)
    assert np.array_equal(own_landing(cloud, landed, None, 0.02), x <= 0.615 + 1e-9)


def test_the_refit_is_kept_only_when_the_held_out_views_agree():
    (src, src_n), cloud_c, cloud_o, static, T = _door_scene()
    pts = np.concatenate([static, src])
    nrm = np.concatenate([np.tile([0.0, -1.0, 0.0], (len(static), 1)), src_n])
    lab = np.r_[np.zeros(len(static), int), np.ones(len(src), int)]
    motions = np.stack([np.eye(4), _slid(T, 0.03)])
    s = EMSettings()
    # a held-out loss that falls as the landing nears the truth keeps the refit ...
    out, rec = refit_pivots(pts, nrm, lab, motions, (None, "revolute"), cloud_o, cloud_c, 2.5, s,
                            lambda M: float(np.abs(M[1] - T).sum()))
    assert rec["parts"][0]["accepted"] and rec["parts"][0]["pivot_shift"] > 0.02
    assert np.abs(out[1] - T).max() < 0.01
    # ... and one that rises rejects it: the motion stays as it was
    out, rec = refit_pivots(pts, nrm, lab, motions, (None, "revolute"), cloud_o, cloud_c, 2.5, s,
                            lambda M: -float(np.abs(M[1] - T).sum()))
    assert not rec["parts"][0]["accepted"] and np.allclose(out, motions)
    # a slide is not a pivot: nothing to refit
    out, rec = refit_pivots(pts, nrm, lab, motions, (None, "prismatic"), cloud_o, cloud_c, 2.5, s,
                            lambda M: 0.0)
    assert rec["parts"] == [] and np.allclose(out, motions)
