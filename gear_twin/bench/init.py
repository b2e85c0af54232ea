"""`gear-twin bench init`: the coarse init alone (``gear.init.coarse_init`` on each state's fused train
depth, as ``gear.reconstruct.init_stage`` runs it) on a split of the random families or on given captures,
scored against gt/: parts found, joint types and axes matched (``gear.metrics.match_joints``), time.

A build takes minutes per object; the init takes seconds. This is the loop for tuning the init on the dev
split (``--set init.FIELD=V`` as in a build) before a full ``gear-twin bench suite`` confirms a change.
The EM refines what the init finds, so "right" here is looser than the suite's success (``InitBounds``);
ground truth is read only to score.

Writes OUT/init.json and OUT/init.md; captures are synthesized into OUT/captures/ (reused by a later run).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from gear.errors import NoMotionError
from gear.io import load_scene
from gear.io.gt import load_gt
from gear.metrics import JointMotion, match_joints
from gear.reconstruct import depth_init
from gear_twin.bench.options import SuiteOptions
from gear_twin.bench.score import gt_diagonal, worst
from gear_twin.bench.suite import plan, synthesize
from gear_twin.build import pipeline_settings
from gear_twin.config import parse_set


@dataclass(frozen=True)
class InitBounds:
    """When the coarse init counts as right on one object: as many moving parts as the truth and every
    true joint matched by one of its type within these bounds (what the EM starts from)."""

    axis_ang_deg: float = 2.0
    """Axis Ang (degrees) at most this."""
    geo_deg: float = 5.0
    """Geo Dist of a revolute joint (degrees) at most this."""
    geo_frac: float = 0.02
    """Geo Dist of a prismatic joint at most this fraction of the object's diagonal."""


def init_motions(init) -> list[JointMotion]:
    """The init's joints as ``gear.metrics.JointMotion`` start -> end (its transforms map the canonical
    state to the other one, so an 'end' canonical state reverses the motion)."""
    sign = 1.0 if init.canonical == 0 else -1.0
    return [JointMotion(t, np.asarray(a, float), np.asarray(o, float), sign * float(q))
            for t, a, o, q in zip(init.joint_types, init.axes, init.origins, init.amounts)]


def score_init(init, obj_dir: str, bounds: InitBounds = InitBounds()) -> dict:
    """{'parts_true', 'parts_found', 'types_found', 'right', 'axis_ang' (worst matched), 'geo_rev_deg',
    'geo_pri_frac' (worst matched, per type), 'joints'} of one init against ``obj_dir``/gt."""
    gt = load_gt(obj_dir)
    gts = [JointMotion(j.type, np.asarray(j.axis), np.asarray(j.origin), j.motion) for j in gt.joints]
    recs = match_joints(init_motions(init), gts)
    diag = gt_diagonal(obj_dir)
    ok = [r["status"] == "matched" and r["axis_ang"] <= bounds.axis_ang_deg and
          (r["geo_dist"] <= bounds.geo_deg if r["type"] == "revolute" else r["geo_dist"] <= bounds.geo_frac * diag)
          for r in recs]
    matched = [r for r in recs if r["status"] == "matched"]
    return {"parts_true": len(gts), "parts_found": init.num_parts, "types_found": list(init.joint_types),
            "right": bool(all(ok) and init.num_parts == len(gts)),
            "axis_ang": worst(r["axis_ang"] for r in matched),
            "geo_rev_deg": worst(r["geo_dist"] for r in matched if r["type"] == "revolute"),
            "geo_pri_frac": worst(r["geo_dist"] / diag for r in matched if r["type"] == "prismatic"),
            "joints": recs, "diagonal": diag}


def run_init(capture: str, settings) -> tuple[object, float]:
    """(CoarseInit, seconds) of one capture with ``settings`` (gear.init.InitSettings), run as the pipeline
    runs it (gear.reconstruct.depth_init: each state's fused train depth, free space from the train
    views). ``init.points = surfels`` needs fitted surfels, which this benchmark does not make."""
    if settings.points != "depth":
        raise ValueError(f"bench init runs the init on fused depth (init.points=depth), got init.points={settings.points!r}")
    scene = load_scene(capture, load_test=False)
    t0 = time.perf_counter()
    init, _ = depth_init(scene, None, settings)
    return init, time.perf_counter() - t0


def bench_init(o: SuiteOptions, out: str, say: Callable[[str], None] = print) -> dict:
    """Synthesize the objects of ``o`` (as ``bench suite``), run and score the init on each; writes
    OUT/init.json and OUT/init.md and returns {'rows', 'summary'}. ``o.sets`` are ``init.FIELD=V`` flags
    over ``o.preset``; the other build options do not apply."""
    bad = [s for s in o.sets if not s.startswith("init.")]
    if bad:
        raise ValueError(f"bench init takes only init.* settings, got {bad}")
    settings = pipeline_settings(o.preset, parse_set(list(o.sets)), seed=o.seed).init
    os.makedirs(out, exist_ok=True)
    objs = plan(o, out)
    for e in synthesize(objs, o, say):
        say(f"error: {e}")
    rows = []
    for k, ob in enumerate(objs):
        row = {"name": ob.name, "family": ob.family, "seed": ob.seed}
        if not os.path.isdir(ob.capture):
            row.update(error="no capture")
        else:
            try:
                init, sec = run_init(ob.capture, settings)
                row.update(score_init(init, ob.capture), seconds=round(sec, 2), canonical=init.canonical)
            except NoMotionError as e:
                row.update(error=f"no motion: {e}")
        rows.append(row)
        say(_progress(k + 1, len(objs), row))
    summary = _summary(rows)
    summary["options"] = {"preset": o.preset, "sets": list(o.sets), "split": o.split, "n": o.n,
                          "families": list(o.families or ()), "objects": list(o.objects), "noise": o.noise,
                          "bounds": asdict(InitBounds())}
    with open(os.path.join(out, "init.json"), "w") as f:
        json.dump({"summary": summary, "rows": rows}, f, indent=2, default=str)
    with open(os.path.join(out, "init.md"), "w") as f:
        f.write(init_markdown(rows, summary))
    return {"rows": rows, "summary": summary}


def _progress(k: int, n: int, row: dict) -> str:
    if "error" in row:
        return f"[{k}/{n}] {row['name']}: {row['error']}"
    types = ",".join(t[:3] for t in row["types_found"]) or "-"
    ang = row["axis_ang"]
    return (f"[{k}/{n}] {row['name']}: parts {row['parts_found']}/{row['parts_true']} ({types}), axis "
            f"{'-' if ang is None else f'{ang:.2f}°'}, right {'yes' if row['right'] else 'no'}, {row['seconds']:.1f} s")


def _rate(rows: list[dict]) -> float | None:
    return round(100.0 * sum(bool(r.get("right")) for r in rows) / len(rows), 1) if rows else None


def _summary(rows: list[dict]) -> dict:
    fams = sorted({r["family"] for r in rows})
    single = [r for r in rows if r.get("parts_true") == 1]
    multi = [r for r in rows if (r.get("parts_true") or 0) >= 2]
    secs = [r["seconds"] for r in rows if "seconds" in r]
    return {"objects": len(rows), "right": _rate(rows), "right_single": _rate(single), "right_multi": _rate(multi),
            "per_family": {f: _rate([r for r in rows if r["family"] == f]) for f in fams},
            "median_seconds": float(np.median(secs)) if secs else None}


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def init_markdown(rows: list[dict], summary: dict) -> str:
    """The table of OUT/init.md: one row per object, then the rates per family."""
    lines = ["# Coarse init", "", f"Right on {_fmt(summary['right'], '')}% of {summary['objects']} objects "
             f"(1 part: {_fmt(summary['right_single'], '')}%, 2+: {_fmt(summary['right_multi'], '')}%); median "
             f"{_fmt(summary['median_seconds'], '.1f')} s per init. Bounds: {InitBounds()}.", "",
             "| object | parts found/true | types | right | Axis Ang (worst) | Geo rev ° | Geo pri / diag | s |",
             "|---|--:|---|---|--:|--:|--:|--:|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['name']} | - | - | no ({r['error']}) | - | - | - | - |")
            continue
        lines.append(f"| {r['name']} | {r['parts_found']}/{r['parts_true']} | {','.join(t[:3] for t in r['types_found'])} "
                     f"| {'yes' if r['right'] else 'no'} | {_fmt(r['axis_ang'], '.2f')} | {_fmt(r['geo_rev_deg'], '.2f')} "
                     f"| {_fmt(r['geo_pri_frac'], '.4f')} | {r['seconds']:.1f} |")
    lines += ["", "| family | right % |", "|---|--:|"]
    lines += [f"| {f} | {_fmt(v, '')} |" for f, v in summary["per_family"].items()]
    return "\n".join(lines) + "\n"
