"""``validate(asset, obj_dir, settings) -> CheckReport``: does the twin behave like the captured object?

Stages (each adds rows to the report; a stage that cannot run adds failing rows saying why):
1. load   the MJCF and the URDF in MuJoCo, the URDF in PyBullet (DIRECT); any loader error, compiler
          warning or printed text is a failure carrying that text (sim_checks.asset).
2. kinematics / agreement   (sim_checks.kinematics) every joint from its 'start' to its 'end' value,
          set directly and driven by position servos (gravity on, fixed base); each link's motion vs the
          reference motion, and the simulators vs each other.
3. observed   render the MJCF at each observed state from the capture's cameras and compare silhouettes
          and depth with the capture (sim_checks.observed).
4. physics   (sim_checks.physics) 10 s free under gravity and 10 s tracking random targets in both simulators: finite, bounded
          speeds, limits respected; no deep penetration between non-adjacent links at rest.
5. interaction dynamics   (sim_checks.interaction_dynamics) a fingertip reaches each handle site and touches
          its part; the same push moves each joint alike in MuJoCo and PyBullet; no drift at rest at the
          closed and open keyframes.
6. interaction geometry   (sim_checks.interaction_geometry) the collision geometry lies on the visual
          surface (median and 95th percentile of first-hit offsets along rays, outside and from the
          cavities); each body's mass over its collision solid is a plausible density.

Reference motion (what the links must do between the two observed states), first that exists:
``result`` (an ArticulationResult or its folder: the reconstructed part motions), else the source joint
table the exporter recorded in ``export_report.json`` (``twin.report.ExportReport``) (for GT-exported procedural assets the model's own
motion), else the MJCF's own joints (then only the loaders' agreement is tested; noted in messages).
Ground-truth files of the capture are never read here.
"""
from __future__ import annotations

import logging
import os
import time
from dataclasses import asdict

from gear.io.result import ArticulationResult
from sim_checks import interaction_dynamics, interaction_geometry, kinematics, observed, physics
from sim_checks.asset import AssetFiles, load_all, resolve_asset
from sim_checks.report import Check, CheckReport, flag, save_report
from sim_checks.settings import CheckSettings
from twin.layout import AssetPaths

log = logging.getLogger(__name__)


def _stage(name: str, group: str, fn, checks: list[Check], timings: dict):
    """Run one stage; an unexpected error becomes a failing row with its text (and a logged traceback)."""
    t = time.perf_counter()
    try:
        return fn()
    except Exception as e:  # noqa: BLE001 - the report must say what broke, not crash the whole check
        log.exception("check stage %s failed", name)
        checks.append(flag(group, f"{name}-error", False, f"{type(e).__name__}: {e}"))
        return None
    finally:
        timings[name] = time.perf_counter() - t


def validate(asset: AssetPaths | AssetFiles | str | os.PathLike, obj_dir: str | None = None,
             settings: CheckSettings = CheckSettings(), *, result: ArticulationResult | str | None = None,
             out_dir: str | None = None) -> CheckReport:
    """Check ``asset`` (AssetPaths, URDF path or asset folder) against the capture ``obj_dir``.

    ``result``: an ArticulationResult or a result folder giving the reference part motion (see module
    doc). ``out_dir``: where report.json and the side-by-side PNGs go (nothing written when None).
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    checks: list[Check] = []
    files = resolve_asset(asset)
    loaded = load_all(files, checks, settings.pybullet_timestep)
    messages = list(loaded.messages)
    messages += [f"export degraded: {d}" for d in (files.export_report.degraded if files.export_report else ())]
    timings["load"] = time.perf_counter() - t0
    per_view, images = {}, []
    try:
        setup = _stage("setup", "kinematics", lambda: kinematics.setup(files, loaded, result, checks, messages),
                       checks, timings)
        if setup is not None:
            _stage("kinematics", "kinematics", lambda: kinematics.run(setup, loaded, settings, checks), checks, timings)
            _stage("physics", "physics", lambda: physics.run(setup, loaded, settings, checks), checks, timings)
            _stage("interaction_dynamics", "interaction", lambda: interaction_dynamics.run(setup, loaded, settings, checks),
                   checks, timings)
        _stage("interaction_geometry", "interaction", lambda: interaction_geometry.run(
            loaded.mj_mjcf, settings.geometry, checks, settings.seed), checks, timings)
        if obj_dir is None:
            messages.append("no observations given (obj_dir=None): observed checks not run")
            checks.append(flag("observed", "capture", False, "no capture given to compare against"))
        else:
            per_view, images = _stage("observed", "observed", lambda: observed.run(
                files, obj_dir, setup, settings, checks, messages, out_dir), checks, timings) or ({}, [])
    finally:
        if loaded.pb is not None:
            loaded.pb.close()
    timings["total"] = time.perf_counter() - t0
    report = CheckReport(
        asset=os.path.abspath(files.urdf), observed=os.path.abspath(obj_dir) if obj_dir else "",
        reference=setup.reference if setup else "none", diagonal=setup.diagonal if setup else float("nan"),
        checks=tuple(checks), messages=tuple(messages), images=tuple(images),
        out_dir=os.path.abspath(out_dir) if out_dir else "", settings=asdict(settings),
        timings={k: round(v, 3) for k, v in timings.items()}, per_view=per_view)
    if out_dir:
        save_report(report, out_dir)
    for c in report.failures:
        log.info("check failed: %s:%s %s", c.group, c.name, c.detail)
    return report
