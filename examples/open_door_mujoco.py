"""Open a door of a gear-twin asset to 60 degrees in MuJoCo: grasp its handle site and pull it along its arc.

    MUJOCO_GL=egl python examples/open_door_mujoco.py out/cabinet_door [--joint door_right_joint] [--angle 60]
        [--tol 5] [--time 10] [--out out/examples]

Runs ``GearTwin/Articulate-v0`` with the scripted ``HandleOpener`` (approach, insert, close, pull along the
hinge's arc), saves an image strip and a GIF of the episode under ``--out``, prints one last line with the
result and exits 0 only when the door ended within ``--tol`` degrees of ``--angle`` within ``--time``
simulated seconds.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import gymnasium

import twin.envs
from twin.envs.media import save_gif, save_strip
from twin.envs.opener import run_opener
from twin.envs.settings import EnvSettings


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("asset", help="asset folder (asset.xml / scene.xml)")
    ap.add_argument("--joint", default=None, help="hinge joint name (default: the asset's first graspable hinge)")
    ap.add_argument("--angle", type=float, default=60.0, help="target opening (degrees)")
    ap.add_argument("--tol", type=float, default=5.0, help="accepted error (degrees)")
    ap.add_argument("--time", type=float, default=10.0, help="simulated time limit (s)")
    ap.add_argument("--out", default="out/examples", help="folder for open_door_mujoco.png / .gif")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=int, default=5, help="render every n-th step")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    probe = twin.envs.ArticulateEnv(asset=args.asset)
    hinges = [j for j in probe.scene.joints if not j.slide]
    joint = next((j for j in hinges if j.name == args.joint), None) if args.joint else (hinges[0] if hinges else None)
    probe.close()
    if joint is None:
        print(f"open_door_mujoco: FAIL: no graspable hinge {args.joint or ''} in {args.asset}")
        return 1
    span = joint.hi - joint.lo
    fraction = (math.radians(args.angle) - joint.lo) / span
    # stop (terminate) within a fifth of the accepted error, so the door rests well inside it
    settings = EnvSettings(success_tol=math.radians(args.tol) / 5.0 / span)
    dt = settings.frame_skip * probe.scene.model.opt.timestep
    env = gymnasium.make(twin.envs.ENV_ID, asset=args.asset, joint=joint.name, target=fraction,
                         render_mode="rgb_array", settings=settings, max_episode_steps=int(round(args.time / dt)))
    frames, step = [], [0]

    def grab(e) -> None:
        step[0] += 1
        if step[0] % args.every == 0:
            frames.append(e.render())

    env.reset(seed=args.seed)
    frames.append(env.render())
    _, info, steps = run_opener(env, seed=args.seed, on_frame=grab)
    frames.append(env.render())
    env.close()
    strip = save_strip(frames, os.path.join(args.out, "open_door_mujoco.png"))
    save_gif(frames, os.path.join(args.out, "open_door_mujoco.gif"), fps=1.0 / (dt * args.every))
    angle, t = math.degrees(info["q"]), steps * dt
    ok = abs(angle - args.angle) <= args.tol and t <= args.time + 1e-9
    print(f"open_door_mujoco: {joint.name} at {angle:.1f} deg (target {args.angle:g} +- {args.tol:g}) after "
          f"{t:.2f} s simulated, frames {strip}: {'SUCCESS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
