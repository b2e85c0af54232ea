"""Movable fronts of the object families, in metres: drawers, side-hinged doors (overlay or inset),
top-hinged flaps, bottom-hinged (drop) doors, sliding panels. Each adds one part and its joint to a
``parts.Builder`` and returns the part index.

Why they never collide (the families only place them so): an overlay front sits a clearance ``gap``
in front of the carcass plane ``yf``, an inset one inside its opening, flush with ``yf``.
- A side door hinged on its back edge sweeps only the space in front of its own outline (up to 90°)
  plus, past the hinge edge, its thickness: overlay doors are hinged on an outer edge of the object
  only (where nothing is beyond); inset doors pivot on the front edge and stay inside their opening's
  width while the handle clears the hinge side (``inset_cap``).
- A flap (top row only) rises above its top edge by its thickness; a drop door (bottom row only) dips
  below its bottom edge by its thickness + handle, which the families keep above the floor.
- Drawers move straight out of their opening; sliding panels run in their own layer (y band).
"""
from __future__ import annotations

import math

import numpy as np

from benchgen.parts import Builder, handle, handle_reach
from benchgen.procedural import EX, EY, EZ, box


def drawer(b: Builder, name: str, slot, front, yf: float, depth: float, pull: float, overlay: bool) -> int:
    """A drawer: open-top box in the opening ``slot`` = (x0, x1, z0, z1) reaching ``depth`` behind the
    carcass plane ``yf``; its front panel covers ``front`` = (x0, x1, z0, z1) (inset: inside the slot,
    flush with ``yf``; overlay: in front of ``yf`` by the gap). Pulled out by ``pull`` m along -y."""
    st = b.style
    g, tf = st.gap, st.tf
    x0, x1, z0, z1 = slot
    fx0, fx1, fz0, fz1 = front
    tw = float(np.clip(0.6 * st.t, 0.008, 0.015))  # drawer wall thickness
    y_face = yf if not overlay else yf - g - tf
    y_box = yf + tf if not overlay else yf - g
    y1 = yf + depth
    xa, xb, za = x0 + g, x1 - g, z0 + g
    zb = za + 0.7 * (z1 - g - za)
    items = [box([fx0, y_face, fz0], [fx1, y_face + tf, fz1]),  # front
             box([xa, y_box, za], [xb, y1, za + tw]),  # bottom
             box([xa, y_box, za + tw], [xa + tw, y1, zb]), box([xb - tw, y_box, za + tw], [xb, y1, zb]),  # sides
             box([xa + tw, y1 - tw, za + tw], [xb - tw, y1, zb])]  # back
    w, h = fx1 - fx0, fz1 - fz0
    zc = fz0 + 0.5 * h if h < 0.25 else fz1 - 0.1
    if st.handle == "recessed":
        zc = fz1 - max(0.02, 0.15 * h)
    if st.handle == "knob" and w > 0.6:
        made = [handle(st, [xc, y_face, zc], EX, 0.0) for xc in (fx0 + 0.25 * w, fx1 - 0.25 * w)]
    else:
        made = [handle(st, [0.5 * (fx0 + fx1), y_face, zc], EX, float(np.clip(0.4 * w, 0.08, 0.35)))]
    i = b.part(name, items + [it for hs, _ in made for it in hs], grasps=[g for _, g in made])
    b.prismatic(f"{name}_slide", i, -EY, pull, max(0.8 * depth, pull))
    return i


def _door_handle_z(z0: float, z1: float) -> float:
    """Handle height on a side door: the middle of a short door, else about 1 m, kept on the door."""
    h = z1 - z0
    return z0 + 0.5 * h if h < 0.5 else float(np.clip(1.0, z0 + 0.2 * h, z1 - 0.2 * h))


def side_door(b: Builder, name: str, x0, x1, z0, z1, yf: float, hinge: str, open_rad: float, hi: float,
              inset: bool = False, glass: bool = False) -> int:
    """A door on a vertical hinge at its 'left' or 'right' edge, covering x0..x1 / z0..z1 (overlay: in
    front of ``yf``, hinged on its back edge; inset: inside that opening less the gap, flush with ``yf``,
    hinged on its front edge), opening outwards by ``open_rad`` (at most ``inset_cap`` when inset)."""
    st = b.style
    g, td = st.gap, st.tf
    if inset:
        x0, x1, z0, z1 = x0 + g, x1 - g, z0 + g, z1 - g
        y_face, y_back, y_pivot = yf, yf + td, yf
    else:
        y_face, y_back, y_pivot = yf - g - td, yf - g, yf - g
    w, h = x1 - x0, z1 - z0
    items = [box([x0, y_face, z0], [x1, y_back, z1])]
    if glass:
        m = 0.18 * min(w, h)
        items.append((box([x0 + m, y_face - 0.0005, z0 + m], [x1 - m, y_face + 0.003, z1 - m]), "glass"))
    e = handle_reach(st) + float(np.clip(0.08 * w, 0.025, 0.06))  # handle centre to the free edge
    xh, xf = (x1, x0 + e) if hinge == "right" else (x0, x1 - e)
    hs, grip = handle(st, [xf, y_face, _door_handle_z(z0, z1)], EZ, float(np.clip(0.3 * h, 0.08, 0.4)))
    if inset:
        cap = inset_cap(st, abs(xh - xf) - handle_reach(st))
        open_rad, hi = min(open_rad, cap), min(max(hi, open_rad), cap)
    i = b.part(name, items + hs, grasps=[grip])
    b.revolute(f"{name}_hinge", i, EZ if hinge == "right" else -EZ, [xh, y_pivot, z0], open_rad, max(hi, open_rad))
    return i


def inset_cap(st, reach: float) -> float:
    """Largest opening (rad) of an inset door whose handle, ``reach`` m from the hinge line, must not
    pass the hinge side of its opening: tan(a) <= reach / handle stand-off, at most 90°, 3° margin."""
    if st.poke <= 0.0:
        return math.radians(90.0)
    return min(math.radians(90.0), math.atan2(reach, st.poke) - math.radians(3.0))


def flap(b: Builder, name: str, x0, x1, z0, z1, yf: float, open_rad: float, glass: bool = False) -> int:
    """A top-hinged overlay flap in front of ``yf`` (top row only: it rises above z1 by its thickness),
    opening up and outwards by ``open_rad`` (<= 90°)."""
    st = b.style
    yb = yf - st.gap
    yface = yb - st.tf
    items = [box([x0, yface, z0], [x1, yb, z1])]
    if glass:
        m = 0.15 * min(x1 - x0, z1 - z0)
        items.append((box([x0 + m, yface - 0.0005, z0 + m], [x1 - m, yface + 0.003, z1 - m]), "glass"))
    hs, grip = handle(st, [0.5 * (x0 + x1), yface, z0 + handle_reach(st) + 0.03], EX, float(np.clip(0.4 * (x1 - x0), 0.08, 0.35)))
    i = b.part(name, items + hs, grasps=[grip])
    b.revolute(f"{name}_hinge", i, -EX, [0.0, yb, z1], open_rad, max(open_rad, math.radians(90.0)))
    return i


def drop_clearance(st) -> float:
    """How far a drop door dips below its hinge when open (thickness + handle) plus two gaps, m."""
    return st.tf + st.poke + 2 * st.gap


def drop_door(b: Builder, name: str, x0, x1, z0, z1, yf: float, open_rad: float, glass: bool = False) -> int:
    """A bottom-hinged overlay door (oven / dishwasher style) in front of ``yf``, opening forwards and down
    by ``open_rad`` (<= 90°: beyond, it would swing towards the floor). Needs ``z0 >= drop_clearance``."""
    st = b.style
    if z0 < drop_clearance(st) - 1e-9 or open_rad > math.radians(90.0) + 1e-9:
        raise ValueError(f"{name}: a drop door needs z0 >= {drop_clearance(st):.3f} m and at most 90°")
    yb = yf - st.gap
    yface = yb - st.tf
    items = [box([x0, yface, z0], [x1, yb, z1])]
    if glass:
        m = 0.15 * min(x1 - x0, z1 - z0)
        items.append((box([x0 + m, yface - 0.0005, z0 + m], [x1 - m, yface + 0.003, z1 - 1.6 * m]), "glass"))
    zh = z1 - handle_reach(st) - 0.035
    hs, grip = handle(st, [0.5 * (x0 + x1), yface, zh], EX, float(np.clip(0.6 * (x1 - x0), 0.1, 0.5)))
    i = b.part(name, items + hs, grasps=[grip])
    b.revolute(f"{name}_hinge", i, EX, [0.0, yb, z0], open_rad, math.radians(90.0))
    return i


def sliding_panel(b: Builder, name: str, x0, x1, z0, z1, y0, y1, direction: float, travel: float,
                  hi: float, handle_kind: str) -> int:
    """A panel x0..x1 / y0..y1 / z0..z1 sliding along ``direction`` (+1: +x, -1: -x) by ``travel`` m (limit
    ``hi``); its handle (``handle_kind``) is near the edge it is pulled by (the trailing one)."""
    st = b.style
    w = x1 - x0
    xe = x0 + 0.1 * w if direction > 0 else x1 - 0.1 * w
    xe = float(np.clip(xe, x0 + 0.04, x1 - 0.04))
    items = [box([x0, y0, z0], [x1, y1, z1])]
    hs, grip = handle(st, [xe, y0, 0.5 * (z0 + z1)], EZ, float(np.clip(0.3 * (z1 - z0), 0.08, 0.35)), kind=handle_kind)
    i = b.part(name, items + hs, grasps=[grip])
    b.prismatic(f"{name}_slide", i, EX if direction > 0 else -EX, travel, max(hi, travel))
    return i
