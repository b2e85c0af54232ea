"""Seeded, randomized families of articulated furniture (``make_random(seed, family=None)``), sized in
metres, for tuning (dev seeds) and reporting (test seeds, ``benchgen.suite``).

Frame as in ``benchgen.procedural``: z up, front faces -y, bottom on z = 0; overall size 0.2-3 m.
Every family draws, from the seed: sizes, panel thickness, clearance gaps between parts, handle style
(bar on posts, knob, recessed groove, none), materials (``textures.SURFACES``) and opening amounts.
Some movable parts do not move between the two states (their joint's 'start' == 'end': closed, or ajar
in both); at least one always moves. Parts are closed boxes / cylinders with real interiors and never
interpenetrate in either state, nor on the way between them (see ``benchgen.fronts``).

Builders live in ``benchgen.cabinets`` (drawer_stack, hinged_cabinet, sliding_cabinet),
``benchgen.appliances`` (appliance, lid) and ``benchgen.counter``; ``benchgen.parts`` has the shared
builder, style and handles.
"""
from __future__ import annotations

import numpy as np

from benchgen import appliances, cabinets, counter
from benchgen.parts import HANDLES, Builder, draw_style, family_rng
from benchgen.textures import SURFACES
from twin.model import ArticulatedObject

FAMILIES: dict[str, tuple] = {
    "drawer_stack": (cabinets.drawer_stack, "chest of 1-6 drawers in one or two columns, each pulled out 10-70%"),
    "hinged_cabinet": (cabinets.hinged_cabinet, "cabinet with 1-4 doors: left / right hinged, double doors, "
                       "top-hinged flap, bottom-hinged drop door"),
    "sliding_cabinet": (cabinets.sliding_cabinet, "sideboard with 1-2 panels sliding sideways on tracks"),
    "appliance": (appliances.appliance, "microwave, oven, dishwasher or fridge (stacked / side-by-side doors)"),
    "lid": (appliances.lid, "laptop, box with a lid hinged at the back, or chest with a thick lid"),
    "counter": (counter.counter, "2-4 kitchen units under one worktop (doors, drawers, sliding doors), "
                "up to 7 movable parts, 1-3 m long"),
}
"""Family name -> (builder(Builder), description)."""
NAMES: tuple[str, ...] = tuple(FAMILIES)
"""Family names, in a fixed order (``make_random`` without a family picks one of them)."""

COMMON_OPTIONS: dict[str, tuple] = {
    "material": SURFACES, "front_material": SURFACES, "handle": HANDLES, "still_prob": (0.0, 1.0)}
"""Options of every family: a tuple of strings = allowed choices, a (lo, hi) pair of numbers = a range
(ints for int bounds)."""
OPTIONS: dict[str, dict[str, tuple]] = {
    "drawer_stack": {"drawers": (1, 6), "columns": (1, 2)},
    "hinged_cabinet": {"doors": (1, 4)},
    "sliding_cabinet": {"panels": (1, 2)},
    "appliance": {"kind": appliances.APPLIANCES},
    "lid": {"kind": appliances.LIDS},
    "counter": {"units": (2, 4)},
}
"""Family-specific options of ``make_random`` (besides ``COMMON_OPTIONS``)."""
STILL_PROB = 0.25
"""Default probability that a movable part stays put between the states."""


def pick_family(seed: int) -> str:
    """The family ``make_random(seed)`` builds when none is given."""
    return NAMES[int(np.random.default_rng([int(seed), 0]).integers(len(NAMES)))]


def describe(family: str) -> str:
    """One line: the family's description and its options."""
    opts = {**OPTIONS[_check(family)], **COMMON_OPTIONS}
    return f"{FAMILIES[family][1]} [options: {', '.join(opts)}]"


def make_random(seed: int, family: str | None = None, scale: float = 1.0, **opts) -> ArticulatedObject:
    """A random object of ``family`` (one of ``NAMES``; None: ``pick_family(seed)``), everything drawn from
    ``seed``. ``opts`` force some draws (``COMMON_OPTIONS`` and ``OPTIONS[family]``, e.g. ``drawers=3``,
    ``kind='oven'``, ``handle='knob'``, ``still_prob=0``); strings are coerced (CLI ``--set object.X=V``).
    ``scale`` multiplies every length (1 = metres). The seed, family, style and drawn parameters are in
    ``obj.meta``; ``obj.meta['still']`` names the joints that do not move."""
    family = pick_family(seed) if family is None else _check(family)
    opts = coerce_options(family, opts)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"make_random: scale must be a positive number, got {scale!r}")
    rng = family_rng(seed, family)
    style = draw_style(rng, body=opts.get("material"), handle=opts.get("handle"), front=opts.get("front_material"))
    b = Builder(family, seed, rng, style, opts, opts.get("still_prob", STILL_PROB), scale)
    FAMILIES[family][0](b)
    return b.build()


def coerce_options(family: str, opts: dict) -> dict:
    """``opts`` checked against the family's options and coerced to their types (ValueError lists every
    problem at once)."""
    spec = {**OPTIONS[family], **COMMON_OPTIONS}
    out, problems = {}, []
    for k, v in opts.items():
        if k not in spec:
            problems.append(f"unknown option {k!r} for {family} (allowed: {', '.join(spec)})")
            continue
        allowed = spec[k]
        try:
            if isinstance(allowed[0], str):
                if str(v) not in allowed:
                    raise ValueError(f"one of {allowed}")
                out[k] = str(v)
            else:
                tp = int if isinstance(allowed[0], int) and isinstance(allowed[1], int) else float
                x = float(v)
                if tp is int and x != int(x):
                    raise ValueError("an integer")
                if not allowed[0] <= x <= allowed[1]:
                    raise ValueError(f"in [{allowed[0]}, {allowed[1]}]")
                out[k] = tp(x)
        except ValueError as e:
            problems.append(f"{k}={v!r}: must be {e}")
    if problems:
        raise ValueError(f"make_random({family!r}):\n  - " + "\n  - ".join(problems))
    return out


def _check(family: str) -> str:
    if family not in FAMILIES:
        raise KeyError(f"unknown family {family!r}; available: {', '.join(NAMES)}")
    return family
