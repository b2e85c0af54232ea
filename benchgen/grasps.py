"""True handles of the generated objects: the grasp frame each handle maker knows (``twin.model.Handle``,
source 'model'), their records in the object's meta (``meta['handles']``: part name -> records, world
frame at q = 0) and the ground truth ``gt/handles.json`` (posed in each state, ``gear.io.gt.GTHandle``).

The frame: ``position`` the handle's centre (a bar's middle, a knob's head, a groove's or plain face's
point), ``approach`` into the outer face, ``axis`` the in-face direction across the handle (fingers close
along it), ``width`` the thickness across it, ``length`` the long extent, ``standoff`` the height of the
handle's outer side above the face.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gear.io.gt import GTGrasp, GTHandle
from twin.model import Handle

KINDS = ("bar", "knob", "recessed", "none")
"""Kinds of true handle (benchgen.parts.HANDLES)."""


@dataclass(frozen=True)
class TrueHandle:
    """A handle as its maker placed it."""

    handle: Handle
    """Grasp frame (world frame of the part at q = 0, the maker's units)."""
    kind: str
    """One of ``KINDS``."""


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def grasp(centre, normal, along, width: float, length: float, standoff: float, kind: str) -> TrueHandle:
    """A ``TrueHandle`` centred at ``centre`` [3] on a face with outward ``normal``; ``along`` is the
    handle's long in-face direction (the fingers close across it)."""
    n, a = _unit(normal), _unit(along)
    h = Handle(position=np.asarray(centre, np.float64), approach=-n, axis=_unit(np.cross(n, a)), width=float(width),
               length=float(length), standoff=float(standoff), source="model")
    return TrueHandle(h, kind)


def scaled(t: TrueHandle, s: float) -> TrueHandle:
    """``t`` with every length multiplied by ``s`` (directions unchanged)."""
    h = t.handle
    return replace(t, handle=replace(h, position=h.position * s, width=h.width * s, length=h.length * s,
                                     standoff=h.standoff * s))


def record(t: TrueHandle) -> dict:
    """JSON-able record of ``t`` (the object meta's entry)."""
    h = t.handle
    return {"kind": t.kind, "position": h.position.tolist(), "approach": h.approach.tolist(), "axis": h.axis.tolist(),
            "width": h.width, "length": h.length, "standoff": h.standoff}


def _posed(rec: dict, T: np.ndarray) -> GTGrasp:
    """The meta record ``rec`` moved by the rigid motion ``T`` [4, 4]."""
    R, t = T[:3, :3], T[:3, 3]
    pos = R @ np.asarray(rec["position"], np.float64) + t
    return GTGrasp(position=tuple(map(float, pos)), approach=tuple(map(float, R @ np.asarray(rec["approach"]))),
                   axis=tuple(map(float, R @ np.asarray(rec["axis"]))), width=float(rec["width"]),
                   length=float(rec["length"]), standoff=float(rec["standoff"]))


def gt_handles(obj, moving: list[int]) -> list[GTHandle]:
    """The true handles of ``obj`` (its ``meta['handles']``) posed in each of its states; ``moving`` are the
    indices of the parts that move (benchgen.synth.moving_parts): GT part k is ``moving[k - 1]``."""
    names = [p.name for p in obj.parts]
    poses = {state: obj.part_transforms(state) for state in obj.states}
    out = []
    for part, recs in (obj.meta.get("handles") or {}).items():
        i = names.index(part)
        gt_part = moving.index(i) + 1 if i in moving else None
        for rec in recs:
            out.append(GTHandle(part, gt_part, rec["kind"], {st: _posed(rec, T[i]) for st, T in poses.items()}))
    return out
