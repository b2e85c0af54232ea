"""Part masses: which density each part gets, and which mass it is given outright (``ExportSettings.mass``).

Each part's mass is its closed solid's volume × its density (``twin.inertia``), the density being, first
found: ``mass.part_density`` for that part, ``Part.density`` of the model, ``mass.density``. A part named in
``mass.part_mass`` gets that mass outright; with ``mass.total_mass`` the other parts are then scaled
together so the object weighs that much. The inertia of a part follows its mass (same solid, same centre).

Parts are named by their asset name (``door_left``) or by the reconstruction's name for them
(``dynamic_1``, kept in ``meta['result_links']``), as ``--set export.names`` takes them::

    --set export.mass.density=450                        every part: 450 kg/m^3
    --set export.mass.part_density=door_left:700,base:500
    --set export.mass.part_mass=door_left:6.5            6.5 kg, whatever its volume
    --set export.mass.total_mass=25                      the rest scaled to a 25 kg object
"""
from __future__ import annotations

from dataclasses import dataclass

from twin.model import ArticulatedObject
from twin.settings import MassSettings


@dataclass(frozen=True)
class MassPlan:
    """Per part index: the density to multiply its volume by, and the mass it is given outright."""

    density: dict[int, float]
    """Part index -> kg / m^3."""
    fixed: dict[int, float]
    """Part index -> kg, for the parts named in ``part_mass``."""
    total: float | None
    """The object's total mass (kg), or None."""
    source: dict[int, str]
    """Part index -> where its density or mass came from ('part_mass', 'part_density', 'model', 'default')."""


def parse_values(spec: str, field: str) -> dict[str, float]:
    """``'door_left:6.5, base:12'`` -> {name: value > 0}; ValueError naming ``field`` on a malformed entry."""
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in (spec or "").split(","))):
        name, sep, value = (s.strip() for s in item.partition(":"))
        try:
            v = float(value)
        except ValueError:
            v = float("nan")
        if not sep or not name or not v > 0:
            raise ValueError(f"export.mass.{field} entry {item!r}: write part:value with value > 0 "
                             f"(e.g. --set export.mass.{field}=door_left:6.5,base:12)")
        out[name] = v
    return out


def part_index(obj: ArticulatedObject) -> dict[str, int]:
    """Every name a part answers to -> its index: asset names and the reconstruction's names."""
    index = {p.name: i for i, p in enumerate(obj.parts)}
    index |= {old: index[new] for old, new in (obj.meta or {}).get("result_links", {}).items() if new in index}
    return index


def mass_plan(obj: ArticulatedObject, s: MassSettings) -> MassPlan:
    """Resolve the settings against the object's parts; ValueError for unknown part names (listing the
    known ones) or fixed masses that already exceed the total."""
    index = part_index(obj)
    by_name = {"part_density": parse_values(s.part_density, "part_density"),
               "part_mass": parse_values(s.part_mass, "part_mass")}
    unknown = sorted({k for d in by_name.values() for k in d if k not in index})
    if unknown:
        raise ValueError(f"export.mass: no part called {', '.join(map(repr, unknown))}; parts: {', '.join(sorted(index))}")
    dens = {index[k]: v for k, v in by_name["part_density"].items()}
    fixed = {index[k]: v for k, v in by_name["part_mass"].items()}
    density, source = {}, {}
    for i, p in enumerate(obj.parts):
        if i in dens:
            density[i], source[i] = dens[i], "part_density"
        elif p.density is not None:
            density[i], source[i] = float(p.density), "model"
        else:
            density[i], source[i] = float(s.density), "default"
        if i in fixed:
            source[i] = "part_mass"
    if s.total_mass is not None and len(fixed) == len(obj.parts):
        raise ValueError("export.mass: total_mass cannot be met when part_mass gives every part's mass")
    if s.total_mass is not None and sum(fixed.values()) >= s.total_mass:
        raise ValueError(f"export.mass: the part masses given ({sum(fixed.values()):g} kg) leave nothing of "
                         f"total_mass={s.total_mass:g} kg for the other parts")
    return MassPlan(density, fixed, s.total_mass, source)


def mass_factors(masses: dict[int, float], plan: MassPlan) -> dict[int, float]:
    """Part index -> factor its volume-based mass (and inertia) is multiplied by: fixed parts to their given
    mass, the others together to what the total leaves (1 without a total)."""
    out = {i: (plan.fixed[i] / m if i in plan.fixed else 1.0) for i, m in masses.items()}
    if plan.total is not None:
        free = sum(m for i, m in masses.items() if i not in plan.fixed)
        rest = plan.total - sum(plan.fixed.get(i, 0.0) for i in masses)
        if free > 0:
            out.update({i: rest / free for i in masses if i not in plan.fixed})
    return out
