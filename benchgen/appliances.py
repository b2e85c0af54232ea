"""Appliance and lid families of ``benchgen.families`` (metres): ``appliance`` (microwave, oven,
dishwasher, fridge) and ``lid`` (laptop, box, chest). Appliances are metal / black / paint / glossy.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from benchgen import fronts
from benchgen.parts import Builder, handle, shelves, stand
from benchgen.procedural import EX, EY, EZ, box, carcass, cylinder

APPLIANCES = ("microwave", "oven", "dishwasher", "fridge")
"""Kinds of the ``appliance`` family."""
LIDS = ("laptop", "box", "chest")
"""Kinds of the ``lid`` family."""
_APPLIANCE_SURFACES = ("metal", "black", "paint", "glossy")


def appliance(b: Builder) -> None:
    """A microwave (left-hinged door, control strip), oven (drop door, control knobs, kick plinth),
    dishwasher (full-height drop door, racks) or fridge (two doors, stacked or side by side)."""
    kind = str(b.pick("kind", str(b.rng.choice(APPLIANCES))))
    b.restyle(_APPLIANCE_SURFACES, ("bar", "recessed", "none"), (0.7, 0.2, 0.1))
    {"microwave": _microwave, "oven": _oven, "dishwasher": _dishwasher, "fridge": _fridge}[kind](b)


def _knobs(xs, y: float, z: float, r: float, ln: float) -> list:
    """Control knobs (short cylinders along -y) on a face at y, one per x."""
    return [(cylinder([x, y - ln / 2 + 0.0005, z], r, ln + 0.001, EY, 20), "handle") for x in xs]


def _microwave(b: Builder) -> None:
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    W, H, D = b.uniform("width", 0.45, 0.6), b.uniform("height", 0.26, 0.35), b.uniform("depth", 0.32, 0.45)
    hs = b.uniform("feet", 0.0, 0.015)
    xc = W / 2 - b.uniform("panel_width", 0.1, 0.15)  # control strip x in [xc, W/2]
    yf = -D / 2
    base = carcass(W, D, H, t, z0=hs)
    base += [box([xc - t, yf, hs + t], [xc, D / 2 - t, hs + H - t]),  # cavity wall
             box([xc, yf, hs + t], [W / 2 - t, yf + t, hs + H - t])]  # control panel
    base += [k for f in (0.35, 0.65) for k in _knobs([0.5 * (xc + W / 2)], yf, hs + H * f, 0.016, 0.014)]
    base.append((cylinder([0.5 * (-W / 2 + xc), 0.0, hs + t + 0.004], 0.35 * min(xc + W / 2, D), 0.006, EZ, 40), "glass"))
    if hs > 0:
        base += [box([sx * (W / 2 - 0.05) - 0.02, sy * (D / 2 - 0.05) - 0.02, 0], [sx * (W / 2 - 0.05) + 0.02, sy * (D / 2 - 0.05) + 0.02, hs])
                 for sx in (-1, 1) for sy in (-1, 1)]
    b.base.extend(base)
    fronts.side_door(b, "door", -W / 2, xc - g, max(hs, g), hs + H, yf, "left", math.radians(rng.uniform(70, 110)),
                     math.radians(120), glass=True)


def _oven(b: Builder) -> None:
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    W, H, D = b.uniform("width", 0.5, 0.9), b.uniform("height", 0.55, 0.9), b.uniform("depth", 0.5, 0.65)
    kick, hp = b.uniform("kick", 0.06, 0.12), b.uniform("controls", 0.08, 0.15)
    yf = -D / 2
    base = carcass(W, D, H, t) + [box([-W / 2 + t, yf + 0.03, 0.0], [W / 2 - t, D / 2 - t, kick]),  # kick plinth
                                  box([-W / 2 + t, yf, H - hp], [W / 2 - t, D / 2 - t, H - t])]  # control block
    zr = kick + rng.uniform(0.35, 0.55) * (H - hp - kick)
    base += shelves(-W / 2 + t, W / 2 - t, yf + 0.06, D / 2 - t, [zr], 0.008)  # rack
    nk = int(rng.integers(2, 6))
    base += _knobs(np.linspace(-0.35, 0.35, nk) * W, yf, H - hp / 2, 0.02, 0.025)
    b.base.extend(base)
    z0 = max(kick + g, fronts.drop_clearance(st))
    fronts.drop_door(b, "door", -W / 2, W / 2, z0, H - hp - g, yf, math.radians(rng.uniform(45, 90)), glass=True)


def _dishwasher(b: Builder) -> None:
    st, rng = b.style, b.rng
    t, g = st.t, st.gap
    W, H, D = b.uniform("width", 0.45, 0.6), b.uniform("height", 0.8, 0.9), b.uniform("depth", 0.55, 0.65)
    kick = b.uniform("kick", 0.08, 0.14)
    yf = -D / 2
    base = carcass(W, D, H - kick, t, z0=kick) + [box([-W / 2 + t, yf + 0.05, 0.0], [W / 2 - t, D / 2 - t, kick])]
    base += shelves(-W / 2 + t, W / 2 - t, yf + 0.08, D / 2 - t, [kick + f * (H - kick) for f in (0.3, 0.65)], 0.01)
    b.base.extend(base)
    z0 = max(kick, fronts.drop_clearance(st))
    i = fronts.drop_door(b, "door", -W / 2, W / 2, z0, H, yf, math.radians(rng.uniform(45, 90)))
    yface = yf - g - st.tf
    b.parts[i][1].append((box([-W / 2 + 0.02, yface - 0.0005, H - 0.05], [W / 2 - 0.02, yface + 0.003, H - 0.015]), "glass"))


def _fridge(b: Builder) -> None:
    st, rng = b.style, b.rng
    b.style = st = replace(st, tf=float(rng.uniform(0.04, 0.07)))  # thick insulated doors
    t, g = st.t, st.gap
    side = bool(b.pick("side_by_side", bool(rng.random() < 0.35)))
    W = b.uniform("width", 0.8, 0.95) if side else b.uniform("width", 0.55, 0.8)
    H, D = b.uniform("height", 1.4, 2.0), b.uniform("depth", 0.6, 0.75)
    hs = b.uniform("feet", 0.0, 0.04)
    yf = -D / 2
    base = carcass(W, D, H, t, z0=hs)
    if hs > 0:
        base += [box([sx * (W / 2 - 0.06) - 0.025, sy * (D / 2 - 0.06) - 0.025, 0], [sx * (W / 2 - 0.06) + 0.025, sy * (D / 2 - 0.06) + 0.025, hs])
                 for sx in (-1, 1) for sy in (-1, 1)]
    z0 = max(hs, g)
    opens = [math.radians(a) for a in rng.uniform(60, 110, 2)]
    if side:
        xs = b.uniform("split", -0.1, 0.0) * W
        base.append(box([xs - t / 2, yf, hs + t], [xs + t / 2, D / 2 - t, hs + H - t]))
        for x0, x1 in ((-W / 2 + t, xs - t / 2), (xs + t / 2, W / 2 - t)):
            base += shelves(x0, x1, yf + 0.03, D / 2 - t, hs + H * np.array([0.3, 0.5, 0.7]), 0.01)
        fronts.side_door(b, "freezer_door", -W / 2, xs - g / 2, z0, hs + H, yf, "left", opens[0], math.radians(120))
        fronts.side_door(b, "fridge_door", xs + g / 2, W / 2, z0, hs + H, yf, "right", opens[1], math.radians(120))
    else:
        top = rng.random() < 0.6  # freezer on top (else at the bottom)
        zs = hs + H * (rng.uniform(0.62, 0.72) if top else rng.uniform(0.3, 0.4))
        base.append(box([-W / 2 + t, yf, zs - t / 2], [W / 2 - t, D / 2 - t, zs + t / 2]))
        lo, hi = (hs + t, zs - t / 2) if top else (zs + t / 2, hs + H - t)
        base += shelves(-W / 2 + t, W / 2 - t, yf + 0.03, D / 2 - t, lo + (hi - lo) * np.array([0.3, 0.6]), 0.01)
        hinge = "left" if rng.random() < 0.5 else "right"
        names = ("fridge_door", "freezer_door") if top else ("freezer_door", "fridge_door")
        fronts.side_door(b, names[0], -W / 2, W / 2, z0, zs - g / 2, yf, hinge, opens[0], math.radians(120))
        fronts.side_door(b, names[1], -W / 2, W / 2, zs + g / 2, hs + H, yf, hinge, opens[1], math.radians(120))
    b.base.extend(base)


def lid(b: Builder) -> None:
    """A laptop (lid hinged at the back, often ajar at 'start'), a box (lid hinged at the back, up to
    180°) or a chest (thick hollow lid, up to 105°)."""
    kind = str(b.pick("kind", str(b.rng.choice(LIDS))))
    {"laptop": _laptop, "box": _box, "chest": _chest}[kind](b)


def _laptop(b: Builder) -> None:
    rng = b.rng
    b.restyle(("metal", "black", "glossy"))
    g = b.style.gap
    W = b.uniform("width", 0.28, 0.42)
    D = W * b.uniform("aspect", 0.62, 0.72)
    tb, tl = b.uniform("base_thickness", 0.012, 0.022), b.uniform("lid_thickness", 0.005, 0.01)
    kb = (box([-0.42 * W, -0.05 * D, tb - 0.002], [0.42 * W, 0.42 * D, tb + 0.0005]), "groove")  # keyboard, 0.5 mm proud
    pad = (box([-0.12 * W, -0.44 * D, tb - 0.002], [0.12 * W, -0.12 * D, tb + 0.0005]), "glass")
    b.base.extend([box([-W / 2, -D / 2, 0.0], [W / 2, D / 2, tb]), kb, pad])
    zh = tb + g
    screen = (box([-0.46 * W, -0.44 * D, zh - 0.0005], [0.46 * W, 0.46 * D, zh + 0.002]), "glass")
    i = b.part("lid", [box([-W / 2, -D / 2, zh], [W / 2, D / 2, zh + tl]), screen])
    start = 0.0 if rng.random() < 0.4 else math.radians(rng.uniform(10, 40))
    b.revolute("lid_hinge", i, -EX, [0.0, D / 2, zh], math.radians(rng.uniform(90, 130)), math.radians(135), start=start)


def _box(b: Builder) -> None:
    st, rng = b.style, b.rng
    g = st.gap
    W, D, H = b.uniform("width", 0.2, 0.8), b.uniform("depth", 0.2, 0.6), b.uniform("height", 0.1, 0.45)
    tw, tl, o = b.uniform("wall", 0.008, 0.02), b.uniform("lid_thickness", 0.01, 0.03), b.uniform("overhang", 0.0, 0.015)
    b.base.extend([box([-W / 2, -D / 2, 0], [W / 2, D / 2, tw]),
                   box([-W / 2, -D / 2, tw], [-W / 2 + tw, D / 2, H]), box([W / 2 - tw, -D / 2, tw], [W / 2, D / 2, H]),
                   box([-W / 2 + tw, -D / 2, tw], [W / 2 - tw, -D / 2 + tw, H]),
                   box([-W / 2 + tw, D / 2 - tw, tw], [W / 2 - tw, D / 2, H])])
    zh = H + g
    items = [box([-W / 2 - o, -D / 2 - o, zh], [W / 2 + o, D / 2 + o, zh + tl])]
    hs, grip = handle(st, [0.0, -D / 2 - o + 0.045, zh + tl], EX, float(np.clip(0.3 * W, 0.06, 0.2)), normal=EZ)
    i = b.part("lid", items + hs, grasps=[grip])
    b.revolute("lid_hinge", i, -EX, [0.0, D / 2 + o, zh], math.radians(rng.uniform(70, 180)), math.pi)


def _chest(b: Builder) -> None:
    st, rng = b.style, b.rng
    g = st.gap
    W, D, H = b.uniform("width", 0.5, 1.3), b.uniform("depth", 0.35, 0.7), b.uniform("height", 0.35, 0.75)
    tw, hl = b.uniform("wall", 0.015, 0.03), b.uniform("lid_height", 0.05, 0.14)
    base = [box([-W / 2, -D / 2, 0], [W / 2, D / 2, tw]),
            box([-W / 2, -D / 2, tw], [-W / 2 + tw, D / 2, H]), box([W / 2 - tw, -D / 2, tw], [W / 2, D / 2, H]),
            box([-W / 2 + tw, -D / 2, tw], [W / 2 - tw, -D / 2 + tw, H]),
            box([-W / 2 + tw, D / 2 - tw, tw], [W / 2 - tw, D / 2, H])]
    if bool(b.pick("side_handles", bool(rng.random() < 0.5))) and st.handle in ("bar", "knob"):
        for sx in (-1.0, 1.0):
            base += handle(st, [sx * W / 2, 0.0, 0.7 * H], EY, float(np.clip(0.4 * D, 0.08, 0.2)), normal=sx * EX)[0]
    b.base.extend(base)
    zh, tt = H + g, min(tw, hl / 3)
    items = [box([-W / 2, -D / 2, zh + hl - tt], [W / 2, D / 2, zh + hl]),  # top
             box([-W / 2, -D / 2, zh], [-W / 2 + tw, D / 2, zh + hl - tt]), box([W / 2 - tw, -D / 2, zh], [W / 2, D / 2, zh + hl - tt]),
             box([-W / 2 + tw, -D / 2, zh], [W / 2 - tw, -D / 2 + tw, zh + hl - tt]),
             box([-W / 2 + tw, D / 2 - tw, zh], [W / 2 - tw, D / 2, zh + hl - tt])]  # skirt
    hs, grip = handle(st, [0.0, -D / 2, zh + 0.5 * hl], EX, float(np.clip(0.25 * W, 0.08, 0.25)))
    i = b.part("lid", items + hs, grasps=[grip])
    b.revolute("lid_hinge", i, -EX, [0.0, D / 2, zh], math.radians(rng.uniform(60, 105)), math.radians(110))
