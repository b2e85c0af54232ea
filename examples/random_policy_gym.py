"""A random policy in ``GearTwin/Articulate-v0``: the gymnasium loop on a gear-twin asset, rendered.

    MUJOCO_GL=egl python examples/random_policy_gym.py out/cabinet_door [--episodes 2] [--steps 100]
        [--seed 0] [--out out/examples]

Draws uniform actions from the action space (seeded), renders every few steps, saves an image strip and a
GIF under ``--out``, prints one last line with the mean return and exits 0 when every episode ran and
every observation lay in the observation space.
"""
from __future__ import annotations

import argparse
import os
import sys

import gymnasium
import numpy as np

import twin.envs
from twin.envs.media import save_gif, save_strip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("asset", help="asset folder, or a folder of asset folders (one drawn per episode)")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--steps", type=int, default=100, help="time limit per episode (max_episode_steps)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=int, default=5, help="render every n-th step")
    ap.add_argument("--out", default="out/examples", help="folder for random_policy_gym.png / .gif")
    args = ap.parse_args(argv)
    one = os.path.isfile(os.path.join(args.asset, "asset.xml"))
    env = gymnasium.make(twin.envs.ENV_ID, **({"asset": args.asset} if one else {"assets": args.asset}),
                         joint="random", render_mode="rgb_array", max_episode_steps=args.steps)
    env.action_space.seed(args.seed)
    frames, returns, valid = [], [], True
    for ep in range(args.episodes):
        obs, info = env.reset(seed=args.seed + ep)
        total, done, t = 0.0, False, 0
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            valid &= env.observation_space.contains(obs)
            total, done, t = total + reward, terminated or truncated, t + 1
            if t % args.every == 0:
                frames.append(env.render())
        returns.append(total)
        print(f"episode {ep}: {info['asset']} {info['joint']} return {total:.2f} over {t} steps, "
              f"success {info['success']}")
    env.close()
    strip = save_strip(frames, os.path.join(args.out, "random_policy_gym.png"))
    save_gif(frames, os.path.join(args.out, "random_policy_gym.gif"))
    ok = valid and len(returns) == args.episodes
    print(f"random_policy_gym: {args.episodes} episodes, mean return {np.mean(returns):.2f}, observations "
          f"{'valid' if valid else 'OUT OF SPACE'}, frames {strip}: {'SUCCESS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
