"""Random object families: every family builds, sized in metres, with parts that never interpenetrate
(closed, open, half-way), at least one moving joint, deterministic draws; non-moving joints are static in
the ground truth; the dev / test split is disjoint; `gear-twin synth --random` works."""
import json
import math
import os
from collections import Counter

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from benchgen import families as F
from benchgen.suite import DEV_SEEDS, TEST_SEEDS, split_objects
from benchgen.textures import ACCENT_PX, SURFACES, split_solids, surface_colour, surface_texture, textured_mesh
from gear.io.gt import load_gt

SEEDS = range(20)
SIZE = {  # family -> per-axis (x, y, z) bounds of the closed object, metres (loose: handles, overhangs)
    "drawer_stack": ((0.3, 1.6), (0.3, 0.75), (0.1, 2.1)),
    "hinged_cabinet": ((0.3, 1.4), (0.3, 0.75), (0.2, 2.2)),
    "sliding_cabinet": ((0.5, 2.0), (0.3, 0.65), (0.3, 1.5)),
    "appliance": ((0.45, 0.95), (0.3, 0.9), (0.25, 2.05)),
    "lid": ((0.2, 1.4), (0.15, 0.75), (0.01, 0.95)),
    "counter": ((1.0, 3.0), (0.5, 0.75), (0.75, 0.95)),
}


def _objects(family, seeds=SEEDS):
    return [F.make_random(s, family) for s in seeds]


def _solids(obj):
    """Per part: [(normals [F, 3], offsets [F], bounds [2, 3])] of its convex solids and the sample points
    [N, 3] of its surface (vertices + area samples), all at q = 0."""
    out = []
    for k, mesh in enumerate(p.mesh for p in obj.parts):
        ss = split_solids(mesh)
        planes = [(s.face_normals, np.einsum("fj,fj->f", s.face_normals, s.triangles[:, 0]), s.bounds) for s in ss]
        pts = np.concatenate([s.vertices for s in ss] + [s.sample(max(8, 1500 // len(ss)), seed=k) for s in ss])
        out.append((planes, pts))
    return out


def overlaps(obj, q, solids=None, tol=1e-4) -> list[tuple[str, str]]:
    """(part a, part b) pairs where a surface point of a lies deeper than ``tol`` inside a solid of b at
    joint values ``q`` (points are moved into b's frame at q = 0)."""
    solids = solids or _solids(obj)
    Ts = obj.part_transforms(q)
    bad = []
    for a, (_, pts) in enumerate(solids):
        world = pts @ Ts[a][:3, :3].T + Ts[a][:3, 3]  # [N, 3]
        for b, (planes, _) in enumerate(solids):
            if a == b:
                continue
            local = (world - Ts[b][:3, 3]) @ Ts[b][:3, :3]  # [N, 3] in b's q = 0 frame
            for n, d, bb in planes:
                m = np.all((local > bb[0] + tol) & (local < bb[1] - tol), axis=1)
                if m.any() and np.all(local[m] @ n.T - d < -tol, axis=1).any():
                    bad.append((obj.parts[a].name, obj.parts[b].name))
                    break
    return bad


def _blend(obj, t: float) -> dict:
    return {j.name: (1 - t) * j.state_values["start"] + t * j.state_values["end"] for j in obj.joints}


@pytest.mark.parametrize("family", F.NAMES)
def test_family_builds_sized_in_metres(family):
    for obj in _objects(family):
        obj.validate()
        assert obj.meta["family"] == family and len(obj.joints) == len(obj.parts) - 1 >= 1
        lo, hi = obj.bounds()
        ext = hi - lo
        assert abs(lo[2]) < 1e-9, f"{obj.name}: bottom not on z = 0"
        assert 0.2 <= ext.max() <= 3.0, f"{obj.name}: size {ext}"
        for axis, (a, b) in enumerate(SIZE[family]):
            assert a <= ext[axis] <= b, f"{obj.name}: extent {ext} outside {SIZE[family]}"
        for state in obj.states:
            assert min(m.vertices[:, 2].min() for m in obj.posed_meshes(state)) > -1e-9, f"{obj.name}: below the floor"
        for p in obj.parts:
            assert p.mesh.visual.kind == "texture" and all(s.is_watertight for s in split_solids(p.mesh)), p.name
        if family != "lid":  # fronts face -y: every front is at the front of the closed object
            base_y = obj.parts[0].mesh.bounds[0, 1]
            for p in obj.parts[1:]:
                assert p.mesh.bounds[0, 1] <= base_y + 0.035, f"{obj.name}/{p.name} is not at the front"


@pytest.mark.parametrize("family", F.NAMES)
def test_parts_never_interpenetrate(family):
    for obj in _objects(family):
        solids = _solids(obj)
        for t in (0.0, 0.5, 1.0):  # start, half-way, end
            bad = overlaps(obj, _blend(obj, t), solids)
            assert not bad, f"{obj.name} at t={t}: {bad}"


def test_the_overlap_check_sees_collisions():
    obj = F.make_random(1, "drawer_stack")
    assert overlaps(obj, {j.name: -0.05 for j in obj.joints})  # drawers pushed into the back panel


def test_motions_some_parts_stay_put():
    still = moving = 0
    for family in F.NAMES:
        for obj in _objects(family):
            moves = [j.state_values["start"] != j.state_values["end"] for j in obj.joints]
            assert any(moves), f"{obj.name}: nothing moves"
            assert sorted(obj.meta["still"]) == sorted(j.name for j, m in zip(obj.joints, moves) if not m)
            still, moving = still + moves.count(False), moving + moves.count(True)
            for j in obj.joints:
                lo, hi = j.limits
                assert lo <= min(j.state_values.values()) and max(j.state_values.values()) <= hi
    assert 0.1 < still / (still + moving) < 0.4  # STILL_PROB = 0.25 of the movable parts


def test_deterministic_and_seeded():
    for family in F.NAMES:
        a, b, c = F.make_random(5, family), F.make_random(5, family), F.make_random(6, family)
        assert a.meta == b.meta and [j.state_values for j in a.joints] == [j.state_values for j in b.joints]
        assert all(np.array_equal(p.mesh.vertices, q.mesh.vertices) for p, q in zip(a.parts, b.parts))
        assert all(np.array_equal(np.asarray(p.mesh.visual.material.image), np.asarray(q.mesh.visual.material.image))
                   for p, q in zip(a.parts, b.parts))
        assert a.meta["params"] != c.meta["params"]
    s = 11
    assert F.make_random(s).meta == F.make_random(s, F.pick_family(s)).meta
    assert set(F.pick_family(s) for s in range(60)) == set(F.NAMES)


def test_options_force_draws():
    assert len(F.make_random(2, "drawer_stack", drawers="3").joints) == 3  # strings coerced (CLI --set)
    two = F.make_random(2, "drawer_stack", drawers=4, columns=2)
    assert two.meta["params"]["columns"] == 2 and len(two.joints) == 4
    for kind in ("microwave", "oven", "dishwasher", "fridge"):
        assert F.make_random(0, "appliance", kind=kind).meta["params"]["kind"] == kind
    oven = F.make_random(0, "appliance", kind="oven")
    assert abs(oven.joints[0].axis[2]) < 1e-9  # drop door: horizontal hinge
    knob = F.make_random(4, "hinged_cabinet", doors=2, handle="knob", material="metal", still_prob=0)
    assert knob.meta["style"]["handle"] == "knob" and knob.meta["style"]["body"] == "metal"
    assert len(knob.joints) == 2 and not knob.meta["still"]
    assert len(F.make_random(1, "counter", units=4).meta["params"]["unit_kinds"]) == 4
    big = F.make_random(1, "counter", scale=2.0)
    assert np.allclose(big.bounds(), F.make_random(1, "counter").bounds() * 2.0)
    for bad in (dict(drawers=9), dict(drawers=2.5), dict(kind="oven"), dict(handle="hook"), dict(still_prob=2)):
        with pytest.raises(ValueError):
            F.make_random(0, "drawer_stack", **bad)
    with pytest.raises(KeyError, match="available"):
        F.make_random(0, "spaceship")


def test_counter_limits():
    for obj in _objects("counter", range(20, 40)):
        assert 1.0 - 1e-9 <= obj.meta["params"]["length"] <= 3.0 and 1 <= len(obj.joints) <= 7
        assert 2 <= len(obj.meta["params"]["unit_kinds"]) <= 4


def test_surfaces_and_accents():
    rng = np.random.default_rng(0)
    means = {}
    for m in SURFACES:
        img = surface_texture(rng, m, *surface_colour(rng, m))
        assert img.shape == (256, 256, 3) and img.dtype == np.uint8
        means[m] = img.mean()
    assert means["black"] < 30 < means["wood_dark"] < means["wood_light"]
    obj = F.make_random(3, "drawer_stack", handle="bar")
    img = np.asarray(obj.parts[1].mesh.visual.material.image)
    assert img.shape[1] == 256 + 3 * ACCENT_PX  # handle, groove and glass columns
    mesh = textured_mesh([trimesh.creation.box()], np.zeros((64, 64, 3), np.uint8))
    assert mesh.visual.uv.max() <= 1 and np.asarray(mesh.visual.material.image).shape == (64, 64, 3)


def test_split_is_disjoint_and_even():
    assert not set(DEV_SEEDS) & set(TEST_SEEDS)
    dev, test = split_objects("dev", 60), split_objects("test", 60)
    assert dev == split_objects("dev", 60) and dev[:30] == split_objects("dev", 30)
    assert all(s in DEV_SEEDS for _, s in dev) and all(s in TEST_SEEDS for _, s in test)
    assert not {s for _, s in dev} & {s for _, s in test}
    counts = Counter(f for f, _ in split_objects("dev", 20))
    assert set(counts) == set(F.NAMES) and max(counts.values()) - min(counts.values()) <= 1
    assert len(set(dev)) == 60
    assert {f for f, _ in split_objects("test", 7, ["lid", "counter"])} == {"lid", "counter"}
    for bad in (("val", 3, None), ("dev", -1, None), ("dev", 3, ["spaceship"])):
        with pytest.raises(ValueError):
            split_objects(*bad)


def test_cli_random_and_still_parts_static_in_gt(tmp_path):
    from typer.testing import CliRunner

    from gear_twin.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["synth", "--list"])
    assert r.exit_code == 0 and all(f in r.output for f in F.NAMES)
    out = str(tmp_path / "tmp")
    r = runner.invoke(app, ["synth", "--random", "3", "--family", "drawer_stack", "-o", out, "--res", "32",
                            "--views", "2", "--test-views", "1"])
    assert r.exit_code == 0, r.output
    with open(os.path.join(out, "gt", "synth.json")) as f:
        info = json.load(f)
    assert info["family"] == "drawer_stack" and info["meta"]["seed"] == 3 and "width" in info["meta"]["params"]
    obj = F.make_random(3, "drawer_stack")
    moving = [j for j in obj.joints if j.state_values["start"] != j.state_values["end"]]
    still = [obj.parts[j.child] for j in obj.joints if j not in moving]
    assert still and moving, "seed 3 should have both moving and still drawers"
    gt = load_gt(out)
    assert len(gt.joints) == len(moving) and not gt.missing
    names = [p.name for p in obj.parts]
    for h in gt.handles:  # true handles, posed per state; a still drawer's belongs to the static mesh
        child = names.index(h.part)
        moves = any(j.child == child for j in moving)
        assert (h.gt_part is not None) == moves and set(h.states) == {"start", "end"}
        if moves:
            assert [j.child for j in moving].index(child) + 1 == h.gt_part
    for g, j in zip(gt.joints, moving):
        assert g.type == j.type and math.isclose(g.end, j.state_values["end"], abs_tol=1e-9)
    for state in obj.states:
        static = cKDTree(np.asarray(trimesh.load(gt.mesh_path(state, 0), process=False).vertices))
        for p in still:  # the non-moving drawers are part of the static mesh, where they are in this state
            dist, _ = static.query(obj.posed_meshes(state)[obj.parts.index(p)].vertices)
            assert dist.max() < 1e-5, p.name
    bad = [["synth", "cabinet_door", "--random", "3", "-o", str(tmp_path / "x")],
           ["synth", "--family", "lid", "-o", str(tmp_path / "y")],
           ["synth", "--random", "3", "--family", "sofa", "-o", str(tmp_path / "z")],
           ["synth", "--random", "3", "--family", "lid", "--set", "object.kind=teapot", "-o", str(tmp_path / "w")]]
    for args in bad:
        assert runner.invoke(app, args).exit_code == 2, args


def test_true_handles_sit_on_their_handles():
    """Each front made with a handle records it: a bar's or knob's grasp point is inside it, a groove's or
    a plain front's on the face; directions are unit and orthogonal; the object meta lists them all."""
    kinds = Counter()
    for seed in range(16):
        obj = F.make_random(seed)
        for p in obj.parts[1:]:
            recs = obj.meta["handles"].get(p.name, [])
            if p.handle is None:
                assert not recs
                continue
            assert recs and np.allclose(recs[0]["position"], p.handle.position)
            for r in recs:
                kinds[r["kind"]] += 1
                a, x = np.asarray(r["approach"]), np.asarray(r["axis"])
                assert np.isclose(np.linalg.norm(a), 1) and np.isclose(np.linalg.norm(x), 1) and abs(a @ x) < 1e-9
                _, dist, _ = trimesh.proximity.closest_point(p.mesh, [r["position"]])
                limit = 0.5 * r["width"] if r["kind"] in ("bar", "knob") else 0.005
                assert dist[0] <= limit + 1e-6, (seed, p.name, r["kind"], dist[0])
    assert kinds["bar"] and kinds["knob"] and len(kinds) >= 3, kinds
