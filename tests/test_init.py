"""Coarse part / joint initialization (gear.init) against ground truth we generate.

Unit tests run on synthetic point sets; the end-to-end tests synthesize procedural objects at low
resolution (benchgen.synth), back-project the train depth of both states and require the right
number of movable parts without K and every initial axis within 10° of ground truth (matched as in
gear.metrics)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gear.init import InitSettings, coarse_init
from gear.init import colour, planes, registration, voxels
from gear.init.clusters import components
from gear.init.scoring import Hypothesis, colour_match
from gear.init.selection import select_parts
from gear.init.settings import GridSettings, SearchSettings, SplitSettings
from gear.io import load_gt, load_scene
from gear.io.types import Camera, Views
from gear.maths import joint_from_transform, rotation_about_line, rotation_angle
from gear.metrics import JointMotion, match_joints


def _plate(n=40, size=(0.5, 0.02, 0.8), rng=None):
    """Points on the surface of a thin box (a door-like plate) at the origin."""
    rng = rng or np.random.default_rng(0)
    p = rng.uniform(-0.5, 0.5, (n * n, 3)) * np.asarray(size)
    p[:, 1] = np.where(rng.random(len(p)) < 0.5, -size[1] / 2, size[1] / 2)
    return p


def test_dynamic_sets_and_components():
    grid = voxels.VoxelGrid(np.zeros(3), 1.0, (12, 12, 12))
    a = np.zeros(grid.shape, bool)
    b = np.zeros(grid.shape, bool)
    a[2:5, 2:5, 2:5] = b[2:5, 2:5, 2:5] = True  # common block -> static
    a[8:10, 8:10, 8:10] = True  # only in state 0 -> dynamic, far from the static block
    b[0:2, 9:11, 0:2] = True
    static, d0, d1 = voxels.dynamic_sets(a, b, 1)
    assert static[1, 1, 1] and static[5, 5, 5] and not static[8, 8, 8]
    assert d0.sum() == 8 and d1.sum() == 8 and not (d0 & static).any()
    lab, cl = components(d0 | d1, 1)
    assert len(cl) == 2 and {c.voxels.shape[0] for c in cl} == {8}


def test_plane_intersection_recovers_hinge():
    rng = np.random.default_rng(1)
    p0 = _plate(rng=rng) + [0.25, 0.0, 0.4]  # hinge line x=0, y=0 (vertical z axis)
    T = rotation_about_line(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.radians(70))
    p1 = p0 @ T[:3, :3].T + T[:3, 3]
    assert planes.fit_plane(p0).aspect > 3
    cands = planes.plane_hinge_candidates(p0, p1)
    best = min(cands, key=lambda C: np.abs(p0 @ C[:3, :3].T + C[:3, 3] - p1).max())
    g = joint_from_transform(best, p0.mean(0), np.radians(10.0))
    assert g.type == "revolute" and abs(np.degrees(g.amount) - 70) < 1.0
    assert abs(abs(g.axis[2]) - 1) < 1e-3 and np.linalg.norm(g.origin[:2]) < 0.02
    assert planes.plane_intersection(planes.fit_plane(p0), planes.fit_plane(p0 + [0, 0.3, 0])) is None


def test_joint_from_transform_types():
    T = np.eye(4)
    T[:3, 3] = [0.0, -0.2, 0.0]
    g = joint_from_transform(T, np.zeros(3), np.radians(10.0))
    assert g.type == "prismatic" and np.allclose(np.abs(g.axis), [0, 1, 0]) and abs(g.amount - 0.2) < 1e-12
    R = rotation_about_line(np.array([1.0, 0, 0]), np.array([0, 0.3, 0.1]), np.pi)  # a half turn
    g = joint_from_transform(R, np.array([0.0, 0.5, 0.1]), np.radians(10.0))
    assert g.type == "revolute" and abs(np.degrees(g.amount) - 180) < 1e-6
    assert np.degrees(rotation_angle(R)) > 179.9
    assert np.linalg.norm(np.cross(g.origin - [0, 0.3, 0.1], [1, 0, 0])) < 1e-9  # pivot on the axis


def test_fft_search_finds_rotation_and_translation():
    rng = np.random.default_rng(2)
    src = np.concatenate([_plate(30, rng=rng), [[0.2, -0.05, 0.3]] * 30 + rng.normal(0, 0.01, (30, 3))])
    T = rotation_about_line(np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.0, 0.0]), np.radians(60))
    dst = src @ T[:3, :3].T + T[:3, 3]
    grid = voxels.make_grid([src, dst], 0.03, 0.3)
    w = voxels.occupancy(grid, dst).astype(float)
    rots = registration.rotation_set([np.array([0.0, 0.0, 1.0])], 10.0)
    best = registration.fft_search(src, w, grid, rots, 1)[0]
    err = np.linalg.norm(src @ best.T[:3, :3].T + best.T[:3, 3] - dst, axis=1).mean()
    assert err < 2 * grid.size, err
    assert abs(np.degrees(rotation_angle(best.T)) - 60) < 1e-6


# --------------------------------------------------------------------------- end to end
def _synth_points(name, tmp_path, res=96, views=24):
    """Synthesize ``name`` at low resolution (``res=None``: the synth defaults, full resolution);
    return (scene, [DepthPoints per state], gt)."""
    from benchgen.synth import SynthSettings, synthesize  # slow: the renderer, only end-to-end tests need it
    from gear.recon.init_from_depth import fused_depth  # slow: imports torch

    out = str(tmp_path / name)
    # res=None: exactly the synth defaults (test views included: they change the train camera draw)
    synthesize(name, out, SynthSettings() if res is None else SynthSettings(views=views, test_views=0, res=res))
    scene = load_scene(out, load_test=False)
    # the points the pipeline gives the coarse init (gear.reconstruct.init_stage, init.points = 'depth')
    pts = [fused_depth(st.train, InitSettings().depth_voxel_frac) for st in scene.states]
    return scene, pts, load_gt(out)


def _check(name, tmp_path, settings=InitSettings(), res=96):
    scene, pts, gt = _synth_points(name, tmp_path, res=res)
    ci = coarse_init(pts[0].points, pts[1].points, None, settings, views0=scene.states[0].train,
                     views1=scene.states[1].train, normals0=pts[0].normals, normals1=pts[1].normals,
                     colors0=pts[0].colors, colors1=pts[1].colors)
    assert ci.labels.shape == (len(pts[ci.canonical].points),)
    assert ci.transforms.shape == (ci.num_parts, 4, 4) and set(np.unique(ci.labels)) <= set(range(ci.num_parts + 1))
    gts = [JointMotion(j.type, np.array(j.axis), np.array(j.origin), j.end - j.start) for j in gt.joints]
    preds = [JointMotion(t, a, o, 0.0) for t, a, o in zip(ci.joint_types, ci.axes, ci.origins)]
    recs = match_joints(preds, gts)
    msg = f"{name}: found {ci.joint_types} {np.round(ci.amounts, 3)}; matches {recs}; {ci.evidence['decisions']}"
    assert ci.num_parts == len(gts), msg
    assert ci.evidence["num_parts_estimated"] == len(gts)
    assert all(r["status"] == "matched" and r["axis_ang"] <= 10.0 for r in recs), msg
    for k in range(1, ci.num_parts + 1):  # every part owns a real share of the canonical points
        assert (ci.labels == k).sum() > 0.01 * len(ci.labels), msg
    return ci


# a lighter search for the default suite (coarser rotation steps, fewer hypotheses); the slow tests
# run the defaults
QUICK = InitSettings(grid=GridSettings(voxel_frac=0.015),
                     search=SearchSettings(rotation_step_deg=15.0, candidates_per_cluster=3, translation_peaks=2),
                     split=SplitSettings(rounds=1))


def test_coarse_init_cabinet_door(tmp_path):
    ci = _check("cabinet_door", tmp_path, QUICK)
    assert ci.joint_types == ("revolute",)


def test_coarse_init_drawer(tmp_path):
    ci = _check("drawer", tmp_path, QUICK)
    assert ci.joint_types == ("prismatic",)


def _grid_plane(x0, x1, y0, y1, z, step=0.006):
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], 1)


def test_coarse_init_panel_moved_out_of_sight():
    """A sliding panel on the back track runs behind the still front panel: the strip it left is seen
    through in the other state, but no landing of it is on surface that state sees as new, so the
    coverage test rejects every motion. With nothing else moving, the panel is accepted without that test,
    and the build is told (a degradation); a capture where nothing moved still yields no part."""
    wall = _grid_plane(0.0, 1.0, 0.0, 0.6, 0.0)
    front = _grid_plane(0.5, 1.0, 0.0, 0.6, 0.14)  # the still panel, on the front track
    start = np.concatenate([wall, front, _grid_plane(0.0, 0.5, 0.0, 0.6, 0.1)])
    end = np.concatenate([wall, front, _grid_plane(0.3, 0.5, 0.0, 0.6, 0.1)])  # the rest is behind the front
    ci = coarse_init(start, end, None, QUICK)
    assert ci.num_parts == 1 and ci.joint_types == ("prismatic",), ci.evidence["decisions"]
    assert "moved_out_of_sight" in ci.evidence and ci.evidence["moved_out_of_sight"] in ci.evidence["degraded"]
    off = dataclasses.replace(QUICK, accept=dataclasses.replace(QUICK.accept, unseen_moved_frac=None))
    assert coarse_init(start, end, None, off).num_parts == 0
    assert coarse_init(start, start.copy(), None, QUICK).num_parts == 0


def test_coarse_init_touching_drawers_are_parallel_slides(tmp_path):
    """A two-column stack of six drawers pulled out by different amounts: the pulled drawers touch and
    make one dynamic component, which one motion (a quarter turn into the carcass) explains best on its
    own; read as parallel slides (gear.init.parallel) it gives one prismatic part per pull, drawers
    pulled within a voxel of each other staying one."""
    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize  # slow: the renderer
    from gear.recon.init_from_depth import fused_depth  # slow: imports torch

    out = str(tmp_path / "stack")
    synthesize(make_random(1, "drawer_stack"), out, SynthSettings(views=24, test_views=0, res=128))
    scene, gt = load_scene(out, load_test=False), load_gt(out)
    pts = [fused_depth(st.train, InitSettings().depth_voxel_frac) for st in scene.states]
    ci = coarse_init(pts[0].points, pts[1].points, None, QUICK, views0=scene.states[0].train,
                     views1=scene.states[1].train, normals0=pts[0].normals, normals1=pts[1].normals,
                     colors0=pts[0].colors, colors1=pts[1].colors)
    msg = f"found {ci.joint_types} {np.round(ci.amounts, 3)}; {ci.evidence['decisions']}"
    assert any(d.get("parallel") and d["replaced"] for d in ci.evidence["decisions"]), msg
    assert 5 <= ci.num_parts <= len(gt.joints) and set(ci.joint_types) == {"prismatic"}, msg
    pulls = np.array([abs(j.end - j.start) for j in gt.joints])
    for a, amount in zip(ci.axes, ci.amounts):
        assert abs(abs(float(a @ np.array(gt.joints[0].axis))) - 1.0) < 1e-3, msg  # along the drawers
        assert np.min(np.abs(pulls - abs(amount))) <= 2.0 * ci.voxel_size, msg  # some drawer's pull


# The slow tests run the setting: default InitSettings on scenes synthesized at the synth
# defaults (full resolution, ~4 s per scene). At 128 px / 24 views the evidence is thinner and
# table_drawers, oven, box_flip and drawers_flush fail (measured 2026-12-13).
@pytest.mark.slow
@pytest.mark.parametrize("name", ["cabinet_door", "drawer", "table_drawers"])
def test_coarse_init_defaults(name, tmp_path):
    ci = _check(name, tmp_path, res=None)
    assert set(ci.joint_types) == {"prismatic" if "drawer" in name else "revolute"}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["laptop", "washer", "fridge", "oven", "storage_multi", "drawers_flush", "box_flip"])
def test_coarse_init_every_object(name, tmp_path):
    ci = _check(name, tmp_path, res=None)
    if name == "box_flip":  # the half-turn is not read as a slide (marginal: the flip's and the slide's
        # gains differ by ~1%; with test_views=0 the camera draw differs and the slide wins)
        assert ci.joint_types == ("revolute",) and abs(ci.amounts[0] - 180.0) < 10.0


@pytest.mark.slow
def test_coarse_init_scale_free(tmp_path):
    """The same object at 3x the size gives the same decisions (thresholds are relative)."""
    scene, pts, _ = _synth_points("drawer", tmp_path)
    k = 3.0
    views = []
    for st in scene.states:
        v = st.train
        cams = tuple(Camera(c.width, c.height, c.fx, c.fy, c.cx, c.cy,
                            np.block([[c.c2w[:3, :3], k * c.c2w[:3, 3:]], [np.zeros((1, 3)), np.ones((1, 1))]]))
                     for c in v.cameras)
        views.append(Views(cams, v.rgb, v.alpha, v.depth * k))
    a = coarse_init(pts[0].points, pts[1].points, None, QUICK, views0=scene.states[0].train, views1=scene.states[1].train)
    b = coarse_init(k * pts[0].points, k * pts[1].points, None, QUICK, views0=views[0], views1=views[1])
    assert a.num_parts == b.num_parts == 1 and a.joint_types == b.joint_types
    assert abs(b.amounts[0] - k * a.amounts[0]) < 0.05 * k * a.amounts[0]
    assert abs(b.voxel_size - k * a.voxel_size) < 1e-9 * k


def test_colour_match_is_shading_invariant():
    s = InitSettings().support
    base = np.array([[0.8, 0.3, 0.2]] * 3)
    other = np.stack([0.45 * base[0], [0.8, 0.6, 0.2], [0.2, 0.3, 0.8]])  # shaded same / other hues
    assert colour_match(base, other, s).tolist() == [True, False, False]


def test_colour_gated_weights_keep_only_matching_support():
    grid = voxels.VoxelGrid(np.zeros(3), 1.0, (8, 8, 8))
    keys = np.array([[1, 1, 1], [6, 6, 6]])
    sup = colour.ColourSupport(keys, np.array([1.0, 1.0]), colour.unit(np.array([[1.0, 0.1, 0.1], [0.1, 0.1, 1.0]])),
                               0.0, np.zeros((4, 4, 4)))
    w = colour.gated_weights(sup, np.array([[0.5, 0.05, 0.05]] * 5), grid.shape, voxels.coarse_grid(grid, 2), 2, 6.0, 0.0)
    assert w[0, 0, 0] > 0 and w[3, 3, 3] == 0  # the red voxel keeps its weight, the blue one loses it


def test_selection_needs_new_coverage():
    """A motion that only hides a cluster (no other-state dynamic voxel covered) is no part."""
    s = InitSettings()
    c = s.costs
    n = 200
    ident = [np.full(n, c.violating)]
    centers = [np.random.default_rng(0).random((n, 3))]
    grid = voxels.VoxelGrid(np.zeros(3), 0.05, (20, 20, 20))
    hide = Hypothesis(0, np.eye(4), np.full(n, c.neutral), np.full(n, -1), "hide")
    sel = select_parts([hide], ident, centers, grid, s)
    assert sel.parts == () and sel.decisions[-1]["best_rejected"][0]["rejected_for"] == ["coverage"]
    cov = np.where(np.arange(n) < 20, np.arange(n), -1)  # lands 20 voxels on other-state dynamic surface
    seen = Hypothesis(0, np.eye(4), np.where(cov >= 0, c.supported, c.neutral), cov, "seen")
    sel = select_parts([hide, seen], ident, centers, grid, s)
    assert len(sel.parts) == 1 and sel.parts[0].source == "seen" and sel.labels[0].all()


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_split_landing_where_its_part_already_lands_is_rejected(scale):
    """A flipped lid: the half turn lands the outer face on the closed top and leaves the inner face
    hidden; a slide would land the inner face on that same top. The slide is the same body seen twice
    (rejected as 'colocated'). Had the half turn contradicted those voxels, the slide would be a real
    split (a second drawer) and is kept."""
    s = InitSettings()
    c = s.costs
    g = 0.01 * scale
    xy = np.stack(np.meshgrid(np.arange(-20, 20), np.arange(0, 30)), -1).reshape(-1, 2) * g  # lid cells
    outer = np.c_[xy, np.full(len(xy), -2 * g)]  # open lid, outer face down
    inner = np.c_[xy, np.zeros(len(xy))]  # inner face up
    centers = [np.concatenate([outer, inner])]
    n = len(xy)
    grid = voxels.VoxelGrid(np.full(3, -1.0 * scale), g, (200, 200, 200))
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # half turn about the x axis through the origin
    slide = np.eye(4)
    slide[:3, 3] = [0.0, -29 * g, 2 * g]  # inner face (y 0..29g, z 0) -> closed top (y -29g..0, z 2g)
    ident = [np.full(2 * n, c.violating)]
    cov = np.arange(2 * n)
    sup, neu = c.supported - 1.0, c.neutral
    turn = Hypothesis(0, flip, np.r_[np.full(n, sup), np.full(n, neu)], np.where(cov < n, cov, -1), "turn")
    slid = Hypothesis(0, slide, np.r_[np.full(n, neu), np.full(n, sup)], np.where(cov >= n, cov, -1), "slide")
    sel = select_parts([turn, slid], ident, centers, grid, s)
    assert [p.source for p in sel.parts] == ["turn"]
    assert "colocated" in sel.decisions[-1]["best_rejected"][0]["rejected_for"]
    # two drawers instead: each motion contradicts the other's voxels, and the slide is a second part
    viol = c.violating
    turn_bad = Hypothesis(0, flip, np.r_[np.full(n, sup), np.full(n, viol)], np.where(cov < n, cov, -1), "turn")
    slid_bad = Hypothesis(0, slide, np.r_[np.full(n, viol), np.full(n, sup)], np.where(cov >= n, cov, -1), "slide")
    sel = select_parts([turn_bad, slid_bad], ident, centers, grid, s)
    assert sorted(p.source for p in sel.parts) == ["slide", "turn"]


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_a_hinge_joins_the_part_to_the_static_body(scale):
    """A bottom-hinged door (a plate in front of a box body) also fits its depth as the opposite turn about a
    line in front of the body, through free space. With the part's points, ``hinge_ok`` keeps only hinges
    whose line runs along the part near the static body (and any line near the object without them)."""
    from types import SimpleNamespace

    from gear.init.hypotheses import hinge_ok, near_object

    g = 0.01 * scale
    grid = voxels.VoxelGrid(np.full(3, -0.5 * scale), g, (100, 100, 100))
    body = np.zeros(grid.shape, bool)
    body[30:70, 50:70, 30:70] = True  # the carcass, front face at y index 50
    door = np.zeros(grid.shape, bool)
    door[30:70, 47:49, 30:70] = True  # the closed door just in front of it
    ctx = SimpleNamespace(settings=InitSettings(), grid=grid, near_object=near_object(body | door, 2),
                          near_static=near_object(body, 2))
    pts = grid.origin + (np.argwhere(door) + 0.5) * g  # [n, 3]
    x = np.array([1.0, 0.0, 0.0])
    at_body = grid.origin + np.array([0.0, 49.0, 30.0]) * g  # the door's bottom edge at the carcass
    in_front = grid.origin + np.array([0.0, 45.0, 30.0]) * g  # in front of the door, off the body
    assert hinge_ok(ctx, rotation_about_line(x, at_body, np.radians(60.0)), pts)
    assert not hinge_ok(ctx, rotation_about_line(x, in_front, np.radians(-120.0)), pts)
    assert hinge_ok(ctx, rotation_about_line(x, in_front, np.radians(-120.0)))  # the old test: near the object
    assert hinge_ok(ctx, np.eye(4), pts)  # no turn: no hinge to test


def test_axis_slides_scan_every_length_along_the_object_axes():
    """The exhaustive 1-D slide scan finds a narrow minimum of the score (a drawer's own slide, which a
    coarse search over all translations can miss) along one of the object's axes, in either sense."""
    from types import SimpleNamespace

    from gear.init.hypotheses import axis_slides

    g = 0.01
    grid = voxels.VoxelGrid(np.full(3, -0.5), g, (100, 100, 100))
    ctx = SimpleNamespace(settings=InitSettings(), grid=grid, axes=[np.eye(3)[i] for i in range(3)])
    true = np.array([0.0, -0.235, 0.0])

    def score(T):  # a narrow well at the true slide, a wide shallow one elsewhere
        t = T[:3, 3]
        return -10.0 * np.exp(-np.sum((t - true) ** 2) / (2 * g ** 2)) - np.exp(-np.sum((t - [0.3, 0, 0]) ** 2) / 0.1)

    best = axis_slides(ctx, score, 2)
    assert len(best) == 2 and np.allclose(best[0][:3, :3], np.eye(3))
    assert np.linalg.norm(best[0][:3, 3] - true) <= 0.5 * g
    assert axis_slides(ctx, score, 0) == []


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_the_shorter_of_two_equal_motions_is_the_part(scale):
    """Two identical drawer fronts side by side: the pulled drawer's voxels are explained nearly as well by
    its own short pull as by a long slide onto its neighbour's front. Within ``accept.slide_tie`` the pull is
    the part, whatever the object's size; a rotation is never swapped for a slide; without the tie-break
    the better-scoring slide wins."""
    s = InitSettings()
    c = s.costs
    n = 200
    g = 0.01 * scale
    grid = voxels.VoxelGrid(np.zeros(3), g, (100, 100, 100))  # voxel_frac of the diagonal: diag = g / voxel_frac
    centers = [np.random.default_rng(0).random((n, 3)) * 10 * g]
    ident = [np.full(n, c.violating)]
    cov = np.arange(n)

    def shift(t):
        T = np.eye(4)
        T[:3, 3] = t
        return T

    slide = Hypothesis(0, shift([60 * g, 0.0, 0.0]), np.full(n, c.supported), cov, "slide onto the neighbour")
    pull = Hypothesis(0, shift([0.0, -8 * g, 0.0]), np.r_[np.full(n - 5, c.supported), np.full(5, c.neutral)],
                      np.where(cov < n - 5, cov, -1), "pull")  # a shade worse: 5 of its voxels land in unseen space
    assert select_parts([slide, pull], ident, centers, grid, s).parts[0].source == "pull"
    far = Hypothesis(0, shift([0.0, -8 * g, 0.0]), np.r_[np.full(n - 60, c.supported), np.full(60, c.neutral)],
                     np.where(cov < n - 60, cov, -1), "pull that explains much less")
    assert select_parts([slide, far], ident, centers, grid, s).parts[0].source == "slide onto the neighbour"
    flip = Hypothesis(0, rotation_about_line([1.0, 0, 0], [0, 0, 0], np.pi), np.full(n, c.supported), cov, "flip")
    assert select_parts([flip, pull], ident, centers, grid, s).parts[0].source == "flip"
    off = dataclasses.replace(s, accept=dataclasses.replace(s.accept, slide_tie=0.0))
    assert select_parts([slide, pull], ident, centers, grid, off).parts[0].source == "slide onto the neighbour"


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_side_by_side_drawers_pulled_a_voxel_and_a_half_apart_are_two_parts(scale):
    """Two adjacent drawers whose pulls differ by 1.5 voxels are two parts (the EM, at the surfels'
    resolution, merges touching parts that move alike); the same motion found twice a third of a voxel
    apart (one part seen as two clusters) is one part."""
    s = InitSettings()
    c = s.costs
    g = 0.01 * scale
    xz = np.stack(np.meshgrid(np.arange(0, 20), np.arange(0, 10)), -1).reshape(-1, 2) * g  # a drawer front
    a = np.c_[xz[:, 0], np.zeros(len(xz)), xz[:, 1]]
    b = a + [21 * g, 0.0, 0.0]  # the next one, a voxel to its right
    grid = voxels.VoxelGrid(np.full(3, -1.0 * scale), g, (200, 200, 200))
    n = len(xz)

    def pull(cluster: int, voxels_out: float) -> Hypothesis:
        T = np.eye(4)
        T[1, 3] = -voxels_out * g
        return Hypothesis(cluster, T, np.full(n, c.supported - 1.0), np.arange(n) + cluster * n, f"pull{cluster}")

    ident = [np.full(n, c.violating), np.full(n, c.violating)]
    sel = select_parts([pull(0, 10.0), pull(1, 11.5)], ident, [a, b], grid, s)
    assert len(sel.parts) == 2
    sel = select_parts([pull(0, 10.0), pull(1, 10.3)], ident, [a, b], grid, s)
    assert len(sel.parts) == 1 and sorted(sel.parts[0].clusters) == [0, 1]
