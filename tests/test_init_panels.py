"""Coarse init (gear.init): in-plane sliding panels (gear.init.panels), the canonical state seen to move,
and slides along the object's axes. Synthetic point sets, plus one random two-panel sideboard synthesized
at low resolution."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gear.init import InitSettings, coarse_init
from gear.io import load_gt, load_scene
from gear.metrics import JointMotion, match_joints


def _rect(rng, lo, hi, density):
    """Random points on an axis-aligned rectangle from ``lo`` to ``hi`` [3] (one extent zero)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    area = np.prod([h - l for l, h in zip(lo, hi) if h > l])
    return lo + rng.random((int(area * density), 3)) * (hi - lo)


def _sideboard(x0, width, scale, seed):
    """Points of an open-fronted 1 x 0.4 x 0.6 box (times ``scale``) with a flat panel of ``width`` just in
    front of its opening, from x = ``x0``."""
    rng = np.random.default_rng(seed)
    dens = 40000 / scale ** 2
    box = [([0, 0.4, 0], [1, 0.4, 0.6]), ([0, 0, 0], [0, 0.4, 0.6]), ([1, 0, 0], [1, 0.4, 0.6]),
           ([0, 0, 0.6], [1, 0.4, 0.6]), ([0, 0, 0], [1, 0.4, 0]),
           ([x0, -0.02, 0.02], [x0 + width, -0.02, 0.58])]
    return np.concatenate([_rect(rng, np.multiply(lo, scale), np.multiply(hi, scale), dens) for lo, hi in box])


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_a_panel_sliding_in_its_own_plane_slides_by_its_travel(scale):
    """A 0.5 wide panel slid 0.3 sideways: only the 0.3 strip it leaves is dynamic, and moved by the panel
    width it lands on the strip the panel covers in the other state. The panel reading takes the coplanar
    overlap into the part and finds the travel, at any size; without it the strip jumps."""
    a, b = _sideboard(0.05, 0.5, scale, 0), _sideboard(0.35, 0.5, scale, 1)
    s = InitSettings()
    ci = coarse_init(a, b, None, s)
    assert ci.joint_types == ("prismatic",) and abs(ci.amounts[0] / scale - 0.3) < 0.02, ci.evidence["panels"]
    assert abs(abs(ci.axes[0][0]) - 1.0) < 1e-3
    canon = [a, b][ci.canonical]  # the panel's points are the part's
    on_panel = np.abs(canon[:, 1] + 0.02 * scale) < 1e-9
    assert ci.evidence["panels"] and (ci.labels[on_panel] == 1).mean() > 0.8 and (ci.labels[~on_panel] == 1).mean() < 0.02
    off = coarse_init(a, b, None, dataclasses.replace(s, panels=dataclasses.replace(s.panels, enabled=False)))
    # without it the strip jumps: a slide by the panel width, or the half-turn that mirrors it onto the other strip
    jump = abs(off.amounts[0] / scale - 0.5) < 0.04 if off.joint_types == ("prismatic",) else \
        abs(off.amounts[0] - np.pi) < 0.1
    assert off.num_parts == 1 and jump, (off.joint_types, off.amounts)


def test_a_narrow_panel_sliding_past_free_space_keeps_its_slide():
    """A 0.2 wide panel slid 0.5: all of it is dynamic and nothing coplanar lies in between, so its slide is
    the search's."""
    a, b = _sideboard(0.05, 0.2, 1.0, 0), _sideboard(0.55, 0.2, 1.0, 1)
    ci = coarse_init(a, b, None, InitSettings())
    assert ci.joint_types == ("prismatic",) and abs(ci.amounts[0] - 0.5) < 0.02
    assert ci.evidence["panels"] == []


def test_a_panel_whose_open_state_only_uncovers_hidden_surface_is_found_from_the_closed_state(tmp_path):
    """Two bypass panels on tracks a few millimetres apart (a random sideboard): the state with more dynamic
    voxels is the open one, and all of them are surface the closed state hides (the inside it uncovers, the
    panel just in front of the other one), so no motion explains them. The closed state's strip, which the
    open state sees through, does move: the init takes that state as canonical and finds both panels."""
    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize
    from gear.recon.init_from_depth import fused_depth

    out = str(tmp_path / "sideboard")
    synthesize(make_random(4, family="sliding_cabinet"), out, SynthSettings(views=24, test_views=0, res=128, seed=4))
    scene, gt = load_scene(out, load_test=False), load_gt(out)
    pts = [fused_depth(st.train, InitSettings().depth_voxel_frac) for st in scene.states]
    ci = coarse_init(pts[0].points, pts[1].points, None, InitSettings(), views0=scene.states[0].train,
                     views1=scene.states[1].train, normals0=pts[0].normals, normals1=pts[1].normals,
                     colors0=pts[0].colors, colors1=pts[1].colors)
    gts = [JointMotion(j.type, np.array(j.axis), np.array(j.origin), j.end - j.start) for j in gt.joints]
    recs = match_joints([JointMotion(t, a, o, 0.0) for t, a, o in zip(ci.joint_types, ci.axes, ci.origins)], gts)
    assert "canonical_switched" in ci.evidence and ci.joint_types == ("prismatic", "prismatic"), ci.evidence
    assert all(r["status"] == "matched" and r["axis_ang"] <= 5.0 for r in recs), recs


def test_slides_run_along_the_object_axes():
    """A slide 45° between two body axes is not furniture's (a drawer landed on the identical front a row
    up); one a few degrees off an axis is laid onto it, its length re-fitted within a voxel."""
    from gear.init.hypotheses import on_axes, slide_on_axis

    axes = list(np.eye(3))
    assert not on_axes(np.array([0.2, 0.2, 0.0]), axes, 15.0)
    tilt = 0.3 * np.array([np.cos(np.radians(8)), np.sin(np.radians(8)), 0.0])
    assert on_axes(tilt, axes, 15.0) and on_axes(np.zeros(3), axes, 15.0)
    T = np.eye(4)
    T[:3, 3] = tilt
    v = 0.01
    true = np.array([0.305, 0.0, 0.0])

    def score(Tc):  # best at the true slide along x
        return float(np.linalg.norm(Tc[:3, 3] - true))

    out = slide_on_axis(T, axes, score, v)
    assert np.allclose(out[:3, :3], np.eye(3)) and out[1, 3] == 0.0 and out[2, 3] == 0.0
    assert abs(out[0, 3] - 0.305) <= 0.125 * v + 1e-12
    T[:3, 3] = -tilt  # the sense is kept
    assert slide_on_axis(T, axes, lambda Tc: float(np.linalg.norm(Tc[:3, 3] + true)), v)[0, 3] < 0


def test_a_hinge_is_at_the_part_s_edge():
    """gear.init.hypotheses.hinge_on_part: a door's turn about its own edge passes, and so does a small
    turn whose voxels near the hinge stayed static (the band grows as the angle shrinks); the same door
    turned onto its identical neighbour's closed place, about a line out in front of both, does not."""
    from types import SimpleNamespace

    from gear.init.hypotheses import hinge_on_part
    from gear.maths import rotation_about_line

    rng = np.random.default_rng(0)
    s = InitSettings()
    v = 0.01
    ctx = SimpleNamespace(settings=s, grid=SimpleNamespace(size=v))
    z = np.array([0.0, 0.0, 1.0])

    def door(x0):  # points of a 0.5 x 1 door in the plane y = 0 from x = x0 to 0.5, hinge line x = 0, y = 0
        return np.c_[x0 + (0.5 - x0) * rng.random(2000), np.zeros(2000), rng.random(2000)]

    assert hinge_on_part(ctx, rotation_about_line(z, np.zeros(3), np.radians(60)), door(0.03))
    assert hinge_on_part(ctx, rotation_about_line(z, np.zeros(3), np.radians(12)), door(0.1))
    assert not hinge_on_part(ctx, rotation_about_line(z, np.array([0.75, -0.2, 0.0]), np.radians(106)), door(0.03))
    off = dataclasses.replace(s, search=dataclasses.replace(s.search, hinge_on_part=False))
    assert hinge_on_part(SimpleNamespace(settings=off, grid=ctx.grid),
                         rotation_about_line(z, np.array([0.75, -0.2, 0.0]), np.radians(106)), door(0.03))


def test_edge_pivots_are_the_outline_corners_and_beyond():
    """gear.init.hypotheses.edge_pivots: seen along z, a 0.5 x 0.02 door's outline corners are pivots, and
    each is also moved out along its direction by the given reach (where a hinge's static band ends)."""
    from gear.init.hypotheses import edge_pivots

    rng = np.random.default_rng(0)
    door = np.c_[0.1 + 0.5 * rng.random(3000), 0.02 * rng.random(3000), rng.random(3000)]
    piv = edge_pivots(door, np.array([0.0, 0.0, 1.0]), 8, np.array([0.0, 0.05]))
    near, out = piv[: len(piv) // 2], piv[len(piv) // 2:]
    assert np.isclose(near[:, 0].min(), door[:, 0].min()) and np.isclose(near[:, 0].max(), door[:, 0].max())
    assert out[:, 0].min() < door[:, 0].min() - 0.03 and out[:, 0].max() > door[:, 0].max() + 0.03
    assert np.allclose(np.linalg.norm((out - near)[:, :2], axis=1), 0.05)
    assert np.allclose(out[:, 2], near[:, 2])  # moved across the axis only


@pytest.mark.parametrize("edge", [2, 0])
def test_edge_turns_make_a_four_part_counter_right(tmp_path, edge):
    """A random 4-unit counter (dev seed 8: three doors and a drawer), at the synth defaults. With the edge
    turns (rotations about a part's outline corners, gear.init.hypotheses.edge_turns) the init is right.
    Without them it is not: at this writing one door turns 5.8° (Geo) off and a fifth, spurious part is
    accepted. (On dev counter-2 the FFT's peaks for a shut door's rotation all land it on other fronts,
    about lines far from the door; see docs/BENCHMARKS.md.)"""
    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize
    from gear_twin.bench.init import run_init, score_init
    from gear_twin.build import pipeline_settings
    from gear_twin.config import parse_set

    out = str(tmp_path / "counter-8")
    synthesize(make_random(8, family="counter"), out, SynthSettings(seed=8))
    s = pipeline_settings("fast", parse_set([f"init.search.edge_turns={edge}"])).init
    init, _ = run_init(out, s)
    sc = score_init(init, out)
    if edge:
        assert sc["right"], (init.joint_types, sc["joints"])
        assert any("edge" in d.get("source", "") for d in init.evidence["decisions"]), init.evidence["decisions"]
    else:
        assert not sc["right"], (init.joint_types, sc["joints"])
