"""Pull a drawer of a gear-twin asset open with PyBullet's Franka Panda (pybullet_data, on disk with pybullet).

    python examples/pull_drawer_pybullet.py out/drawer [--joint drawer_1_joint] [--fraction 0.9] [--need 0.8]
        [--out out/examples]

The asset is loaded with ``twin.sim.load_pybullet`` (joints free but for the URDF's friction). The Panda
stands in front of the drawer's handle link ``<part>_handle`` (URDF fixed link: z = approach into the face,
x = the direction the fingers close along), reaches it by inverse kinematics, closes its fingers across the
handle and pulls along the drawer's axis. Once both fingers touch the drawer, a fixed constraint holds the
grasp (reconstructed handles are rounded, a friction pinch slides off; the same grasp lock as
``twin.envs.grasp``). Saves an image strip under ``--out``, prints one last line with the result and exits 0
only when the drawer came out at least ``--need`` of its range.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import pybullet as p
import pybullet_data

from twin.envs.media import save_strip
from twin.sim import load_pybullet

HZ = 240.0
"""PyBullet's default step rate."""
ARM, FINGERS, EE = list(range(7)), [9, 10], 11
"""Panda joint indices (pybullet_data/franka_panda/panda.urdf) and the grasp-target link between the fingertips."""
REST = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]
"""Arm start pose (rad)."""


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("asset", help="asset folder (asset.urdf)")
    ap.add_argument("--joint", default=None, help="prismatic joint (default: the first with a handle link)")
    ap.add_argument("--fraction", type=float, default=0.9, help="pull to this fraction of the range")
    ap.add_argument("--need", type=float, default=0.8, help="success: at least this fraction of the range")
    ap.add_argument("--depth", type=float, default=0.6, help="grasp this fraction of the standoff into the handle")
    ap.add_argument("--out", default="out/examples", help="folder for pull_drawer_pybullet.png")
    return ap.parse_args(argv)


def quat_from_matrix(r: np.ndarray) -> list[float]:
    """PyBullet quaternion (x y z w) of rotation matrix ``r`` [3, 3]."""
    w = np.sqrt(max(1e-12, 1.0 + np.trace(r))) / 2.0
    if w > 1e-3:
        q = [(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w]
    else:  # half-turn: the largest diagonal element picks the axis
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = np.sqrt(max(1e-12, 1.0 + r[i, i] - r[j, j] - r[k, k])) * 2.0
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i], q[j], q[k] = s / 4.0, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
    q = np.asarray(q)
    return (q / np.linalg.norm(q)).tolist()


def find_drawer(body: int, joint: str | None) -> tuple[int, int]:
    """(drawer joint = link index, its handle link index); LookupError when the asset has none."""
    names = {p.getJointInfo(body, i)[12].decode(): i for i in range(p.getNumJoints(body))}
    for i in range(p.getNumJoints(body)):
        info = p.getJointInfo(body, i)
        part = info[12].decode()
        if info[2] == p.JOINT_PRISMATIC and f"{part}_handle" in names and joint in (None, info[1].decode()):
            return i, names[f"{part}_handle"]
    raise LookupError(f"no prismatic joint{' ' + joint if joint else ''} with a <part>_handle link")


class Scene:
    """The asset, the Panda in front of the handle, and the camera."""

    def __init__(self, asset: str, joint: str | None, depth: float):
        p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81)
        self.body = load_pybullet(os.path.join(asset, "asset.urdf"))
        self.joint, self.handle = find_drawer(self.body, joint)
        info = p.getJointInfo(self.body, self.joint)
        self.upper = float(info[9])
        pos, orn = p.getLinkState(self.body, self.handle)[4:6]
        self.frame = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)  # [3, 3] close, along, approach
        half_standoff = self.half_standoff(asset, info[12].decode())
        self.grasp = np.array(pos) + depth * 2.0 * half_standoff * self.frame[:, 2]  # [3]
        link_orn = p.getLinkState(self.body, self.joint)[5]  # the joint frame is the child link's URDF frame
        self.axis = np.array(p.rotateVector(link_orn, info[13]))  # [3] world direction of opening
        out = -self.frame[:, 2] * np.array([1.0, 1.0, 0.0])
        out /= np.linalg.norm(out)
        # on a mount 0.6 m below the handle, 0.75 m in front: the tool can point into the face all the way out
        base = self.grasp + 0.75 * out + np.array([0.0, 0.0, -0.6])  # [3]
        yaw = np.arctan2(-out[1], -out[0])
        self.panda = p.loadURDF(os.path.join(pybullet_data.getDataPath(), "franka_panda/panda.urdf"), base.tolist(),
                                p.getQuaternionFromEuler([0, 0, yaw]), useFixedBase=True)
        for i, q in zip(ARM, REST):
            p.resetJointState(self.panda, i, q)
        for i in FINGERS:
            p.resetJointState(self.panda, i, 0.04)
        ee = np.stack([np.cross(self.frame[:, 0], self.frame[:, 2]), self.frame[:, 0], self.frame[:, 2]], axis=1)
        self.ee_orn = quat_from_matrix(ee)  # hand z = approach, fingers close along the handle's x
        centre = self.grasp + 0.2 * out
        side = np.cross([0.0, 0.0, 1.0], out)  # [3]
        eye = centre + 1.1 * out + 0.9 * side + np.array([0.0, 0.0, 0.7])
        self.view = p.computeViewMatrix(eye.tolist(), centre.tolist(), [0.0, 0.0, 1.0])
        self.proj = p.computeProjectionMatrixFOV(50, 320 / 240, 0.05, 10)

    @staticmethod
    def half_standoff(asset: str, part: str) -> float:
        """Half the handle's standoff (m), from export_report.json (the URDF link carries no size)."""
        with open(os.path.join(asset, "export_report.json")) as f:
            handles = json.load(f).get("handles", {})
        return 0.5 * float(handles.get(f"{part}_handle", {}).get("standoff", 0.02))

    def frame_image(self) -> np.ndarray:
        img = p.getCameraImage(320, 240, self.view, self.proj, renderer=p.ER_TINY_RENDERER)[2]
        return np.asarray(img, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3]

    def q(self) -> float:
        return float(p.getJointState(self.body, self.joint)[0])


class Panda:
    """Inverse kinematics to a tool pose, position-controlled joints, the fingers and the grasp lock."""

    def __init__(self, scene: Scene):
        self.sc, self.lock, self.frames, self.t = scene, None, [], 0
        n = p.getNumJoints(scene.panda)
        infos = [p.getJointInfo(scene.panda, i) for i in range(n)]
        movable = [i for i in range(n) if infos[i][2] != p.JOINT_FIXED]
        self.lower = [infos[i][8] for i in movable]
        self.upper = [infos[i][9] for i in movable]
        self.rest = REST + [0.04, 0.04]

    def step(self, target: np.ndarray, fingers: float, n: int = 1) -> None:
        """Drive the tool toward ``target`` [3] with the handle-facing orientation for ``n`` steps."""
        sc = self.sc
        for _ in range(n):
            q = p.calculateInverseKinematics(sc.panda, EE, target.tolist(), sc.ee_orn, self.lower, self.upper,
                                             [u - lo for lo, u in zip(self.lower, self.upper)], self.rest,
                                             maxNumIterations=60, residualThreshold=1e-5)
            p.setJointMotorControlArray(sc.panda, ARM, p.POSITION_CONTROL, targetPositions=list(q[:7]),
                                        forces=[87.0] * 4 + [12.0] * 3)
            p.setJointMotorControlArray(sc.panda, FINGERS, p.POSITION_CONTROL, targetPositions=[fingers] * 2,
                                        forces=[40.0] * 2)
            p.stepSimulation()
            self.t += 1
            if self.t % 48 == 0:
                self.frames.append(sc.frame_image())

    def move(self, goal: np.ndarray, fingers: float, speed: float = 0.25) -> None:
        """Move the tool target in a straight line to ``goal`` [3] at ``speed`` m/s, then settle 0.25 s."""
        start = np.array(p.getLinkState(self.sc.panda, EE)[4])  # [3]
        n = max(1, int(np.linalg.norm(goal - start) / speed * HZ))
        for k in range(1, n + 1):
            self.step(start + (goal - start) * k / n, fingers)
        self.step(goal, fingers, int(0.25 * HZ))

    def tool(self) -> np.ndarray:
        return np.array(p.getLinkState(self.sc.panda, EE)[4])

    def grasp(self) -> bool:
        """Lock the grasp with a fixed constraint once both fingers touch the drawer."""
        sc = self.sc
        touch = [p.getContactPoints(sc.panda, sc.body, f, sc.joint) for f in FINGERS]
        if not all(touch):
            return False
        ee_pos, ee_orn = p.getLinkState(sc.panda, EE)[0:2]  # constraint frames are centre-of-mass frames
        dr_pos, dr_orn = p.getLinkState(sc.body, sc.joint)[0:2]
        inv_pos, inv_orn = p.invertTransform(dr_pos, dr_orn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, ee_pos, ee_orn)
        self.lock = p.createConstraint(sc.panda, EE, sc.body, sc.joint, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], rel_pos,
                                       [0, 0, 0, 1], rel_orn)
        p.changeConstraint(self.lock, maxForce=500.0)
        return True


def run(args: argparse.Namespace) -> tuple[float, float, bool, list[np.ndarray]]:
    """Reach, grasp and pull; returns (opening, range, grasped, frames)."""
    sc = Scene(args.asset, args.joint, args.depth)
    arm = Panda(sc)
    arm.frames.append(sc.frame_image())
    approach = sc.frame[:, 2]  # [3]
    arm.step(arm.tool(), 0.04, int(0.5 * HZ))
    arm.move(sc.grasp - 0.12 * approach, 0.04)
    arm.move(sc.grasp, 0.04, speed=0.1)
    arm.step(sc.grasp, 0.0, int(0.5 * HZ))
    grasped = arm.grasp()
    goal = sc.grasp + sc.axis * args.fraction * sc.upper
    arm.move(goal, 0.0, speed=0.15)
    arm.step(goal, 0.0, int(0.5 * HZ))
    arm.frames.append(sc.frame_image())
    q = sc.q()
    p.disconnect()
    return q, sc.upper, grasped, arm.frames


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    try:
        q, upper, grasped, frames = run(args)
    except LookupError as e:
        p.disconnect()
        print(f"pull_drawer_pybullet: {args.asset}: {e}: FAIL")
        return 1
    strip = save_strip(frames, os.path.join(args.out, "pull_drawer_pybullet.png"))
    ok = q >= args.need * upper
    print(f"pull_drawer_pybullet: drawer out {q:.3f} m of {upper:.3f} m ({q / upper:.0%}, need {args.need:.0%}), "
          f"grasp {'locked' if grasped else 'friction only'}, frames {strip}: {'SUCCESS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
