"""An asset's MuJoCo scene with the gripper composed in, and the table of its graspable joints.

``load_scene(asset_dir)`` reads the asset's ``scene.xml`` (floor + light; it includes ``asset.xml``), or
``asset.xml`` when there is no scene, into a ``mujoco.MjSpec``, adds the primitive gripper
(``twin.envs.gripper``) and compiles it. Why MjSpec: the asset's MJCF is made to compose (every body has
an inertial, nothing model-wide is set), so the gripper goes into the asset's own model without editing
or copying its files.

A joint is graspable when it is a hinge or slide of the asset with a handle site ``<part>_handle`` on the
body it moves (the exporter writes one per movable part).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.envs import gripper as grip


@dataclass(frozen=True)
class Graspable:
    """One joint of the asset that the gripper can open by its handle."""

    name: str
    """Joint name (``<part>_joint``)."""
    part: str
    """Body the joint moves."""
    slide: bool
    """True for a prismatic joint (m), False for a hinge (rad)."""
    lo: float
    """Lower limit (closed, 0 for exported assets)."""
    hi: float
    """Upper limit (open)."""
    qpos_adr: int
    """Index into qpos."""
    dof_adr: int
    """Index into qvel."""
    site: int
    """Id of the handle site."""
    half: tuple[float, float, float]
    """Handle site half-sizes: (width, length, standoff) / 2 (m)."""
    open_q: float
    """The joint's value in the ``open`` keyframe (or the upper limit when there is none)."""


@dataclass
class Scene:
    """A compiled model of asset + gripper with the ids the environment needs."""

    asset_dir: str
    """The asset folder."""
    model: mujoco.MjModel
    """Compiled model."""
    joints: list[Graspable]
    """Graspable joints of the asset, in model order."""
    mocap: int
    """mocap index of the gripper's mocap body."""
    hand_qpos: int
    """qpos index of the hand's free joint (7 values)."""
    hand_dof: int
    """qvel index of the hand's free joint (6 values)."""
    finger_qpos: tuple[int, int]
    """qpos indices of the left and right finger joints."""
    tcp: int
    """Id of the TCP site."""
    actuator: int
    """Id of the grip actuator."""

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]


def _scene_file(asset_dir: str) -> str:
    """The asset's scene.xml, or its asset.xml when the folder has no scene."""
    for name in ("scene.xml", "asset.xml"):
        path = os.path.join(asset_dir, name)
        if os.path.isfile(path):
            return os.path.abspath(path)
    raise FileNotFoundError(f"{asset_dir}: no scene.xml or asset.xml (not an asset folder written by twin.export)")


def _graspables(model: mujoco.MjModel) -> list[Graspable]:
    """Hinge / slide joints of the asset with a ``<part>_handle`` site on the moved body."""
    out, key = [], (model.key("open").id if "open" in _names(model, mujoco.mjtObj.mjOBJ_KEY, model.nkey) else -1)
    kinds = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
    for j in range(model.njnt):
        name = model.joint(j).name
        if int(model.jnt_type[j]) not in [int(k) for k in kinds] or name.startswith(grip.PREFIX):
            continue
        part = model.body(model.jnt_bodyid[j]).name
        try:
            site = model.site(f"{part}_handle").id
        except KeyError:
            continue
        lo, hi = (float(v) for v in model.jnt_range[j])
        qadr = int(model.jnt_qposadr[j])
        open_q = float(model.key_qpos[key][qadr]) if key >= 0 else hi
        out.append(Graspable(name, part, bool(int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE)), lo, hi, qadr,
                             int(model.jnt_dofadr[j]), site, tuple(float(v) for v in model.site_size[site]), open_q))
    return out


def _names(model: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) or "" for i in range(n)]


def load_scene(asset_dir: str, settings: grip.GripperSettings = grip.GripperSettings(),
               render_size: tuple[int, int] = (480, 640)) -> Scene:
    """Compose the asset in ``asset_dir`` with the gripper (parked 1 m above the origin; the environment
    moves it at reset) and compile. ``render_size`` (height, width) sizes the offscreen framebuffer."""
    spec = mujoco.MjSpec.from_file(_scene_file(asset_dir))
    # keyframes of the asset cover only its own qpos; the gripper adds values, so they are rewritten here
    keys = {k.name: np.array(k.qpos) for k in spec.keys}
    for k in list(spec.keys):
        spec.delete(k)
    grip.add_gripper(spec, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]), settings)
    # friction grasps in MuJoCo creep under a steady pull unless the friction cone is elliptic and stiff
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = settings.impratio
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, render_size[0])
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, render_size[1])
    model = spec.compile()
    if keys:
        _restore_keys(spec, model, keys)
        model = spec.compile()
    hand = model.joint(grip.PREFIX + "hand_free")
    return Scene(asset_dir=asset_dir, model=model, joints=_graspables(model), mocap=int(model.body(grip.MOCAP).mocapid[0]),
                 hand_qpos=int(hand.qposadr[0]), hand_dof=int(hand.dofadr[0]),
                 finger_qpos=(int(model.joint(grip.JOINT_L).qposadr[0]), int(model.joint(grip.JOINT_R).qposadr[0])),
                 tcp=model.site(grip.TCP).id, actuator=model.actuator(grip.ACTUATOR).id)


def _restore_keys(spec: mujoco.MjSpec, model: mujoco.MjModel, keys: dict[str, np.ndarray]) -> None:
    """Re-add the asset's keyframes with the gripper's default qpos appended (the asset's joints come first
    in qpos: its bodies precede the gripper's)."""
    for name, q in keys.items():
        full = model.qpos0.copy()  # [nq]
        full[: len(q)] = q
        spec.add_key(name=name, qpos=full)
