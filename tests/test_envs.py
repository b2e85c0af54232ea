"""twin.envs: the GearTwin/Articulate-v0 environment, its gripper, grasp lock and scripted opener, and the
`gear-twin bench env` tables; on ground-truth exports of the procedural cabinet_door and drawer (quick), and
on built assets in the slow suite (GEAR_TWIN_BUILT_DOOR / GEAR_TWIN_BUILT_DRAWER: asset folders)."""
from __future__ import annotations

import os

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")  # the envs extra


def export_gt(family: str, out: str) -> str:
    """Export the true model of a procedural family (collision 'components': the handle is its own hull)."""
    from benchgen.procedural import make
    from twin.export import export
    from twin.settings import ExportSettings

    export(make(family), out, ExportSettings(collision="components"))
    return out


@pytest.fixture(scope="session")
def gt_assets(tmp_path_factory):
    root = tmp_path_factory.mktemp("gt_assets")
    return {f: export_gt(f, os.path.join(root, f)) for f in ("cabinet_door", "drawer")}


def built(var: str) -> str:
    path = os.environ.get(var, "")
    if not os.path.isfile(os.path.join(path, "asset.xml")):
        pytest.skip(f"{var} does not name a built asset folder")
    return path


def test_import_twin_stays_light():
    import subprocess
    import sys

    code = "import sys, twin, twin.sim; print('gymnasium' in sys.modules, 'twin.envs' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split()[-2:] == ["False", "False"]


def test_registered_and_check_env(gt_assets):
    from gymnasium.utils.env_checker import check_env

    import twin.envs

    assert twin.envs.ENV_ID in gymnasium.registry
    env = gymnasium.make(twin.envs.ENV_ID, asset=gt_assets["cabinet_door"])
    assert env.spec.max_episode_steps == twin.envs.DEFAULT_MAX_STEPS
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs["joint_mask"].tolist() == [1.0] and obs["target_joint"].tolist() == [1.0]
    assert info["joint"] == "door_hinge" and not info["success"]


def test_gripper_composes_into_the_asset_scene(gt_assets):
    from twin.envs.scene import load_scene

    sc = load_scene(gt_assets["drawer"])
    m = sc.model
    names = [m.body(i).name for i in range(1, m.nbody)]
    assert names[-4:] == ["gt_mocap", "gt_hand", "gt_finger_l", "gt_finger_r"] and "drawer" in names
    assert all(m.body_mass[i] > 0 for i in range(1, m.nbody))  # every body has an inertial
    assert [j.name for j in sc.joints] == ["drawer_slide"] and sc.joints[0].slide
    assert m.nkey == 4 and m.key("open").qpos[0] == pytest.approx(sc.joints[0].open_q)
    assert m.actuator(sc.actuator).name == "gt_grip" and m.nmocap == 1


def test_seeded_reset_is_deterministic_and_spawns_in_front_of_the_handle(gt_assets):
    from twin.envs import ArticulateEnv

    a, b = ArticulateEnv(asset=gt_assets["drawer"]), ArticulateEnv(asset=gt_assets["drawer"])
    oa, ob = a.reset(seed=7)[0], b.reset(seed=7)[0]
    assert all(np.array_equal(oa[k], ob[k]) for k in oa)
    oc = a.reset(seed=8)[0]
    assert not np.allclose(oa["gripper_pos"], oc["gripper_pos"])
    rot = a.data.site_xmat[a.joint.site].reshape(3, 3)
    offset = oc["gripper_pos"] - oc["handle_pos"][0]
    assert -offset @ rot[:, 2] == pytest.approx(a.settings.spawn_distance, abs=2 * a.settings.spawn_jitter)
    assert oc["finger_opening"][0] > 0.05  # spawned open


def test_actions_are_bounded_moves_of_the_hand_target(gt_assets):
    from twin.envs import ArticulateEnv

    env = ArticulateEnv(asset=gt_assets["cabinet_door"])
    env.reset(seed=0)
    start = env.data.mocap_pos[env.scene.mocap].copy()
    env.step(np.array([5.0, 0.0, 0.0, 0.0, -1.0]))  # clipped to 1
    moved = env.data.mocap_pos[env.scene.mocap] - start
    assert moved[0] == pytest.approx(env.settings.max_dpos) and abs(moved[1]) < 1e-12
    env.step(np.array([0.0, 0.0, 0.0, 1.0, -1.0]))
    assert env.yaw == pytest.approx(env.settings.max_dyaw)
    for _ in range(40):  # the target may not run far ahead of the hand
        env.step(np.array([0.0, 0.0, 1.0, 0.0, -1.0]))
    lead = np.linalg.norm(env.data.mocap_pos[env.scene.mocap] - env.data.site_xpos[env.scene.tcp])
    assert lead <= np.sqrt(3) * env.settings.max_lead + 1e-9


@pytest.mark.parametrize("family,target", [("cabinet_door", "open"), ("drawer", 0.8), ("cabinet_door", "closed")])
def test_scripted_opener_reaches_the_target(gt_assets, family, target):
    from twin.envs import ArticulateEnv
    from twin.envs.opener import run_opener

    env = ArticulateEnv(asset=gt_assets[family], target=target)
    ok, info, steps = run_opener(env, seed=1, max_steps=500)
    assert ok and info["success"] and info["grasped"] and steps < 500
    span = env.joint.hi - env.joint.lo
    assert abs(info["q"] - env.target_q) <= env.settings.success_tol * span


def test_the_opener_goes_in_deeper_when_its_fingers_close_on_nothing(gt_assets, tmp_path):
    """A handle site 3.5 cm in front of the handle (a reconstructed site off its hull): the first close holds
    nothing, and the opener opens and inserts again, deeper, until it holds the handle."""
    import shutil

    import mujoco
    from lxml import etree
    from twin.envs import ArticulateEnv
    from twin.envs.opener import run_opener
    from twin.envs.settings import OpenerSettings

    folder = shutil.copytree(gt_assets["drawer"], tmp_path / "drawer")
    model = mujoco.MjModel.from_xml_path(str(folder / "asset.xml"))
    tree = etree.parse(str(folder / "asset.xml"))
    for site in tree.iter("site"):
        if site.get("name", "").endswith("_handle"):
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.site(site.get("name")).quat)
            pos = model.site(site.get("name")).pos - 0.035 * R.reshape(3, 3)[:, 2]  # back along the approach
            site.set("pos", " ".join(f"{x:.6f}" for x in pos))
    tree.write(str(folder / "asset.xml"))
    env = ArticulateEnv(asset=str(folder), target=0.8)
    ok, info, _ = run_opener(env, seed=1, max_steps=500, settings=OpenerSettings(regrasps=0))
    assert not ok and not info["grasped"]
    ok, info, _ = run_opener(env, seed=1, max_steps=500)
    assert ok and info["grasped"]


def test_grasp_lock_needs_both_pads_on_a_part(gt_assets):
    from twin.envs import ArticulateEnv

    env = ArticulateEnv(asset=gt_assets["drawer"])
    env.reset(seed=0)
    for _ in range(20):  # close the fingers in free space: nothing to hold
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.0, 0.0, 1.0]))
    assert not info["grasped"] and env.data.qpos[env.joint.qpos_adr] == pytest.approx(0.0, abs=1e-4)


def test_make_vec_and_assets_list(gt_assets):
    import twin.envs

    envs = gymnasium.make_vec(twin.envs.ENV_ID, num_envs=2, vectorization_mode="sync", asset=gt_assets["drawer"])
    obs, _ = envs.reset(seed=0)
    assert obs["gripper_pos"].shape == (2, 3) and obs["handle_pos"].shape == (2, 1, 3)
    _, reward, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert reward.shape == (2,) and not terminated.any()
    envs.close()
    env = twin.envs.ArticulateEnv(assets=list(gt_assets.values()))
    drawn = {env.reset(seed=s)[1]["joint"] for s in range(8)}
    assert drawn == {"door_hinge", "drawer_slide"}


def test_rgb_array_render(gt_assets):
    from twin.envs import ArticulateEnv

    env = ArticulateEnv(asset=gt_assets["cabinet_door"], render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    h, w = env.settings.render_size
    assert img.shape == (h, w, 3) and img.dtype == np.uint8 and img.std() > 5
    env.close()


def test_bench_tables(gt_assets):
    from gear_twin.bench.env import expand, open_all, opener_table, rate_table, step_rate

    assert expand([os.path.dirname(gt_assets["drawer"])]) == sorted(gt_assets.values())
    rate = step_rate(gt_assets["drawer"], steps=50)
    assert rate.steps == 50 and rate.steps_per_s > 0
    assert "| drawer | no | 50 |" in "\n".join(rate_table([rate], None))
    rows = open_all([gt_assets["drawer"]])
    table = opener_table(rows)
    assert rows[0].success and table[-1] == "success: 1 of 1"


def test_bench_env_command(gt_assets):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "gear_twin", "bench", "env", gt_assets["drawer"], "--steps", "30", "--render-steps", "2"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    assert "| drawer | no | 30 |" in out and "| drawer | yes | 2 |" in out and out.startswith("one core (cpu ")
    out = subprocess.run(cmd[:5] + [gt_assets["cabinet_door"], "--policy"], capture_output=True, text=True,
                         check=True).stdout
    assert "| cabinet_door | door_hinge | hinge |" in out and out.strip().endswith("success: 1 of 1")


@pytest.mark.slow
def test_check_env_and_opener_on_a_built_cabinet_door():
    from gymnasium.utils.env_checker import check_env

    import twin.envs
    from twin.envs.opener import run_opener

    env = gymnasium.make(twin.envs.ENV_ID, asset=built("GEAR_TWIN_BUILT_DOOR"), render_mode="rgb_array")
    check_env(env.unwrapped)
    ok, info, _ = run_opener(env, seed=0)
    assert ok, info


def test_the_opener_narrows_its_fingers_where_a_pad_would_land_on_the_worktop(tmp_path):
    """A recessed grip 2.3 cm under the top edge of a counter's drawer (dev seed 6): fingers opened half the
    grip's width plus the margin put the upper pad on the rail under the worktop, and the grasp never locked.
    The opener narrows them until both pads land on the drawer, and pulls it open."""
    from benchgen.families import make_random
    from twin.envs import ArticulateEnv
    from twin.envs.opener import HandleOpener, run_opener
    from twin.export import export
    from twin.settings import ExportSettings

    folder = str(tmp_path / "counter")
    export(make_random(6, "counter"), folder, ExportSettings(collision="components"))
    env = ArticulateEnv(asset=folder, joint="u2_drawer_slide", target="open")
    env.reset(seed=0)
    policy = HandleOpener(env)
    assert env.joint.half[0] <= policy.pad_clearance() < env.joint.half[0] + policy.s.finger_margin
    ok, info, _ = run_opener(env, seed=0)
    assert ok and info["grasped"]
