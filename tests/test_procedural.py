"""Procedural benchmark objects: valid, textured, non-interpenetrating in both states, scale-free."""
import numpy as np
import pytest
import trimesh

from benchgen import procedural
from benchgen.textures import split_solids


def _solids(obj, state):
    """Per part: list of closed convex primitives posed at ``state``."""
    out = []
    for mesh in obj.posed_meshes(state):
        out.append(split_solids(mesh))
    return out


def _inside_convex(points, solid, tol):
    """[N] bool: points strictly inside a closed convex solid (deeper than ``tol``)."""
    n = solid.face_normals  # [F, 3]
    d = np.einsum("fj,fj->f", n, solid.triangles[:, 0])  # [F]
    return np.all(points @ n.T - d[None] < -tol, axis=1)


def overlap_fraction(obj, state, n=3000, seed=0):
    """Largest fraction of one part's surface samples lying inside another part's solids."""
    rng = np.random.default_rng(seed)
    tol = 1e-4 * obj.diagonal()
    solids = _solids(obj, state)
    worst = 0.0
    for a, sa in enumerate(solids):
        pts = np.concatenate([s.sample(max(20, n // len(sa)), seed=int(rng.integers(1 << 30))) for s in sa])
        for b, sb in enumerate(solids):
            if a == b:
                continue
            inside = np.zeros(len(pts), bool)
            for s in sb:
                inside |= _inside_convex(pts, s, tol)
            worst = max(worst, float(inside.mean()))
    return worst


@pytest.mark.parametrize("name", procedural.NAMES)
def test_object_valid_textured_and_separated(name):
    obj = procedural.make(name, seed=0)
    obj.validate()
    assert len(obj.joints) == len(obj.parts) - 1 >= 1
    for p in obj.parts:
        assert p.mesh.visual.kind == "texture", p.name
        img = np.asarray(p.mesh.visual.material.image)
        assert img.ndim == 3 and img.shape[0] >= 64
        assert img.reshape(-1, img.shape[-1])[:, :3].std(0).mean() > 10, f"{name}/{p.name} looks flat"
        uv = p.mesh.visual.uv
        assert uv.shape == (len(p.mesh.vertices), 2) and uv.min() >= 0 and uv.max() <= 1
        assert all(s.is_watertight for s in split_solids(p.mesh)), p.name
    for j in obj.joints:
        assert j.state_values["start"] != j.state_values["end"], f"{j.name} does not move"
    for state in obj.states:
        assert overlap_fraction(obj, state) < 0.002, f"{name}: parts interpenetrate in {state}"


@pytest.mark.parametrize("name", procedural.NAMES)
def test_part_colours_distinct(name):
    obj = procedural.make(name, seed=1)
    means = np.array([np.asarray(p.mesh.visual.material.image)[..., :3].reshape(-1, 3).mean(0) for p in obj.parts])
    d = np.linalg.norm(means[:, None] - means[None], axis=-1) + np.eye(len(means)) * 1e9
    assert d.min() > 8.0, f"{name}: two parts have near-identical mean colour"


def test_seed_changes_proportions_and_is_deterministic():
    a, b, c = (procedural.make("cabinet_door", seed=s) for s in (0, 0, 1))
    assert np.allclose(a.bounds(), b.bounds()) and a.joints[0].state_values == b.joints[0].state_values
    assert not np.allclose(a.bounds(), c.bounds())


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_scale_is_uniform(scale):
    a, b = procedural.make("table_drawers", seed=2), procedural.make("table_drawers", seed=2, scale=scale)
    assert np.allclose(b.bounds(), a.bounds() * scale)
    for ja, jb in zip(a.joints, b.joints):
        assert np.allclose(jb.origin, ja.origin * scale)
        assert np.isclose(jb.state_values["end"], ja.state_values["end"] * scale)  # prismatic: lengths
    assert overlap_fraction(b, "end") < 0.002


def test_materials_and_params():
    plain = procedural.make("drawer", material="plain")
    tex = procedural.make("drawer", material="textured")
    dark = procedural.make("drawer", material="dark")
    std = lambda o: np.asarray(o.parts[0].mesh.visual.material.image)[..., :3].reshape(-1, 3).astype(float).std(0).mean()  # noqa: E731
    mean = lambda o: np.asarray(o.parts[0].mesh.visual.material.image)[..., :3].mean()  # noqa: E731
    assert std(plain) < 0.5 * std(tex)
    assert mean(dark) < 0.5 * mean(tex)
    door = procedural.make("cabinet_door", open_deg=45)
    assert np.isclose(door.joints[0].state_values["end"], np.radians(45))
    with pytest.raises(ValueError, match="unknown parameter"):
        procedural.make("cabinet_door", bogus=1)
    with pytest.raises(ValueError, match="material"):
        procedural.make("cabinet_door", material="shiny")
    for bad in (dict(open_deg=-10), dict(open_deg=0), dict(open_deg=200)):
        with pytest.raises(ValueError, match="open_deg"):
            procedural.make("cabinet_door", **bad)
    with pytest.raises(ValueError, match="plinth|90"):
        procedural.make("oven", open_deg=120)
    with pytest.raises(ValueError, match="open_frac"):
        procedural.make("drawer", open_frac=0.9)
    wide = procedural.make("cabinet_door", open_deg=175)
    assert wide.joints[0].limits[1] <= np.pi + 1e-12
    assert overlap_fraction(wide, "end") < 0.002
    assert overlap_fraction(procedural.make("laptop", start_deg=0, end_deg=180), "end") < 0.002
    with pytest.raises(KeyError, match="available"):
        procedural.make("spaceship")


def test_special_cases():
    flip = procedural.make("box_flip")
    assert np.isclose(abs(flip.joints[0].state_values["end"] - flip.joints[0].state_values["start"]), np.pi)
    flush = procedural.make("drawers_flush")
    assert len(flush.joints) == 3 and all(j.type == "prismatic" for j in flush.joints)
    # flush fronts: adjacent drawer fronts are separated by a gap well under 1% of the diagonal
    fronts = sorted(p.mesh.bounds[:, 2].tolist() for p in flush.parts[1:])
    gaps = [fronts[i + 1][0] - fronts[i][1] for i in range(2)]
    assert all(0 < g < 0.01 * flush.diagonal() for g in gaps)
    multi = procedural.make("storage_multi")
    types = sorted(j.type for j in multi.joints)
    assert types == ["prismatic"] * 4 + ["revolute"] * 2
    oven = procedural.make("oven")
    assert abs(oven.joints[0].axis[2]) < 1e-9  # bottom hinge: horizontal axis


@pytest.mark.parametrize("name", procedural.NAMES)
def test_true_handles_are_recorded_on_their_bars(name):
    """Every part made with a handle carries it (twin.model.Handle, source 'model') and the meta records it;
    the grasp point is inside the bar (within half its thickness of the surface), which stands off the face."""
    obj = procedural.make(name, seed=0, scale=2.0)
    recorded = obj.meta["handles"]
    for p in obj.parts[1:]:
        if name == "laptop":  # a plain lid: no handle
            assert p.handle is None and p.name not in recorded
            continue
        h = p.handle
        assert h is not None and h.source == "model" and recorded[p.name][0]["kind"] == "bar"
        assert abs(np.dot(h.approach, h.axis)) < 1e-9 and np.isclose(np.linalg.norm(h.axis), 1.0)
        _, dist, _ = trimesh.proximity.closest_point(p.mesh, [h.position])
        assert dist[0] <= 0.5 * h.width + 1e-9 and h.standoff >= 0.5 * h.width
        assert np.allclose(recorded[p.name][0]["position"], h.position)
