"""twin.export: every procedural object -> URDF + MJCF; round trips through yourdfpy and MuJoCo; the
URDF loads in MuJoCo's compiler and in PyBullet with no warnings; 10 s of simulation stay finite and
inside the joint limits."""
from __future__ import annotations

import os

import numpy as np
import pytest

from benchgen import procedural
from sim_checks.stdio import capture_fds as sim_capture_fds
from twin.export import export
from twin.settings import CoacdSettings, ExportSettings, MassSettings
from twin.sim import load_pybullet

FAST = ExportSettings(collision="components")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """name -> (ArticulatedObject, AssetPaths) for all 10 procedural objects (seed 0)."""
    out = {}
    root = tmp_path_factory.mktemp("assets")
    for name in procedural.NAMES:
        obj = procedural.make(name, seed=0)
        out[name] = (obj, export(obj, str(root / name), FAST))
    return out


def capture_fds(fn):
    """Run ``fn`` with fd 1 and 2 captured (C-level prints included); returns (result, text)."""
    with sim_capture_fds() as cap:
        result = fn()
    return result, cap.text


def expected_joints(obj):
    """name -> (type, axis, origin relative to the parent's body frame, limits) from the model."""
    pos = {0: np.zeros(3)}
    for j in obj.joints:
        pos[j.child] = np.asarray(j.origin, float)
    return {j.name: (j.type, np.asarray(j.axis, float), pos[j.child] - pos[j.parent], tuple(j.limits)) for j in obj.joints}


@pytest.mark.parametrize("name", procedural.NAMES)
def test_urdf_roundtrip_yourdfpy(exported, name):
    import yourdfpy

    obj, paths = exported[name]
    robot = yourdfpy.URDF.load(paths.urdf, build_scene_graph=False, load_meshes=False)
    assert robot.validate(), robot.errors
    exp = expected_joints(obj)
    assert {n for n, j in robot.joint_map.items() if j.type != "fixed"} == set(exp)
    handles = {f"{p.name}_handle" for p in obj.parts if p.handle is not None}
    assert {n for n, j in robot.joint_map.items() if j.type == "fixed"} == {f"{h}_joint" for h in handles}
    for jn, (jt, axis, origin, lim) in exp.items():
        j = robot.joint_map[jn]
        assert j.type == jt
        np.testing.assert_allclose(j.axis, axis, atol=1e-7)
        np.testing.assert_allclose(j.origin[:3, 3], origin, atol=1e-7)
        np.testing.assert_allclose(j.origin[:3, :3], np.eye(3), atol=1e-9)
        np.testing.assert_allclose([j.limit.lower, j.limit.upper], lim, atol=1e-7)
        assert float(j.dynamics.damping) > 0 and float(j.dynamics.friction) > 0
    for link in robot.robot.links:
        assert link.inertial.mass > 0
        assert link.collisions or link.name in handles, f"{link.name} has no collision"  # a grasp frame has none
        assert all(os.path.isfile(os.path.join(os.path.dirname(paths.urdf), c.geometry.mesh.filename))
                   for c in link.collisions + link.visuals)


def _mj_joints(model):
    import mujoco

    out = {}
    for i in range(model.njnt):
        b = model.jnt_bodyid[i]
        t = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}[int(model.jnt_type[i])]
        out[model.joint(i).name] = (t, model.jnt_axis[i].copy(), model.body_pos[b].copy(), tuple(model.jnt_range[i]),
                                    model.body_quat[b].copy())
    return out


@pytest.mark.parametrize("name", procedural.NAMES)
def test_mjcf_and_urdf_compile_in_mujoco(exported, name):
    import mujoco

    obj, paths = exported[name]
    exp = expected_joints(obj)
    for path in (paths.mjcf, paths.urdf, paths.scene_xml):
        model, out = capture_fds(lambda: mujoco.MjModel.from_xml_path(path))
        assert "warning" not in out.lower(), out
        got = _mj_joints(model)
        assert set(got) == set(exp), path
        for jn, (jt, axis, origin, lim) in exp.items():
            t, a, o, r, q = got[jn]
            assert t == jt
            np.testing.assert_allclose(a, axis, atol=1e-6)
            np.testing.assert_allclose(o, origin, atol=1e-6)
            np.testing.assert_allclose(r, lim, atol=1e-6)
            np.testing.assert_allclose(np.abs(q), [1, 0, 0, 0], atol=1e-9)
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    assert [model.key(k).name for k in range(model.nkey)] == ["closed", "open", "start", "end"]
    for k, state in enumerate(["start", "end"], start=2):
        for jn, v in obj.qpos(state).items():
            assert model.key_qpos[k][model.jnt_qposadr[model.joint(jn).id]] == pytest.approx(v, abs=1e-7)
    # joint dynamics are written, not dropped
    assert (model.dof_damping > 0).all() and (model.dof_frictionloss > 0).all() and (model.dof_armature > 0).all()
    # geom -> part mapping: every geom is in the body named after its part
    geom_part = paths.report.geom_part
    for g in range(model.ngeom):
        gname = model.geom(g).name
        assert geom_part[gname] == model.body(model.geom_bodyid[g]).name
        vis = model.geom_group[g] == 2
        assert vis == (model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0)
        assert model.geom_group[g] in (2, 3)


def _mujoco_step(path: str, obj, seconds: float = 10.0):
    import mujoco

    model = mujoco.MjModel.from_xml_path(path)
    data = mujoco.MjData(model)
    for jn, v in obj.qpos("start").items():
        data.qpos[model.jnt_qposadr[model.joint(jn).id]] = v
    n = int(seconds / model.opt.timestep)
    worst = 0.0
    for _ in range(n // 50):
        mujoco.mj_step(model, data, nstep=50)
        assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
        lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
        span = hi - lo
        worst = max(worst, float(np.max(np.maximum(lo - data.qpos, data.qpos - hi) / span)))
    warned = {mujoco.mjtWarning(i).name: data.warning[i].number for i in range(len(data.warning)) if data.warning[i].number}
    assert not warned, f"MuJoCo warnings while stepping {path}: {warned}"
    return worst


@pytest.mark.parametrize("name", procedural.NAMES)
def test_mujoco_steps_10s_within_limits(exported, name):
    obj, paths = exported[name]
    for path in (paths.scene_xml, paths.urdf):
        worst = _mujoco_step(path, obj)
        assert worst < 0.02, f"{path}: joint beyond its limit by {worst:.3f} of its range"


@pytest.mark.parametrize("name", procedural.NAMES)
def test_pybullet_loads_without_warnings_and_steps(exported, name):
    import pybullet as pb

    obj, paths = exported[name]

    def load():
        cid = pb.connect(pb.DIRECT)
        body = pb.loadURDF(paths.urdf, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        return cid, body

    (cid, body), out = capture_fds(load)
    try:
        assert body >= 0
        assert out.strip() == "", out
        pb.setGravity(0, 0, -9.81, physicsClientId=cid)
        info = {pb.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i for i in range(pb.getNumJoints(body, physicsClientId=cid))
                if pb.getJointInfo(body, i, physicsClientId=cid)[2] != pb.JOINT_FIXED}
        assert set(info) == {j.name for j in obj.joints}
        for j in obj.joints:
            ji = pb.getJointInfo(body, info[j.name], physicsClientId=cid)
            assert ji[2] == (pb.JOINT_REVOLUTE if j.type == "revolute" else pb.JOINT_PRISMATIC)
            np.testing.assert_allclose([ji[8], ji[9]], j.limits, atol=1e-7)
            pb.resetJointState(body, info[j.name], j.state_values["start"], physicsClientId=cid)
        for _ in range(int(10 * 240)):
            pb.stepSimulation(physicsClientId=cid)
        for j in obj.joints:
            q = pb.getJointState(body, info[j.name], physicsClientId=cid)[0]
            lo, hi = j.limits
            assert np.isfinite(q)
            assert lo - 0.02 * (hi - lo) <= q <= hi + 0.02 * (hi - lo), (j.name, q, j.limits)
    finally:
        pb.disconnect(cid)


def test_scene_renders_textured_part_colours(exported):
    """The rendered door shows its texture (not a flat grey): pixel colours vary like the image."""
    import mujoco

    obj, paths = exported["cabinet_door"]
    model = mujoco.MjModel.from_xml_path(paths.scene_xml)
    assert model.ntex >= 2 and model.nmat >= 2  # door / base textures (+ floor)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, 96, 128) as r:
        cam = mujoco.MjvCamera()
        lo, hi = obj.bounds()
        cam.lookat[:] = (lo + hi) / 2
        cam.distance = 1.2 * obj.diagonal()
        cam.azimuth, cam.elevation = 90.0, 0.0  # looking along +y at the front (-y) face
        opt = mujoco.MjvOption()
        r.update_scene(data, cam, opt)
        rgb = r.render()
        r.enable_segmentation_rendering()
        r.update_scene(data, cam, opt)
        seg = r.render()[..., 0]
    door_geoms = [g for g in range(model.ngeom) if model.geom(g).name.startswith("door_visual")]
    mask = np.isin(seg, door_geoms)
    assert mask.sum() > 500
    assert rgb[mask].std(axis=0).mean() > 5.0  # textured, not one flat colour


@pytest.mark.parametrize("name,scale", [("laptop", 0.1), ("oven", 4.0), ("box_flip", 0.1)])
def test_scale_free_defaults_simulate_at_any_size(tmp_path, name, scale):
    """Damping / armature / friction scale with mass and size: a 10 cm and a 4 m object both export,
    load and simulate within limits in MuJoCo and PyBullet."""
    import pybullet as pb

    obj = procedural.make(name, seed=2, scale=scale)
    paths = export(obj, str(tmp_path / name), FAST)
    assert _mujoco_step(paths.scene_xml, obj) < 0.02
    # MuJoCo's URDF importer cannot carry per-joint limit softness (solreflimit): default 0.02 s
    assert _mujoco_step(paths.urdf, obj) < 0.05
    cid = pb.connect(pb.DIRECT)
    try:
        body = load_pybullet(paths.urdf, cid)  # joints free but for their friction, as in MuJoCo
        pb.setGravity(0, 0, -9.81, physicsClientId=cid)
        for i, j in enumerate(obj.joints):
            pb.resetJointState(body, i, j.state_values["start"], physicsClientId=cid)
        for _ in range(2400):
            pb.stepSimulation(physicsClientId=cid)
        for i, j in enumerate(obj.joints):
            q = pb.getJointState(body, i, physicsClientId=cid)[0]
            lo, hi = j.limits
            assert np.isfinite(q) and lo - 0.02 * (hi - lo) <= q <= hi + 0.02 * (hi - lo)
    finally:
        pb.disconnect(cid)


def _visual_points(model, data, body: int) -> np.ndarray:
    """[N, 3] world positions of the visual-mesh vertices of one body."""
    pts = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body and model.geom_group[g] == 2:
            m = model.geom_dataid[g]
            v = model.mesh_vert[model.mesh_vertadr[m]: model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            pts.append(v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
    return np.concatenate(pts)


def chain_object():
    """base -> arm (revolute about x) -> slider (prismatic along the arm): a two-level tree."""
    import trimesh

    base = trimesh.creation.box(bounds=[[-0.2, -0.2, 0.0], [0.2, 0.2, 0.1]])
    arm = trimesh.creation.box(bounds=[[-0.05, -0.05, 0.1], [0.05, 0.05, 0.6]])
    sl = trimesh.creation.box(bounds=[[-0.08, -0.08, 0.3], [0.08, 0.08, 0.4]])
    from twin.model import ArticulatedObject, Joint, Part

    ax = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    joints = (Joint("arm_hinge", "revolute", 0, 1, ax, np.array([0.0, 0.0, 0.1]), (-1.0, 1.0), {"start": 0.0, "end": 0.7}),
              Joint("slider_slide", "prismatic", 1, 2, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.35]), (-0.1, 0.2),
                    {"start": 0.0, "end": 0.15}))
    return ArticulatedObject("chain", (Part("base", base), Part("arm", arm), Part("slider", sl)), joints)


@pytest.mark.parametrize("name", list(procedural.NAMES) + ["chain"])
def test_posed_geometry_matches_model_in_mujoco_and_pybullet(exported, tmp_path, name):
    """At keyframe 'end', every body's visual vertices in MuJoCo and every link frame in PyBullet sit
    where ArticulatedObject.part_transforms('end') puts them."""
    import mujoco
    import pybullet as pb

    if name == "chain":
        obj = chain_object()
        paths = export(obj, str(tmp_path / "chain"), FAST)
    else:
        obj, paths = exported[name]
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("end").id)
    mujoco.mj_kinematics(model, data)
    posed = obj.posed_meshes("end")
    Ts = obj.part_transforms("end")
    pos = {0: np.zeros(3), **{j.child: np.asarray(j.origin, float) for j in obj.joints}}
    for i, part in enumerate(obj.parts):
        b = model.body(part.name).id
        got = _visual_points(model, data, b)
        np.testing.assert_allclose(got.min(0), posed[i].vertices.min(0), atol=1e-6)
        np.testing.assert_allclose(got.max(0), posed[i].vertices.max(0), atol=1e-6)
        frame = Ts[i][:3, :3] @ pos[i] + Ts[i][:3, 3]  # body frame origin = pivot, moved with the part
        np.testing.assert_allclose(data.xpos[b], frame, atol=1e-6)
        np.testing.assert_allclose(data.xmat[b].reshape(3, 3), Ts[i][:3, :3], atol=1e-6)
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(paths.urdf, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        idx = {pb.getJointInfo(body, k, physicsClientId=cid)[12].decode(): k for k in range(pb.getNumJoints(body, physicsClientId=cid))}
        for j in obj.joints:
            pb.resetJointState(body, idx[obj.parts[j.child].name], j.state_values["end"], physicsClientId=cid)
        for i, part in enumerate(obj.parts[1:], start=1):
            st = pb.getLinkState(body, idx[part.name], computeForwardKinematics=True, physicsClientId=cid)
            frame = Ts[i][:3, :3] @ pos[i] + Ts[i][:3, 3]
            np.testing.assert_allclose(st[4], frame, atol=1e-5)
            R = np.asarray(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            np.testing.assert_allclose(R, Ts[i][:3, :3], atol=1e-5)
    finally:
        pb.disconnect(cid)


def test_self_collision_flag_controls_sibling_excludes(tmp_path):
    import mujoco

    obj = procedural.make("drawers_flush", seed=0)
    off = mujoco.MjModel.from_xml_path(export(obj, str(tmp_path / "off"), FAST).mjcf)
    on = mujoco.MjModel.from_xml_path(export(obj, str(tmp_path / "on"), ExportSettings(collision="components",
                                                                                       self_collision=True)).mjcf)
    # three drawers: 3 sibling pairs, excluded unless self_collision; the 3 base-drawer pairs are always
    # excluded (the base is welded to the world, so MuJoCo's parent filter does not cover them)
    assert off.nexclude == 6 and on.nexclude == 3


def test_visual_budget_decimates_and_keeps_texture(tmp_path):
    import trimesh
    from PIL import Image

    from twin.model import ArticulatedObject, Joint, Part

    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.2)  # 5120 faces
    ball.apply_translation([0, 0, 0.5])
    uv = (ball.vertices[:, :2] - ball.vertices[:, :2].min(0)) / np.ptp(ball.vertices[:, :2], axis=0)
    ball.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(np.full((8, 8, 3), 90, np.uint8)))
    base = trimesh.creation.box(bounds=[[-0.3, -0.3, 0], [0.3, 0.3, 0.2]])
    j = Joint("ball_slide", "prismatic", 0, 1, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.5]), (0.0, 0.1),
              {"start": 0.0, "end": 0.1})
    obj = ArticulatedObject("ball", (Part("base", base), Part("ball", ball)), (j,))
    paths = export(obj, str(tmp_path / "b"), ExportSettings(collision="convex_hull", max_visual_faces=800))
    rep = paths.report.parts["ball"]
    assert rep.input_faces == 5120 and rep.visual_faces <= 800 and rep.textured
    assert rep.hulls == 1


def test_invalid_settings_are_reported_together(tmp_path):
    obj = procedural.make("laptop", seed=0)
    with pytest.raises(ValueError) as e:
        export(obj, str(tmp_path / "x"), ExportSettings(collision="vhacd", mass=MassSettings(density=-1.0),
                                                         max_ch_vertex=2))
    msg = str(e.value)
    assert "collision" in msg and "mass.density" in msg and "max_ch_vertex" in msg


def test_reconstruction_like_mesh_exports_and_loads(tmp_path):
    """A TSDF-like part (holes, inconsistent winding, random vertex colours) still exports: mass from
    the hull, colours baked to a texture, MuJoCo compiles it and PyBullet loads it silently."""
    import mujoco
    import pybullet as pb
    import trimesh

    from twin.model import ArticulatedObject, Joint, Part

    rng = np.random.default_rng(0)
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    s.apply_translation([0, 0, 0.5])
    F = s.faces.copy()
    flip = rng.random(len(F)) < 0.5
    F[flip] = F[flip][:, ::-1]
    soup = trimesh.Trimesh(s.vertices, F[rng.random(len(F)) > 0.1], process=False)
    soup.visual = trimesh.visual.ColorVisuals(soup, vertex_colors=rng.integers(0, 255, (len(s.vertices), 4)).astype(np.uint8))
    base = trimesh.creation.box(bounds=[[-0.3, -0.3, 0], [0.3, 0.3, 0.2]])
    j = Joint("ball_slide", "prismatic", 0, 1, np.array([0, 0, 1.0]), np.array([0, 0, 0.5]), (0.0, 0.1),
              {"start": 0.0, "end": 0.1})
    obj = ArticulatedObject("soup", (Part("base", base), Part("ball", soup)), (j,))
    paths = export(obj, str(tmp_path / "soup"), ExportSettings(collision="convex_hull"))
    rep = paths.report.parts["ball"]
    assert rep.mass_source == "hulls" and rep.textured
    hull = trimesh.load(os.path.join(paths.assets_dir, "ball_collision_0.obj"), force="mesh")  # vertex-capped hull
    assert len(hull.vertices) <= 64
    assert rep.mass == pytest.approx(MassSettings().density * hull.volume, rel=1e-5)
    model, out = capture_fds(lambda: mujoco.MjModel.from_xml_path(paths.scene_xml))
    assert "warning" not in out.lower()
    assert _mujoco_step(paths.scene_xml, obj, seconds=2.0) < 0.02

    def load():
        cid = pb.connect(pb.DIRECT)
        return cid, pb.loadURDF(paths.urdf, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)

    (cid, body), out = capture_fds(load)
    pb.disconnect(cid)
    assert body >= 0 and out.strip() == ""


@pytest.mark.slow
def test_coacd_export_of_a_procedural_object_simulates(tmp_path):
    """Default settings (CoACD) on a whole procedural object: tighter hulls than the convex hull,
    loads and simulates like the fast path."""
    obj = procedural.make("drawer", seed=0)
    paths = export(obj, str(tmp_path / "drawer"), ExportSettings(coacd=CoacdSettings(time_limit_s=300.0)))
    assert paths.report.degraded == ()
    assert all(p.collision == "coacd" for p in paths.report.parts.values())
    assert paths.report.parts["base"].hulls > 1  # the hollow carcass is not one solid hull
    for path in (paths.scene_xml, paths.urdf):
        assert _mujoco_step(path, obj) < 0.05

