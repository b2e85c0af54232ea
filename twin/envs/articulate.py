"""``GearTwin/Articulate-v0``: open (or close) one joint of an exported twin with a mocap-driven gripper.

Why: the twin exists so that robots can use it; this environment is the smallest task that exercises what
the export promises (q = 0 closed, a handle site per movable part, joint dynamics by one rule).

- Assets: ``asset=`` one folder, or ``assets=`` a folder of asset folders or a list; one is drawn per episode
  at ``reset`` (from the reset seed). All are compiled once, at construction.
- ``joint=``: a joint name, an index into the asset's graspable joints, or ``"random"`` (drawn per episode).
- ``target=``: a fraction of the joint's range, ``"open"`` (the joint's value in the asset's ``open``
  keyframe: the observed opening; the upper limit where that keyframe leaves the joint closed) or
  ``"closed"``. Episodes start closed, or from the ``open`` keyframe's
  value when the target is closed; ``reset(options={"start_q": q})`` sets the start.
- Action, Box(-1, 1, (5,)): hand target move dx, dy, dz (x ``max_dpos`` m per step, world frame), yaw about
  world z (x ``max_dyaw`` rad per step), grip (-1 open ... +1 closed; above 0.5 the grasp lock may engage).
  The hand's target may lead the hand by at most ``max_lead`` m and stays in the object's bounding box grown
  by ``workspace_margin``.
- Observation, Dict (N = the most graspable joints over the assets; absent joints are zero, mask 0):
  ``gripper_pos`` [3] TCP position, ``gripper_quat`` [4] hand orientation (w x y z), ``finger_opening`` [1]
  gap between the pads (m), ``qpos`` [N], ``qvel`` [N] of the graspable joints, ``handle_pos`` [N, 3]
  handle site positions, ``joint_mask`` [N], ``target_joint`` [N] one-hot, ``target_q`` [1] target value.
- Reward: ``reach_weight`` (1 - tanh(10 d)), d = TCP to grasp point, + ``progress_weight``
  (1 - |q - target| / range) + ``success_bonus`` on success. ``info["success"]``: |q - target| <= success_tol
  x range; the episode terminates then. ``info["grasped"]``: the grasp lock holds a part
  (``twin.envs.grasp``). Time limit: ``max_episode_steps`` (gymnasium's TimeLimit).
- ``render_mode="rgb_array"``: MuJoCo's offscreen renderer (headless: ``MUJOCO_GL=egl``).
"""
from __future__ import annotations

import os
import warnings

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from twin.envs.grasp import GraspLock
from twin.envs.scene import Graspable, Scene, load_scene
from twin.envs.settings import EnvSettings


def asset_folders(asset: str | None, assets) -> list[str]:
    """The asset folders named by ``asset=`` / ``assets=`` (a folder holding asset folders, or a list)."""
    if (asset is None) == (assets is None):
        raise ValueError("give exactly one of asset= (a folder) or assets= (a folder of folders, or a list)")
    if asset is not None:
        return [str(asset)]
    if isinstance(assets, (str, os.PathLike)):
        root = str(assets)
        found = []
        for d, dirs, files in os.walk(root):
            dirs[:] = [x for x in dirs if not x.startswith(".")]  # hidden: staging folders of builds in progress
            if "asset.xml" in files:
                found.append(d)
        found.sort()
        if not found:
            raise FileNotFoundError(f"{root}: no asset folders (asset.xml) below it")
        return found
    return [str(a) for a in assets]


def _yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # [3, 3]


class ArticulateEnv(gym.Env):
    """Gymnasium environment: a primitive gripper opens a joint of a gear-twin asset (module doc)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, asset: str | None = None, assets=None, joint: str | int = 0, target: float | str = "open",
                 render_mode: str | None = None, settings: EnvSettings = EnvSettings()):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array' is supported")
        self.settings, self.render_mode, self.joint_arg, self.target_arg = settings, render_mode, joint, target
        scenes = [load_scene(a, settings.gripper, settings.render_size) for a in asset_folders(asset, assets)]
        bare = [sc.asset_dir for sc in scenes if not sc.joints]
        if bare and (asset is not None or not isinstance(assets, (str, os.PathLike)) or len(bare) == len(scenes)):
            raise ValueError(f"{bare}: no hinge / slide joint with a <part>_handle site (export it again)")
        if bare:  # a folder of folders: skip the old exports in it, say so
            warnings.warn(f"skipping asset folders without a handle site: {bare}", stacklevel=2)
        self.scenes: list[Scene] = [sc for sc in scenes if sc.joints]
        dt = settings.frame_skip * self.scenes[0].model.opt.timestep
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / dt))}
        self.n_joints = max(len(sc.joints) for sc in self.scenes)
        self.datas = [mujoco.MjData(sc.model) for sc in self.scenes]
        self.locks = [GraspLock(sc.model, {sc.model.body(j.part).id for j in sc.joints}) for sc in self.scenes]
        n, inf = self.n_joints, np.inf
        box = lambda shape, lo=-inf, hi=inf: spaces.Box(lo, hi, shape, np.float64)  # noqa: E731
        self.observation_space = spaces.Dict({
            "gripper_pos": box((3,)), "gripper_quat": box((4,), -1.0, 1.0), "finger_opening": box((1,), 0.0, inf),
            "qpos": box((n,)), "qvel": box((n,)), "handle_pos": box((n, 3)), "joint_mask": box((n,), 0.0, 1.0),
            "target_joint": box((n,), 0.0, 1.0), "target_q": box((1,))})
        self.action_space = spaces.Box(-1.0, 1.0, (5,), np.float32)
        self._renderer, self._renderer_scene = None, -1
        self._select(0, 0, 0.0)

    # --- episode set-up -------------------------------------------------------------------------------------
    def _select(self, scene: int, joint: int, target_q: float) -> None:
        self.k, self.scene, self.data = scene, self.scenes[scene], self.datas[scene]
        self.joint_index, self.joint, self.target_q = joint, self.scenes[scene].joints[joint], float(target_q)
        self.yaw, self.base_rot = 0.0, np.eye(3)

    def _pick_joint(self, sc: Scene) -> int:
        arg = self.joint_arg
        if isinstance(arg, str) and arg == "random":
            return int(self.np_random.integers(len(sc.joints)))
        if isinstance(arg, str):
            if arg not in sc.joint_names:
                raise ValueError(f"{sc.asset_dir}: no graspable joint {arg!r} (has {sc.joint_names})")
            return sc.joint_names.index(arg)
        return int(arg) % len(sc.joints)

    def target_of(self, j: Graspable) -> float:
        """The joint value that ``target=`` names for joint ``j``."""
        t = self.target_arg
        if isinstance(t, str):
            if t not in ("open", "closed"):
                raise ValueError(f"target {t!r}: a fraction of the range, 'open' or 'closed'")
            return j.lo if t == "closed" else self.open_value(j)
        return j.lo + float(np.clip(t, 0.0, 1.0)) * (j.hi - j.lo)

    def open_value(self, j: Graspable) -> float:
        """Joint ``j`` open: the observed opening (keyframe ``open``), or the upper limit where that keyframe
        leaves the joint closed."""
        return j.open_q if j.open_q - j.lo > self.settings.success_tol * (j.hi - j.lo) else j.hi

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        k = int(self.np_random.integers(len(self.scenes)))
        j = self._pick_joint(self.scenes[k])
        joint = self.scenes[k].joints[j]
        self._select(k, j, self.target_of(joint))
        m, d = self.scene.model, self.data
        mujoco.mj_resetData(m, d)
        start_open = abs(self.target_q - joint.lo) <= self.settings.success_tol * self._range()
        start = self.open_value(joint) if start_open else joint.lo
        d.qpos[joint.qpos_adr] = float((options or {}).get("start_q", start))
        mujoco.mj_forward(m, d)
        self._spawn()
        return self._obs(), self._info()

    def _spawn(self) -> None:
        """Put the hand, open, ``spawn_distance`` in front of the chosen handle, in the handle's frame."""
        s, m, d, sc = self.settings, self.scene.model, self.data, self.scene
        rot = d.site_xmat[self.joint.site].reshape(3, 3).copy()  # [3, 3] columns: close, along, approach
        jitter = self.np_random.uniform(-s.spawn_jitter, s.spawn_jitter, 3)  # [3]
        pos = d.site_xpos[self.joint.site] - s.spawn_distance * rot[:, 2] + jitter  # [3]
        self.base_rot, self.yaw = rot, 0.0
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        d.mocap_pos[sc.mocap], d.mocap_quat[sc.mocap] = pos, quat
        d.qpos[sc.hand_qpos: sc.hand_qpos + 3], d.qpos[sc.hand_qpos + 3: sc.hand_qpos + 7] = pos, quat
        opening = s.gripper.max_opening
        d.qpos[list(sc.finger_qpos)] = opening
        d.ctrl[sc.actuator] = opening
        mujoco.mj_forward(m, d)
        lo, hi = self._object_box()
        self.workspace = (lo - s.workspace_margin, hi + s.workspace_margin)
        self._cam = self._camera()  # fixed for the episode

    def _object_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box around the asset's geoms (world, at the current state)."""
        m, d = self.scene.model, self.data
        hand_bodies = {m.body(n).id for n in ("gt_hand", "gt_finger_l", "gt_finger_r", "gt_mocap")}
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        keep = [g for g in range(m.ngeom) if m.geom_bodyid[g] not in hand_bodies and int(m.geom_type[g]) != plane]
        centres, radii = d.geom_xpos[keep], m.geom_rbound[keep][:, None]  # [G, 3], [G, 1]
        return (centres - radii).min(axis=0), (centres + radii).max(axis=0)

    # --- stepping -------------------------------------------------------------------------------------------
    def step(self, action):
        s, sc, m, d = self.settings, self.scene, self.scene.model, self.data
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)  # [5]
        tcp = d.site_xpos[sc.tcp]  # [3]
        goal = d.mocap_pos[sc.mocap] + s.max_dpos * a[:3]
        goal = np.clip(goal, tcp - s.max_lead, tcp + s.max_lead)
        d.mocap_pos[sc.mocap] = np.clip(goal, *self.workspace)
        self.yaw = float(self.yaw + s.max_dyaw * a[3])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.target_rotation().ravel())
        d.mocap_quat[sc.mocap] = quat
        d.ctrl[sc.actuator] = s.gripper.max_opening * 0.5 * (1.0 - a[4])
        if s.grasp_lock:
            self.locks[self.k].update(m, d, closing=bool(a[4] > 0.5))
        mujoco.mj_step(m, d, nstep=s.frame_skip)
        info = self._info()
        reward = (s.reach_weight * (1.0 - np.tanh(10.0 * info["reach_distance"]))
                  + s.progress_weight * (1.0 - info["error"] / self._range()) + s.success_bonus * info["success"])
        return self._obs(), float(reward), bool(info["success"]), False, info

    def target_rotation(self) -> np.ndarray:
        """Orientation of the hand's target [3, 3]: the spawn frame turned by the commanded yaw about world z."""
        return _yaw_rotation(self.yaw) @ self.base_rot

    def _range(self) -> float:
        return max(self.joint.hi - self.joint.lo, 1e-9)

    def grasp_point(self, j: Graspable | None = None) -> np.ndarray:
        """Where the TCP grasps joint ``j``'s handle: the site pushed ``grasp_depth`` x standoff into it."""
        j, depth = (self.joint if j is None else j), self.settings.grasp_depth
        rot = self.data.site_xmat[j.site].reshape(3, 3)  # [3, 3]
        return self.data.site_xpos[j.site] + depth * 2.0 * j.half[2] * rot[:, 2]  # [3]

    def _info(self) -> dict:
        q = float(self.data.qpos[self.joint.qpos_adr])
        err = abs(q - self.target_q)
        return {"success": bool(err <= self.settings.success_tol * self._range()), "q": q, "error": err,
                "grasped": self.locks[self.k].held(self.scene.model, self.data) >= 0, "joint": self.joint.name,
                "asset": self.scene.asset_dir, "target_q": self.target_q,
                "reach_distance": float(np.linalg.norm(self.data.site_xpos[self.scene.tcp] - self.grasp_point()))}

    def _obs(self) -> dict:
        n, sc, d = self.n_joints, self.scene, self.data
        qpos, qvel, handles, mask, onehot = np.zeros(n), np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros(n)
        for i, j in enumerate(sc.joints):
            qpos[i], qvel[i], handles[i], mask[i] = d.qpos[j.qpos_adr], d.qvel[j.dof_adr], d.site_xpos[j.site], 1.0
        onehot[self.joint_index] = 1.0
        quat = d.qpos[sc.hand_qpos + 3: sc.hand_qpos + 7].copy()
        quat /= max(np.linalg.norm(quat), 1e-12)
        opening = float(d.qpos[sc.finger_qpos[0]] + d.qpos[sc.finger_qpos[1]])
        return {"gripper_pos": d.site_xpos[sc.tcp].copy(), "gripper_quat": np.clip(quat, -1.0, 1.0),
                "finger_opening": np.array([max(opening, 0.0)]), "qpos": qpos, "qvel": qvel, "handle_pos": handles,
                "joint_mask": mask, "target_joint": onehot, "target_q": np.array([self.target_q])}

    # --- rendering ------------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        h, w = self.settings.render_size
        if self._renderer is None or self._renderer_scene != self.k:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer, self._renderer_scene = mujoco.Renderer(self.scene.model, h, w), self.k
        self._renderer.update_scene(self.data, camera=self._cam)
        if not self.settings.render_effects:
            flags = self._renderer.scene.flags
            for f in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
                flags[f] = 0
        return self._renderer.render()

    def _camera(self) -> mujoco.MjvCamera:
        """A free camera in front of the chosen handle, turned toward the handle's side and looking down."""
        cam = mujoco.MjvCamera()
        approach = self.base_rot[:, 2]  # [3]
        lo, hi = self._object_box()
        centre = 0.5 * (lo + hi)  # [3]
        side = np.cross(approach, self.data.site_xpos[self.joint.site] - centre)[2]  # > 0: handle left of centre
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = centre
        cam.distance = 0.9 * float(np.linalg.norm(hi - lo))
        cam.azimuth = float(np.degrees(np.arctan2(approach[1], approach[0]))) + (35.0 if side < 0 else -35.0)
        cam.elevation = -25.0
        return cam

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
