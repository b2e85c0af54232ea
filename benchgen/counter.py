"""The ``counter`` family of ``benchgen.families`` (metres): 2-4 kitchen units side by side under one
worktop, on a recessed kick plinth, with inset fronts (doors, drawers, a drawer over doors, a pair of
sliding panels, or an open shelf); 1-3 m long, at most 7 movable parts.

Inset fronts stay inside their unit's opening while they move (``fronts`` module docstring), so units
never reach into each other.
"""
from __future__ import annotations

import math

import numpy as np

from benchgen import fronts
from benchgen.parts import Builder, shelves
from benchgen.procedural import box, carcass

UNITS = ("doors", "drawers", "drawer_door", "sliding", "open")
"""Kinds of counter unit."""
_UNIT_P = (0.33, 0.3, 0.25, 0.07, 0.05)
_MIN = {"doors": 1, "drawers": 1, "drawer_door": 2, "sliding": 1, "open": 0}
"""Fewest movable parts of each unit kind (when the counter must shed parts)."""


def _unit_counts(rng: np.random.Generator, kinds: list[str], widths, Hc: float, t: float) -> list[int]:
    """Movable parts per unit, at most 7 in all and at least 1."""
    max_drawers = max(1, int((Hc - 2 * t) // 0.13))
    counts = []
    for kind, w in zip(kinds, widths):
        two = w >= 0.6 and rng.random() < 0.6
        counts.append({"doors": 1 + two, "drawers": min(int(rng.integers(2, 5)), max_drawers),
                       "drawer_door": 2 + two, "sliding": 1 + (w >= 0.5 and rng.random() < 0.5), "open": 0}[kind])
    while sum(counts) > 7:
        k = int(np.argmax([c - _MIN[kd] for c, kd in zip(counts, kinds)]))
        counts[k] -= 1
    return counts


def counter(b: Builder) -> None:
    """2-4 units under one worktop; see the module docstring."""
    rng = b.rng
    n = int(b.pick("units", int(rng.integers(2, 5))))
    widths = rng.uniform(0.3, 0.9, n)
    widths *= float(np.clip(widths.sum(), 1.0, 2.96)) / widths.sum()
    L = float(widths.sum())
    H, D = b.uniform("height", 0.75, 0.95), b.uniform("depth", 0.5, 0.65)
    tt, over, kick = b.uniform("worktop", 0.02, 0.04), b.uniform("overhang", 0.01, 0.03), b.uniform("kick", 0.08, 0.15)
    t = b.style.t
    Hc = H - tt - kick
    kinds = [str(k) for k in rng.choice(UNITS, size=n, p=_UNIT_P)]
    for k in [i for i, kd in enumerate(kinds) if kd == "sliding"][1:]:
        kinds[k] = "doors"  # one sliding unit at most
    if all(kd == "open" for kd in kinds):
        kinds[0] = "doors"
    counts = _unit_counts(rng, kinds, widths, Hc, t)
    b.params.update(length=L, unit_widths=widths.tolist(), unit_kinds=kinds, unit_fronts=counts)
    yf = -D / 2
    ux = -L / 2 + np.concatenate([[0.0], np.cumsum(widths)])  # [n + 1] unit boundaries
    base = carcass(L, D, Hc, t, z0=kick)
    base += [box([x - t / 2, yf, kick + t], [x + t / 2, D / 2 - t, kick + Hc - t]) for x in ux[1:-1]]  # dividers
    base.append(box([-L / 2 + 0.01, yf + rng.uniform(0.04, 0.08), 0.0], [L / 2 - 0.01, D / 2 - 0.01, kick]))  # kick
    side = rng.uniform(0.0, 0.01)
    base.append(box([-L / 2 - side, yf - over, kick + Hc], [L / 2 + side, D / 2, kick + Hc + tt]))  # worktop
    rails = rng.random() < 0.6
    for u in range(n):
        x0 = ux[u] + (t if u == 0 else t / 2)
        x1 = ux[u + 1] - (t if u == n - 1 else t / 2)
        base += _unit(b, f"u{u}", kinds[u], counts[u], (x0, x1, kick + t, kick + Hc - t), D, rails)
    b.base.extend(base)


def _unit(b: Builder, tag: str, kind: str, count: int, slot, D: float, rails: bool) -> list:
    """Add one unit's fronts in the opening ``slot`` = (x0, x1, z0, z1); returns its fixed shelves."""
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    x0, x1, z0, z1 = slot
    yf = -D / 2
    back = D / 2 - t
    setback = yf + 2 * (st.tf + g) + 0.01  # shelves stay clear of inset fronts
    if kind == "drawers":
        depth = D - t - 2 * g
        for k in range(count):
            za, zb = _rows(z0, z1, count, t, rails)[k]
            fronts.drawer(b, f"{tag}_drawer_{k}", (x0, x1, za, zb), (x0 + g, x1 - g, za + g, zb - g), yf, depth,
                          float(rng.uniform(0.1, 0.7)) * depth, overlay=False)
        return [box([x0, yf, za - t], [x1, back, za]) for za, _ in _rows(z0, z1, count, t, rails)[1:]] if rails else []
    out = []
    if kind == "drawer_door":
        hd = float(rng.uniform(0.12, 0.2))
        depth = D - t - 2 * g
        fronts.drawer(b, f"{tag}_drawer", (x0, x1, z1 - hd, z1), (x0 + g, x1 - g, z1 - hd + g, z1 - g), yf, depth,
                      float(rng.uniform(0.1, 0.7)) * depth, overlay=False)
        out.append(box([x0, yf, z1 - hd - t], [x1, back, z1 - hd]))  # rail under the drawer
        z1, count = z1 - hd - t, count - 1
    if kind in ("doors", "drawer_door"):
        out += shelves(x0, x1, setback, back, [0.5 * (z0 + z1)], 0.8 * t)
        if count == 1:
            hinge = "left" if rng.random() < 0.5 else "right"
            fronts.side_door(b, f"{tag}_door", x0, x1, z0, z1, yf, hinge, _open(rng), math.radians(90), inset=True)
        else:
            xm = 0.5 * (x0 + x1)
            fronts.side_door(b, f"{tag}_door_l", x0, xm, z0, z1, yf, "left", _open(rng), math.radians(90), inset=True)
            fronts.side_door(b, f"{tag}_door_r", xm, x1, z0, z1, yf, "right", _open(rng), math.radians(90), inset=True)
    elif kind == "sliding":
        out += shelves(x0, x1, setback, back, [0.5 * (z0 + z1)], 0.8 * t)
        _sliding(b, tag, count, (x0 + g, x1 - g, z0 + g, z1 - g), yf)
    elif kind == "open":
        out += shelves(x0, x1, yf + 0.02, back, [0.5 * (z0 + z1)], 0.8 * t)
    return out


def _open(rng: np.random.Generator) -> float:
    """Opening of an inset door: 60-90° (then capped by ``fronts.inset_cap``)."""
    return math.radians(rng.uniform(60, 90))


def _rows(z0: float, z1: float, n: int, t: float, rails: bool) -> list[tuple[float, float]]:
    """n equal openings between z0 and z1, with rails of thickness t between them when ``rails``."""
    h = (z1 - z0 - ((n - 1) * t if rails else 0.0)) / n
    step = h + (t if rails else 0.0)
    return [(z0 + k * step, z0 + k * step + h) for k in range(n)]


def _sliding(b: Builder, tag: str, count: int, area, yf: float) -> None:
    """1-2 panels sliding sideways inside ``area`` = (x0, x1, z0, z1), the front one flush with ``yf``."""
    st, rng = b.style, b.rng
    x0, x1, z0, z1 = area
    w = x1 - x0
    tp = float(np.clip(0.8 * st.tf, 0.01, 0.02))
    layer = lambda k: (yf + k * (tp + st.gap), yf + k * (tp + st.gap) + tp)  # noqa: E731  k = 0: front
    if count == 1:
        wp = float(rng.uniform(0.5, 0.65)) * w
        left = rng.random() < 0.5
        xa = x0 if left else x1 - wp
        fronts.sliding_panel(b, f"{tag}_panel", xa, xa + wp, z0, z1, *layer(0), 1.0 if left else -1.0,
                             float(rng.uniform(0.4, 1.0)) * (w - wp), w - wp, st.handle)
        return
    wp = w / 2 + float(rng.uniform(0.01, 0.03))
    rear_grip = "recessed" if st.handle in ("bar", "knob") else st.handle
    for k, (xa, d, layer_k, grip) in enumerate(((x0, 1.0, 1, rear_grip), (x1 - wp, -1.0, 0, st.handle))):
        fronts.sliding_panel(b, f"{tag}_panel_{k}", xa, xa + wp, z0, z1, *layer(layer_k), d,
                             float(rng.uniform(0.3, 1.0)) * (w - wp), w - wp, grip)
