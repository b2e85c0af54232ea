"""Shared pieces of the randomized object families (``benchgen.families``): the per-object ``Style``
(materials, handle style, panel thickness, clearance), the metric ``Builder`` that collects parts and
joints and decides which movable parts stay put, handles, bases (plinth / legs) and shelves.

All lengths are metres, in the frame of ``benchgen.procedural``: z up, front faces -y, bottom on z = 0.
A part is a list of closed solids (``procedural.box`` / ``procedural.cylinder``); an item may be a
``(solid, accent)`` pair, where accent names a flat colour of the style ('handle', 'groove', 'glass')
instead of the part's texture (``textures.textured_mesh`` accents). ``handle`` also returns the handle's
grasp (``benchgen.grasps``), which the builder puts on the part (``Part.handle``) and in ``meta['handles']``.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from benchgen.grasps import TrueHandle, grasp, record, scaled
from benchgen.procedural import EX, EY, EZ, box, cylinder
from benchgen.textures import SURFACES, surface_colour, surface_texture, textured_mesh
from twin.model import ArticulatedObject, Joint, Part

HANDLES = ("bar", "knob", "recessed", "none")
"""Handle styles: a bar on two posts, a knob (short cylinders), a recessed groove (a thin dark inset), none."""
HANDLE_P = (0.4, 0.25, 0.2, 0.15)
"""How often each of ``HANDLES`` is drawn."""
ACCENTS = ("handle", "groove", "glass")
"""Named flat colours of a style."""


@dataclass(frozen=True)
class Style:
    """What one object looks like and how it is made (drawn once per object by ``draw_style``)."""

    body: str
    """Surface material of the carcass (one of ``textures.SURFACES``)."""
    front: str
    """Surface material of doors, drawer fronts, lids."""
    handle: str
    """Handle style, one of ``HANDLES``."""
    t: float
    """Carcass panel thickness, m."""
    tf: float
    """Door / drawer-front thickness, m."""
    gap: float
    """Clearance between neighbouring parts, m."""
    bar_off: float
    """Bar handle stand-off from the face (outer side of the bar), m."""
    bar_th: float
    """Bar thickness, m."""
    bar_round: bool
    """Round (cylinder) bar instead of a square one."""
    knob_r: float
    """Knob radius, m."""
    knob_len: float
    """Knob length (stand-off), m."""
    accent_rgb: dict = field(default_factory=dict)
    """Accent name -> [3] RGB in [0, 1] (handles: metal, black or brass; grooves and glass: near black)."""

    @property
    def poke(self) -> float:
        """How far the handle stands off the front face, m."""
        return {"bar": self.bar_off, "knob": self.knob_len, "recessed": 0.0005, "none": 0.0}[self.handle]


def draw_style(rng: np.random.Generator, body: str | None = None, handle: str | None = None,
               front: str | None = None) -> Style:
    """A random ``Style``; ``body`` / ``handle`` / ``front`` force those choices (draws happen anyway, so the
    rest of the object does not change with them)."""
    d_body = str(rng.choice(SURFACES, p=(0.25, 0.2, 0.25, 0.1, 0.1, 0.1)))
    d_front = d_body if rng.random() < 0.6 else str(rng.choice(SURFACES))
    d_handle = str(rng.choice(HANDLES, p=HANDLE_P))
    h = rng.integers(0, 3)
    handle_rgb = [(rng.uniform(0.6, 0.75),) * 3, (rng.uniform(0.04, 0.1),) * 3, (0.72, 0.56, 0.3)][h]
    return Style(body=body or d_body, front=front or d_front, handle=handle or d_handle,
                 t=float(rng.uniform(0.014, 0.025)), tf=float(rng.uniform(0.016, 0.026)),
                 gap=float(rng.uniform(0.002, 0.006)), bar_off=float(rng.uniform(0.025, 0.04)),
                 bar_th=float(rng.uniform(0.01, 0.016)), bar_round=bool(rng.random() < 0.5),
                 knob_r=float(rng.uniform(0.01, 0.02)), knob_len=float(rng.uniform(0.02, 0.035)),
                 accent_rgb={"handle": tuple(float(c) for c in handle_rgb),
                             "groove": (0.03, 0.03, 0.035), "glass": (0.05, 0.06, 0.08)})


def handle(st: Style, c, along, length: float, normal=-EY, kind: str | None = None) -> tuple[list, TrueHandle]:
    """Handle items on a face and the handle's grasp: ``c`` [3] is the face point at the handle centre,
    ``normal`` the face's outward direction, ``along`` the bar / groove direction (in the face). ``kind``
    overrides the style's; 'none' makes no items, its grasp is the face point ``c``."""
    kind = kind or st.handle
    c, a, n = (np.asarray(v, float) for v in (c, along, normal))
    across = np.cross(n, a)
    if kind == "bar":
        L, th, off = length, st.bar_th, st.bar_off
        mid = c + (off - th / 2) * n
        bar = cylinder(mid, th / 2, L, a, 16) if st.bar_round else _obox(mid, L / 2 * a + th / 2 * across + th / 2 * n)
        posts = [_obox(c + s * 0.4 * L * a + (off - th) / 2 * n - 0.0005 * n,
                       0.4 * th * (a + across) + ((off - th) / 2 + 0.0005) * n) for s in (-1.0, 1.0)]
        return [(bar, "handle")] + [(p, "handle") for p in posts], grasp(mid, n, a, th, L, off, kind)
    if kind == "knob":
        r, ln = st.knob_r, st.knob_len
        neck = cylinder(c + (0.3 * ln - 0.0005) * n, 0.45 * r, 0.6 * ln + 0.001, n, 16)
        head = cylinder(c + 0.8 * ln * n, r, 0.4 * ln, n, 24)
        return [(neck, "handle"), (head, "handle")], grasp(c + 0.8 * ln * n, n, a, 2 * r, 2 * r, ln, kind)
    if kind == "recessed":
        w = 0.022
        groove = _obox(c - 0.00175 * n, length / 2 * a + w / 2 * across + 0.00225 * n)  # 0.5 mm proud
        return [(groove, "groove")], grasp(c, n, a, w, length, 0.0005, kind)
    return [], grasp(c, n, a, 0.0, length, 0.0, "none")


def handle_reach(st: Style) -> float:
    """Half-size of the handle across its bar direction (for placing it clear of an edge), m."""
    return {"bar": st.bar_th / 2, "knob": st.knob_r, "recessed": 0.011, "none": 0.0}[st.handle]


def _obox(c, half) -> object:
    """Axis-aligned box centred at ``c`` [3] with signed half-extent vector ``half`` [3]."""
    c, half = np.asarray(c, float), np.abs(np.asarray(half, float))
    return box(c - half, c + half)


def shelves(x0: float, x1: float, y0: float, y1: float, zs, t: float) -> list:
    """Horizontal shelf boards (thickness ``t``) centred at heights ``zs``."""
    return [box([x0, y0, z - t / 2], [x1, y1, z + t / 2]) for z in zs]


def stand(rng: np.random.Generator, W: float, D: float, kind: str) -> tuple[list, float]:
    """(solids, height) of what a carcass stands on: 'floor' (nothing), 'plinth' (a recessed kick box) or
    'legs' (four cylinders or square legs set in from the corners)."""
    if kind == "floor":
        return [], 0.0
    if kind == "plinth":
        h, r = float(rng.uniform(0.05, 0.12)), float(rng.uniform(0.02, 0.06))
        return [box([-W / 2 + 0.01, -D / 2 + r, 0.0], [W / 2 - 0.01, D / 2 - 0.01, h])], h
    h, rad, inset = float(rng.uniform(0.08, 0.22)), float(rng.uniform(0.012, 0.025)), float(rng.uniform(0.01, 0.04))
    round_legs = rng.random() < 0.5
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            c = np.array([sx * (W / 2 - inset - rad), sy * (D / 2 - inset - rad), h / 2])
            out.append(cylinder(c, rad, h, EZ, 20) if round_legs else _obox(c, [rad, rad, h / 2]))
    return out, h


class Builder:
    """Collects the parts and joints of one object (metres) and builds the ``ArticulatedObject``.

    Joints are registered with their *open* value (how far the geometry allows them to open, already
    drawn); ``build`` decides per movable part whether it moves (closed or ajar at 'start', open at 'end')
    or stays put (the same value in both states), keeping at least one moving."""

    def __init__(self, family: str, seed: int, rng: np.random.Generator, style: Style, opts: dict,
                 still_prob: float, scale: float = 1.0):
        self.family, self.seed, self.rng, self.style = family, int(seed), rng, style
        self.opts, self.still_prob, self.scale = dict(opts), float(still_prob), float(scale)
        self.base: list = []
        """Items of the static base (part 0, body material): the families extend it."""
        self.parts: list[tuple[str, list, str]] = [("base", self.base, "body")]
        self.joints: list[dict] = []
        self.grasps: dict[int, list[TrueHandle]] = {}
        """Part index -> its true handles (``handle``'s grasps), in metres before ``scale``."""
        self.params: dict = {}

    def pick(self, name: str, drawn):
        """``opts[name]`` when given, else the ``drawn`` value; recorded in the object's params."""
        value = self.opts.get(name, drawn)
        self.params[name] = value.item() if hasattr(value, "item") else value
        return value

    def uniform(self, name: str, lo: float, hi: float) -> float:
        """A recorded uniform draw in [lo, hi]."""
        return float(self.pick(name, float(self.rng.uniform(lo, hi))))

    def restyle(self, surfaces: tuple[str, ...], handles: tuple[str, ...] | None = None,
                p_handles: tuple[float, ...] | None = None) -> None:
        """Redraw the body / front materials from ``surfaces`` (and the handle style from ``handles``), for
        kinds that are not made of everything (an oven is not wood), unless the options force them."""
        body = str(self.rng.choice(surfaces))
        front = body if self.rng.random() < 0.7 else str(self.rng.choice(surfaces))
        kind = str(self.rng.choice(handles, p=p_handles)) if handles else self.style.handle
        self.style = replace(self.style, body=self.opts.get("material", body),
                             front=self.opts.get("front_material", front), handle=self.opts.get("handle", kind))

    def part(self, name: str, items: list, finish: str = "front", grasps: list[TrueHandle] = ()) -> int:
        """Add a part made of ``items`` (solids or (solid, accent) pairs) with the style's ``finish``
        ('body' | 'front') material and its true handles; returns its index."""
        self.parts.append((name, items, finish))
        if grasps:
            self.grasps[len(self.parts) - 1] = list(grasps)
        return len(self.parts) - 1

    def revolute(self, name: str, child: int, axis, origin, open_value: float, hi: float, start=None):
        """A hinge about the line (``origin``, ``axis``), opening to ``open_value`` rad (mechanical limit ``hi``)."""
        self.joints.append(dict(name=name, type="revolute", child=child, axis=np.asarray(axis, float),
                                origin=np.asarray(origin, float), open=float(open_value), hi=float(hi), start=start))

    def prismatic(self, name: str, child: int, axis, open_value: float, hi: float, start=None):
        """A slide along ``axis`` by ``open_value`` m (limit ``hi``); the origin is the part's centre."""
        pts = np.concatenate([_solid(it).vertices for it in self.parts[child][1]])
        self.joints.append(dict(name=name, type="prismatic", child=child, axis=np.asarray(axis, float),
                                origin=pts.mean(0), open=float(open_value), hi=float(hi), start=start))

    def _motions(self) -> list[tuple[float, float]]:
        """(start, end) per joint: moving (closed or ajar -> open) or still (closed or ajar in both)."""
        out, moving = [], []
        for j in self.joints:
            still = self.rng.random() < self.still_prob
            ajar = float(self.rng.uniform(0.3, 1.0)) * j["open"] if self.rng.random() < 0.3 else 0.0
            start = float(self.rng.uniform(0.1, 0.35)) * j["open"] if self.rng.random() < 0.2 else 0.0
            start = start if j["start"] is None else float(j["start"])
            out.append((ajar, ajar) if still else (start, j["open"]))
            moving.append(not still and start != j["open"])
        if not any(moving):
            k = int(self.rng.integers(len(self.joints)))
            j = self.joints[k]
            out[k] = (0.0 if j["start"] is None else float(j["start"]), j["open"])
        return out

    def build(self) -> ArticulatedObject:
        """Joint states, textures, scaling and provenance -> a validated ``ArticulatedObject``. Textures
        draw from their own stream, so the geometry and motions do not depend on how textures are made."""
        st, s = self.style, self.scale
        motions = self._motions()
        tex_rng = np.random.default_rng([self.seed, zlib.crc32(self.family.encode()), 1])
        finishes = {k: surface_colour(tex_rng, getattr(st, k)) for k in ("body", "front")}
        accent_names = list(ACCENTS)
        accent_rgb = [st.accent_rgb[a] for a in accent_names]
        parts, handles = [], {}
        for i, (name, items, finish) in enumerate(self.parts):
            rgb, contrast = finishes[finish]
            shade = float(tex_rng.uniform(0.96, 1.04))
            img = surface_texture(tex_rng, getattr(st, finish), np.clip(rgb * shade, 0, 1), contrast)
            solids = [_scaled(_solid(it), s) for it in items]
            accent = [accent_names.index(it[1]) if isinstance(it, tuple) else -1 for it in items]
            grips = [scaled(g, s) for g in self.grasps.get(i, ())]
            handles.update({name: [record(g) for g in grips]} if grips else {})
            parts.append(Part(name, textured_mesh(solids, img, accent, accent_rgb),
                              handle=grips[0].handle if grips else None))
        joints = []
        for j, (q0, q1) in zip(self.joints, motions):
            k = s if j["type"] == "prismatic" else 1.0
            lo, hi = min(0.0, q0, q1), max(j["hi"], q0, q1)
            joints.append(Joint(j["name"], j["type"], 0, j["child"], j["axis"], j["origin"] * s,
                                (lo * k, hi * k), {"start": q0 * k, "end": q1 * k}))
        meta = {"generator": "benchgen.families", "family": self.family, "seed": self.seed, "scale": s,
                "params": dict(self.params), "style": {k: v for k, v in vars(st).items() if k != "accent_rgb"},
                "still": [j.name for j in joints if j.state_values["start"] == j.state_values["end"]],
                "handles": handles}
        obj = ArticulatedObject(f"{self.family}_{self.seed}", tuple(parts), tuple(joints), meta=meta)
        obj.validate()
        return obj


def family_rng(seed: int, family: str) -> np.random.Generator:
    """The generator one family builder draws from (the seed and the family name, so families differ at
    equal seeds and ``make_random(s)`` equals ``make_random(s, family=<the one drawn>)``)."""
    return np.random.default_rng([int(seed), zlib.crc32(family.encode())])


def _solid(item):
    return item[0] if isinstance(item, tuple) else item


def _scaled(mesh, s: float):
    m = mesh.copy()
    if s != 1.0:
        m.apply_scale(s)
    return m
