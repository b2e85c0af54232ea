"""A scripted "open joint j by its handle" policy for ``ArticulateEnv``, for revolute and prismatic joints.

Why scripted: it shows that an asset can be opened the way its export says (handle site frame, q = 0
closed, opening positive) and it is the yardstick of the benchmark (``gear-twin bench env --policy``).
It reads the environment's state (a privileged expert, not a learned policy): the handle site's frame, the
joint's axis and anchor and the hand's target.

Phases: ``approach`` (to ``pregrasp`` in front of the handle, each finger ``finger_margin`` beyond half the
handle's width, or less where a pad would land on another body than the part: ``pad_clearance``),
``insert`` (to the environment's grasp point, ``grasp_depth`` x standoff into the handle,
or until both pads touch the part: a handle-less face is pressed, not pushed shut), ``close`` (fingers shut
for ``close_time`` with the hand held where the insert ended; when they hold nothing of the part, up to
``regrasps`` times: open and insert ``regrasp_depth`` deeper), ``pull`` (each step the hand's target goes to
where the held point, the TCP, would be with the joint at a reference that runs toward the target at
``hinge_speed`` / ``slide_speed``, at most ``max_lead`` ahead: rotated about the hinge axis through its
anchor, or moved along the slide axis; the hand turns about world z with the handle's approach direction).
"""
from __future__ import annotations

import mujoco
import numpy as np

from twin.envs import gripper as grip
from twin.envs.articulate import ArticulateEnv
from twin.envs.settings import OpenerSettings
from twin.headroom import subtree

PHASES = ("approach", "insert", "close", "pull")
CLEARANCE_STEP = 0.001
"""How much narrower each try of ``HandleOpener.pad_clearance`` opens the fingers (m; the gripper is metric)."""


def _signed_yaw(a: np.ndarray, b: np.ndarray) -> float:
    """Angle about world z from the horizontal part of ``a`` [3] to that of ``b`` [3] (0 if either is vertical)."""
    if np.hypot(a[0], a[1]) < 1e-6 or np.hypot(b[0], b[1]) < 1e-6:
        return 0.0
    return float(np.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1]))


class HandleOpener:
    """Call ``reset()`` after each ``env.reset``, then ``act()`` for each step's action."""

    def __init__(self, env, settings: OpenerSettings = OpenerSettings()):
        self.env: ArticulateEnv = env.unwrapped
        self.s = settings
        self.reset()

    def reset(self) -> None:
        self.phase, self.phase_steps, self.q_ref, self.hold = "approach", 0, None, None
        self.opening: float | None = None  # each finger's pre-shape travel (m), from pad_clearance on the first act
        self.regrasps, self.deeper = 0, 0.0  # tries so far, and how much deeper than the grasp point they go

    @property
    def dt(self) -> float:
        return self.env.settings.frame_skip * self.env.scene.model.opt.timestep

    def _advance(self, done: bool) -> None:
        self.phase_steps += 1
        if done or self.phase_steps * self.dt > self.s.phase_timeout:
            self.phase, self.phase_steps = PHASES[min(PHASES.index(self.phase) + 1, len(PHASES) - 1)], 0

    def act(self, obs=None) -> np.ndarray:
        """The next action [5] (``obs`` is not needed: the policy reads the environment's state)."""
        env, s = self.env, self.s
        d, j = env.data, env.joint
        rot = d.site_xmat[j.site].reshape(3, 3)  # [3, 3] handle frame: close, along, approach
        grasp = env.grasp_point()  # [3]
        tcp = d.site_xpos[env.scene.tcp]  # [3]
        if self.opening is None:
            self.opening = self.pad_clearance()
        grip = 1.0 - 2.0 * self.opening / env.settings.gripper.max_opening
        if self.phase == "approach":
            goal = grasp - (s.pregrasp + env.settings.grasp_depth * 2.0 * j.half[2]) * rot[:, 2]
            self._advance(np.linalg.norm(tcp - goal) < s.settle_tol)
        elif self.phase == "insert":
            goal = grasp + self.deeper * rot[:, 2]
            # both pads already on the part (a handle-less face): pressing on would push the part shut
            on_part = env.locks[env.k].pinched(env.scene.model, d) >= 0
            self._advance(on_part or np.linalg.norm(tcp - goal) < s.settle_tol)
            self.hold = tcp.copy()
        elif self.phase == "close":  # the hand stays where the insert ended, so it does not push the part
            goal, grip = self.hold, 1.0
            closed = self.phase_steps * self.dt >= s.close_time
            if closed and env.locks[env.k].held(env.scene.model, d) < 0 and self.regrasps < s.regrasps:
                # the fingers closed on nothing of the part: open, and go in deeper
                self.regrasps, self.deeper = self.regrasps + 1, self.deeper + s.regrasp_depth
                self.phase, self.phase_steps = "insert", 0
            else:
                self._advance(closed)
        else:
            goal, grip = self._pull_goal(tcp.copy()), 1.0
        return self._action(goal, rot[:, 2], grip)

    def pad_clearance(self) -> float:
        """Each finger's pre-shape travel (m): half the handle's width plus ``finger_margin``, so the fingers
        clear a handle that stands off the face, but no more than lets both pads land on the part itself. Rays
        cast along the approach direction through each pad's centre and outer edge find what a pad would touch;
        a handle close to the part's edge (a drawer just under a worktop, a door next to its neighbour) would
        otherwise put a pad on the other body, and the grasp would never lock. Never less than half the
        handle's width."""
        env, s = self.env, self.s
        m, d, j = env.scene.model, env.data, env.joint
        rot = d.site_xmat[j.site].reshape(3, 3)  # [3, 3] handle frame: close, along, approach
        pad = env.settings.gripper.finger_half[0]  # half the pad's thickness
        part = subtree(m, int(m.jnt_bodyid[m.joint(j.name).id])) | {-1}  # the part, bodies fixed to it; a miss
        start = d.site_xpos[j.site] - s.pregrasp * rot[:, 2]  # [3] in front of the handle
        opening = min(j.half[0] + s.finger_margin, env.settings.gripper.max_opening)
        while opening > j.half[0]:
            offsets = [side * (opening + f * pad) for side in (1.0, -1.0) for f in (1.0, 2.0)]
            if all(self._first_body(start + o * rot[:, 0], rot[:, 2]) in part for o in offsets):
                break
            opening -= CLEARANCE_STEP
        return max(opening, j.half[0])

    def _first_body(self, point: np.ndarray, direction: np.ndarray) -> int:
        """Id of the body of the first asset geom hit by a ray from ``point`` [3] along ``direction`` [3], or
        -1 for none. The gripper's own geoms are not in the way."""
        m, d = self.env.scene.model, self.env.data
        geom = np.zeros(1, np.int32)
        for _ in range(8):  # step past the gripper's geoms
            dist = mujoco.mj_ray(m, d, point, direction, None, 1, -1, geom)
            if geom[0] < 0:
                return -1
            body = int(m.geom_bodyid[geom[0]])
            if not m.body(body).name.startswith(grip.PREFIX):
                return body
            point = point + (dist + 1e-4) * direction
        return -1

    def _pull_goal(self, grasp: np.ndarray) -> np.ndarray:
        """Where the held point (``grasp``: the TCP, fixed to the part once grasped) would be with the joint at
        the reference ``q_ref``, which runs toward the target at the joint's speed and at most ``max_lead``
        (along the point's path) ahead of the joint, so the weld pulls harder while the joint lags and stops
        pulling at the target."""
        env, s = self.env, self.s
        d, j, m = env.data, env.joint, env.scene.model
        q = float(d.qpos[j.qpos_adr])
        jid = m.joint(j.name).id
        axis, anchor = d.xaxis[jid].copy(), d.xanchor[jid].copy()  # [3], [3]
        if self.q_ref is None:
            self.q_ref = q
        err = env.target_q - self.q_ref
        vmax = s.slide_speed if j.slide else s.hinge_speed
        self.q_ref += float(np.sign(err) * min(vmax * self.dt, abs(err)))
        radius = 1.0 if j.slide else max(np.linalg.norm(np.cross(axis, grasp - anchor)), 1e-3)
        lead = s.max_lead / radius
        self.q_ref = float(np.clip(self.q_ref, q - lead, q + lead))
        dq = self.q_ref - q
        if j.slide:
            return grasp + axis * dq
        r = grasp - anchor  # [3] Rodrigues rotation of the grasp point about the hinge by dq
        c, sn = np.cos(dq), np.sin(dq)
        return anchor + r * c + np.cross(axis, r) * sn + axis * np.dot(axis, r) * (1.0 - c)

    def _action(self, goal: np.ndarray, approach: np.ndarray, grip: float) -> np.ndarray:
        """Action that moves the hand's target toward ``goal`` [3] at most at the phase's speed and turns the
        hand target's z toward ``approach`` [3]."""
        env, s = self.env, self.s
        target = env.data.mocap_pos[env.scene.mocap]  # [3]
        delta = goal - target
        if self.phase in ("approach", "insert"):
            step = s.approach_speed * self.dt
            norm = np.linalg.norm(delta)
            delta = delta * min(1.0, step / max(norm, 1e-12))
        target_z = env.target_rotation()[:, 2]  # [3] the hand target's z (not the hand's: no wind-up)
        dyaw = _signed_yaw(target_z, approach)
        a = np.concatenate([delta / env.settings.max_dpos, [dyaw / env.settings.max_dyaw, grip]])  # [5]
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def run_opener(env, seed: int = 0, max_steps: int | None = None, on_frame=None, settings: OpenerSettings = OpenerSettings()):
    """One episode of ``HandleOpener`` in ``env``. ``on_frame(env)`` is called after each step (e.g. to
    render). Returns (success, final info, steps)."""
    obs, info = env.reset(seed=seed)
    policy = HandleOpener(env, settings)
    steps, limit = 0, max_steps or getattr(env.spec, "max_episode_steps", None) or 1000
    while steps < limit:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        steps += 1
        if on_frame is not None:
            on_frame(env)
        if terminated or truncated:
            break
    return bool(info["success"]), info, steps
