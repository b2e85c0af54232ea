"""The README's "Using the asset" code, runnable: list an asset's joints and handle sites, then pull one part
by its handle for a second in MuJoCo and in PyBullet and compare how far it opened.

    MUJOCO_GL=egl python examples/load_and_inspect.py out/cabinet_door [--part door_right] [--force 10]
        [--out out/examples]

Saves a MuJoCo render of the pulled asset under ``--out``, prints one last line with both openings and exits
0 when the part opened in both simulators (more than ``--min`` in its joint's units).
"""
from __future__ import annotations

import argparse
import os
import sys

import imageio.v3 as iio
import mujoco
import numpy as np
import pybullet as p

from twin.sim import load_pybullet


def inspect(m: mujoco.MjModel) -> list[str]:
    """Print the asset's hinge / slide joints and handle sites; returns the parts that have a handle."""
    parts = []
    for j in range(m.njnt):
        kind = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}.get(int(m.jnt_type[j]))
        if kind:
            part = m.body(m.jnt_bodyid[j]).name
            print(f"joint {m.joint(j).name}: {kind}, part {part}, range {m.jnt_range[j].round(4).tolist()}")
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{part}_handle") >= 0:
                parts.append(part)
    for s in range(m.nsite):
        if m.site(s).name.endswith("_handle"):
            print(f"site {m.site(s).name}: (width, length, standoff) = {(2 * m.site_size[s]).round(4).tolist()} m")
    return parts


def pull_mujoco(asset: str, part: str, force: float, out: str) -> float:
    """README, "Using the asset": pull ``force`` N straight out of the face at the handle for 1 s."""
    m = mujoco.MjModel.from_xml_path(os.path.join(asset, "scene.xml"))
    d = mujoco.MjData(m)  # closed
    site, body = m.site(f"{part}_handle").id, m.body(part).id
    mujoco.mj_forward(m, d)
    for _ in range(int(1.0 / m.opt.timestep)):
        approach = d.site_xmat[site].reshape(3, 3)[:, 2]
        d.qfrc_applied[:] = 0
        mujoco.mj_applyFT(m, d, -force * approach, np.zeros(3), d.site_xpos[site], body, d.qfrc_applied)
        mujoco.mj_step(m, d)
    with mujoco.Renderer(m, 240, 320) as renderer:
        renderer.update_scene(d)
        os.makedirs(out, exist_ok=True)
        iio.imwrite(os.path.join(out, "load_and_inspect.png"), renderer.render())
    joint = m.body_jntadr[body]  # the part's joint: <part>_joint in built assets
    return float(d.qpos[m.jnt_qposadr[joint]])


def pull_pybullet(asset: str, part: str, force: float) -> float:
    """README, "Using the asset": the same pull in PyBullet, the asset loaded with ``twin.sim.load_pybullet``."""
    client = p.connect(p.DIRECT)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    body = load_pybullet(os.path.join(asset, "asset.urdf"), client)
    links = {p.getJointInfo(body, i, physicsClientId=client)[12].decode(): i
             for i in range(p.getNumJoints(body, physicsClientId=client))}
    for _ in range(240):  # 1 s at PyBullet's 240 Hz
        pos, orn = p.getLinkState(body, links[f"{part}_handle"], physicsClientId=client)[4:6]
        approach = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
        p.applyExternalForce(body, links[part], (-force * approach).tolist(), pos, p.WORLD_FRAME, physicsClientId=client)
        p.stepSimulation(physicsClientId=client)
    q = float(p.getJointState(body, links[part], physicsClientId=client)[0])
    p.disconnect(client)
    return q


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("asset", help="asset folder")
    ap.add_argument("--part", default=None, help="part to pull (default: the first with a handle site)")
    ap.add_argument("--force", type=float, default=10.0, help="pull (N)")
    ap.add_argument("--min", type=float, default=1e-3, help="success: opened more than this (rad or m)")
    ap.add_argument("--out", default="out/examples", help="folder for load_and_inspect.png")
    args = ap.parse_args(argv)
    parts = inspect(mujoco.MjModel.from_xml_path(os.path.join(args.asset, "asset.xml")))
    part = args.part or (parts[0] if parts else None)
    if part is None:
        print(f"load_and_inspect: FAIL: no part with a handle site in {args.asset}")
        return 1
    q_mj = pull_mujoco(args.asset, part, args.force, args.out)
    q_pb = pull_pybullet(args.asset, part, args.force)
    ok = q_mj > args.min and q_pb > args.min
    print(f"load_and_inspect: {part} pulled {args.force:g} N for 1 s: MuJoCo {q_mj:.4f}, PyBullet {q_pb:.4f} "
          f"(rad or m): {'SUCCESS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
