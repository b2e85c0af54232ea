"""Interaction-grade assets (issue 15, joints / names / MJCF / URDF / dynamics): q = 0 closed, headroom,
names by role, an MJCF that composes with a user's model, dynamics by one rule in SI units stated in the
README, handle sites and links, ``twin.sim.load_pybullet``, and the interaction-dynamics checks."""
from __future__ import annotations

import dataclasses
import os
import re

import mujoco
import numpy as np
import pytest

from benchgen import procedural
from sim_checks.stdio import capture_fds
from twin.export import export
from twin.naming import apply_names, rename, role_names
from twin.settings import ExportSettings

FAST = ExportSettings(collision="components")


def observed_span(obj):
    """``obj`` with every range cut to the observed span [0, open], as a reconstruction gives it."""
    joints = tuple(dataclasses.replace(j, limits=(0.0, max(j.state_values.values()))) for j in obj.joints)
    return dataclasses.replace(obj, joints=joints)


@pytest.fixture(scope="module")
def assets(tmp_path_factory):
    """name -> (object, AssetPaths) for a door, a drawer and a fridge, exported with observed-span ranges."""
    root = tmp_path_factory.mktemp("interaction")
    out = {}
    for name in ("cabinet_door", "drawer", "fridge"):
        obj = observed_span(procedural.make(name, seed=0))
        out[name] = (obj, export(obj, str(root / name), FAST))
    return out


@pytest.mark.parametrize("name,expected", [
    ("drawer", ("base", "drawer_1")), ("laptop", ("base", "lid")), ("oven", ("base", "door_bottom")),
    ("fridge", ("base", "door_top_right", "door_bottom_right")), ("box_flip", ("base", "lid")),
    ("drawers_flush", ("base", "drawer_3", "drawer_2", "drawer_1"))])
def test_names_by_role_and_place(name, expected):
    assert role_names(procedural.make(name, seed=0)) == expected


def test_door_side_is_the_hinge_edge_seen_from_the_front():
    for seed in range(4):
        obj = procedural.make("cabinet_door", seed=seed)
        right = obj.joints[0].origin[0] > obj.parts[1].mesh.centroid[0]  # the front faces -y: right is +x
        assert role_names(obj)[1] == ("door_right" if right else "door_left")


def test_export_names_renames_parts_and_joints(tmp_path):
    obj = procedural.make("drawer", seed=0)
    obj = dataclasses.replace(obj, meta={**obj.meta, "result_links": {"dynamic_1": "drawer"}})
    paths = export(obj, str(tmp_path / "a"), dataclasses.replace(FAST, names="dynamic_1:top_drawer"))
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    assert model.body("top_drawer").id > 0 and model.joint("top_drawer_joint").id == 0
    assert model.site("top_drawer_handle").bodyid == model.body("top_drawer").id
    assert paths.report.meta["result_links"] == {"dynamic_1": "top_drawer"}
    with pytest.raises(ValueError, match="no part called 'lid'.*parts: base, drawer"):
        apply_names(obj, "lid:top")
    with pytest.raises(ValueError, match="old:new"):
        apply_names(obj, "drawer=top")


def test_q0_is_closed_with_keyframes_and_headroom(assets):
    """mj_resetData gives the closed object; keyframes closed / open / start / end; every range starts at
    the closed state and has headroom beyond the observed opening, recorded with what set it."""
    for name, (obj, paths) in assets.items():
        model = mujoco.MjModel.from_xml_path(paths.scene_xml)
        assert [model.key(k).name for k in range(model.nkey)] == ["closed", "open", "start", "end"]
        assert np.allclose(model.qpos0, 0.0) and np.allclose(model.key("closed").qpos, 0.0)
        for j in obj.joints:
            q_open = max(j.state_values.values())
            jid = model.joint(j.name).id
            assert model.key("open").qpos[model.jnt_qposadr[jid]] == pytest.approx(q_open)
            lo, hi = model.jnt_range[jid]
            rec = paths.report.joints[j.name]
            assert lo == 0.0 and hi > q_open + 1e-3, (name, j.name, hi, q_open)
            assert rec.headroom == pytest.approx(hi - q_open, abs=1e-6) and rec.headroom_source
        if name == "drawer":  # until only drawer_keep of its depth is left inside the carcass
            rec = paths.report.joints["drawer_slide"]
            assert rec.headroom_source.startswith("carcass")
        if name == "cabinet_door":  # hinged on its outer corner, the door folds back flat against the side
            assert paths.report.joints["door_hinge"].headroom_source == "cap (180 deg)"


def test_hinge_sweep_stops_at_a_neighbour(tmp_path):
    """A block beside the cabinet stops the door at ~97 degrees: the limit is set a step and the margin short."""
    import trimesh

    from twin.model import ArticulatedObject, Joint, Part

    carcass = trimesh.creation.box(bounds=[[-0.5, 0.0, 0.0], [0.5, 0.5, 1.0]])
    block = trimesh.creation.box(bounds=[[0.56, -0.6, 0.0], [0.9, 0.0, 1.0]])
    door = trimesh.creation.box(bounds=[[-0.49, -0.03, 0.01], [0.49, -0.01, 0.99]])
    j = Joint("door_joint", "revolute", 0, 1, np.array([0.0, 0.0, 1.0]), np.array([0.5, -0.02, 0.0]),
              (0.0, np.radians(60)), {"start": 0.0, "end": np.radians(60)})
    obj = ArticulatedObject("blocked", (Part("base", trimesh.util.concatenate([carcass, block])), Part("door", door)), (j,))
    rec = export(obj, str(tmp_path / "a"), FAST).report.joints["door_joint"]
    assert rec.headroom_source.startswith("contact with base at")
    contact = float(re.search(r"at (\d+) deg", rec.headroom_source).group(1))
    assert 94 <= contact <= 100 and np.degrees(rec.limits[1]) == pytest.approx(contact - 1 - 3, abs=0.01)


def test_a_model_with_its_own_range_keeps_it(tmp_path):
    obj = procedural.make("cabinet_door", seed=0)
    paths = export(obj, str(tmp_path / "a"), FAST)
    assert paths.report.joints["door_hinge"].limits == pytest.approx(obj.joints[0].limits)
    assert paths.report.joints["door_hinge"].headroom_source == "model"


def _user_model(folder: str, include: str) -> str:
    """A user's own model in ``folder``: the asset's scene included, a free body with no inertial and a
    hinge whose range is in MuJoCo's default degrees."""
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, "mine.xml")
    with open(path, "w") as f:
        f.write(f'<mujoco><include file="{include}"/><worldbody>'
                '<body name="my_box" pos="0 0 2"><freejoint/><geom type="box" size="0.05 0.05 0.05"/></body>'
                '<body name="my_arm" pos="1 1 0"><joint name="my_hinge" range="0 90"/>'
                '<geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.3"/></body></worldbody></mujoco>')
    return path


def test_the_mjcf_composes_with_a_users_model(assets, tmp_path):
    """A free body without an inertial and a degrees hinge compile beside the included scene (no model-wide
    inertiafromgeom or angle), from another folder, with a relative or an absolute include."""
    _, paths = assets["cabinet_door"]
    scene = os.path.abspath(paths.scene_xml)
    for folder, include in ((tmp_path / "abs", scene), (tmp_path / "rel", os.path.relpath(scene, tmp_path / "rel"))):
        model = mujoco.MjModel.from_xml_path(_user_model(str(folder), include))
        assert model.body_mass[model.body("my_box").id] > 0  # inertia from its geom, as MuJoCo does by default
        assert model.jnt_range[model.joint("my_hinge").id][1] == pytest.approx(np.pi / 2)  # degrees stay degrees
        assert model.jnt_range[model.joint("door_hinge").id][1] > 1.5  # the asset's own ranges are right too
        assert model.site("door_handle").id >= 0 and model.nkey == 4
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("open").id)  # short keyframes pad the user's qpos
        mujoco.mj_step(model, data, nstep=10)
        assert np.isfinite(data.qpos).all()


def test_scene_loads_from_any_working_folder(assets, tmp_path):
    _, paths = assets["drawer"]
    here = os.getcwd()
    try:
        os.chdir(tmp_path)
        model, out = _compile(os.path.relpath(paths.scene_xml, tmp_path))
    finally:
        os.chdir(here)
    assert model.nmesh > 0 and "warning" not in out.lower()


def _compile(path):
    with capture_fds() as cap:
        model = mujoco.MjModel.from_xml_path(path)
    return model, cap.text


def test_handle_site_and_link_mark_the_grasp(assets):
    """The MJCF site ``<part>_handle`` and the URDF fixed link of the same name carry the grasp frame: z =
    approach, x = the closing axis, at the model's handle; the README and the report list it."""
    import pybullet as pb

    from twin.sim import load_pybullet

    obj, paths = assets["cabinet_door"]
    h = obj.parts[1].handle
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    s = model.site("door_handle").id
    np.testing.assert_allclose(data.site_xpos[s], h.position, atol=1e-6)
    np.testing.assert_allclose(data.site_xmat[s].reshape(3, 3)[:, 2], h.approach, atol=1e-6)
    np.testing.assert_allclose(data.site_xmat[s].reshape(3, 3)[:, 0], h.axis, atol=1e-6)
    assert model.site_size[s][0] == pytest.approx(h.width / 2)
    with capture_fds():
        cid = pb.connect(pb.DIRECT)
    try:
        body = load_pybullet(paths.urdf, cid)
        links = {pb.getJointInfo(body, i, physicsClientId=cid)[12].decode(): i
                 for i in range(pb.getNumJoints(body, physicsClientId=cid))}
        st = pb.getLinkState(body, links["door_handle"], computeForwardKinematics=True, physicsClientId=cid)
        np.testing.assert_allclose(st[4], h.position, atol=1e-5)
        R = np.asarray(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        np.testing.assert_allclose(R[:, 2], h.approach, atol=1e-5)
    finally:
        pb.disconnect(cid)
    assert "door_handle" in paths.report.handles and "`door_handle`" in open(paths.readme).read()


def test_readme_states_the_dynamics_rule_with_the_numbers_the_model_carries(assets):
    _, paths = assets["drawer"]
    text = open(paths.readme).read()
    assert "metres, kilograms, seconds" in text and "q = 0 is closed" in text and "load_pybullet" in text
    assert "damping = I / 0.5 s" in text and "scene units" not in text
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    dyn = text[text.index("## Dynamics"):text.index("## Handles")]
    row = next(ln for ln in dyn.splitlines() if ln.startswith("| `drawer_slide` | "))
    cells = [c.strip() for c in row.strip("|").split("|")]
    damping, friction = float(cells[4]), float(cells[5])
    assert damping == pytest.approx(model.dof_damping[0], rel=1e-3)
    assert friction == pytest.approx(model.dof_frictionloss[0], rel=1e-3)
    assert float(re.search(r'friction="([0-9.e-]+)"', open(paths.urdf).read()).group(1)) == pytest.approx(friction, rel=1e-3)
    assert "<lateral_friction" in open(paths.urdf).read()


def test_load_pybullet_frees_the_joints(assets):
    """PyBullet's default motors would stop a 2 rad/s spin in under 0.1 s; through load_pybullet the door
    slows by its damping (time constant 0.5 s) and friction only."""
    import pybullet as pb

    from twin.sim import load_pybullet

    _, paths = assets["cabinet_door"]
    with capture_fds():
        cid = pb.connect(pb.DIRECT)
    try:
        def spin(body) -> float:
            pb.resetJointState(body, 0, 0.3, 2.0, physicsClientId=cid)
            for _ in range(24):  # 0.1 s
                pb.stepSimulation(physicsClientId=cid)
            speed = pb.getJointState(body, 0, physicsClientId=cid)[1]
            pb.removeBody(body, physicsClientId=cid)
            return speed

        assert abs(spin(pb.loadURDF(paths.urdf, useFixedBase=True, physicsClientId=cid))) < 0.1  # the default motor
        assert 1.3 < spin(load_pybullet(paths.urdf, cid)) < 1.9  # ~2 e^(-0.1 / 0.5), less a little friction
    finally:
        pb.disconnect(cid)


def test_interaction_checks_pass_and_catch_a_buried_handle(assets, tmp_path):
    """Handle reach, push agreement (<= 25%) and rest stability pass on the exports; a site moved behind
    the carcass wall is reached through the base and fails."""
    from sim_checks import validate

    for name, (obj, paths) in assets.items():
        rows = [c for c in validate(paths).checks if c.group == "interaction" and
                c.name.split("/")[0] in ("handle", "push", "rest")]
        assert len([c for c in rows if c.name.startswith("push/")]) == len(obj.joints)
        assert all(c.passed for c in rows), [f"{c.name}: {c.detail}" for c in rows if not c.passed]
    obj, paths = assets["cabinet_door"]
    text = open(paths.mjcf).read()
    lo, hi = obj.parts[0].mesh.bounds
    inside = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] * 0.5]) - obj.joints[0].origin  # in the carcass
    moved = re.sub(r'(<site name="door_handle"[^>]*pos=")[^"]*',
                   lambda m: m.group(1) + " ".join(f"{v:.6f}" for v in inside), text)
    with open(paths.mjcf, "w") as f:
        f.write(moved)
    try:
        bad = [c for c in validate(paths).checks if c.name == "handle/door_handle/closed"]
    finally:
        with open(paths.mjcf, "w") as f:
            f.write(text)
    assert bad and not bad[0].passed and "wanted door" in bad[0].detail


def test_readme_opens_the_door_by_its_handle_in_both_simulators(assets, tmp_path):
    """The README's "Using the asset" snippets run on an exported door and open it by about as much in
    MuJoCo as in PyBullet (within 25%)."""
    import subprocess
    import sys

    obj, _ = assets["cabinet_door"]
    obj = rename(obj, dict(enumerate(role_names(obj))))  # named as a build names it: door_*, door_*_joint
    part = obj.parts[1].name
    paths = export(obj, str(tmp_path / "asset"), FAST)
    text = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "README.md")).read()
    section = text[text.index("## Using the asset"):]
    section = section[: section.index("\n## ", 5)]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 2
    opened = []
    for code in blocks:
        code = code.replace('"out/cabinet_door", "door_right"', f'{os.path.dirname(paths.urdf)!r}, {part!r}')
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                             env={**os.environ, "MUJOCO_GL": "egl"})
        assert out.returncode == 0, out.stderr
        opened.append(float(re.search(r"open by (\S+) rad", out.stdout).group(1)))
    mj, pb = opened
    assert mj > 0.2 and abs(pb - mj) <= 0.25 * mj, opened


def test_push_exceeds_the_resistance_and_catches_a_urdf_three_times_heavier(tmp_path):
    """A 0.33 m laptop lid whose hinge friction holds it at any angle. The push exceeds friction + gravity
    load by ``push_excess`` of it: a push that only just balanced them left a net torque of ~1% of the
    friction, and on a built lid the two simulators' static-friction models then decided the travel
    (2.45 rad in MuJoCo, 0.93 in PyBullet). Both agree on the exported lid; a URDF whose lid is three times
    heavier than the MJCF's lags MuJoCo's travel and fails."""
    from lxml import etree

    from sim_checks import mujoco as mj
    from sim_checks import validate
    from sim_checks.interaction_dynamics import _push_force
    from sim_checks.settings import InteractionSettings

    obj = observed_span(procedural.make("laptop", seed=0, scale=0.33))
    paths = export(obj, str(tmp_path / "laptop"), FAST)
    model = mj.load(paths.mjcf).model
    j = model.joint(0).id
    dof, q_open = model.jnt_dofadr[j], max(obj.joints[0].state_values.values())
    data = mujoco.MjData(model)
    load = 0.0
    for q in (0.0, q_open):
        mj.set_q(model, data, {model.joint(j).name: q})
        load = max(load, abs(float(data.qfrc_bias[dof])))
    s = InteractionSettings()
    assert _push_force(model, j, q_open, s) >= (1 + s.push_excess) * (model.dof_frictionloss[dof] + load)
    row = next(c for c in validate(paths).checks if c.name.startswith("push/"))
    assert row.passed, row.detail
    tree = etree.parse(paths.urdf)
    lid = tree.find(".//joint[@type='revolute']/child").get("link")
    inertial = tree.find(f".//link[@name='{lid}']/inertial")
    inertial.find("mass").set("value", str(3.0 * float(inertial.find("mass").get("value"))))
    inertia = inertial.find("inertia")
    for k, v in inertia.attrib.items():
        inertia.set(k, str(3.0 * float(v)))
    tree.write(paths.urdf)
    bad = next(c for c in validate(paths).checks if c.name.startswith("push/"))
    assert not bad.passed and bad.value > 0.5, bad.detail
