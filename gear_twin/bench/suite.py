"""`gear-twin bench suite`: synthesize a split of the random object families, build each object with the
defaults a user gets (``gear-twin build`` through ``gear_twin.batch``), score it (``gear_twin.bench.score``)
and write one table (OUT/suite.md + OUT/suite.json).

Layout of OUT/: ``captures/<name>/`` (the synthesized captures, ``<name>`` = family-seed), ``builds/<name>/``
(each object's build folder, as ``gear-twin build`` writes it), ``suite.json``, ``suite.md``, and the batch's
own ``batch.json`` / ``batch.md``. A second run with the same OUT/ reuses the captures and the finished
builds (resumable); ``--overwrite`` rebuilds.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Optional

from benchgen.suite import split_objects
from gear_twin.batch import plan_jobs, run_batch, unique_names
from gear_twin.batch_model import BatchOptions, Row
from gear_twin.bench.options import SuiteOptions
from gear_twin.bench.score import CLEAN, NOISY, score
from gear_twin.bench.tables import suite_markdown, summary
from gear_twin.retry import EXPORT_GROUPS


@dataclass
class SuiteObject:
    """One object of the suite."""

    name: str
    capture: str
    family: str = "-"
    seed: Optional[int] = None


@dataclass
class SuiteRun:
    """The rows and the summary of a run."""

    rows: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def plan(o: SuiteOptions, out: str) -> list[SuiteObject]:
    """The suite's objects: the split's (family, seed) pairs, or the given capture folders."""
    if o.objects:
        names = unique_names(list(o.objects))
        return [SuiteObject(n, os.path.abspath(p), recorded_family(p)) for n, p in zip(names, o.objects)]
    return [SuiteObject(f"{fam}-{seed}", os.path.join(out, "captures", f"{fam}-{seed}"), fam, seed)
            for fam, seed in split_objects(o.split, o.n, list(o.families) if o.families else None)]


def recorded_family(capture: str) -> str:
    """The family a capture made by ``gear-twin synth --random`` records in ``gt/synth.json`` (for the
    per-family table only), '-' for any other folder."""
    try:
        with open(os.path.join(capture, "gt", "synth.json")) as f:
            family = json.load(f).get("family")
    except (OSError, ValueError, AttributeError):
        return "-"
    return family if isinstance(family, str) and family else "-"


def synthesize(objs: list[SuiteObject], o: SuiteOptions, say: Callable[[str], None]) -> list[str]:
    """Write every missing capture (``gear-twin synth --random``, ``o.jobs`` at a time); returns errors."""
    todo = [ob for ob in objs if ob.seed is not None and not os.path.isfile(os.path.join(ob.capture, "gt", "synth.json"))]

    def one(ob: SuiteObject) -> str | None:
        cmd = [sys.executable, "-m", "gear_twin", "synth", "--random", str(ob.seed), "--family", ob.family,
               "-o", ob.capture, "--noise", o.noise, "--overwrite", "-q", *o.synth_args]
        r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
        return None if r.returncode == 0 else f"{ob.name}: synth failed ({r.returncode}): {r.stderr.strip()[-300:]}"

    if todo:
        say(f"synthesizing {len(todo)} capture(s) ({o.jobs} at a time)")
    with ThreadPoolExecutor(max_workers=max(1, o.jobs)) as pool:
        return [e for e in pool.map(one, todo) if e]


def _row(ob: SuiteObject, r: Row, o: SuiteOptions) -> dict:
    """The table row of one built object (metrics when the build wrote a result and gt/ exists)."""
    build = r.build or {}
    res_dir = os.path.join(r.out_dir, "result")
    row = {"name": ob.name, "family": ob.family, "seed": ob.seed, "verdict": r.verdict, "exit_code": r.exit_code,
           "check": "PASS" if build.get("status") == "passed" else ("FAIL" if build.get("status") else "-"),
           "reason": r.reason, "wall_s": r.wall_s, "peak_mb": r.peak_mb, "timings": build.get("timings", {}),
           "report": os.path.join(r.out_dir, "report.html")}
    if os.path.isfile(os.path.join(res_dir, "result.json")):
        with open(os.path.join(res_dir, "result.json")) as f:
            res = json.load(f)
        row["stage_timings"] = res.get("timings", {})
        row["types_found"] = [j["type"] for j in res["joints"]]
    if os.path.isfile(os.path.join(res_dir, "result.json")) and os.path.isfile(os.path.join(ob.capture, "gt", "trans.json")):
        row.update(score(res_dir, ob.capture, NOISY if o.noise != "none" else CLEAN))
        row["types_true"] = [j["type"] for j in row["metrics"]["joints"]]
    else:
        row.update(success=False, parts_true=None, parts_found=len(row.get("types_found", [])) or None)
    row["agree"] = (row["check"] == "PASS") == bool(row["success"]) if row["parts_true"] is not None else None
    # the verdict of the reconstruction rows alone (without the export's collision / mass / dynamics rows)
    recon_failed = [f for f in build.get("failures", []) if f.split(":", 1)[0] not in EXPORT_GROUPS]
    row["check_recon"] = "-" if row["check"] == "-" else ("FAIL" if recon_failed else "PASS")
    row["agree_recon"] = ((row["check_recon"] == "PASS") == bool(row["success"])
                          if row["parts_true"] is not None and row["check"] != "-" else None)
    return row


def run_suite(o: SuiteOptions, out: str, say: Callable[[str], None] = print) -> SuiteRun:
    """Synthesize, build, score; writes OUT/suite.json and OUT/suite.md and returns the run."""
    os.makedirs(out, exist_ok=True)
    objs = plan(o, out)
    run = SuiteRun()
    errors = synthesize(objs, o, say)
    for e in errors:
        say(f"error: {e}")
    ready = [ob for ob in objs if os.path.isdir(ob.capture)]
    by_name = {ob.name: ob for ob in ready}
    args = ["--preset", o.preset, "--seed", str(o.seed)] + [f"--set={s}" for s in o.sets]
    jobs = plan_jobs([ob.capture for ob in ready], os.path.join(out, "builds"), args)
    assert [j.name for j in jobs] == [ob.name for ob in ready], "the batch names jobs by folder, as the suite does"
    t0 = time.perf_counter()

    def on_row(r: Row) -> None:
        row = _row(by_name[r.name], r, o)
        run.rows.append(row)
        say(_progress(len(run.rows), len(ready), row, time.perf_counter() - t0))

    run_batch(jobs, BatchOptions(workers=o.jobs, ray=o.ray, overwrite=o.overwrite, summary_dir=out), on_row)
    order = {ob.name: k for k, ob in enumerate(objs)}
    run.rows.sort(key=lambda r: order.get(r["name"], 0))
    run.summary = summary(run.rows)
    run.summary["options"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in o.__dict__.items()}
    run.summary["synth_errors"] = errors
    with open(os.path.join(out, "suite.json"), "w") as f:
        json.dump({"summary": run.summary, "rows": run.rows}, f, indent=2, default=str)
    with open(os.path.join(out, "suite.md"), "w") as f:
        f.write(suite_markdown(run.rows, run.summary, o))
    return run


def _progress(k: int, n: int, row: dict, elapsed: float) -> str:
    parts = f"{row.get('parts_found')}/{row.get('parts_true')}" if row.get("parts_true") is not None else "-"
    types = ",".join(t[:3] for t in row.get("types_found", [])) or "-"
    ang = row.get("metrics", {}).get("axis_ang") if row.get("metrics") else None
    ok = "yes" if row.get("success") else "no"
    return (f"[{k}/{n}] {row['name']}: parts {parts} ({types}), axis {ang if ang is None else f'{ang:.3f}°'}, "
            f"check {row['check']}, success {ok}, build {row.get('wall_s') or 0:.0f} s (elapsed {elapsed:.0f} s)")
