"""Camera conventions end to end: procedural object -> twin.export -> MuJoCo render -> gear.io files
-> load_scene -> back-projection lands on the GT mesh of that state, for every procedural object."""
import numpy as np
import pytest
import trimesh

from gear.io import load_scene
from gear.io.gt import load_gt
from benchgen.synth import SynthSettings, synthesize
from benchgen import procedural


def backprojected_points(views, rng, n=1500):
    """[M, 3] world points from every view's depth (pixels with depth > 0), subsampled."""
    pts = []
    for cam, d in zip(views.cameras, views.depth):
        P = cam.backproject(d)  # [H, W, 3]
        pts.append(P[d > 0])
    pts = np.concatenate(pts)
    return pts[rng.choice(len(pts), size=min(n, len(pts)), replace=False)]


@pytest.mark.parametrize("name", procedural.NAMES)
def test_backprojected_depth_lands_on_gt_mesh(name, tmp_path):
    out = str(tmp_path / name)
    synthesize(name, out, SynthSettings(views=8, test_views=1, res=64, seed=0))
    scene = load_scene(out)
    gt = load_gt(out)
    rng = np.random.default_rng(0)
    for s, state in enumerate(("start", "end")):
        views = scene.state(s).train
        assert len(views) == 8 and views.depth.shape == (8, 64, 64)
        assert (views.depth > 0).mean() > 0.05, "object barely visible"
        mesh = trimesh.load(gt.mesh_path(state, "whole"), force="mesh")
        diag = float(np.linalg.norm(mesh.bounds[1] - mesh.bounds[0]))
        pts = backprojected_points(views, rng)
        _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
        assert dist.mean() < 0.005 * diag, f"{name}/{state}: mean distance {dist.mean() / diag:.4%} of diagonal"
        # and the other state's mesh is measurably worse (the test can fail: states are not mixed up)
        other = trimesh.load(gt.mesh_path(("end", "start")[s], "whole"), force="mesh")
        _, d_other, _ = trimesh.proximity.closest_point(other, pts)
        assert d_other.mean() > dist.mean()


def test_depth_is_z_depth_not_ray_length(tmp_path):
    """A wall seen head-on has constant z-depth across the image (ray length would grow to the corners)."""
    from sim_checks.render import render_asset
    from benchgen.synth import look_at
    from gear.io.types import Camera
    from twin.export import export
    from twin.settings import ExportSettings

    obj = procedural.make("washer", seed=0)  # closed front panel: a flat wall facing -y
    asset = export(obj, str(tmp_path / "asset"), ExportSettings(collision="none"))
    v = obj.parts[0].mesh.vertices
    hi = v.max(0)
    front = v[np.abs(v[:, 0]) > 0.99 * np.abs(v[:, 0]).max(), 1].min()  # side panels' front edge = front wall
    eye = np.array([0.0, front - 0.25 * obj.diagonal(), 0.8 * hi[2]])  # close: the view sees only the panel top
    target = eye + np.array([0.0, 1.0, 0.0])
    cam = Camera(64, 64, 40.0, 40.0, 32.0, 32.0, look_at(eye, target))
    r = render_asset(asset.mjcf, [cam], "start", [p.name for p in obj.parts])[0]
    wall = (r.part_ids == 0) & (r.depth > 0)
    z = r.depth[wall]
    expected = front - eye[1]
    assert wall.mean() > 0.3
    near_wall = np.abs(z - expected) < 1e-4 * obj.diagonal()  # exactly on the wall plane (not knob / porthole)
    assert near_wall.mean() > 0.5
    # ray length to the wall's corner pixels would exceed z by > 10% with this 77° field of view
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(64) + 0.5)
    ray_factor = np.sqrt(1 + ((u - 32) / 40) ** 2 + ((v - 32) / 40) ** 2)[wall][near_wall]
    assert ray_factor.max() > 1.1


def test_refuses_cameras_mujoco_cannot_reproduce():
    from gear.io.types import Camera
    from sim_checks.render import check_camera, render_asset

    ok = Camera(64, 48, 50.0, 50.0, 32.0, 24.0, np.eye(4))
    assert check_camera(ok) == []
    bad = [Camera(64, 48, 50.0, 55.0, 32.0, 24.0, np.eye(4)), Camera(64, 48, 50.0, 50.0, 30.0, 24.0, np.eye(4))]
    assert "non-square" in check_camera(bad[0])[0] and "principal point" in check_camera(bad[1])[0]
    with pytest.raises(ValueError) as e:
        render_asset("/nonexistent.xml", bad, "start")
    assert "camera 0" in str(e.value) and "camera 1" in str(e.value)  # every problem, collected


def test_recentred_asset_renders_the_same_from_capture_cameras(tmp_path):
    from sim_checks.render import render_asset
    from benchgen.synth import bounding_sphere, sphere_cameras
    from twin.export import export
    from twin.settings import ExportSettings

    obj = procedural.make("drawer", seed=3)
    obj = type(obj)(obj.name, tuple(type(p)(p.name, p.mesh.copy().apply_translation([0.4, -0.2, 0.3])) for p in obj.parts),
                    tuple(type(j)(j.name, j.type, j.parent, j.child, j.axis, j.origin + [0.4, -0.2, 0.3], j.limits,
                                  j.state_values) for j in obj.joints))
    c, r = bounding_sphere(obj)
    cams = sphere_cameras(2, c, 3 * r, 48, 45.0, (10.0, 40.0), np.random.default_rng(0))
    plain = export(obj, str(tmp_path / "a"), ExportSettings(collision="none"))
    moved = export(obj, str(tmp_path / "b"), ExportSettings(collision="none", recenter=True))
    W = moved.report.world_from_capture
    assert np.linalg.norm(W[:3, 3]) > 0.1
    a = render_asset(plain.mjcf, cams, "end")
    b = render_asset(moved.mjcf, cams, "end", world_from_capture=W)
    for x, y in zip(a, b):
        both = (x.depth > 0) & (y.depth > 0)
        assert both.mean() > 0.05 and (x.alpha != y.alpha).mean() < 0.01
        assert np.abs(x.depth[both] - y.depth[both]).max() < 1e-3 * obj.diagonal()
