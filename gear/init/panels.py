"""In-plane sliding panels: a motion that jumps a strip across coplanar static surface is re-read as the
whole panel sliding by the strip's width.

A panel of width W that slides by d < W in its own plane keeps the overlap of its two positions (width
W - d) occupied in both states, so that overlap is static and only the strip it leaves (width d) is
dynamic. The strip lands exactly on the strip the panel covers in the other state when moved by W, so
the voxel search reads a slide of the panel *width* (or a half-turn in the plane that mirrors one strip
onto the other). Such a strip would have to pass through the
coplanar surface between the two strips, which no rigid part can; that surface is the rest of the
panel. ``regrow`` takes it into the part and re-scans the slide length of the grown panel along the same
direction, scoring landings on static surface as supported (the panel lands on its own other-state
position, most of which both states see).
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np

from gear.init import planes, scoring
from gear.init.hypotheses import nearest_axis, on_axes
from gear.init.scoring import ClusterPoints
from gear.init.settings import InitSettings
from gear.init.voxels import VoxelGrid

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Regrowth:
    """One part re-read as a whole panel."""

    part: int
    """Index of the part in the selection (0-based)."""
    T: np.ndarray = field(repr=False)
    """[4, 4] the panel's slide, canonical -> other."""
    rows: np.ndarray = field(repr=False)
    """[m] int64 canonical voxel rows added to the part (the panel's static overlap)."""
    record: dict = field(default_factory=dict)
    """What the decision rests on (logged in the init evidence)."""


def _cells(x, step: float) -> np.ndarray:
    """Cell index of each coordinate ``x`` [n] on a line cut into cells of ``step``."""
    return np.floor(np.asarray(x) / step).astype(np.int64)


def regrow_slide(T: np.ndarray, part: ClusterPoints, free: ClusterPoints, free_rows: np.ndarray,
                 other: scoring.OtherState, grid: VoxelGrid, s: InitSettings,
                 axes: list[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray, dict] | None:
    """The panel reading of motion ``T`` [4, 4] of a part with voxels ``part``, or None when it does not
    apply. ``free`` are the canonical voxels no part holds (rows ``free_rows`` [m]); ``axes`` [3] the
    object's own axes, which the slide direction snaps to within ``search.axis_snap_deg``; returns
    (T [4, 4], added rows [k], record)."""
    p, v = s.panels, grid.size
    if len(part.points) < 10:
        return None
    plane = planes.fit_plane(part.points)
    # where the motion takes the strip: a slide by the panel width, or a half-turn in the plane that
    # mirrors one strip onto the other (both land it exactly)
    t = (part.points @ T[:3, :3].T + T[:3, 3]).mean(0) - part.points.mean(0)  # [3]
    L = float(np.linalg.norm(t))
    if plane.aspect <= s.search.planar_aspect or L < v:
        return None
    u = t / L
    n = plane.normal
    if abs(float(u @ n)) > np.sin(np.radians(p.in_plane_deg)):
        return None
    u = u - (u @ n) * n
    u /= np.linalg.norm(u)
    if axes and on_axes(u, axes, s.search.axis_snap_deg):  # furniture slides along its body's axes
        u = nearest_axis(u, axes)
    w = np.cross(n, u)
    a, b = part.points @ u, part.points @ w  # [n] in-plane coordinates: along the slide, across it
    strip = float(a.max() - a.min()) + v
    if L <= strip + v:  # the strip moves less than its own width: no jump
        return None
    c0 = float(plane.point @ n)
    fa, fb, fc = free.points @ u, free.points @ w, free.points @ n  # [m]
    band = (np.abs(fc - c0) <= p.slab * v) & (fb >= b.min() - 0.5 * v) & (fb <= b.max() + 0.5 * v)
    gap = band & (fa > a.max()) & (fa < a.min() + L)  # between the strip and where it lands
    # the gap is filled when most of its cells under the strip's footprint hold coplanar surface
    foot = np.unique(_cells(b, v))
    ga = np.arange(_cells(a.max() + 0.5 * v, v), _cells(a.min() + L - 0.5 * v, v) + 1)  # gap cells along u
    if len(ga) == 0:
        return None
    want = {(int(i), int(j)) for i in ga for j in foot}
    have = {(int(i), int(j)) for i, j in zip(_cells(fa[gap], v), _cells(fb[gap], v))}
    fill = len(want & have) / len(want)
    rec = dict(slide=round(L, 4), strip=round(strip, 4), gap_fill=round(fill, 3))
    if fill < p.fill_frac:
        return None
    grow = band & (fa > a.min() - 0.5 * v) & (fa < a.min() + L)
    panel = ClusterPoints(np.concatenate([part.points, free.points[grow]]),
                          None if part.normals is None else np.concatenate([part.normals, free.normals[grow]]),
                          None if part.colors is None else np.concatenate([part.colors, free.colors[grow]]))
    costs = dataclasses.replace(s.costs, static=None)  # the panel lands on itself: static surface supports it
    steps = np.arange(1, int(L / (0.5 * v)) + 1) * 0.5 * v  # [k] slide lengths up to the original
    totals = []
    for d in steps:
        Td = np.eye(4)
        Td[:3, 3] = d * u
        totals.append(float(scoring.evaluate(Td, panel, other, grid, s.support, costs)[0].sum()))
    k = int(np.argmin(totals))
    old = float(scoring.evaluate(T, panel, other, grid, s.support, costs)[0].sum())  # the motion as selected
    rec.update(panel_voxels=len(panel.points), slide_new=round(float(steps[k]), 4),
               mean_cost_new=round(totals[k] / len(panel.points), 3), mean_cost_old=round(old / len(panel.points), 3))
    # the grown panel must prefer a slide nearer its strip's width than the jump, and explain the capture
    # at least as well as the selected motion moving the same voxels (a half-turn of a plain panel about
    # the line midway lands it as exactly as its slide: the slide is the simpler joint)
    if abs(steps[k] - L) < abs(steps[k] - strip) or totals[k] > old:
        return None
    out = np.eye(4)
    out[:3, 3] = steps[k] * u
    return out, free_rows[grow], rec


def regrow(parts_T: list[np.ndarray], part_rows: list[np.ndarray], keys_points: ClusterPoints,
           other: scoring.OtherState, grid: VoxelGrid, s: InitSettings, axes: list[np.ndarray] = ()) -> list[Regrowth]:
    """Panel readings of the selected parts (``parts_T`` their motions, ``part_rows`` their canonical voxel
    rows; ``keys_points`` every canonical voxel; ``axes`` the object's own axes)."""
    if not s.panels.enabled or not parts_T:
        return []
    held = np.zeros(len(keys_points.points), dtype=bool)
    for r in part_rows:
        held[r] = True
    out = []
    for k, (T, rows) in enumerate(zip(parts_T, part_rows)):
        free_rows = np.flatnonzero(~held)
        got = regrow_slide(T, keys_points.take(rows), keys_points.take(free_rows), free_rows, other, grid, s, axes)
        if got is None:
            continue
        Tn, add, rec = got
        held[add] = True
        log.info("part %d: a motion carrying a planar strip %.4g across coplanar static surface re-read as a "
                 "panel sliding %.4g", k + 1, rec["slide"], rec["slide_new"])
        out.append(Regrowth(k, Tn, add, dict(part=k + 1, **rec)))
    return out
