"""Parametric, seeded articulated objects for the benchmark (``make('cabinet_door', seed=3)``).

Frame: z up, the object's front faces -y, the bottom rests on z = 0, centred in x and y. At
``scale=1`` the largest dimension is about 1 scene unit; ``scale`` multiplies every length (use
0.3..3 for metric-size variants). Proportions, opening amounts and hinge sides are drawn from
``seed``. Carcasses are hollow (panels, open fronts, shelves) so what a door hides is real
geometry. Every part is a union of closed boxes / cylinders with a per-part procedural texture
(see ``benchgen.textures``). State 'start' is closed (laptop: slightly open), 'end' is open; each
joint's limits span both; parts keep a clearance gap and never interpenetrate in either state.
Each handle's grasp is known (``benchgen.grasps``): ``Part.handle`` and ``meta['handles']``.
"""
from __future__ import annotations

import inspect
import zlib

import numpy as np
import trimesh

from benchgen.grasps import TrueHandle, grasp, record, scaled
from benchgen.textures import MATERIALS, part_texture, textured_mesh
from twin.model import ArticulatedObject, Joint, Part

EX, EY, EZ = np.eye(3)


def box(lo, hi):
    """Closed axis-aligned box between corners ``lo`` and ``hi`` ([3] each)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=_translation((lo + hi) / 2))


def cylinder(center, radius: float, height: float, axis=EY, sections: int = 32):
    """Closed cylinder centred at ``center`` along ``axis``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    T = np.eye(4)
    T[:3, :3] = trimesh.geometry.align_vectors(EZ, z)[:3, :3]
    T[:3, 3] = center
    return trimesh.creation.cylinder(radius=radius, height=height, sections=sections, transform=T)


def _translation(t) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = t
    return T


def carcass(W: float, D: float, H: float, t: float, z0: float = 0.0, open_front: bool = True) -> list:
    """Hollow box x in [-W/2, W/2], y in [-D/2, D/2], z in [z0, z0 + H] made of panels of thickness
    ``t``: back, two sides, top, bottom (and a front panel when ``open_front`` is False)."""
    x, y, z1 = W / 2, D / 2, z0 + H
    solids = [box([-x, -y, z0], [-x + t, y, z1]), box([x - t, -y, z0], [x, y, z1]),  # sides
              box([-x + t, y - t, z0 + t], [x - t, y, z1 - t]),  # back
              box([-x + t, -y, z1 - t], [x - t, y, z1]), box([-x + t, -y, z0], [x - t, y, z0 + t])]  # top, bottom
    if not open_front:
        solids.append(box([-x + t, -y, z0 + t], [x - t, -y + t, z1 - t]))
    return solids


def handle(center, length: float, vertical: bool = False) -> tuple[list, TrueHandle]:
    """A bar handle on a front face: ``center`` is the face point (the face's y), the bar runs along
    x (or z when ``vertical``) and stands off towards -y on two posts. Returns (solids, its grasp)."""
    c = np.asarray(center, float)
    a = EZ if vertical else EX
    off, th = 0.03, 0.012  # stand-off and bar thickness (unit-scale lengths)
    across = (EX + EZ) - a  # the in-face direction orthogonal to the bar
    half = 0.5 * length * a + 0.5 * th * across
    bar = box(c - half - (off + th) * EY, c + half - off * EY)
    posts = []
    for sgn in (-1.0, 1.0):
        p = c + sgn * 0.4 * length * a
        ph = 0.5 * th * (EX + EZ)
        posts.append(box(p - ph - off * EY, p + ph))
    return [bar] + posts, grasp(c - (off + 0.5 * th) * EY, -EY, a, th, length, off + th, "bar")


class _Builder:
    """Collects parts and joints for one object."""

    def __init__(self, name: str, rng: np.random.Generator, scale: float, material: str):
        self.name, self.rng, self.s, self.material = name, rng, float(scale), material
        self.solids: list[tuple[str, list]] = []
        self.joints: list[dict] = []
        self.grasps: dict[int, list[TrueHandle]] = {}

    def part(self, name: str, solids: list, grasps: list[TrueHandle] = ()) -> int:
        """Add a part of closed ``solids`` and its true handles (unit scale); returns its index."""
        self.solids.append((name, solids))
        if grasps:
            self.grasps[len(self.solids) - 1] = list(grasps)
        return len(self.solids) - 1

    def revolute(self, name, child, axis, origin, start, end, lo=None, hi=None):
        self._joint(name, "revolute", child, axis, origin, start, end, lo, hi)

    def prismatic(self, name, child, axis, start, end, lo=None, hi=None):
        centre = np.concatenate([m.vertices for m in self.solids[child][1]]).mean(0)
        self._joint(name, "prismatic", child, axis, centre, start, end, lo, hi)

    def _joint(self, name, kind, child, axis, origin, start, end, lo, hi):
        lo = min(start, end) if lo is None else lo
        hi = max(start, end) if hi is None else hi
        self.joints.append(dict(name=name, type=kind, parent=0, child=child, axis=np.asarray(axis, float),
                                origin=np.asarray(origin, float), limits=(float(lo), float(hi)),
                                state_values={"start": float(start), "end": float(end)}))

    def build(self, seed: int, params: dict) -> ArticulatedObject:
        n = len(self.solids)
        hue0 = self.rng.uniform(0, 1) + zlib.crc32(self.name.encode()) / 2 ** 32  # objects differ at equal seeds
        parts, handles = [], {}
        for i, (pname, solids) in enumerate(self.solids):
            img = part_texture(self.rng, i, n, self.material, hue_offset=hue0)
            grips = [scaled(g, self.s) for g in self.grasps.get(i, ())]
            handles.update({pname: [record(g) for g in grips]} if grips else {})
            parts.append(Part(pname, textured_mesh([_scaled(m, self.s) for m in solids], img),
                              handle=grips[0].handle if grips else None))
        joints = []
        for j in self.joints:
            scale_q = self.s if j["type"] == "prismatic" else 1.0
            joints.append(Joint(j["name"], j["type"], j["parent"], j["child"], j["axis"], j["origin"] * self.s,
                                (j["limits"][0] * scale_q, j["limits"][1] * scale_q),
                                {k: v * scale_q for k, v in j["state_values"].items()}))
        meta = {"generator": "benchgen.procedural", "object": self.name, "seed": int(seed),
                "params": {k: v for k, v in params.items()}, "scale": self.s, "material": self.material,
                "handles": handles}
        obj = ArticulatedObject(self.name, tuple(parts), tuple(joints), meta=meta)
        obj.validate()
        return obj


def _scaled(mesh, s: float):
    m = mesh.copy()
    m.apply_scale(s)
    return m


# ---------------------------------------------------------------------------------------------
# movable-part helpers (unit-scale lengths; the builder scales everything at the end)
G = 0.006
"""Clearance between parts (unit scale)."""
T = 0.025
"""Panel thickness (unit scale)."""


def side_door(b: _Builder, name: str, x0, x1, z0, z1, yf, hinge: str, angle: float, td: float = 0.03):
    """A door slab covering x0..x1 / z0..z1 just in front of the plane y = yf, hinged on its
    'left' or 'right' edge (vertical axis), opening outwards by ``angle`` radians."""
    yb = yf - G
    hx, free = (x1, x0 + 0.1 * (x1 - x0)) if hinge == "right" else (x0, x1 - 0.1 * (x1 - x0))
    bar, grip = handle([free, yb - td, z0 + 0.5 * (z1 - z0)], min(0.3 * (z1 - z0), 0.25), vertical=True)
    i = b.part(name, [box([x0, yb - td, z0], [x1, yb, z1])] + bar, [grip])
    axis = EZ if hinge == "right" else -EZ
    b.revolute(f"{name}_hinge", i, axis, [hx, yb, z0], 0.0, angle, hi=max(angle, min(angle + np.radians(15), np.pi)))


def drawer(b: _Builder, name: str, x0, x1, z0, z1, yf, depth: float, pull: float, gap: float = G):
    """A drawer in the slot x0..x1 / z0..z1 whose front panel is flush with the plane y = yf (the
    carcass front); an open-top box ``depth`` deep behind it; pulled out by ``pull`` along -y."""
    xa, xb, za, zb = x0 + gap, x1 - gap, z0 + gap, z1 - gap
    tf, t = 0.03, 0.015
    hb = za + 0.75 * (zb - za)
    y1 = yf + depth
    solids = [box([xa, yf, za], [xb, yf + tf, zb]),  # front
              box([xa, yf + tf, za], [xb, y1, za + t]),  # bottom
              box([xa, yf + tf, za + t], [xa + t, y1, hb]), box([xb - t, yf + tf, za + t], [xb, y1, hb]),  # sides
              box([xa + t, y1 - t, za + t], [xb - t, y1, hb])]  # back
    bar, grip = handle([0.5 * (xa + xb), yf, 0.5 * (za + zb)], min(0.4 * (xb - xa), 0.2))
    i = b.part(name, solids + bar, [grip])
    b.prismatic(f"{name}_slide", i, -EY, 0.0, pull, hi=0.6 * depth)


def _deg(b: _Builder, lo: float, hi: float, value, name: str = "open_deg", max_deg: float = 180.0,
         allow_zero: bool = False) -> float:
    """Angle in radians: ``value`` degrees when given (checked against (0, max_deg]), else drawn from
    [lo, hi] degrees."""
    if value is None:
        return float(np.radians(b.rng.uniform(lo, hi)))
    if not (0.0 <= value <= max_deg) or (value == 0.0 and not allow_zero):
        raise ValueError(f"{b.name}: {name}={value} outside {'[' if allow_zero else '('}0, {max_deg:g}] degrees")
    return float(np.radians(value))


def _frac(b: _Builder, lo: float, hi: float, value, name: str = "open_frac") -> float:
    """Pull-out fraction of the drawer depth: ``value`` when given (checked against (0, 0.6]), else drawn."""
    if value is None:
        return float(b.rng.uniform(lo, hi))
    if not 0.0 < value <= 0.6:
        raise ValueError(f"{b.name}: {name}={value} outside (0, 0.6] of the drawer depth")
    return float(value)


# ---------------------------------------------------------------------------------------------
# objects
def _cabinet_door(b: _Builder, open_deg: float | None = None):
    W, H, D = b.rng.uniform(0.55, 0.8), b.rng.uniform(0.8, 1.0), b.rng.uniform(0.4, 0.55)
    hinge = "right" if b.rng.random() < 0.5 else "left"
    shelf_z = H * b.rng.uniform(0.4, 0.6)
    base = carcass(W, D, H, T) + [box([-W / 2 + T, -D / 2 + 0.03, shelf_z - 0.01], [W / 2 - T, D / 2 - T, shelf_z + 0.01])]
    b.part("base", base)
    side_door(b, "door", -W / 2, W / 2, 0.0, H, -D / 2, hinge, _deg(b, 60, 90, open_deg))


def _drawer(b: _Builder, open_frac: float | None = None):
    W, H, D = b.rng.uniform(0.6, 0.9), b.rng.uniform(0.3, 0.45), b.rng.uniform(0.5, 0.7)
    b.part("base", carcass(W, D, H, T))
    depth = D - T - 2 * G
    drawer(b, "drawer", -W / 2 + T, W / 2 - T, T, H - T, -D / 2, depth, depth * _frac(b, 0.35, 0.5, open_frac))


def _laptop(b: _Builder, start_deg: float | None = None, end_deg: float | None = None):
    W = b.rng.uniform(0.85, 1.0)
    D, tb, tl = W * b.rng.uniform(0.62, 0.72), 0.04, 0.025
    kb = box([-0.42 * W, -0.05 * D, tb], [0.42 * W, 0.42 * D, tb + 0.006])  # raised keyboard
    b.part("base", [box([-W / 2, -D / 2, 0], [W / 2, D / 2, tb]), kb])
    zh = tb + 0.006 + G
    lid = b.part("lid", [box([-W / 2, -D / 2, zh], [W / 2, D / 2, zh + tl])])
    start = _deg(b, 15, 35, start_deg, "start_deg", allow_zero=True)
    end = _deg(b, 95, 120, end_deg, "end_deg")
    if start == end:
        raise ValueError(f"laptop: start_deg and end_deg are equal ({end_deg}): the lid would not move")
    b.revolute("lid_hinge", lid, -EX, [0.0, D / 2, zh], start, end, lo=0.0, hi=max(np.radians(135), start, end))


def _fridge(b: _Builder, top_deg: float | None = None, bottom_deg: float | None = None):
    W, H, D = b.rng.uniform(0.5, 0.62), b.rng.uniform(0.95, 1.0), b.rng.uniform(0.5, 0.62)
    hinge = "right" if b.rng.random() < 0.5 else "left"
    zs = H * b.rng.uniform(0.6, 0.7)
    base = carcass(W, D, H, T) + [box([-W / 2 + T, -D / 2, zs - T / 2], [W / 2 - T, D / 2 - T, zs + T / 2])]
    for f in (0.33, 0.66):
        z = T + f * (zs - T)
        base.append(box([-W / 2 + T, -D / 2 + 0.05, z - 0.006], [W / 2 - T, D / 2 - T, z + 0.006]))
    b.part("base", base)
    side_door(b, "freezer_door", -W / 2, W / 2, zs + G, H, -D / 2, hinge, _deg(b, 50, 80, top_deg, "top_deg"), td=0.04)
    side_door(b, "fridge_door", -W / 2, W / 2, 0.0, zs - G, -D / 2, hinge, _deg(b, 70, 100, bottom_deg, "bottom_deg"), td=0.04)


def _oven(b: _Builder, open_deg: float | None = None):
    W, H, D = b.rng.uniform(0.6, 0.75), b.rng.uniform(0.6, 0.8), b.rng.uniform(0.55, 0.65)
    kick, hp = 0.08, 0.15 * H
    base = carcass(W, D, H, T) + [box([-W / 2 + T, -D / 2, 0], [W / 2 - T, D / 2 - T, kick]),  # plinth
                                  box([-W / 2 + T, -D / 2, H - hp], [W / 2 - T, D / 2 - T, H - T])]  # controls
    zr = kick + 0.45 * (H - hp - kick)
    base.append(box([-W / 2 + T, -D / 2 + 0.05, zr - 0.006], [W / 2 - T, D / 2 - T, zr + 0.006]))  # rack
    for k in range(4):
        base.append(cylinder([(-0.3 + 0.2 * k) * W, -D / 2 - 0.015, H - hp / 2], 0.022, 0.03, EY, 20))
    b.part("base", base)
    yb, z0, z1, td = -D / 2 - G, 0.5 * kick, H - hp - G, 0.04
    bar, grip = handle([0.0, yb - td, z1 - 0.06], 0.5 * W)
    i = b.part("door", [box([-W / 2, yb - td, z0], [W / 2, yb, z1])] + bar, [grip])
    angle = _deg(b, 70, 90, open_deg, max_deg=90.0)  # beyond 90° the door would swing into the plinth
    b.revolute("door_hinge", i, EX, [0.0, yb, z0], 0.0, angle, hi=np.radians(95))


def _washer(b: _Builder, open_deg: float | None = None):
    W, H, D = b.rng.uniform(0.55, 0.65), b.rng.uniform(0.8, 0.9), b.rng.uniform(0.55, 0.65)
    zc, r, td = 0.45 * H, 0.33 * W, 0.05
    base = carcass(W, D, H, T, open_front=False)
    base.append(box([-W / 2 + T, -D / 2, T], [W / 2 - T, -D / 2 + T, H - T]))  # front panel
    base.append(cylinder([0.0, -D / 2 - 0.005, zc], 0.8 * r, 0.01, EY))  # porthole rim
    base.append(cylinder([0.3 * W, -D / 2 - 0.0125, H - 0.08], 0.03, 0.025, EY, 20))  # knob
    b.part("base", base)
    yb = -D / 2 - 0.01 - G
    bar, grip = handle([-0.7 * r, yb - td, zc], 0.12, vertical=True)
    i = b.part("door", [cylinder([0.0, yb - td / 2, zc], r, td, EY, 40)] + bar, [grip])
    angle = _deg(b, 60, 95, open_deg)
    b.revolute("door_hinge", i, EZ, [r, yb, zc], 0.0, angle, hi=max(np.radians(110), angle))


def _table_drawers(b: _Builder):
    W, D, H = b.rng.uniform(0.95, 1.05), b.rng.uniform(0.5, 0.6), b.rng.uniform(0.65, 0.75)
    Wh, Dh, Hh, tt = W - 0.12, D - 0.02, 0.16, 0.03
    zh = H - tt - Hh
    base = [box([-W / 2, -D / 2, H - tt], [W / 2, D / 2, H])]
    for sx in (-1, 1):
        for sy in (-1, 1):
            base.append(box([sx * (W / 2 - 0.035) - 0.025, sy * (Dh / 2 - 0.025) - 0.025, 0],
                            [sx * (W / 2 - 0.035) + 0.025, sy * (Dh / 2 - 0.025) + 0.025, H - tt]))
    base += carcass(Wh, Dh, Hh, T, z0=zh)
    xs = np.linspace(-Wh / 2 + T, Wh / 2 - T, 4)  # slot boundaries (dividers at the inner two)
    for x in xs[1:-1]:
        base.append(box([x - T / 2, -Dh / 2, zh + T], [x + T / 2, Dh / 2 - T, zh + Hh - T]))
    b.part("base", base)
    depth = Dh - T - 2 * G
    pulls = b.rng.permutation(np.linspace(0.25, 0.5, 3)) + b.rng.uniform(-0.03, 0.03, 3)
    for k in range(3):
        x0 = xs[k] + (T / 2 if k > 0 else 0.0)
        x1 = xs[k + 1] - (T / 2 if k < 2 else 0.0)
        drawer(b, f"drawer_{k}", x0, x1, zh + T, zh + Hh - T, -Dh / 2, depth, pulls[k] * depth)


def _storage_multi(b: _Builder):
    W, H, D = b.rng.uniform(0.9, 1.0), b.rng.uniform(0.85, 1.0), b.rng.uniform(0.45, 0.55)
    xd = -W / 2 + b.rng.uniform(0.5, 0.6) * W  # vertical divider between drawer column and doors
    base = carcass(W, D, H, T) + [box([xd - T / 2, -D / 2, T], [xd + T / 2, D / 2 - T, H - T])]
    zs = np.linspace(T, H - T, 5)  # drawer slot boundaries (left column)
    for z in zs[1:-1]:
        base.append(box([-W / 2 + T, -D / 2, z - T / 2], [xd - T / 2, D / 2 - T, z + T / 2]))
    base.append(box([xd + T / 2, -D / 2, H / 2 - T / 2], [W / 2 - T, D / 2 - T, H / 2 + T / 2]))  # door shelf
    b.part("base", base)
    depth = D - T - 2 * G
    pulls = b.rng.permutation(np.linspace(0.2, 0.45, 4)) + b.rng.uniform(-0.02, 0.02, 4)
    for k in range(4):
        z0 = zs[k] + (T / 2 if k > 0 else 0.0)
        z1 = zs[k + 1] - (T / 2 if k < 3 else 0.0)
        drawer(b, f"drawer_{k}", -W / 2 + T, xd - T / 2, z0, z1, -D / 2, depth, pulls[k] * depth)
    side_door(b, "door_top", xd + G, W / 2, H / 2 + G, H, -D / 2, "right", _deg(b, 60, 95, None))
    side_door(b, "door_bottom", xd + G, W / 2, 0.0, H / 2 - G, -D / 2, "right", _deg(b, 60, 95, None))


def _drawers_flush(b: _Builder):
    W, H, D = b.rng.uniform(0.6, 0.8), b.rng.uniform(0.7, 0.9), b.rng.uniform(0.45, 0.55)
    b.part("base", carcass(W, D, H, T))
    zs = np.linspace(T, H - T, 4)  # no dividers: the three fronts are flush and adjacent
    depth = D - T - 2 * G
    pulls = b.rng.permutation(np.linspace(0.2, 0.45, 3)) + b.rng.uniform(-0.02, 0.02, 3)
    for k in range(3):
        drawer(b, f"drawer_{k}", -W / 2 + T, W / 2 - T, zs[k], zs[k + 1], -D / 2, depth, pulls[k] * depth, gap=0.003)


def _box_flip(b: _Builder):
    W, D, H = b.rng.uniform(0.6, 0.9), b.rng.uniform(0.4, 0.6), b.rng.uniform(0.3, 0.45)
    t, tl = 0.02, 0.025
    tray = [box([-W / 2, -D / 2, 0], [W / 2, D / 2, t]),
            box([-W / 2, -D / 2, t], [-W / 2 + t, D / 2, H]), box([W / 2 - t, -D / 2, t], [W / 2, D / 2, H]),
            box([-W / 2 + t, -D / 2, t], [W / 2 - t, -D / 2 + t, H]), box([-W / 2 + t, D / 2 - t, t], [W / 2 - t, D / 2, H])]
    b.part("base", tray)
    z0 = H + G
    lid = [box([-W / 2, -D / 2, z0], [W / 2, D / 2, z0 + tl]),
           box([-0.08, -D / 2 + 0.03, z0 + tl], [0.08, -D / 2 + 0.06, z0 + tl + 0.025])]  # grip
    grip = grasp([0.0, -D / 2 + 0.045, z0 + tl + 0.0125], EZ, EX, 0.03, 0.16, 0.025, "bar")  # a block, seized like a bar
    i = b.part("lid", lid, [grip])
    b.revolute("lid_hinge", i, -EX, [0.0, D / 2 + G, z0], 0.0, np.pi, hi=np.pi)


_OBJECTS = {
    "cabinet_door": (_cabinet_door, "hollow cabinet with a shelf and one side-hinged door"),
    "drawer": (_drawer, "chest with one drawer (open-top box, flush front)"),
    "laptop": (_laptop, "laptop: base with raised keyboard, lid hinged at the back edge"),
    "fridge": (_fridge, "fridge with freezer and fridge doors on one hinge side, shelves inside"),
    "oven": (_oven, "oven with a bottom-hinged door, rack and control knobs"),
    "washer": (_washer, "front-loading washer with a round side-hinged door"),
    "table_drawers": (_table_drawers, "table with three side-by-side drawers under the top"),
    "storage_multi": (_storage_multi, "storage unit: four drawers and two doors (6 movable parts)"),
    "drawers_flush": (_drawers_flush, "chest of three flush, adjacent drawers that all move"),
    "box_flip": (_box_flip, "open box whose lid flips 180 degrees over the back edge"),
}
NAMES: tuple[str, ...] = tuple(_OBJECTS)
"""Names accepted by ``make``."""


def describe(name: str) -> str:
    """One-line description of a procedural object and its specific parameters (see ``params_of``)."""
    params = list(params_of(name))
    return _lookup(name)[1] + (f" [params: {', '.join(params)}]" if params else "")


def params_of(name: str) -> dict:
    """Object-specific keyword parameters of ``make(name, ...)`` and their defaults (besides the common
    ``scale`` and ``material``)."""
    sig = inspect.signature(_lookup(name)[0])
    return {k: p.default for k, p in list(sig.parameters.items())[1:]}


def make(name: str, seed: int = 0, scale: float = 1.0, material: str = "textured", **params) -> ArticulatedObject:
    """Build procedural object ``name`` (one of ``NAMES``).

    ``seed`` draws proportions, opening amounts, hinge sides and textures; ``scale`` multiplies every
    length (largest dimension ~``scale``); ``material`` is 'textured' | 'plain' | 'dark'; further
    keyword parameters are object-specific (``params_of(name)``, e.g. ``open_deg`` for cabinet_door).
    """
    fn, _ = _lookup(name)
    problems = []
    allowed = params_of(name)
    problems += [f"unknown parameter {k!r} for {name} (allowed: scale, material, {', '.join(allowed) or '-'})"
                 for k in params if k not in allowed]
    if not (np.isfinite(scale) and scale > 0):
        problems.append(f"scale must be a positive number, got {scale!r}")
    if material not in MATERIALS:
        problems.append(f"material must be one of {MATERIALS}, got {material!r}")
    if problems:
        raise ValueError(f"procedural.make({name!r}):\n  - " + "\n  - ".join(problems))
    b = _Builder(name, np.random.default_rng(seed), scale, material)
    fn(b, **params)
    return b.build(seed, dict(params))


def _lookup(name: str):
    if name not in _OBJECTS:
        raise KeyError(f"unknown procedural object {name!r}; available: {', '.join(NAMES)}")
    return _OBJECTS[name]
