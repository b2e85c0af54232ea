"""Physics sanity stage of ``validate``: in MuJoCo (the MJCF) and PyBullet (the URDF), ``sim_seconds`` with
the joints free under gravity and ``sim_seconds`` tracking random joint targets. Each run must stay
finite and warning-free, keep joint speeds bounded and joints inside their limits (up to ``limit_tol`` of
the range: MuJoCo's limits are soft). At the observed states, no two non-adjacent links may penetrate
deeper than ``penetration_tol`` (parent-child pairs are never collided by either simulator; explicit
MJCF excludes are ignored here so a later self-collision setting would not explode).
"""
from __future__ import annotations

import numpy as np

from sim_checks import mujoco as mj
from sim_checks import pybullet as pb
from sim_checks.asset import Loaded
from sim_checks.kinematics import Setup
from sim_checks.report import Check, bound, flag
from sim_checks.settings import CheckSettings, PhysicsSettings

STATES = ("start", "end")


def random_schedule(names: list[str], limits: dict, seconds: float, period: float, seed: int):
    """t -> {joint: target}: a new uniform target inside the limits every ``period`` s, reached by a
    linear ramp over the first half of the period (starting from the first target)."""
    rng = np.random.default_rng(seed)
    n = int(np.ceil(seconds / period)) + 2
    lo = np.array([limits[k][0] for k in names])
    hi = np.array([limits[k][1] for k in names])
    pts = lo + rng.random((n, len(names))) * (hi - lo)  # [n, J]

    def at(t: float) -> dict[str, float]:
        k = min(int(t // period), n - 2)
        a = min(1.0, (t - k * period) / (0.5 * period))
        v = pts[k] + a * (pts[k + 1] - pts[k])
        return dict(zip(names, v.tolist()))

    return at


def _run_rows(sim: str, run: str, res, setup: Setup, settings: PhysicsSettings) -> list[Check]:
    """finite / speed / limits rows of one run."""
    types = {j.name: j.type for j in setup.joints}
    limits = {j.name: j.limits for j in setup.joints}
    d = max(setup.diagonal, 1e-12)
    rows = [flag("physics", f"{sim}/{run}/finite", res.finite and not res.warnings,
                 "; ".join(res.warnings) or ("ok" if res.finite else "NaN / inf in joint state"))]
    worst_v, where_v, worst_l, where_l = 0.0, "", 0.0, ""
    for name, v in res.max_speed.items():
        lim = settings.max_speed_rad if types.get(name) == "revolute" else settings.max_speed_rel * d
        if v / lim >= worst_v:
            worst_v, where_v = v / lim, f"{name}: {v:.3g} (bound {lim:.3g})"
        lo, hi = limits.get(name, (-np.inf, np.inf))
        if np.isfinite(lo) and np.isfinite(hi):
            over = max(lo - res.q_min[name], res.q_max[name] - hi, 0.0) / max(hi - lo, 1e-12)
            if over >= worst_l:
                worst_l, where_l = over, f"{name}: reached [{res.q_min[name]:.4g}, {res.q_max[name]:.4g}] of [{lo:.4g}, {hi:.4g}]"
    rows.append(bound("physics", f"{sim}/{run}/speed", worst_v, 1.0, unit="of bound", detail=where_v))
    rows.append(bound("physics", f"{sim}/{run}/limits", worst_l, settings.limit_tol, unit="of range", detail=where_l))
    return rows


def _mujoco_runs(setup: Setup, loaded: Loaded, settings: CheckSettings, checks: list[Check]) -> None:
    phys = settings.physics
    model = loaded.mj_mjcf
    path = setup.files.mjcf
    if model is None:
        checks.append(flag("physics", "mujoco", False, "MJCF did not load: no MuJoCo physics runs"))
        return
    q0 = setup.q[STATES[0]]
    names = [j.name for j in setup.joints]
    free = mj.simulate(model, q0, phys.sim_seconds)
    checks.extend(_run_rows("mujoco", "free", free, setup, phys))
    servo = mj.load(path, spec_edit=lambda s: mj.add_servos(s, names))
    if servo.model is None:
        checks.append(flag("physics", "mujoco/random/finite", False, "; ".join(servo.messages)))
    else:
        order = [servo.model.joint(servo.model.actuator_trnid[i, 0]).name for i in range(servo.model.nu)]
        sched = random_schedule(names, {j.name: j.limits for j in setup.joints}, phys.sim_seconds,
                                phys.target_period_s, settings.seed)
        res = mj.simulate(servo.model, q0, phys.sim_seconds, targets=lambda t: np.array([sched(t)[n] for n in order]),
                          omega=2 * np.pi * phys.random_servo_hz, feedforward=settings.gravity_feedforward)
        checks.extend(_run_rows("mujoco", "random", res, setup, phys))
    pen = mj.load(path, spec_edit=_drop_excludes)
    deepest, where = 0.0, ""
    for s in STATES:
        dpt, pair = mj.penetration(model, pen.model if pen.model is not None else model, setup.q[s], _adjacent(setup))
        if dpt >= deepest:
            deepest, where = dpt, f"{pair} at {s}" if pair else ""
    checks.append(bound("physics", "mujoco/penetration", deepest / max(setup.diagonal, 1e-12), phys.penetration_tol,
                        unit="rel", detail=where or "no contact between non-adjacent links"))


def _drop_excludes(spec) -> None:
    for e in list(spec.excludes):
        spec.delete(e)


def _adjacent(setup: Setup) -> set[frozenset]:
    """Parent-child link pairs ('' and the base count as the same root)."""
    root = setup.parts[0] if setup.parts else ""
    return {frozenset((j.parent or root, j.child)) for j in setup.joints}


def _pybullet_runs(setup: Setup, loaded: Loaded, settings: CheckSettings, checks: list[Check]) -> None:
    phys = settings.physics
    s = loaded.pb
    if s is None:
        checks.append(flag("physics", "pybullet", False, "URDF did not load in PyBullet: no PyBullet physics runs"))
        return
    q0 = setup.q[STATES[0]]
    names = [n for n in s.joints]
    checks.extend(_run_rows("pybullet", "free", pb.simulate(s, q0, phys.sim_seconds), setup, phys))
    sched = random_schedule(names, {j.name: j.limits for j in setup.joints}, phys.sim_seconds,
                            phys.target_period_s, settings.seed)
    res = pb.simulate(s, q0, phys.sim_seconds, targets=sched, force_scale=settings.pybullet_force_scale)
    checks.extend(_run_rows("pybullet", "random", res, setup, phys))
    deepest, where = 0.0, ""
    root = setup.parts[0] if setup.parts else "base"
    adj = {frozenset((j.parent or root, j.child)) for j in setup.joints}
    for st in STATES:
        dpt, pair = pb.penetration(s, setup.q[st], skip=adj, base_name=root)
        if dpt >= deepest:
            deepest, where = dpt, f"{pair} at {st}" if pair else ""
    checks.append(bound("physics", "pybullet/penetration", deepest / max(setup.diagonal, 1e-12), phys.penetration_tol,
                        unit="rel", detail=where or "no contact between non-adjacent links"))


def run(setup: Setup, loaded: Loaded, settings: CheckSettings, checks: list[Check]) -> None:
    """Physics rows for both simulators."""
    _mujoco_runs(setup, loaded, settings, checks)
    _pybullet_runs(setup, loaded, settings, checks)
