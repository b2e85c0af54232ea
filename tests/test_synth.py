"""Scene synthesis: files and format as in DESIGN.md, region maps over-segment parts, noise does what
it says, the CLI works."""
import json
import math
import os

import numpy as np
import pytest
from PIL import Image

from gear.io import load_scene
from gear.io.gt import load_gt
from benchgen import noise as N
from benchgen.settings import NOISE_PRESETS, NoiseSettings, noise_preset
from sim_checks.render import RenderSettings, render_asset
from benchgen.synth import SynthSettings, synthesize
from benchgen import procedural


@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("synth") / "storage")
    res = synthesize("storage_multi", out, SynthSettings(views=3, test_views=1, res=64, seed=1, regions=True))
    return out, res


def test_files_and_format(multi):
    out, res = multi
    obj = procedural.make("storage_multi", seed=1)
    for split, n in (("train", 3), ("test", 1)):
        for t, state in enumerate(("start", "end")):
            meta = json.load(open(os.path.join(out, f"transforms_{split}_{state}.json")))
            assert math.isclose(meta["camera_angle_x"], math.radians(45.0), rel_tol=1e-9)
            assert math.isclose(meta["camera_angle_y"], math.radians(45.0), rel_tol=1e-9)
            assert len(meta["frames"]) == n
            for i, fr in enumerate(meta["frames"]):
                assert fr["file_path"] == f"{state}/{split}/rgba/{i:04d}.png" and fr["time"] == t
                M = np.array(fr["transform_matrix"])
                assert M.shape == (4, 4) and np.allclose(M[:3, :3].T @ M[:3, :3], np.eye(3), atol=1e-9)
                rgba = np.asarray(Image.open(os.path.join(out, fr["file_path"])))
                depth = np.asarray(Image.open(os.path.join(out, f"{state}/{split}/depth/{i:04d}.png")))
                mask = np.load(os.path.join(out, f"{state}/{split}/mask/{i:04d}.npy"), allow_pickle=False)
                assert rgba.shape == (64, 64, 4) and rgba.dtype == np.uint8
                assert depth.shape == (64, 64) and depth.dtype == np.uint16
                assert mask.shape == (64, 64) and mask.dtype == np.uint16
                fg = rgba[..., 3] >= 128
                assert fg.mean() > 0.05 and np.all(depth[~fg] == 0) and np.all(depth[fg] > 0)
                assert np.all(mask[~fg] == 0) and np.all(mask[fg] > 0)
                # OpenGL c2w: the camera looks along -z towards the object centre
                to_obj = np.array(res.info["center"]) - M[:3, 3]
                assert np.dot(-M[:3, 2], to_obj / np.linalg.norm(to_obj)) > 0.999
    gt = load_gt(out)
    assert len(gt.joints) == 6 and not gt.missing
    assert sorted(h.gt_part for h in gt.handles) == list(range(1, 7))  # one true handle per moving part
    for h in gt.handles:  # posed per state with the part: the handle moves with its part
        k = [p.name for p in obj.parts].index(h.part)
        for state in ("start", "end"):
            T = obj.part_transforms(state)[k]
            assert np.allclose(h.states[state].position, T[:3, :3] @ obj.parts[k].handle.position + T[:3, 3])
    trans = json.load(open(os.path.join(out, "gt", "trans.json")))["trans_info"]
    for entry, j in zip(trans, obj.joints):
        kind = {"revolute": "rotate", "prismatic": "translate"}[j.type]
        assert entry["type"] == kind
        conv = math.degrees if j.type == "revolute" else float
        assert math.isclose(entry[kind]["r"], conv(j.state_values["end"]), rel_tol=1e-9)
        assert np.allclose(entry["axis"]["d"], j.axis)
    for state in ("start", "end"):
        for i in range(6):
            assert os.path.isfile(os.path.join(out, "gt", state, f"{state}_dynamic_{i}_rotate.ply"))
    assert os.path.isfile(os.path.join(out, "gt", "asset", "asset.xml"))
    scene = load_scene(out)
    assert scene.state(0).train.regions is not None and len(scene.state(1).test) == 1


def test_handles_can_be_added_to_an_older_capture(multi):
    """A capture written before handles were recorded gets gt/handles.json from the regenerated object;
    a capture whose gt/ the regenerated object does not match is refused."""
    from benchgen.synth import add_gt_handles

    out, _ = multi
    path = os.path.join(out, "gt", "handles.json")
    with open(path) as f:
        written = json.load(f)
    os.remove(path)
    assert add_gt_handles(out) == path
    with open(path) as f:
        assert json.load(f) == written
    info_path = os.path.join(out, "gt", "synth.json")
    with open(info_path) as f:
        info = json.load(f)
    try:
        with open(info_path, "w") as f:
            json.dump({**info, "meta": {**info["meta"], "seed": 2}}, f)
        with pytest.raises(ValueError, match="differs from gt"):
            add_gt_handles(out)
    finally:
        with open(info_path, "w") as f:
            json.dump(info, f, indent=2)


def test_regions_over_segment_parts(multi):
    out, res = multi
    scene = load_scene(out)
    obj = procedural.make("storage_multi", seed=1)
    names = [p.name for p in obj.parts]
    pure, finer = [], []
    for s, state in enumerate(("start", "end")):
        views = scene.state(s).train
        renders = render_asset(res.asset_mjcf, views.cameras, state, names)  # clean scene: written = true poses
        for r, reg in zip(renders, views.regions):
            ids = np.unique(reg[reg > 0])
            for k in ids:
                counts = np.bincount(r.part_ids[reg == k] + 1, minlength=len(names) + 1)
                pure.append(counts.max() / counts.sum())
            finer.append(len(ids) > len(np.unique(r.part_ids[r.part_ids >= 0])))
    assert np.mean(pure) > 0.98
    assert np.mean(finer) > 0.5


def test_depth_noise_grows_with_distance_squared():
    rng = np.random.default_rng(0)
    z_ref, sigma = 2.0, 0.004
    for z, expected in ((z_ref, sigma), (2 * z_ref, 4 * sigma)):
        d = np.full((200, 200), z, np.float32)
        noisy = N.depth_noise(d, sigma, z_ref, rng)
        assert abs((noisy - d).std() / expected - 1) < 0.05
        assert abs((noisy - d).mean()) < 0.05 * expected
    d = np.zeros((10, 10), np.float32)
    assert np.all(N.depth_noise(d, sigma, z_ref, rng) == 0)  # no measurement stays none


def test_edge_dropout_and_mask_jitter():
    rng = np.random.default_rng(0)
    d = np.zeros((40, 40), np.float32)
    d[10:30, 10:30] = 1.0
    d[15:25, 15:25] = 0.8  # a step: an inner edge
    edges = N.depth_edges(d, 0.03)
    out = N.drop_depth(d, NoiseSettings(edge_dropout=1.0), rng)
    assert np.all(out[edges] == 0) and np.all(out[~edges] == d[~edges])
    assert edges[10, 20] and edges[15, 20] and edges[14, 20] and not edges[20, 20]
    a = (d > 0).astype(np.float32)
    sizes = {int(N.jitter_mask(a, 1, np.random.default_rng(s)).sum()) for s in range(20)}
    assert sizes == {18 * 18, 20 * 20, 20 * 20 + 4 * 20}  # eroded, kept, dilated by one pixel (4-connected)


def test_pose_error_magnitude():
    rng = np.random.default_rng(0)
    c2w = np.eye(4)
    angles, shifts = [], []
    for _ in range(500):
        M = N.perturb_pose(c2w, 0.5, 0.01, rng)
        angles.append(math.degrees(math.acos(np.clip((np.trace(M[:3, :3]) - 1) / 2, -1, 1))))
        shifts.append(M[:3, 3])
    assert abs(np.sqrt(np.mean(np.square(angles))) - 0.5) < 0.05
    assert abs(np.std(shifts) - 0.01) < 0.001


def test_realistic_noise_scene(tmp_path, multi):
    out = str(tmp_path / "noisy")
    res = synthesize("storage_multi", out, SynthSettings(views=3, test_views=1, res=64, seed=1, noise="realistic"))
    clean, noisy = load_scene(multi[0]), load_scene(out)
    for s in range(2):
        a, b = clean.state(s).train, noisy.state(s).train
        rot = [math.degrees(math.acos(np.clip((np.trace(ca.c2w[:3, :3].T @ cb.c2w[:3, :3]) - 1) / 2, -1, 1)))
               for ca, cb in zip(a.cameras, b.cameras)]
        assert 0 < max(rot) < 2.0  # written poses are perturbed, slightly
        both = (a.depth > 0) & (b.depth > 0)
        diff = np.abs(a.depth[both] - b.depth[both])
        diag = res.info["diagonal"]
        assert 1e-4 * diag < np.median(diff) < 0.02 * diag
        assert (b.depth == 0).sum() > (a.depth == 0).sum()  # dropout
    # the lighting change: the same camera renders darker in the 'end' lighting
    cam = clean.state(0).train.cameras[0]
    base = RenderSettings(specular=0.0)
    lit = [render_asset(res.asset_mjcf, [cam], "start", settings=N.state_render_settings(base, k, noise_preset("realistic")))[0]
           for k in (0, 1)]
    fg = lit[0].alpha > 0
    assert lit[1].rgb[fg].mean() < 0.95 * lit[0].rgb[fg].mean()


def test_metric_scale_scene_is_consistent(tmp_path):
    import trimesh

    out = str(tmp_path / "big")
    synthesize("drawer", out, SynthSettings(views=4, test_views=0, res=48, scale=2.5))
    scene, gt = load_scene(out), load_gt(out)
    mesh = trimesh.load(gt.mesh_path("end", "whole"), force="mesh")
    diag = float(np.linalg.norm(mesh.extents))
    assert diag > 2.5
    views = scene.state(1).train
    pts = np.concatenate([c.backproject(d)[d > 0] for c, d in zip(views.cameras, views.depth)])[::5]
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    assert dist.mean() < 0.005 * diag


def test_cli(tmp_path):
    from typer.testing import CliRunner

    from gear_twin.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["synth", "--list"])
    assert r.exit_code == 0 and all(n in r.output for n in procedural.NAMES)
    out = str(tmp_path / "cli")
    args = ["synth", "laptop", "-o", out, "--views", "2", "--test-views", "1", "--res", "32", "--material", "dark"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert os.path.isfile(os.path.join(out, "transforms_train_end.json"))
    assert json.load(open(os.path.join(out, "gt", "synth.json")))["meta"]["material"] == "dark"
    assert runner.invoke(app, args).exit_code == 2  # exists, no --overwrite
    assert runner.invoke(app, args + ["--overwrite"]).exit_code == 0
    fine = ["synth", "cabinet_door", "-o", str(tmp_path / "fine"), "--views", "1", "--test-views", "0", "--res", "32",
            "--noise", "realistic", "--set", "noise.depth_sigma=0.01", "--set", "object.open_deg=45"]
    r = runner.invoke(app, fine)
    assert r.exit_code == 0, r.output
    info = json.load(open(os.path.join(tmp_path, "fine", "gt", "synth.json")))
    assert info["noise"]["depth_sigma"] == 0.01 and info["noise"]["edge_dropout"] == NOISE_PRESETS["realistic"].edge_dropout
    assert math.isclose(info["joints"][0]["state_values"]["end"], math.radians(45))
    assert runner.invoke(app, fine[:4] + ["--set", "noise.bogus=1"]).exit_code == 2
    assert runner.invoke(app, ["synth", "spaceship", "-o", str(tmp_path / "x")]).exit_code == 2
    assert runner.invoke(app, ["synth", "laptop", "-o", str(tmp_path / "y"), "--noise", "loud"]).exit_code == 2


@pytest.mark.slow
def test_cli_defaults_under_60s(tmp_path):
    import subprocess
    import sys
    import time

    t = time.perf_counter()
    exe = os.path.join(os.path.dirname(sys.executable), "gear-twin")
    subprocess.run([exe, "synth", "cabinet_door", "-o", str(tmp_path / "x")], check=True,
                   env={**os.environ, "MUJOCO_GL": "egl"})
    assert time.perf_counter() - t < 60


def test_deterministic_with_seed(tmp_path):
    s = SynthSettings(views=2, test_views=0, res=32, seed=4, noise="realistic", regions=True)
    a, b = (load_scene(synthesize("drawer", str(tmp_path / k), s).out_dir) for k in "ab")
    c = load_scene(synthesize("drawer", str(tmp_path / "c"), SynthSettings(views=2, test_views=0, res=32, seed=5)).out_dir)
    for s_ in range(2):
        x, y = a.state(s_).train, b.state(s_).train
        assert np.array_equal(x.depth, y.depth) and np.array_equal(x.rgb, y.rgb) and np.array_equal(x.regions, y.regions)
        assert all(np.array_equal(p.c2w, q.c2w) for p, q in zip(x.cameras, y.cameras))
        assert not np.allclose(x.cameras[0].c2w, c.state(s_).train.cameras[0].c2w)
