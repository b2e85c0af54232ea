"""twin.overlaps: hulls of sibling parts that overlap at an observed state are cut apart at the contact's
mid-plane, in the body frame, so the asset starts without penetration and the cut moves with the part."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from twin.export import export
from twin.model import ArticulatedObject, Joint, Part
from twin.overlaps import clip_hull
from twin.settings import ExportSettings, OverlapSettings

OVERLAP = 0.02
"""How far the lower drawer's box runs into the upper one's (m)."""


def two_drawers() -> ArticulatedObject:
    """A carcass with two drawers one above the other whose boxes overlap by ``OVERLAP`` in height; the
    lower drawer is pulled 0.15 m at 'end', the upper one stays shut."""
    base = trimesh.creation.box(bounds=[[-0.32, 0.0, 0.0], [0.32, 0.5, 0.62]])
    low = trimesh.creation.box(bounds=[[-0.3, -0.02, 0.02], [0.3, 0.48, 0.3 + OVERLAP]])
    high = trimesh.creation.box(bounds=[[-0.3, -0.02, 0.3], [0.3, 0.48, 0.6]])
    out = np.array([0.0, -1.0, 0.0])
    joints = (Joint("low_slide", "prismatic", 0, 1, out, np.array([0.0, -0.02, 0.16]), (0.0, 0.3),
                    {"start": 0.0, "end": 0.15}),
              Joint("high_slide", "prismatic", 0, 2, out, np.array([0.0, -0.02, 0.45]), (0.0, 0.3),
                    {"start": 0.0, "end": 0.0}))
    return ArticulatedObject("two_drawers", (Part("base", base), Part("low", low), Part("high", high)), joints)


def deepest(mjcf: str, state_q: dict[str, float]) -> float:
    """Deepest contact between the two drawers at joint values ``state_q``, excludes removed."""
    spec = mujoco.MjSpec.from_file(mjcf)
    for e in list(spec.excludes):
        spec.delete(e)
    model = spec.compile()
    data = mujoco.MjData(model)
    for name, q in state_q.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = q
    mujoco.mj_forward(model, data)
    pair = {model.body("low").id, model.body("high").id}
    return max([-c.dist for c in data.contact[: data.ncon]
                if {int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])} == pair], default=0.0)


@pytest.mark.parametrize("enabled", [True, False])
def test_sibling_hulls_that_overlap_are_cut_apart(tmp_path, enabled):
    obj = two_drawers()
    s = ExportSettings(collision="components", overlaps=OverlapSettings(enabled=enabled))
    paths = export(obj, str(tmp_path / "out"), s)
    start = deepest(paths.mjcf, {"low_slide": 0.0, "high_slide": 0.0})
    end = deepest(paths.mjcf, {"low_slide": 0.15, "high_slide": 0.0})
    if not enabled:
        assert start == pytest.approx(OVERLAP, rel=0.05) and end == pytest.approx(OVERLAP, rel=0.05)
        assert not any("overlap" in n for n in paths.report.notes)
        return
    diag = obj.diagonal()
    assert start <= 1e-3 * diag and end <= 1e-3 * diag  # and the cut moved with the pulled drawer
    assert any("low/high at start" in n or "high/low at start" in n for n in paths.report.notes)
    assert not paths.report.degraded
    for part, lo_z, hi_z in (("low", 0.02, 0.3 + 0.5 * OVERLAP), ("high", 0.3 + 0.5 * OVERLAP, 0.6)):
        hull = trimesh.load(f"{paths.assets_dir}/{part}_collision_0.obj", force="mesh")
        z = np.asarray(hull.vertices)[:, 2] + (0.16 if part == "low" else 0.45)  # body frame -> world
        # each keeps its side of the mid-plane, the gap split between them
        assert z.min() == pytest.approx(lo_z, abs=2e-3 * diag) and z.max() == pytest.approx(hi_z, abs=2e-3 * diag)


def test_a_clipped_hull_is_the_hull_on_the_kept_side():
    cube = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    n = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    hull = clip_hull(cube, [(n, 0.5 / np.sqrt(2.0))])  # keep x + y <= 0.5: a prism of volume 1/8
    assert hull is not None and hull.is_convex and hull.volume == pytest.approx(0.125, rel=1e-6)
    assert clip_hull(cube, [(n, -0.1)]) is None  # nothing left on the kept side
    assert clip_hull(cube, [(n, 5.0)]).volume == pytest.approx(1.0)  # untouched


def test_a_sliver_left_by_a_cut_is_dropped():
    cube = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    assert clip_hull(cube, [(np.array([1.0, 0.0, 0.0]), 0.005)], min_thickness=0.01) is None
    assert clip_hull(cube, [(np.array([1.0, 0.0, 0.0]), 0.02)], min_thickness=0.01).volume == pytest.approx(0.02)
