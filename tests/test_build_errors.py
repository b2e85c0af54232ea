"""`gear-twin build` on bad input: one clear message, exit code 2, nothing existing overwritten, nothing
half-written — and the capture is rejected before any reconstruction starts."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from _build_helpers import CUT, copy_scene, leftovers, tiny_scene, tree_snapshot

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return tiny_scene(tmp_path_factory)


@pytest.fixture
def existing_out(tmp_path):
    """An output folder that already holds a user's files (must survive every failed build)."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "asset.urdf").write_text("<robot name='previous'/>")
    (out / "notes.txt").write_text("keep me")
    return out


@pytest.fixture
def no_heavy_work(monkeypatch):
    """Reconstruction must not start for input errors: calling it fails the test."""
    import gear_twin.build

    def boom(*a, **k):
        raise AssertionError("reconstruction started before the input was validated")

    monkeypatch.setattr(gear_twin.build, "reconstruct", boom)


def run(args):
    from gear_twin.cli import app

    return CliRunner().invoke(app, ["build", *map(str, args)])


def assert_input_error(res, *needles: str):
    """Exit code 2, exactly one 'error:' line mentioning every needle, no traceback."""
    out = res.output
    assert res.exit_code == 2, out
    assert out.count("error:") == 1, out
    assert "Traceback" not in out, out
    for n in needles:
        assert n.lower() in out.lower(), (n, out)


def build_bad(scene_dir, existing_out, *extra):
    """Build into an existing folder with --overwrite: an error must leave it exactly as it was."""
    before = tree_snapshot(existing_out)
    res = run([scene_dir, "-o", existing_out / "asset.urdf", "--overwrite", *extra])
    assert tree_snapshot(existing_out) == before
    assert leftovers(existing_out.parent) == []
    return res


def _json(path):
    with open(path) as f:
        return json.load(f)


def test_missing_transforms_json(scene, tmp_path, existing_out, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    os.remove(s / "transforms_train_end.json")
    assert_input_error(build_bad(s, existing_out), "transforms_train_end.json", "missing")


def test_corrupt_transforms_json(scene, tmp_path, existing_out, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    (s / "transforms_train_start.json").write_text('{"camera_angle_x": 0.8, "frames": [')
    assert_input_error(build_bad(s, existing_out), "transforms_train_start.json", "corrupt json")


def test_missing_depth(scene, tmp_path, existing_out, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    frame = _json(s / "transforms_train_end.json")["frames"][3]["file_path"]
    depth = (s / frame).parent.parent / "depth" / (os.path.splitext(os.path.basename(frame))[0] + ".png")
    os.remove(depth)
    assert_input_error(build_bad(s, existing_out), "depth")


def test_image_depth_size_mismatch(scene, tmp_path, existing_out, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    frame = _json(s / "transforms_train_start.json")["frames"][0]["file_path"]
    depth = (s / frame).parent.parent / "depth" / (os.path.splitext(os.path.basename(frame))[0] + ".png")
    with Image.open(depth) as im:
        im.resize((im.width // 2, im.height // 2)).save(depth)
    assert_input_error(build_bad(s, existing_out), "depth")


def test_non_rigid_cameras(scene, tmp_path, existing_out, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    meta = _json(s / "transforms_train_start.json")
    T = np.asarray(meta["frames"][2]["transform_matrix"])
    T[:3, :3] *= 1.5  # a scaled "rotation"
    meta["frames"][2]["transform_matrix"] = T.tolist()
    (s / "transforms_train_start.json").write_text(json.dumps(meta))
    assert_input_error(build_bad(s, existing_out), "non-rigid camera", "frame 2")


def test_empty_foreground(scene, tmp_path, existing_out, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    frame = _json(s / "transforms_train_end.json")["frames"][1]["file_path"]
    path = s / frame if (s / frame).suffix == ".png" else s / (frame + ".png")
    rgba = np.array(Image.open(path))
    rgba[..., 3] = 0
    Image.fromarray(rgba).save(path)
    assert_input_error(build_bad(s, existing_out), "empty foreground")


def test_no_motion_between_states(tmp_path_factory, existing_out, no_heavy_work):
    static = tiny_scene(tmp_path_factory, static=True)
    assert_input_error(build_bad(static, existing_out), "no motion")


@pytest.mark.parametrize("where", ["under_file", "proc"])
def test_unwritable_output(scene, tmp_path, where, no_heavy_work):
    if where == "under_file":
        (tmp_path / "a_file").write_text("x")
        out = tmp_path / "a_file" / "out" / "asset.urdf"
    else:
        out = "/proc/gear_twin_build_test/out/asset.urdf"
    res = run([scene, "-o", out])
    assert_input_error(res, "cannot write")
    assert not os.path.exists(os.path.dirname(str(out)))


def test_existing_output_needs_overwrite(scene, existing_out, no_heavy_work):
    before = tree_snapshot(existing_out)
    res = run([scene, "-o", existing_out / "asset.urdf"])
    assert_input_error(res, "--overwrite")
    assert tree_snapshot(existing_out) == before


@pytest.mark.parametrize("flags,needle", [
    (["--set", "em.no_such_field=1"], "no_such_field"),
    (["--set", "em.iterations"], "section.field=value"),
    (["--preset", "no_such_preset"], "unknown preset"),
    (["--num-parts", "0"], "--num-parts"),
    (["--device", "tpu"], "--device"),
])
def test_bad_flags(scene, existing_out, flags, needle, no_heavy_work):
    assert_input_error(build_bad(scene, existing_out, *flags), needle)


def test_interrupt_leaves_nothing(scene, tmp_path, monkeypatch):
    """Ctrl-C midway (inside reconstruction, after it wrote files): no output folder, no partial
    leftovers; an existing folder (with --overwrite) is untouched."""
    import gear_twin.build

    seen = {}

    def interrupted(scene, settings, num_parts=None, out_dir=None, progress=None):
        os.makedirs(os.path.join(out_dir, "renders"), exist_ok=True)
        with open(os.path.join(out_dir, "renders", "half.png"), "wb") as f:
            f.write(b"half-written")
        seen["out_dir"] = out_dir
        raise KeyboardInterrupt

    monkeypatch.setattr(gear_twin.build, "reconstruct", interrupted)
    fresh = tmp_path / "fresh"
    res = run([scene, "-o", fresh / "asset.urdf"])
    assert res.exit_code == 130, res.output
    assert "interrupted" in res.output
    assert seen["out_dir"].startswith(str(tmp_path)) and not os.path.exists(seen["out_dir"])
    assert not fresh.exists() and leftovers(tmp_path) == []

    old = tmp_path / "old"
    old.mkdir()
    (old / "asset.urdf").write_text("previous")
    res = run([scene, "-o", old / "asset.urdf", "--overwrite"])
    assert res.exit_code == 130
    assert tree_snapshot(old) == {"asset.urdf": b"previous"} and leftovers(tmp_path) == []


def test_view_without_viser_gives_install_hint(tmp_path, monkeypatch):
    import sys

    from gear_twin.cli import app

    urdf = tmp_path / "asset.urdf"
    urdf.write_text("<robot name='a'><link name='base'/></robot>")
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser -> ImportError
    res = CliRunner().invoke(app, ["view", str(urdf)])
    assert res.exit_code == 2 and "pip install 'gear-twin[viz]'" in res.output, res.output
    res = CliRunner().invoke(app, ["view", str(tmp_path / "missing.urdf")])
    assert res.exit_code == 2 and "no URDF" in res.output, res.output


def test_output_must_not_hold_the_capture(scene, tmp_path, no_heavy_work):
    s = copy_scene(scene, tmp_path / "cap")
    before = tree_snapshot(s)
    res = run([s, "-o", tmp_path / "asset.urdf", "--overwrite"])  # OUT = tmp_path, which holds the capture
    assert_input_error(res, "holds the capture")
    assert tree_snapshot(s) == before


def test_num_parts_larger_than_what_moves(scene, existing_out):
    """One door moves; asking for 4 movable parts stops after the coarse init with NumPartsError."""
    res = build_bad(scene, existing_out, "--num-parts", "4", "--preset", "fast", *CUT)
    assert_input_error(res, "--num-parts 4", "move")


def test_device_cuda(scene, existing_out, monkeypatch, no_heavy_work):
    """--device cuda: refused (exit 2) without a CUDA device; with one, stages that take a device get it
    and the others are recorded as running on the CPU."""
    import torch

    from gear_twin.build import resolve_settings

    if not torch.cuda.is_available():
        assert_input_error(build_bad(scene, existing_out, "--device", "cuda"), "no CUDA device")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    eff = resolve_settings("fast", [], None, None, "cuda")
    assert eff.pipeline.recon.device == "cuda"
    assert eff.run["notes"] and "em" in eff.run["notes"][0]
    assert resolve_settings("fast", [], None, None, "cpu").run["notes"] == []


def test_output_must_not_be_the_current_folder(scene, tmp_path, monkeypatch, no_heavy_work):
    """`-o asset.urdf --overwrite` would replace the whole current folder: refused."""
    (tmp_path / "mine.txt").write_text("keep")
    monkeypatch.chdir(tmp_path)
    assert_input_error(run([scene, "-o", "asset.urdf", "--overwrite"]), "current folder")
    assert (tmp_path / "mine.txt").read_text() == "keep"
