"""Shared by tests/test_build*.py: one tiny synthesized capture per test session, copied per test."""
from __future__ import annotations

import dataclasses
import os
import shutil

TINY = dict(views=12, test_views=2, res=64, seed=0)
"""Tiny capture: low resolution, few views (keeps the default-suite build tests fast)."""

CUT = [f"--set={kv}" for kv in (
    "recon.iterations=10", "em.iterations=10", "em.alternate_every=5", "em.classify_at=5", "em.test_views=1",
    "mesh.voxel_frac=0.01", "export.collision=convex_hull", "check.observed.max_views=6", "check.physics.sim_seconds=2",
    "build.retry=")]
"""``--set`` flags cutting the fast preset further for the tiny scene (a ~40 s CPU build; its asset fails the
check at this size, so no retries: test_build.py covers them with a replayed reconstruction)."""


def tiny_scene(tmp_path_factory, name: str = "cabinet_door", static: bool = False) -> str:
    """Synthesize (once per session) a tiny two-state capture of ``name``; ``static``: both states at the
    start value (nothing moves). Returns its folder (treat as read-only: copy before modifying)."""
    from benchgen.synth import SynthSettings, synthesize
    from benchgen import procedural

    root = os.path.join(str(tmp_path_factory.getbasetemp()), f"tiny_{name}{'_static' if static else ''}")
    if os.path.isfile(os.path.join(root, "transforms_train_end.json")):
        return root
    obj = procedural.make(name, seed=TINY["seed"])
    if static:
        obj = dataclasses.replace(obj, joints=tuple(
            dataclasses.replace(j, state_values={s: j.state_values["start"] for s in j.state_values}) for j in obj.joints))
    synthesize(obj, root, SynthSettings(**TINY))
    return root


def copy_scene(src: str, dst: str) -> str:
    """A writable copy of a capture (without gt/, which build must never need)."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("gt"))
    return dst


def tree_snapshot(root: str) -> dict[str, bytes]:
    """Relative path -> bytes of every file under root (to show nothing was touched)."""
    out = {}
    for dp, _, files in os.walk(root):
        for f in files:
            p = os.path.join(dp, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = fh.read()
    return out


def leftovers(parent: str) -> list[str]:
    """Hidden staging folders ('.NAME.partial-*' / '.old-*') left in ``parent``."""
    return sorted(f for f in os.listdir(parent) if ".partial-" in f or ".old-" in f) if os.path.isdir(parent) else []
