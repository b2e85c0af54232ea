"""examples/: each script runs headless on a ground-truth export (quick) and on a built asset (slow suite,
GEAR_TWIN_BUILT_DOOR / GEAR_TWIN_BUILT_DRAWER name the asset folders), saves its images, prints one last line
with the result and returns 0 only on success."""
from __future__ import annotations

import importlib.util
import math
import os

import pytest

pytest.importorskip("gymnasium")  # the envs extra
pytest.importorskip("imageio")

from test_envs import built, export_gt  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def example(name: str):
    """Import examples/<name>.py as a module (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", os.path.join(ROOT, "examples", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(name: str, argv: list[str], capsys) -> tuple[int, str]:
    rc = example(name).main(argv)
    lines = capsys.readouterr().out.strip().splitlines()
    return rc, lines[-1]


@pytest.fixture(scope="module")
def gt(tmp_path_factory):
    root = tmp_path_factory.mktemp("gt_examples")
    return {f: export_gt(f, os.path.join(root, f)) for f in ("cabinet_door", "drawer")}


def check_door(asset: str, out: str, capsys) -> None:
    rc, last = run("open_door_mujoco", [asset, "--out", out, "--every", "25"], capsys)
    assert rc == 0 and last.endswith("SUCCESS"), last
    angle = float(last.split(" at ")[1].split(" deg")[0])
    assert abs(angle - 60.0) <= 5.0 and float(last.split("after ")[1].split(" s")[0]) <= 10.0
    assert all(os.path.isfile(os.path.join(out, f"open_door_mujoco.{ext}")) for ext in ("png", "gif"))


def check_drawer(asset: str, out: str, capsys) -> None:
    rc, last = run("pull_drawer_pybullet", [asset, "--out", out], capsys)
    assert rc == 0 and last.endswith("SUCCESS"), last
    share = float(last.split("(")[1].split("%")[0])
    assert share >= 80.0
    assert os.path.isfile(os.path.join(out, "pull_drawer_pybullet.png"))


def test_open_door_mujoco_on_gt(gt, tmp_path, capsys):
    check_door(gt["cabinet_door"], str(tmp_path), capsys)


def test_open_door_fails_when_it_cannot_reach_the_angle(gt, tmp_path, capsys):
    rc, last = run("open_door_mujoco", [gt["cabinet_door"], "--out", str(tmp_path), "--angle", "60", "--time", "0.5"],
                   capsys)
    assert rc == 1 and last.endswith("FAIL")


def test_pull_drawer_pybullet_on_gt(gt, tmp_path, capsys):
    check_drawer(gt["drawer"], str(tmp_path), capsys)


def test_pull_drawer_fails_on_an_asset_without_a_drawer(gt, tmp_path, capsys):
    rc, last = run("pull_drawer_pybullet", [gt["cabinet_door"], "--out", str(tmp_path)], capsys)
    assert rc == 1 and last.endswith("FAIL")


def test_random_policy_gym(gt, tmp_path, capsys):
    rc, last = run("random_policy_gym", [gt["drawer"], "--episodes", "2", "--steps", "15", "--out", str(tmp_path)], capsys)
    assert rc == 0 and last.startswith("random_policy_gym: 2 episodes") and last.endswith("SUCCESS"), last
    assert os.path.isfile(os.path.join(tmp_path, "random_policy_gym.png"))


def test_load_and_inspect(gt, tmp_path, capsys):
    rc, last = run("load_and_inspect", [gt["cabinet_door"], "--out", str(tmp_path)], capsys)
    assert rc == 0 and last.endswith("SUCCESS"), last
    mj, pb = (float(last.split(name + " ")[1].split(",")[0].split(" ")[0]) for name in ("MuJoCo", "PyBullet"))
    assert mj > 0.01 and pb > 0.01 and math.isclose(mj, pb, rel_tol=0.5)


@pytest.mark.slow
def test_examples_on_built_assets(tmp_path, capsys):
    check_door(built("GEAR_TWIN_BUILT_DOOR"), str(tmp_path), capsys)
    check_drawer(built("GEAR_TWIN_BUILT_DRAWER"), str(tmp_path), capsys)
