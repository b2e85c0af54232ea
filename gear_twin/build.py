"""The build: capture -> reconstruct -> export -> check -> report, behind `gear-twin build`.

One command composing the stages (each still runnable alone: ``gear-twin reconstruct / export / check``).
OUT/ receives the asset folder (asset.urdf, asset.xml, scene.xml, assets/, README.md, export_report.json),
result/ (the ArticulationResult), check/ (report.json + images), report.html, settings.json (the
effective settings + flags) and settings.toml (the same settings as a preset: ``--preset OUT/settings.toml``
repeats the run), build.json (status, timings, degradations), build.log (every log message, debug
included) and, when a check fails, FAILED.

Inputs are validated before any heavy work (flags, settings, output folder writability, the whole capture,
a cheap motion pre-check). Everything is written into a temp folder beside OUT and moved into place at the
end, so an error or Ctrl-C never leaves a half-written asset and never touches an existing folder unless
``--overwrite``. Exit codes: 0 = the check passed, 1 = the asset was written but failed its check,
2 = unusable input (one clear message), 130 = interrupted.
"""
from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
import torch
from scipy.spatial import cKDTree

from gear.errors import InputError, NoMotionError, NumPartsError
from gear.io import load_scene
from gear.io.result import save_result
from gear.maths import object_scale
from gear.em.settings import EMSettings
from gear.init.settings import InitSettings
from gear.mesh.tsdf import MeshSettings
from gear.recon.settings import ReconSettings
from gear.reconstruct import PipelineSettings, reconstruct
from gear_twin import logs, retry
from gear_twin.config import apply_overrides, load_preset, merge, parse_set, preset_path
from gear_twin.progress import StageProgress
from gear_twin.report import write_outputs
from gear_twin.staging import check_writable, staged_dir
from sim_checks import CheckSettings, save_report, validate
from twin.export import export
from twin.from_result import result_to_object
from twin.settings import ExportSettings

STAGES = ("inputs", "reconstruct", "export", "check", "report")


log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BuildSettings:
    """Checks and report options of ``gear-twin build`` itself (preset table ``[build]``)."""

    motion_tol: float = 0.02
    """Pre-check: a depth point has moved when no point of the other state lies within this fraction
    of the bounding diagonal."""
    min_moved_frac: float = 0.005
    """Pre-check: when fewer than this fraction of the points of either state moved, the capture shows
    no motion (NoMotionError, before reconstruction)."""
    preflight_points: int = 60000
    """Depth points per state (seeded subsample) used by the motion pre-check."""
    report_views: int = 3
    """Input views per state shown in report.html."""
    seed: int = 0
    """Seed of the pre-check's subsample."""
    retry: tuple[str, ...] = ("fewer_parts", "budget")
    """When the asset fails its check, build again with these strategies, in order, until one passes
    (gear_twin.retry): 'fewer_parts' drops the weakest movable part (the coarse init's next-best model,
    K - 1 parts; skipped with --num-parts or one part), 'budget' doubles the fit and EM iterations. The
    asset kept is the first attempt that passes, else the one that matches the capture best
    (gear_twin.retry.best); build.json lists every attempt. Empty = never retry."""
    retry_time_cap_s: float = 900.0
    """A retry starts only if the build's wall time so far plus the expected time of the retry (the first
    attempt's, twice that for 'budget') stays within this many seconds."""


@dataclass(frozen=True)
class Effective:
    """Every stage's settings for one build, plus the flags that selected them."""

    build: BuildSettings
    pipeline: PipelineSettings
    """Reconstruction settings (recon, init, em, mesh)."""
    export: ExportSettings
    """Asset export settings."""
    check: CheckSettings
    """Validation settings."""
    run: dict = field(default_factory=dict)
    """preset, sets, seed, num_parts, device."""

    def sections(self) -> dict:
        return {"build": dataclasses.asdict(self.build), **self.pipeline.to_dict(),
                "export": dataclasses.asdict(self.export), "check": dataclasses.asdict(self.check)}


@dataclass
class Outcome:
    """What a build produced (paths are final, after the move into place)."""

    out_dir: str
    urdf: str
    passed: bool
    failures: list
    timings: dict
    degraded: list
    result: object = None
    report: object = None
    attempts: list = field(default_factory=list)
    """One record per reconstruct -> export -> check (gear_twin.retry.Attempt.record), the first first."""
    retry_note: str | None = None
    """What the retries did (None when the first asset passed)."""


def _seeded(st, seed):
    if seed is not None and "seed" in {f.name for f in dataclasses.fields(st)}:
        return dataclasses.replace(st, seed=int(seed))
    return st


def _check_device(device: str) -> None:
    """--device: 'cpu' or 'cuda' (which must be usable by torch)."""
    if device not in ("cpu", "cuda"):
        raise InputError(f"--device must be cpu or cuda, got {device!r}")
    if device == "cuda":
        if not torch.cuda.is_available():
            raise InputError("--device cuda: no CUDA device is available to torch (use --device cpu)")


def pipeline_settings(preset: str | None = "fast", overrides: dict | None = None, seed: int | None = None) -> PipelineSettings:
    """Settings from a preset (name or TOML path) plus ``--set``-style overrides ({section: {field: v}});
    ``seed`` sets every stage's seed field that exists."""
    table = merge(load_preset(preset) if preset else {}, overrides or {})
    known = {"recon", "init", "em", "mesh", "export", "check"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"unknown settings section(s) {unknown}; known: {sorted(known)}")
    out = {}
    for name, cls in (("recon", ReconSettings), ("init", InitSettings), ("em", EMSettings),
                      ("mesh", MeshSettings)):
        st = apply_overrides(cls(), table.get(name))
        if seed is not None and "seed" in {f.name for f in dataclasses.fields(st)}:
            st = dataclasses.replace(st, seed=int(seed))
        out[name] = st
    return PipelineSettings(**out)


def resolve_settings(preset: Optional[str], sets: List[str], seed: Optional[int], num_parts: Optional[int],
                     device: str) -> Effective:
    """Preset tables + ``--set`` overrides -> every stage's frozen settings. Raises InputError."""
    _check_device(device)
    if num_parts is not None and num_parts < 1:
        raise InputError(f"--num-parts must be >= 1, got {num_parts}")
    try:
        table = merge(load_preset(preset) if preset else {}, parse_set(sets or []))
        build = _seeded(apply_overrides(BuildSettings(), table.pop("build", None)), seed)
        unknown = [st for st in build.retry if st not in retry.STRATEGIES]
        if unknown:
            raise ValueError(f"build.retry: unknown strategies {unknown}; use any of {list(retry.STRATEGIES)}")
        pipe = pipeline_settings(None, {k: v for k, v in table.items() if k not in ("export", "check")}, seed)
        pipe, device_notes = _device_pipeline(pipe, device)
        exp = _seeded(apply_overrides(ExportSettings(), table.get("export")), seed)
        chk = _seeded(apply_overrides(CheckSettings(), table.get("check")), seed)
    except (ValueError, FileNotFoundError, TypeError) as e:
        raise InputError(str(e)) from e
    run = {"preset": preset, "preset_file": preset_path(preset) if preset else None, "sets": list(sets or []),
           "seed": seed, "num_parts": num_parts, "device": device, "notes": device_notes}
    return Effective(build, pipe, exp, chk, run)


def _device_pipeline(pipe, device: str):
    """Put ``device`` into every pipeline stage that has a ``device`` field; returns (settings, notes)
    where notes name the stages that have none (they run on the CPU, recorded as a degradation)."""
    changes, cpu_only = {}, []
    for name in ("recon", "init", "em", "mesh"):
        st = getattr(pipe, name)
        if dataclasses.is_dataclass(st) and "device" in {f.name for f in dataclasses.fields(st)}:
            changes[name] = dataclasses.replace(st, device=device)
        else:
            cpu_only.append(name)
    notes = [f"--device {device}: stages {cpu_only} have no device setting and run on the CPU"] \
        if device != "cpu" and cpu_only else []
    return (dataclasses.replace(pipe, **changes) if changes else pipe), notes


def _state_points(views, n: int, rng: np.random.Generator) -> np.ndarray:
    """[M, 3] world points back-projected from every view's depth (seeded subsample of at most n)."""
    pts = [cam.backproject(views.depth[i])[views.depth[i] > 0] for i, cam in enumerate(views.cameras)]
    pts = np.concatenate(pts) if pts else np.zeros((0, 3))  # [M, 3]
    if len(pts) > n:
        pts = pts[rng.choice(len(pts), n, replace=False)]
    return pts


def motion_precheck(scene, s: BuildSettings) -> dict:
    """Cheap test that the two states differ: the fraction of each state's depth points with no point
    of the other state within ``motion_tol`` × diagonal. Raises NoMotionError when both are below
    ``min_moved_frac``; returns the measured fractions."""
    rng = np.random.default_rng(s.seed)
    clouds = [_state_points(st.train, s.preflight_points, rng) for st in scene.states]
    if min(len(c) for c in clouds) < 10:
        return {"moved_frac": None, "note": "too few depth points for the motion pre-check"}
    both = np.concatenate(clouds)  # [M0 + M1, 3]
    tol = s.motion_tol * object_scale(both, trim=0.005)
    frac = [float((cKDTree(clouds[1 - k]).query(clouds[k], distance_upper_bound=tol)[0] > tol).mean()) for k in (0, 1)]
    info = {"moved_frac": {scene.states[k].name: round(frac[k], 5) for k in (0, 1)}, "tol": tol}
    if max(frac) < s.min_moved_frac:
        raise NoMotionError(
            f"no motion between the states of {scene.root!r}: only {100 * frac[0]:.2f}% / {100 * frac[1]:.2f}% of the "
            f"depth points of {scene.states[0].name!r} / {scene.states[1].name!r} lie farther than "
            f"{s.motion_tol:g} x the object's size from the other state (need >= {100 * s.min_moved_frac:.2f}%). "
            "Capture the object in two different articulation states.")
    return info


def check_parts(result, num_parts: Optional[int]) -> None:
    """After reconstruction: no movable part -> NoMotionError; fewer than --num-parts -> NumPartsError."""
    if not result.joints:
        raise NoMotionError("reconstruction found no moving part between the two states "
                            f"(degradations: {'; '.join(result.degraded) or 'none'})")
    if num_parts is not None and len(result.joints) < num_parts:
        raise NumPartsError(f"--num-parts {num_parts} but only {len(result.joints)} part(s) move between the "
                            "states; pass a smaller --num-parts or omit it to estimate K")


def _fix_check_paths(report, tmp: str, final: str):
    """The check ran inside the temp folder: rewrite its paths to the final folder and re-save it."""
    sub = lambda p: p.replace(tmp, final) if isinstance(p, str) else p  # noqa: E731
    fixed = dataclasses.replace(report, asset=sub(report.asset), out_dir=sub(report.out_dir),
                                reference=sub(report.reference))
    save_report(fixed, os.path.join(tmp, "check"))
    return fixed


def _stage_reconstruct(scene, eff: Effective, work: str, prog: StageProgress, tag: str = ""):
    stage = "reconstruct" + tag
    prog.start(stage, "surfels -> coarse init -> EM -> meshes"
               + (f" (K = {eff.run['num_parts']})" if tag and eff.run.get("num_parts") else ""))
    rdir = os.path.join(work, "result")
    os.makedirs(rdir)
    result, meshes = reconstruct(scene, eff.pipeline, num_parts=eff.run["num_parts"], out_dir=rdir,
                                 progress=lambda m: prog.say(stage, m))
    check_parts(result, eff.run["num_parts"])
    save_result(result, rdir, meshes)
    prog.done(stage, f"{len(result.joints)} movable part(s): " + ", ".join(j.type for j in result.joints))
    return result, rdir


def _stage_export(result, rdir: str, eff: Effective, work: str, final: str, urdf_name: str, prog: StageProgress,
                  tag: str = ""):
    prog.start("export" + tag, "URDF + MJCF, collision, inertia")
    obj = result_to_object(result, rdir, eff.export.name)
    obj = dataclasses.replace(obj, meta={**obj.meta, "result_dir": os.path.join(final, "result")})
    paths = export(obj, work, eff.export, urdf_name=urdf_name)
    prog.done("export" + tag, f"{len(obj.parts)} links, {len(obj.joints)} joints")
    return paths


def _stage_check(paths, obj_dir: str, rdir: str, eff: Effective, work: str, final: str, prog: StageProgress,
                 tag: str = ""):
    prog.start("check" + tag, "MuJoCo + PyBullet vs the capture")
    report = validate(paths, obj_dir, eff.check, result=rdir, out_dir=os.path.join(work, "check"))
    report = _fix_check_paths(report, work, final)
    prog.done("check" + tag, "PASS" if report.passed else f"FAIL ({len(report.failures)} of {len(report.checks)} checks)")
    return report


def _attempt(strategy: str, scene, eff: Effective, work: str, final: str, obj_dir: str, urdf_name: str,
             prog: StageProgress, tag: str = "") -> retry.Attempt:
    """Reconstruct -> export -> check into ``work`` (the staging folder, or a retry's folder inside it)."""
    t0 = time.perf_counter()
    result, rdir = _stage_reconstruct(scene, eff, work, prog, tag)
    paths = _stage_export(result, rdir, eff, work, final, urdf_name, prog, tag)
    report = _stage_check(paths, obj_dir, rdir, eff, work, final, prog, tag)
    return retry.Attempt(strategy, work, result, rdir, paths, report, time.perf_counter() - t0)


def _attempts(scene, eff: Effective, tmp: str, final: str, obj_dir: str, urdf_name: str, prog: StageProgress,
              t0: float) -> tuple[retry.Attempt, list[retry.Attempt], list[str]]:
    """The first attempt and, when its asset fails the check, the retries of ``BuildSettings.retry``; the
    kept attempt's files end up in ``tmp``. Returns (kept, every attempt that made an asset, a note per
    retry that broke)."""
    first = _attempt("first", scene, eff, tmp, final, obj_dir, urdf_name, prog)
    attempts, broken = [first], []
    for k, (strategy, e) in enumerate(retry.plan(eff, first) if not first.report.passed else [], start=1):
        if not retry.fits(eff, strategy, first, time.perf_counter() - t0):
            log.info("retry %s skipped: it would pass the time cap of %.0f s", strategy, eff.build.retry_time_cap_s)
            continue
        folder = retry.retry_folder(tmp, k, strategy)
        try:
            attempts.append(_attempt(strategy, scene, e, folder, final, obj_dir, urdf_name, prog, f"+{strategy}"))
        except InputError as err:  # e.g. the reconstruction found fewer parts than asked for
            log.info("retry %s gave no asset: %s", strategy, err)
            shutil.rmtree(folder, ignore_errors=True)
            continue
        except Exception as err:  # a bug in a stage: it must not cost the build the asset it already has
            log.warning("retry %s broke; the earlier attempts stand", strategy, exc_info=True)
            broken.append(f"retry {strategy} broke ({type(err).__name__}: {err}); the earlier attempts stand "
                          "(traceback in build.log)")
            shutil.rmtree(folder, ignore_errors=True)
            continue
        if attempts[-1].report.passed:
            break
    kept = retry.best(attempts)
    for a in attempts:
        if a is not kept and a.folder != tmp:
            shutil.rmtree(a.folder, ignore_errors=True)
    if kept is not first:
        retry.adopt(kept, tmp, urdf_name)
        kept = dataclasses.replace(kept, folder=tmp, rdir=os.path.join(tmp, "result"))
    return kept, attempts, broken


def run_build(obj_dir: str, out: str, eff: Effective, overwrite: bool, console) -> Outcome:
    """The whole build (see module doc). Raises InputError for unusable input before heavy work."""
    if not out.endswith(".urdf") or os.path.basename(out) == ".urdf":
        raise InputError(f"-o must name the URDF file to write (…/asset.urdf), got {out!r}")
    final = check_writable(os.path.dirname(os.path.abspath(out)), overwrite)
    cap, dst, cwd = os.path.realpath(obj_dir), os.path.realpath(final), os.path.realpath(os.getcwd())
    if cap == dst or cap.startswith(dst + os.sep):
        raise InputError(f"the output folder {final!r} holds the capture {obj_dir!r}; choose another -o")
    if cwd == dst or cwd.startswith(dst + os.sep) or dst == os.path.dirname(dst):
        raise InputError(f"the output folder {final!r} is the current folder (or holds it); the whole folder is "
                         "written (and replaced with --overwrite): name a folder of its own, e.g. -o out/asset.urdf")
    t0 = time.perf_counter()
    with StageProgress(console) as prog:
        prog.start("inputs", f"loading {obj_dir}")
        scene = load_scene(obj_dir)
        pre = motion_precheck(scene, eff.build)
        prog.done("inputs", f"{sum(len(s.train) for s in scene.states)} train views, motion pre-check ok")
        with staged_dir(final, overwrite) as tmp, logs.log_file(os.path.join(tmp, "build.log")):
            kept, attempts, broken = _attempts(scene, eff, tmp, final, obj_dir, os.path.basename(out), prog, t0)
            result, paths, report = kept.result, kept.paths, kept.report
            prog.start("report", "report.html")
            degraded = list(dict.fromkeys(eff.run.get("notes", []) + list(result.degraded)
                                          + list(paths.report.degraded) + broken))
            timings = {**prog.timings, "total_before_report": time.perf_counter() - t0}
            outcome = Outcome(final, os.path.join(final, os.path.basename(out)), report.passed,
                              [f"{c.group}:{c.name} {c.detail}".strip() for c in report.failures], timings, degraded,
                              result, report, [a.record() for a in attempts], retry.note(kept, attempts))
            write_outputs(tmp, scene, result, paths.report, report, eff, outcome, pre)
            prog.done("report", "report.html")
    outcome.timings.pop("total_before_report", None)
    outcome.timings["report"] = prog.timings["report"]
    outcome.timings["total"] = time.perf_counter() - t0
    return outcome


