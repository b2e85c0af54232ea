"""Grasp lock: while the fingers are closed on a movable part, weld the hand to it.

Why: the handles of reconstructed twins are rounded blobs (a wedge in section, widest at the face), and a
friction pinch on a wedge slides off under a steady pull, in MuJoCo as on a real robot with hard fingers.
Many simulated manipulation benchmarks hold a grasped object with a constraint for the same reason. The lock
engages only when both finger pads touch the same movable body and the grip is commanded closed (> 0.5), so the
policy still has to reach the handle and close on it; it releases as soon as the grip opens. Turn it off with
``EnvSettings(grasp_lock=False)`` for a pure friction grasp.
"""
from __future__ import annotations

import mujoco
import numpy as np

from twin.envs import gripper as grip


class GraspLock:
    """The lock of one compiled scene: ``update(model, data, closing)`` before each physics step."""

    def __init__(self, model: mujoco.MjModel, movable: set[int]):
        self.eq = model.equality(grip.GRASP).id
        self.hand = model.body(grip.HAND).id
        self.pads = {model.geom(grip.FINGER_L + "_pad").id: 0, model.geom(grip.FINGER_R + "_pad").id: 1}
        self.movable = movable
        """Ids of the bodies the hand may lock onto (those moved by a graspable joint)."""

    def held(self, model: mujoco.MjModel, data: mujoco.MjData) -> int:
        """Id of the locked body, or -1."""
        return int(model.eq_obj2id[self.eq]) if data.eq_active[self.eq] else -1

    def pinched(self, model: mujoco.MjModel, data: mujoco.MjData) -> int:
        """A movable body both pads touch, or -1."""
        pairs = data.contact.geom[: data.ncon]  # [C, 2] geom ids of the active contacts
        touched: list[set[int]] = [set(), set()]
        for pad, side in self.pads.items():
            for col in (0, 1):
                others = pairs[pairs[:, col] == pad, 1 - col]  # [K]
                touched[side].update(int(b) for b in model.geom_bodyid[others] if int(b) in self.movable)
        both = touched[0] & touched[1]
        return min(both) if both else -1

    def update(self, model: mujoco.MjModel, data: mujoco.MjData, closing: bool) -> None:
        """Engage on a pinch while ``closing``; release when not ``closing``."""
        active = bool(data.eq_active[self.eq])
        if not closing:
            data.eq_active[self.eq] = 0
            return
        if active:
            return
        body = self.pinched(model, data)
        if body < 0:
            return
        inv, rel_quat = np.zeros(4), np.zeros(4)  # [4], [4]: the part's orientation in the hand's frame
        mujoco.mju_negQuat(inv, data.xquat[self.hand])
        mujoco.mju_mulQuat(rel_quat, inv, data.xquat[body])
        part_rot = data.xmat[body].reshape(3, 3)  # [3, 3]
        # MuJoCo's weld: data[0:3] the weld point in body2's frame, data[3:6] the same point in body1's frame;
        # the point is the hand's origin (the TCP), so the lock holds at the handle, not at the part's pivot
        anchor = part_rot.T @ (data.xpos[self.hand] - data.xpos[body])  # [3]
        model.eq_obj2id[self.eq] = body
        model.eq_data[self.eq, :11] = np.concatenate([anchor, np.zeros(3), rel_quat, [1.0]])
        data.eq_active[self.eq] = 1
