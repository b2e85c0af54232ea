"""A build that uses its own check: when the first asset fails, build again with the next strategy and keep
the attempt the check likes best. The verdict stays honest: the asset kept is the first attempt that
passes, else the one that reproduces the capture best (a part dropped only where the held-out views do not
render worse without it), then with the fewest failed checks (``best``; still marked FAILED), and build.json
lists every attempt with its parts, verdict and time. Ground truth is never read.

Strategies (``BuildSettings.retry``):
- ``fewer_parts``: the reconstruction's next-best model, one movable part fewer (``--num-parts K-1``): the
  coarse init keeps its K-1 strongest parts, so a spurious part (a sliver, a part seen twice) goes.
- ``budget``: twice the per-state fit and EM iterations (same schedule ratios).

Only a failed reconstruction check starts a retry: failures in the export's own groups (``EXPORT_GROUPS``:
collision offsets, masses, dynamics) come out the same from any reconstruction.
"""
from __future__ import annotations

import dataclasses
import logging
import os
import shutil
from dataclasses import dataclass
from typing import Optional

log = logging.getLogger(__name__)

STRATEGIES = ("fewer_parts", "budget")
"""The strategies ``BuildSettings.retry`` may name."""


@dataclass
class Attempt:
    """One reconstruct -> export -> check of a build, in its own folder until it is kept."""

    strategy: str
    """'first' or a strategy name."""
    folder: str
    """Where its result/, check/ and asset files are."""
    result: object
    rdir: str
    paths: object
    report: object
    seconds: float

    def record(self) -> dict:
        """Its line in build.json."""
        return {"strategy": self.strategy, "parts": len(self.result.joints),
                "joint_types": [j.type for j in self.result.joints], "passed": bool(self.report.passed),
                "failed_checks": len(self.report.failures),
                "failures": [f"{c.group}:{c.name} {c.detail}".strip() for c in self.report.failures][:10],
                "heldout_loss": heldout(self),
                "seconds": round(self.seconds, 1)}


def strategy_settings(eff, strategy: str, first: Attempt):
    """The build settings of a retry with ``strategy`` after ``first``, or None when it does not apply."""
    if strategy == "fewer_parts":
        k = len(first.result.joints)
        if eff.run.get("num_parts") is not None or k < 2:
            return None
        return dataclasses.replace(eff, run={**eff.run, "num_parts": k - 1})
    if strategy == "budget":
        p = eff.pipeline
        em = dataclasses.replace(p.em, iterations=2 * p.em.iterations, alternate_every=2 * p.em.alternate_every,
                                 classify_at=2 * p.em.classify_at)
        recon = dataclasses.replace(p.recon, iterations=2 * p.recon.iterations)
        return dataclasses.replace(eff, pipeline=dataclasses.replace(p, em=em, recon=recon))
    raise ValueError(f"unknown retry strategy {strategy!r}; use one of {STRATEGIES}")


def expected_seconds(strategy: str, first: Attempt) -> float:
    """How long a retry with ``strategy`` should take, from the first attempt."""
    return first.seconds * (2.0 if strategy == "budget" else 1.0)


def heldout(attempt: Attempt) -> float | None:
    """The held-out render loss of an attempt's final model (``result.selection['heldout_final']``), None
    where it was not recorded."""
    x = (getattr(attempt.result, "selection", None) or {}).get("heldout_final")
    return None if x is None else float(x)


def best(attempts: list[Attempt]) -> Attempt:
    """The first attempt that passed, else the one with the fewest failed ``observed`` checks (renders
    against the capture), then one that is not ``fewer_parts``, then the fewest failed checks, the
    earliest on a tie. A failing ``fewer_parts`` attempt whose held-out render loss is higher than the first
    attempt's is not a candidate.

    A model that does not reproduce the capture (a door merged into the carcass) is worse than one that
    does but whose parts clash in the simulator, however many rows each fails. ``fewer_parts`` drops a
    part that the reconstruction's own model selection kept, so only the capture (or a pass) overrules
    that selection, never the row count: two doors found as two parts fail a penetration row per pair that
    one part holding both doors cannot. The held-out render loss (``heldout``, in build.json) does not
    decide either: with the same budget, the two readings of one drawer bank came within 0.05% of each
    other, and a ``budget`` attempt's loss is lower for its longer fit whatever its part count. It vetoes:
    a model one part short that renders the held-out views worse than the first attempt (same budget) did
    not show that part to be spurious, even where it fails fewer rows (a per-part depth row cannot fail on a
    part that is not there)."""
    passed = [a for a in attempts if a.report.passed]
    if passed:
        return passed[0]
    ref = heldout(attempts[0])

    def vetoed(a: Attempt) -> bool:
        loss = heldout(a)
        return a.strategy == "fewer_parts" and None not in (loss, ref) and loss > ref

    return min([a for a in attempts if not vetoed(a)],
               key=lambda a: (sum(c.group == "observed" for c in a.report.failures), a.strategy == "fewer_parts",
                              len(a.report.failures)))


ASSET_ENTRIES = ("result", "check", "assets", "README.md", "export_report.json", "scene.xml")
"""What an attempt writes into its folder besides the URDF and the MJCF (named after the URDF)."""


def adopt(attempt: Attempt, root: str, urdf_name: str) -> None:
    """Move a retry's files from its folder into the build folder ``root``, replacing the first attempt's."""
    stem = urdf_name[: -len(".urdf")]
    for name in ASSET_ENTRIES + (urdf_name, f"{stem}.xml"):
        dst, src = os.path.join(root, name), os.path.join(attempt.folder, name)
        if os.path.isdir(dst):
            shutil.rmtree(dst)
        elif os.path.exists(dst):
            os.remove(dst)
        if os.path.exists(src):
            os.rename(src, dst)
    shutil.rmtree(attempt.folder, ignore_errors=True)


def retry_folder(root: str, k: int, strategy: str) -> str:
    """A hidden folder inside the build's staging folder for retry ``k``."""
    path = os.path.join(root, f".attempt-{k}-{strategy}")
    os.makedirs(path)
    return path


EXPORT_GROUPS = ("interaction",)
"""Check groups about what the export made of a reconstruction (collision offsets, masses, dynamics, handle
reach): a new reconstruction does not change them, so failures there alone start no retry."""


def plan(eff, first: Attempt) -> list[tuple[str, object]]:
    """(strategy, settings) of the retries that apply, in order, as far as the time cap allows (checked
    again before each one starts: ``fits``). None when every failed check is an export one (EXPORT_GROUPS)."""
    if all(c.group in EXPORT_GROUPS for c in first.report.failures):
        log.info("no retry: only export checks failed (%s); another reconstruction would not change them",
                 ", ".join(f"{c.group}:{c.name}" for c in first.report.failures))
        return []
    out = []
    for st in eff.build.retry:
        e = strategy_settings(eff, st, first)
        if e is not None:
            out.append((st, e))
    return out


def fits(eff, strategy: str, first: Attempt, elapsed: float) -> bool:
    """Whether a retry with ``strategy`` may start after ``elapsed`` seconds of the build."""
    return elapsed + expected_seconds(strategy, first) <= eff.build.retry_time_cap_s


def note(kept: Attempt, attempts: list[Attempt]) -> Optional[str]:
    """The one-line summary of the retries for the terminal (None when there was none)."""
    if len(attempts) == 1:
        return None
    tried = ", ".join(f"{a.strategy} ({'PASS' if a.report.passed else f'{len(a.report.failures)} failed'})"
                      for a in attempts)
    return f"the first asset failed its check; tried {tried}; kept {kept.strategy}"
