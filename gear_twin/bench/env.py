"""``gear-twin bench env``: steps per second of ``GearTwin/Articulate-v0`` on one core, with and without
rendering, and the scripted handle opener's success over many assets.

Why: a twin is only useful to robot learning if its environment steps fast; and the scripted opener is the
yardstick that a built asset can be opened the way its export says (handle site, q = 0 closed).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from twin.envs.articulate import ArticulateEnv, asset_folders
from twin.envs.opener import run_opener
from twin.envs.settings import EnvSettings


@dataclass(frozen=True)
class StepRate:
    """Throughput of one configuration."""

    asset: str
    """Asset folder."""
    render: bool
    """Whether every step also rendered an rgb_array frame."""
    steps: int
    """Environment steps timed."""
    seconds: float
    """Wall time of those steps (s), resets included."""

    @property
    def steps_per_s(self) -> float:
        return self.steps / max(self.seconds, 1e-12)


@dataclass(frozen=True)
class OpenerRow:
    """One scripted opening."""

    asset: str
    """Asset folder."""
    joint: str
    """Joint opened."""
    slide: bool
    """Prismatic (True) or hinge."""
    target: float
    """Target joint value (rad or m)."""
    reached: float
    """Joint value at the end (rad or m)."""
    span: float
    """The joint's range (rad or m)."""
    success: bool
    """Within the environment's tolerance of the target before the time limit."""
    sim_s: float
    """Simulated time used (s)."""


def pin_to_one_core() -> int | None:
    """Restrict this process to one CPU (the first it may use); returns it, or None where unsupported."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return cpu
    except (AttributeError, OSError):
        return None


def step_rate(asset: str, steps: int = 2000, render: bool = False, seed: int = 0) -> StepRate:
    """Time ``steps`` random-action steps (seeded) of the environment on ``asset``; resets when an episode ends
    (every 500 steps at most)."""
    env = ArticulateEnv(asset=asset, render_mode="rgb_array" if render else None)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    actions = [env.action_space.sample() for _ in range(steps)]  # drawn before timing
    start, t = time.perf_counter(), 0
    for i, a in enumerate(actions):
        _, _, terminated, _, _ = env.step(a)
        if render:
            env.render()
        t += 1
        if terminated or t >= 500:
            env.reset(seed=seed + i)
            t = 0
    seconds = time.perf_counter() - start
    env.close()
    return StepRate(asset, render, steps, seconds)


def open_all(assets: list[str], target: float | str = "open", seed: int = 0, max_time_s: float = 10.0,
             all_joints: bool = False) -> list[OpenerRow]:
    """Run the scripted opener on each asset's first graspable joint (or every one) toward ``target``."""
    rows = []
    for asset in assets:
        try:
            probe = ArticulateEnv(asset=asset)
        except ValueError:  # an export without handle sites: nothing to open, a failure of the asset
            rows.append(OpenerRow(asset, "(no handle site)", False, math.nan, math.nan, math.nan, False, 0.0))
            continue
        names = probe.scene.joint_names if all_joints else probe.scene.joint_names[:1]
        dt = probe.settings.frame_skip * probe.scene.model.opt.timestep
        probe.close()
        for name in names:
            env = ArticulateEnv(asset=asset, joint=name, target=target, settings=EnvSettings())
            ok, info, steps = run_opener(env, seed=seed, max_steps=int(round(max_time_s / dt)))
            j = env.joint
            rows.append(OpenerRow(asset, name, j.slide, env.target_q, info["q"], j.hi - j.lo, ok, steps * dt))
            env.close()
    return rows


def rate_table(rates: list[StepRate], cpu: int | None) -> list[str]:
    """Markdown table of step rates."""
    lines = [f"one core (cpu {cpu if cpu is not None else 'unpinned'}), random actions, frame_skip "
             f"{EnvSettings().frame_skip} (50 Hz control), render {EnvSettings().render_size[1]}x"
             f"{EnvSettings().render_size[0]}", "",
             "| asset | render | steps | s | steps/s | ms/step |", "|---|---|---|---|---|---|"]
    for r in rates:
        lines.append(f"| {os.path.basename(os.path.normpath(r.asset))} | {'yes' if r.render else 'no'} | {r.steps} | "
                     f"{r.seconds:.2f} | {r.steps_per_s:.0f} | {1000.0 / r.steps_per_s:.3f} |")
    return lines


def opener_table(rows: list[OpenerRow]) -> list[str]:
    """Markdown table of scripted openings, with the success count last."""
    lines = ["| asset | joint | type | target | reached | range | success | sim s |", "|---|---|---|---|---|---|---|---|"]
    root = os.path.commonpath([os.path.abspath(r.asset) for r in rows]) if len(rows) > 1 else ""
    for r in rows:
        rel = os.path.relpath(os.path.abspath(r.asset), root) if root else "."
        name = rel if rel != "." else os.path.basename(os.path.normpath(r.asset))
        unit = (lambda v: f"{v:.3f} m") if r.slide else (lambda v: f"{math.degrees(v):.1f} deg")
        lines.append(f"| {name} | {r.joint} | {'slide' if r.slide else 'hinge'} "
                     f"| {unit(r.target)} | {unit(r.reached)} | {unit(r.span)} | {'yes' if r.success else 'no'} | "
                     f"{r.sim_s:.2f} |")
    lines += ["", f"success: {sum(r.success for r in rows)} of {len(rows)}"]
    return lines


def expand(paths: list[str]) -> list[str]:
    """Asset folders named by ``paths``: each an asset folder or a folder of them."""
    out: list[str] = []
    for path in paths:
        is_asset = os.path.isfile(os.path.join(path, "asset.xml"))
        out += asset_folders(path, None) if is_asset else asset_folders(None, path)
    return list(dict.fromkeys(out))


def mean_rate(rates: list[StepRate], render: bool) -> float:
    """Mean steps/s over the rates with or without rendering."""
    vals = [r.steps_per_s for r in rates if r.render == render]
    return float(np.mean(vals)) if vals else float("nan")
