"""Names by role and place: ``base``, ``door_left``, ``drawer_2``, ``lid``, ... from each joint's type and
the parts' geometry (world frame at q = 0 = closed, z up), and the user's renames (``--set export.names``).

Roles (a part's joint, its axis and where the axis sits on the part):
- hinge with a vertical axis: ``door_left`` / ``door_right``, by the edge the hinge is on as seen from
  the front (the side the door opens towards);
- hinge with a horizontal axis: ``lid`` when the part lies on top of the base, else ``flap`` (hinge above
  the part's centre) or ``door_bottom`` (hinge below it, an oven door);
- any other hinge: ``hinged``;
- slide that carries the part out of the base's box (at its largest observed value, or its upper limit for
  a part seen still): ``drawer``; any other slide (sideways, in its own plane): ``slider``. Drawers and
  sliders are numbered from 1, top to bottom, then left to right.
A part's place is its handle when known (else its bounding box's centre). Several doors (or flaps, lids) of
one role get their place: ``door_top_left`` / ``door_bottom_left`` when
they sit one above the other (up to three), else a number (top to bottom, left to right). Joints are
named ``<link>_joint``.
"""
from __future__ import annotations

import re
from dataclasses import replace

import numpy as np

from twin.model import ArticulatedObject, Joint

UP = np.array([0.0, 0.0, 1.0])
VERTICAL_COS = np.cos(np.radians(30.0))
"""A hinge axis within 30 degrees of vertical is a door's; within 30 degrees of horizontal, a lid's or flap's."""
LID_BAND = 0.1
"""A part lies on top of the base when its centre is above the base's top less this fraction of the base's
height."""
DRAWER_OUT = 0.3
"""A slide is a drawer when, at its largest observed value, the part stands out of the base's box along the
slide by more than this fraction of the travel."""
STACK_GAP = 0.1
"""Parts of one role sit one above the other when their centres differ in height by more than this
fraction of the object's diagonal."""
PLACES = {2: ("top", "bottom"), 3: ("top", "middle", "bottom")}
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def joint_name(link: str) -> str:
    """The joint that moves ``link``: ``<link>_joint``."""
    return f"{link}_joint"


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v


def _front(j: Joint, centre: np.ndarray) -> np.ndarray:
    """[3] horizontal unit direction the part moves towards when it opens (its front)."""
    v = np.asarray(j.axis, float) if j.type == "prismatic" else np.cross(j.axis, centre - np.asarray(j.origin, float))
    h = v - UP * float(v @ UP)
    return _unit(h) if np.linalg.norm(h) > 1e-9 else np.array([0.0, -1.0, 0.0])


def _right(front: np.ndarray) -> np.ndarray:
    """[3] the viewer's right for a viewer facing the front (looking along -front, z up)."""
    return _unit(np.cross(-front, UP))


def _place(obj: ArticulatedObject, i: int) -> np.ndarray:
    """[3] where part ``i`` is: its handle when known (a reconstructed part's mesh may reach beyond the part,
    its grasp does not), else the centre of its bounding box."""
    if obj.parts[i].handle is not None:
        return np.asarray(obj.parts[i].handle.position, float)
    verts = np.asarray(obj.parts[i].mesh.vertices, float)
    return 0.5 * (verts.min(0) + verts.max(0))


def _role(obj: ArticulatedObject, j: Joint, base_lo: np.ndarray, base_hi: np.ndarray) -> str:
    """One part's role from its joint and geometry (see module doc)."""
    verts = np.asarray(obj.parts[j.child].mesh.vertices, float)  # [V, 3] at q = 0
    centre = _place(obj, j.child)
    axis = np.asarray(j.axis, float)
    if j.type == "prismatic":
        q_open = max(max(j.state_values.values(), default=0.0), float(j.limits[1]))  # a part seen still: its range
        lead = float((verts @ axis).max()) + q_open  # the part's leading face at the open value
        out = lead - float(np.max(np.stack([base_lo, base_hi]) @ axis))
        return "drawer" if q_open > 0 and out > DRAWER_OUT * q_open else "slider"
    up = abs(float(axis @ UP))
    if up >= VERTICAL_COS:
        side = float((np.asarray(j.origin, float) - centre) @ _right(_front(j, centre)))
        return "door_right" if side > 0 else "door_left"
    if up <= 1.0 - VERTICAL_COS:
        if centre[2] >= base_hi[2] - LID_BAND * (base_hi[2] - base_lo[2]):
            return "lid"
        return "flap" if float(np.asarray(j.origin, float)[2]) > centre[2] else "door_bottom"
    return "hinged"


def _order_key(obj: ArticulatedObject, j: Joint) -> tuple[float, float]:
    """Top to bottom, then left to right as seen from the part's front."""
    c = _place(obj, j.child)
    return (-round(float(c[2]), 4), round(float(c @ _right(_front(j, c))), 4))


def role_names(obj: ArticulatedObject) -> tuple[str, ...]:
    """One name per part, base first (``base``), from roles and places (see module doc)."""
    verts = np.asarray(obj.parts[0].mesh.vertices, float)
    lo, hi = verts.min(0), verts.max(0)
    roles = {j.child: _role(obj, j, lo, hi) for j in obj.joints}
    names = {0: "base"}
    diag = obj.diagonal()
    for role in dict.fromkeys(roles.values()):
        group = sorted((j for j in obj.joints if roles[j.child] == role), key=lambda j: _order_key(obj, j))
        if role in ("drawer", "slider"):
            names |= {j.child: f"{role}_{k + 1}" for k, j in enumerate(group)}
            continue
        if len(group) == 1:
            names[group[0].child] = role
            continue
        z = [-_order_key(obj, j)[0] for j in group]
        stacked = len(group) in PLACES and all(a - b > STACK_GAP * diag for a, b in zip(z, z[1:]))
        if stacked:
            head, _, tail = role.partition("_")
            names |= {j.child: "_".join(x for x in (head, p, tail) if x) for j, p in zip(group, PLACES[len(group)])}
        else:
            names |= {j.child: f"{role}_{k + 1}" for k, j in enumerate(group)}
    return tuple(names[i] for i in range(len(obj.parts)))


def rename(obj: ArticulatedObject, names: dict[int, str]) -> ArticulatedObject:
    """``obj`` with parts renamed (part index -> new name) and each renamed part's joint called
    ``<link>_joint``; ``meta['result_links']`` (reconstruction part name -> link name) follows."""
    parts = tuple(replace(p, name=names.get(i, p.name)) for i, p in enumerate(obj.parts))
    joints = tuple(replace(j, name=joint_name(names[j.child])) if j.child in names else j for j in obj.joints)
    meta = dict(obj.meta or {})
    if "result_links" in meta:
        old = {p.name: i for i, p in enumerate(obj.parts)}
        meta["result_links"] = {k: parts[old[v]].name if v in old else v for k, v in meta["result_links"].items()}
    out = replace(obj, parts=parts, joints=joints, meta=meta)
    out.validate()
    return out


def parse_names(spec: str) -> dict[str, str]:
    """``'dynamic_1:door_left, door_right:front_door'`` -> {old: new}; ValueError on a malformed entry."""
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in (spec or "").split(","))):
        old, sep, new = (s.strip() for s in item.partition(":"))
        if not sep or not old or not NAME_RE.match(new):
            raise ValueError(f"export.names entry {item!r}: write old:new, new made of [A-Za-z0-9_] "
                             "(e.g. --set export.names=dynamic_1:door_left,drawer_1:top_drawer)")
        out[old] = new
    return out


def apply_names(obj: ArticulatedObject, spec: str) -> ArticulatedObject:
    """Apply ``--set export.names=old:new,...``: ``old`` is a part's current name (``door_left``) or the
    reconstruction's name for it (``dynamic_1``, kept in ``meta['result_links']``). Unknown or clashing
    names are a ValueError listing the known ones."""
    wanted = parse_names(spec)
    if not wanted:
        return obj
    index = {p.name: i for i, p in enumerate(obj.parts)}
    index |= {old: index[new] for old, new in (obj.meta or {}).get("result_links", {}).items() if new in index}
    unknown = [k for k in wanted if k not in index]
    if unknown:
        raise ValueError(f"export.names: no part called {', '.join(map(repr, unknown))}; parts: "
                         + ", ".join(sorted(index)))
    names = {index[k]: v for k, v in wanted.items()}
    final = [names.get(i, p.name) for i, p in enumerate(obj.parts)]
    if len(set(final)) != len(final):
        raise ValueError(f"export.names gives two parts one name: {final}")
    return rename(obj, names)
