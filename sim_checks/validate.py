"""``validate(asset, obj_dir, settings) -> CheckReport``: does the twin behave like the captured object?

Stages (each adds rows to the report; a stage that cannot run adds failing rows saying why):
1. load   the MJCF and the URDF in MuJoCo, the URDF in PyBullet (DIRECT); any loader error, compiler
          warning or printed text is a failure carrying that text.
2. kinematics / agreement   (sim_checks.kinematics) every joint from its 'start' to its 'end' value,
          set directly and driven by position servos (gravity on, fixed base); each link's motion vs the
          reference motion, and the simulators vs each other.
3. observed   render the MJCF at each observed state from the capture's cameras and compare silhouettes
          and depth with the capture (sim_checks.observed).
4. physics   10 s free under gravity and 10 s tracking random targets in both simulators: finite, bounded
          speeds, limits respected; no deep penetration between non-adjacent links at rest.

Reference motion (what the links must do between the two observed states), first that exists:
``result`` (an ArticulationResult or its folder: the reconstructed part motions), else the source joint
table the exporter recorded in ``export_report.json`` (for GT-exported procedural assets the model's own
motion), else the MJCF's own joints (then only the loaders' agreement is tested; noted in messages).
Ground-truth files of the capture are never read here.
"""
from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from sim_checks.report import Check, CheckReport, bound, flag, save_report

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CheckSettings:
    """Thresholds and run parameters of ``validate`` (preset table ``[check]``). Lengths are fractions of
    the asset's bounding diagonal at q = 0 ('rel')."""

    rot_tol_deg: float = 0.1
    """Largest link rotation error (degrees) vs the reference motion, and between simulators."""
    trans_tol: float = 1e-3
    """Largest link-centre translation error vs the reference motion and between simulators (rel). The
    reference is the result's joint motion (reconstruction projects each part's motion onto its 1-DoF
    joint and records the residual screw in the result's evidence), so this measures the export alone."""
    iou_min: float = 0.95
    """Smallest mean silhouette IoU (simulated vs observed foreground) per state."""
    depth_tol: float = 0.01
    """Largest mean |simulated - observed depth| per state, over pixels both see (rel); also per part."""
    depth_edge_px: int = 1
    """Depth errors skip pixels within this many pixels of a simulated depth discontinuity or of the
    simulated silhouette's border, where a sub-pixel camera error makes the difference meaningless (0 = none)."""
    depth_edge_slope: float = 4.0
    """A depth discontinuity is a depth range inside that window above this many times the window's width at
    that depth (surfaces steeper than atan(4) = 76 deg to the image plane count as edges)."""
    views: str = "all"
    """Observed views to compare: 'train', 'test' or 'all'."""
    max_views: int = 0
    """Use at most this many views per state, evenly spaced (0 = all)."""
    render_scale: float = 1.0
    """Resolution factor for the comparison (observations are resized by area averaging)."""
    images_per_state: int = 3
    """Side-by-side PNGs written per state (the views with the lowest IoU)."""
    ramp_s: float = 1.0
    """Seconds over which servo targets move from the 'start' to the 'end' value."""
    settle_s: float = 1.0
    """Seconds the servos then hold the 'end' value before poses are read."""
    servo_hz: float = 25.0
    """MuJoCo servo natural frequency (Hz); gains kp = M ω², kv = 2 M ω from each joint's inertia."""
    gravity_feedforward: bool = True
    """Add the gravity/Coriolis bias to the MuJoCo servo set-point (without it a servo sags by bias / kp)."""
    pybullet_force_scale: float = 1.0
    """PyBullet POSITION_CONTROL force = this × the URDF effort limit."""
    sim_seconds: float = 10.0
    """Length of each physics sanity run (free, then random targets), simulated seconds."""
    target_period_s: float = 1.0
    """Random-target runs pick a new target every this many seconds (ramped over half of it)."""
    random_servo_hz: float = 2.0
    """Servo natural frequency (Hz) for the random-target run (a gentle, robot-like servo)."""
    max_speed_rad: float = 50.0
    """Largest revolute joint speed (rad/s) before a run counts as an explosion."""
    max_speed_rel: float = 20.0
    """Largest prismatic joint speed (diagonals/s) before a run counts as an explosion."""
    limit_tol: float = 0.02
    """Allowed excursion beyond a joint limit during physics runs, as a fraction of the joint's range."""
    penetration_tol: float = 0.01
    """Deepest allowed penetration between non-adjacent links at the observed states (rel)."""
    pybullet_timestep: float = 1.0 / 240.0
    """PyBullet time step (s); MuJoCo uses the asset's own."""
    seed: int = 0
    """Seed of the random joint targets."""


@dataclass(frozen=True)
class AssetFiles:
    """An asset folder as found on disk."""

    urdf: str
    mjcf: str
    folder: str
    export_report: dict | None
    """export_report.json written by twin.export (None when absent)."""
    world_from_capture: np.ndarray
    """[4, 4] asset frame from the capture frame (identity unless the asset was recentred)."""


def resolve_asset(asset) -> AssetFiles:
    """AssetPaths, a URDF path, an MJCF path or an asset folder -> AssetFiles. The MJCF sits beside the
    URDF with the same stem (or is asset.xml)."""
    if hasattr(asset, "urdf") and hasattr(asset, "mjcf"):
        urdf, mjcf = asset.urdf, asset.mjcf
    else:
        p = os.fspath(asset)
        if os.path.isdir(p):
            p = os.path.join(p, "asset.urdf")
        stem, ext = os.path.splitext(p)
        urdf = p if ext == ".urdf" else stem + ".urdf"
        mjcf = p if ext == ".xml" else stem + ".xml"
        if not os.path.isfile(mjcf) and os.path.isfile(os.path.join(os.path.dirname(p), "asset.xml")):
            mjcf = os.path.join(os.path.dirname(p), "asset.xml")
    folder = os.path.dirname(os.path.abspath(urdf))
    rep = None
    rp = os.path.join(folder, "export_report.json")
    if os.path.isfile(rp):
        with open(rp) as f:
            rep = json.load(f)
    W = np.asarray(rep.get("world_from_capture", np.eye(4)), float) if rep else np.eye(4)
    return AssetFiles(urdf, mjcf, folder, rep, W)


@dataclass
class Loaded:
    """What each loader gave (None where it failed)."""

    mj_mjcf: object
    mj_urdf: object
    pb: object
    messages: list


def load_all(files: AssetFiles, checks: list[Check], pybullet_timestep: float = 1.0 / 240.0) -> Loaded:
    """Stage 1: every loader, each a pass/fail row carrying the loader's text."""
    from sim_checks import mujoco as mj
    from sim_checks import pybullet as pb

    msgs: list[str] = []
    models = {}
    for label, path in (("mujoco-mjcf", files.mjcf), ("mujoco-urdf", files.urdf)):
        if not os.path.isfile(path):
            res = mj.Loaded(None, (f"no such file: {path}",))
        else:
            res = mj.load(path)
        models[label] = res.model
        checks.append(flag("load", label, res.model is not None and not res.messages, "; ".join(res.messages)))
        msgs += res.messages
    sess = pb.connect_and_load(files.urdf, pybullet_timestep) if os.path.isfile(files.urdf) else None
    text = list(sess.messages) if sess else [f"no such file: {files.urdf}"]
    ok = sess is not None and sess.body >= 0
    checks.append(flag("load", "pybullet-urdf", ok and not text, "; ".join(text)))
    msgs += text
    if sess is not None and not ok:
        sess.close()
        sess = None
    scene = os.path.join(files.folder, "scene.xml")
    if os.path.isfile(scene):
        res = mj.load(scene)
        checks.append(flag("load", "mujoco-scene", res.model is not None and not res.messages, "; ".join(res.messages)))
        msgs += res.messages
    return Loaded(models["mujoco-mjcf"], models["mujoco-urdf"], sess, msgs)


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


def validate(asset, obj_dir: str | None = None, settings: CheckSettings = CheckSettings(), *, result=None,
             out_dir: str | None = None) -> CheckReport:
    """Check ``asset`` (AssetPaths, URDF path or asset folder) against the capture ``obj_dir``.

    ``result``: an ArticulationResult or a result folder giving the reference part motion (see module
    doc). ``out_dir``: where report.json and the side-by-side PNGs go (nothing written when None).
    """
    from sim_checks import kinematics, observed, physics

    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    checks: list[Check] = []
    files = resolve_asset(asset)
    loaded = load_all(files, checks, settings.pybullet_timestep)
    messages = list(loaded.messages)
    messages += [f"export degraded: {d}" for d in (files.export_report or {}).get("degraded", [])]
    timings["load"] = time.perf_counter() - t0
    per_view, images = {}, []
    try:
        setup = _stage("setup", "kinematics", lambda: kinematics.setup(files, loaded, result, checks, messages),
                       checks, timings)
        if setup is not None:
            _stage("kinematics", "kinematics", lambda: kinematics.run(setup, loaded, settings, checks), checks, timings)
            _stage("physics", "physics", lambda: physics.run(setup, loaded, settings, checks), checks, timings)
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


def with_overrides(settings: CheckSettings, **kw) -> CheckSettings:
    """``dataclasses.replace`` spelled for callers that do not import dataclasses."""
    return replace(settings, **kw)
