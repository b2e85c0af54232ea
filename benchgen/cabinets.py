"""Cabinet families of ``benchgen.families`` (metres): ``drawer_stack``, ``hinged_cabinet``,
``sliding_cabinet``. Each takes a ``parts.Builder`` and adds a hollow carcass (the base) and its fronts.
"""
from __future__ import annotations

import math

import numpy as np

from benchgen import fronts
from benchgen.parts import Builder, shelves, stand
from benchgen.procedural import box, carcass

STANDS = ("floor", "plinth", "legs")
"""What a carcass stands on (``parts.stand``)."""


def _stand(b: Builder, W: float, D: float) -> tuple[list, float]:
    return stand(b.rng, W, D, b.pick("stand", str(b.rng.choice(STANDS))))


def _bounds(z0: float, z1: float, n: int, t: float, rails: bool) -> list[tuple[float, float]]:
    """n equal openings between z0 and z1, separated by rails of thickness t (or touching when not ``rails``)."""
    if not rails:
        zs = np.linspace(z0, z1, n + 1)
        return [(float(zs[k]), float(zs[k + 1])) for k in range(n)]
    h = (z1 - z0 - (n - 1) * t) / n
    return [(z0 + k * (h + t), z0 + k * (h + t) + h) for k in range(n)]


def drawer_stack(b: Builder) -> None:
    """1-6 drawers in one or two columns, inset or overlay fronts, with or without rails between them;
    each pulled out 10-70% of its depth."""
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    n = int(b.pick("drawers", int(rng.integers(1, 7))))
    cols = int(b.pick("columns", 2 if n >= 2 and rng.random() < 0.35 else 1))
    if cols == 2 and n < 2:
        raise ValueError("drawer_stack: two columns need at least 2 drawers")
    counts = [n] if cols == 1 else [(n + 1) // 2, n // 2]
    W = b.uniform("width", 0.7, 1.6) if cols == 2 else b.uniform("width", 0.3, 1.2)
    D = b.uniform("depth", 0.3, 0.65)
    rails = bool(b.pick("rails", bool(rng.random() < 0.5)))
    overlay = bool(b.pick("overlay", bool(rng.random() < 0.4)))
    row_h = b.uniform("row_height", 0.1, 0.28)
    base, hs = _stand(b, W, D)
    rows = max(counts)
    Hc = rows * row_h + 2 * t + ((rows - 1) * t if rails else 0.0)
    b.params["height"] = hs + Hc
    base += carcass(W, D, Hc, t, z0=hs)
    xd = b.uniform("split", -0.1, 0.1) * W if cols == 2 else None
    xs = [(-W / 2 + t, W / 2 - t)] if cols == 1 else [(-W / 2 + t, xd - t / 2), (xd + t / 2, W / 2 - t)]
    tiles_x = [(-W / 2, W / 2)] if cols == 1 else [(-W / 2, xd - g / 2), (xd + g / 2, W / 2)]
    if cols == 2:
        base.append(box([xd - t / 2, -D / 2, hs + t], [xd + t / 2, D / 2 - t, hs + Hc - t]))
    depth, yf = D - t - 2 * g, -D / 2
    k = 0
    for (x0, x1), (tx0, tx1), cnt in zip(xs, tiles_x, counts):
        slots = _bounds(hs + t, hs + Hc - t, cnt, t, rails)
        for r, (z0, z1) in enumerate(slots):
            if rails and r > 0:
                base.append(box([x0, -D / 2, z0 - t], [x1, D / 2 - t, z0]))
            if overlay:  # fronts tile the carcass face, split half-way between openings
                lo = max(hs, g) if r == 0 else 0.5 * (slots[r - 1][1] + z0) + g / 2
                hi = hs + Hc if r == cnt - 1 else 0.5 * (z1 + slots[r + 1][0]) - g / 2
                front = (tx0, tx1, lo, hi)
            else:
                front = (x0 + g, x1 - g, z0 + g, z1 - g)
            pull = float(rng.uniform(0.1, 0.7)) * depth
            fronts.drawer(b, f"drawer_{k}", (x0, x1, z0, z1), front, yf, depth, pull, overlay)
            k += 1
    b.base.extend(base)


ROWS = {"side": 1, "double": 2, "drop": 1, "flap": 1}
"""Door rows of a hinged cabinet and their door counts."""


def _layouts(n: int) -> list[tuple[str, ...]]:
    """Bottom-to-top row sequences (1-3 rows) with ``n`` doors: drop doors only at the bottom, flaps only
    at the top (so neither swings into another front)."""
    out = []
    for rows in (1, 2, 3):
        for seq in np.ndindex(*(4,) * rows):
            kinds = tuple(list(ROWS)[i] for i in seq)
            if any(k == "drop" for k in kinds[1:]) or any(k == "flap" for k in kinds[:-1]):
                continue
            if sum(ROWS[k] for k in kinds) == n:
                out.append(kinds)
    return out


def hinged_cabinet(b: Builder) -> None:
    """1-4 overlay doors in rows: side-hinged (left / right), double doors meeting in the middle,
    a top-hinged flap (top row) or a bottom-hinged drop door (bottom row); shelves inside."""
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    n = int(b.pick("doors", int(rng.integers(1, 5))))
    options = _layouts(n)
    rows = options[int(rng.integers(len(options)))]
    b.params["rows"] = list(rows)
    W = b.uniform("width", 0.6, 1.4) if "double" in rows else b.uniform("width", 0.3, 0.8)
    D = b.uniform("depth", 0.3, 0.65)
    hs_rng = {"flap": (0.2, 0.45), "drop": (0.3, 0.6), "side": (0.3, 0.9), "double": (0.3, 0.9)}
    heights = np.array([rng.uniform(*hs_rng[k]) for k in rows])
    heights *= min(1.0, 1.9 / heights.sum())  # carcass at most 1.9 m
    b.params["row_heights"] = heights.tolist()
    base, hs = _stand(b, W, D)
    Hc = float(heights.sum())
    base += carcass(W, D, Hc, t, z0=hs)
    zb = hs + np.concatenate([[0.0], np.cumsum(heights)])  # [rows + 1] row boundaries
    yf = -D / 2
    for z in zb[1:-1]:  # fixed shelves behind the row boundaries
        base.append(box([-W / 2 + t, yf, z - t / 2], [W / 2 - t, D / 2 - t, z + t / 2]))
    glass = bool(b.pick("glass", bool(rng.random() < 0.15)))
    k = 0
    for r, kind in enumerate(rows):
        z0 = max(hs, g) if r == 0 else zb[r] + g / 2
        z1 = zb[r + 1] - (g / 2 if r < len(rows) - 1 else 0.0)
        if heights[r] > 0.45:
            fr = sorted(rng.uniform(0.3, 0.7, 1 if heights[r] < 0.7 else 2))
            base += shelves(-W / 2 + t, W / 2 - t, yf + rng.uniform(0.01, 0.03), D / 2 - t,
                            [zb[r] + f * heights[r] for f in fr], 0.8 * t)
        if kind == "side":
            hinge = "left" if rng.random() < 0.5 else "right"
            fronts.side_door(b, f"door_{k}", -W / 2, W / 2, z0, z1, yf, hinge, _side_open(rng), math.radians(120), glass=glass)
        elif kind == "double":
            fronts.side_door(b, f"door_{k}", -W / 2, -g / 2, z0, z1, yf, "left", _side_open(rng), math.radians(120), glass=glass)
            k += 1
            fronts.side_door(b, f"door_{k}", g / 2, W / 2, z0, z1, yf, "right", _side_open(rng), math.radians(120), glass=glass)
        elif kind == "flap":
            fronts.flap(b, f"flap_{k}", -W / 2, W / 2, z0, z1, yf, math.radians(rng.uniform(50, 90)), glass=glass)
        else:
            z0 = max(z0, fronts.drop_clearance(st))
            fronts.drop_door(b, f"door_{k}", -W / 2, W / 2, z0, z1, yf, math.radians(rng.uniform(45, 90)))
        k += 1
    b.params["height"] = hs + Hc
    b.base.extend(base)


def _side_open(rng: np.random.Generator) -> float:
    """Opening of an overlay side door hinged on an outer edge: 60-110°."""
    return math.radians(rng.uniform(60, 110))


def sliding_cabinet(b: Builder) -> None:
    """A sideboard with 1-2 panels sliding sideways on a bottom and a top track, each panel in its own
    layer in front of the carcass (the rear one has a recessed grip when the front one can pass it)."""
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    n = int(b.pick("panels", int(rng.integers(1, 3))))
    W = b.uniform("width", 0.8, 2.0) if n == 2 else b.uniform("width", 0.5, 1.2)
    D = b.uniform("depth", 0.3, 0.55)
    Hc = b.uniform("carcass_height", 0.3, 1.2)
    tp = b.uniform("panel_thickness", 0.008, 0.02)
    rh = b.uniform("track_height", 0.012, 0.03)
    base, hs = _stand(b, W, D)
    base += carcass(W, D, Hc, t, z0=hs)
    yf = -D / 2
    if Hc > 0.5:
        base += shelves(-W / 2 + t, W / 2 - t, yf + 0.02, D / 2 - t, [hs + Hc * rng.uniform(0.4, 0.6)], 0.8 * t)
    y_track = yf - n * (g + tp) - g - 0.006  # the tracks' lip in front of the front layer
    base += [box([-W / 2, y_track, hs], [W / 2, yf, hs + rh]), box([-W / 2, y_track, hs + Hc - rh], [W / 2, yf, hs + Hc])]
    z0, z1 = hs + rh + g, hs + Hc - rh - g
    layer = lambda k: (yf - (k + 1) * (g + tp), yf - (k + 1) * g - k * tp)  # noqa: E731  k = 0: rear
    if n == 1:
        wp = b.uniform("panel_width", 0.5, 0.65) * W
        left = rng.random() < 0.5
        x0 = -W / 2 if left else W / 2 - wp
        travel = float(rng.uniform(0.4, 1.0)) * (W - wp)
        fronts.sliding_panel(b, "panel_0", x0, x0 + wp, z0, z1, *layer(0), 1.0 if left else -1.0, travel, W - wp, st.handle)
    else:
        ov = b.uniform("overlap", 0.02, 0.06)
        wp = W / 2 + ov / 2
        rear_grip = "recessed" if st.handle in ("bar", "knob") else st.handle
        for k, (x0, d, grip) in enumerate(((-W / 2, 1.0, rear_grip), (W / 2 - wp, -1.0, st.handle))):
            travel = float(rng.uniform(0.3, 1.0)) * (W - wp)
            fronts.sliding_panel(b, f"panel_{k}", x0, x0 + wp, z0, z1, *layer(k), d, travel, W - wp, grip)
    b.params["height"] = hs + Hc
    b.base.extend(base)
