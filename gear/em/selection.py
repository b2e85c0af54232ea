"""Model selection after the EM: the ordered passes that turn the chosen iterate into the final parts.

The EM loop (gear.em.schedule) picks the iterate with the lowest held-out render loss; ``select`` then
runs ``PASSES`` on it, in this order, each recording its decision under its key:

1. ``pruned`` (result.selection): a movable part whose motion puts under ``prune.min_support`` of the
   canonical depth points on the other state's observed surface is dropped (its surfels become static);
2. ``spin`` (result.selection): a hinged panel that turned about its own face normal becomes the slide
   that fits as well (a half turn of a rectangle there lands where a slide does; gear.em.spin);
3. ``axis_snap`` (result.selection): joint axes aligned with the static body's frame where the depth and
   the held-out views agree (gear.em.snap);
4. ``merged_after_snap`` (result.selection): parts that the snap put on one joint are merged (gear.em.merge);
5. ``split`` (result.selection): a part holding two bodies that moved by different amounts along its joint
   (drawers pulled nearly alike, doors on one hinge line opened nearly alike) becomes two (gear.em.split),
   and the pieces' axes go through the snap of 3 again, now that each is one body;
6. ``absorbed`` (result.selection): a movable part that a touching part or the static body explains as well
   in the other state's views joins it (a surface one state hides can take any motion; gear.em.absorb);
7. ``em`` (result.evidence): the selected model's joint types and rotation angles;
8. ``free_space_relabel`` (result.evidence): a surfel that its part's motion puts in space the other
   state's cameras see through moves to the nearest part whose motion does not (gear.em.relabel);
9. ``unseen_relabel`` (result.evidence): among two or more hinged parts, a surfel takes the part whose
   motion decisively puts it on the other state's observed surface, and one that no motion shows is
   re-read from the shown surfels around it along the surfel graph (gear.em.relabel);
10. ``pivot`` (result.selection): each revolute joint's angle and pivot fitted again against both states'
   depth, the axis fixed, on the parts as the relabels left them, kept where the held-out views agree (the
   forward fits leave a door's pivot weakly held along its own plane; gear.em.pivot);
11. ``degraded``: a movable part left with under ``prune.min_surfels`` surfels is dropped (result.degraded).

Passes 1-5, 9 and 10 need the other state's depth (3-4 and 10 also the canonical state's), 6 the other state's
views, 8 the free-space views; a pass that does not apply records nothing.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
import torch

from gear.em.absorb import LocalComparer, PixelTolerances, absorb_parts, decision_views
from gear.em.blend import heldout_loss
from gear.em.dualquat import dq_from_matrix
from gear.em.icp import match_radius, matched_residuals
from gear.em.merge import merge_alike
from gear.em.mstep import project_motions
from gear.em.pivot import refit_pivots
from gear.em.relabel import free_space_relabel, unseen_relabel
from gear.em.settings import EMSettings
from gear.em.snap import snap_joints
from gear.em.spin import slide_for_spin
from gear.em.split import split_parts
from gear.em.state import EMInputs, EMState, drop_part, keep_parts
from gear.maths import rotation_angle

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SelectionContext:
    """What the passes read besides the part model."""

    inp: EMInputs
    """The EM's inputs (depth clouds, held-out views, free-space views, object scale)."""
    s: EMSettings
    """Settings (prune, axis_snap, merge, free_space, icp, logit_init, ...)."""
    surfels: object
    """Canonical surfels as the held-out loss renders them (appearance as trained)."""
    means: np.ndarray
    """[N, 3] float64 canonical surfel centres."""
    spacing: float
    """Median surfel spacing (scene units): the merge's touch radius is a multiple of it."""
    normals: np.ndarray | None
    """[N, 3] outward surfel normals (None where the canonical depth was not there to orient them)."""
    src: tuple
    """ICP source: the canonical depth points [M, 3], normals [M, 3], index of the nearest surfel [M]."""

    def heldout(self, labels: torch.Tensor, T: np.ndarray, dtype: torch.dtype) -> float:
        """The held-out render loss of surfel ``labels`` [N] long with part motions ``T`` [K+1, 4, 4]
        (dual quaternions of ``dtype``), as the EM's checkpoints are scored."""
        q = dq_from_matrix(torch.from_numpy(T)).to(dtype)
        return heldout_loss(self.surfels, labels, q, self.inp.test, include_state0=self.s.appearance.train)


PassFn = Callable[[SelectionContext, EMState], "tuple[EMState, object] | None"]


@dataclass(frozen=True)
class Pass:
    """One selection pass: ``run(ctx, state)`` -> (state, record), or None where it does not apply."""

    key: str
    """The record's key (in result.selection / result.evidence)."""
    record_in: Literal["selection", "evidence", "degraded"]
    """Where the record goes; 'degraded' records are lists of degradation notes."""
    run: PassFn


@dataclass
class Selected:
    """The final parts and every pass's record."""

    state: EMState
    """The part model after every pass."""
    selection: dict = field(default_factory=dict)
    """Records for result.selection, in pass order."""
    evidence: dict = field(default_factory=dict)
    """Records for result.evidence, in pass order."""
    degraded: list = field(default_factory=list)
    """Degradation notes."""


def prune_unsupported(ctx: SelectionContext, state: EMState):
    """Drop every movable part whose own motion puts under ``prune.min_support`` of the canonical depth
    points on the other state's observed surface: nothing shows that it moved (its surfels become static).
    The last movable part stays. Record: per part dict(part, matched_share, dropped)."""
    inp, s = ctx.inp, ctx.s
    if inp.cloud_other is None or s.prune.min_support <= 0:
        return None
    src_p, src_n, surf = ctx.src
    cloud = inp.cloud_other
    radius = match_radius(cloud, min(s.icp.radii), inp.scale)
    T = state.transforms()  # [K+1, 4, 4]
    labels = state.labels.numpy()[surf]  # [M] part of each depth point
    records = []
    for k in range(T.shape[0] - 1, 0, -1):  # from the last, so earlier indices stay valid
        sel = labels == k
        matched = np.isfinite(matched_residuals(src_p[sel], src_n[sel], cloud, T[k], radius))
        share = int(matched.sum()) / max(len(src_p), 1)
        # the last movable part stays: the coarse init saw motion, and no part at all is no answer
        dropped = share < s.prune.min_support and state.num_parts > 2
        rec = {"part": k, "matched_share": round(share, 6), "dropped": dropped}
        records.append(rec)
        if rec["dropped"]:
            log.warning("EM: movable part %d dropped: its motion matches %.4f%% of the depth points", k, 100 * share)
            state = drop_part(state, k, 0)
    return state, records[::-1]


def spin_as_slide(ctx: SelectionContext, state: EMState):
    """gear.em.spin: a revolute part that is a panel turned about its own face normal becomes the slide that
    fits as well (and renders the held-out views as well). Record: per revolute part the angle, the panel
    test, both costs and held-out losses, the decision."""
    inp, s, dtype = ctx.inp, ctx.s, state.dqs.dtype
    if not s.spin.enabled or inp.cloud_other is None or "revolute" not in state.types:
        return None
    src_p, src_n, surf = ctx.src
    part_of = state.labels.numpy()[surf]  # [M] part of each depth point
    T, types, angles = state.transforms(), list(state.types), list(state.angles)
    records, loss = [], None
    for k in range(1, state.num_parts):
        if types[k] != "revolute":
            continue
        sel = part_of == k
        slide, rec = slide_for_spin(src_p[sel], src_n[sel], inp.cloud_other, T[k], inp.scale, s.spin, s.icp.radii)
        rec = {"part": k, **rec}
        if slide is not None:
            loss = ctx.heldout(state.labels, T, dtype) if loss is None else loss
            T2 = T.copy()
            T2[k] = slide
            loss2 = ctx.heldout(state.labels, T2, dtype)
            rec.update(heldout_turn=round(loss, 7), heldout_slide=round(loss2, 7))
            if loss2 <= loss * (1.0 + s.spin.tolerance / 5.0):
                log.info("EM: part %d turned %.1f deg in its own plane; read as a slide (cost %.3g vs %.3g)", k,
                         rec["angle_deg"], rec["cost_slide"], rec["cost_turn"])
                T, loss, types[k] = T2, loss2, "prismatic"
                if len(angles) > k:
                    angles[k] = 0.0
            else:
                rec["decision"] = "the turn renders the held-out views better"
        records.append(rec)
    if tuple(types) == tuple(state.types):
        return state, records
    dqs = project_motions(dq_from_matrix(torch.from_numpy(T)).to(dtype), tuple(types))
    return EMState(state.logits, dqs, tuple(types), angles), records


def _snaps(ctx: SelectionContext) -> bool:
    return (ctx.inp.cloud_other is not None and ctx.inp.cloud_canonical is not None
            and ctx.s.axis_snap.angle_deg > 0)


def snap_axes(ctx: SelectionContext, state: EMState):
    """gear.em.snap on the selected iterate: axes aligned with the static frame where the data agree.
    Record: gear.em.snap.snap_joints's."""
    if not _snaps(ctx):
        return None
    return _snapped(ctx, state)


def _snapped(ctx: SelectionContext, state: EMState, parts: frozenset[int] | None = None):
    """gear.em.snap.snap_joints on ``parts`` (default all movable ones): (the state with the motions it
    returns, its record)."""
    dtype, labels = state.dqs.dtype, state.labels
    T, rec = snap_joints(ctx.src[0], ctx.src[1], labels.numpy()[ctx.src[2]], state.transforms(), state.types,
                         ctx.inp.cloud_other, ctx.inp.scale, ctx.s, lambda T: ctx.heldout(labels, T, dtype),
                         parts=parts)
    dqs = project_motions(dq_from_matrix(torch.from_numpy(T)).to(dtype), state.types)
    return EMState(state.logits, dqs, state.types, state.angles), rec


def merge_after_snap(ctx: SelectionContext, state: EMState):
    """Parts the axis snap aligned onto the same joint are one part (gear.em.merge). Record: the merges."""
    if not _snaps(ctx) or ctx.s.merge.tol <= 0 or state.num_parts <= 2:
        return None
    return merge_alike(state, ctx.means, ctx.spacing, ctx.src, ctx.inp.cloud_other, ctx.inp.scale, ctx.s)


def split_along_joints(ctx: SelectionContext, state: EMState):
    """gear.em.split: a part holding two bodies moved by different amounts along its joint becomes two (never
    beyond a K the caller gave). Record: one entry per part tested (costs, separation, held-out losses, the
    decision)."""
    inp, s, dtype = ctx.inp, ctx.s, state.dqs.dtype
    if not s.split.enabled or inp.cloud_other is None or state.num_parts < 2:
        return None

    def heldout(labels: np.ndarray, T: np.ndarray) -> float:
        return ctx.heldout(torch.from_numpy(labels).long(), T, dtype)

    room = s.split.max_new if inp.num_parts is None else min(s.split.max_new, inp.num_parts - (state.num_parts - 1))
    if room <= 0:
        return None  # K was given and is reached
    labels, T, types, rec = split_parts(ctx.means, state.labels.numpy(), state.transforms(), state.types, ctx.src,
                                        inp.cloud_other, inp.scale, dataclasses.replace(s.split, max_new=room),
                                        heldout)
    if len(types) == state.num_parts:
        return state, rec
    angles = list(state.angles)
    if angles:  # the new parts' rotation angles, as the classification records them
        angles += [float(np.degrees(rotation_angle(T[k]))) for k in range(state.num_parts, len(types))]
    dqs = project_motions(dq_from_matrix(torch.from_numpy(T)).to(dtype), types)
    out = EMState(state.logits, dqs, types, angles).with_labels(labels, s.logit_init)
    return snap_pieces(ctx, out, rec)


def snap_pieces(ctx: SelectionContext, state: EMState, split_records: list[dict]):
    """The axis snap again, on the pieces of every kept split (each kept split's record gets its pieces'
    snap entries under 'axis_snap'). Before the split the part's motion was a compromise between two
    bodies, which can tilt its joint off the frame by more than the snap accepts; the pieces keep that
    joint line, and each is now one body that the snap's test is meant for."""
    kept = [r for r in split_records if r.get("split")]
    pieces = frozenset(p for r in kept for p in (r["part"], r["new_part"]))
    if not _snaps(ctx) or not pieces:
        return state, split_records
    snapped, snap = _snapped(ctx, state, pieces)
    for r in kept:
        r["axis_snap"] = [e for e in snap["parts"] if e["part"] in (r["part"], r["new_part"])]
    return (snapped if any(e["accepted"] for e in snap["parts"]) else state), split_records


def absorb_explained(ctx: SelectionContext, state: EMState):
    """gear.em.absorb: a movable part that a touching part or the static body explains as well, on the pixels
    of the other state's views where the two renders differ, joins it (the last movable part stays). Record:
    per part tested its neighbours' errors and the decision."""
    inp, s = ctx.inp, ctx.s
    a = s.absorb
    if not a.enabled or state.num_parts <= 2:
        return None
    train = inp.train_at(s.resolution_scale)[1] if a.views > 0 else None
    tol = PixelTolerances(rgb=a.pixel_rgb, alpha=a.pixel_alpha, depth=a.pixel_depth * inp.scale)
    comparer = LocalComparer(ctx.surfels, state.dqs, decision_views(inp.test[1], train, a.views), tol)
    labels, rec, gone = absorb_parts(ctx.means, state.labels.numpy(), ctx.spacing * s.connectivity.radius,
                                     state.num_parts, comparer, a.tolerance)
    if not gone:
        return state, rec
    return _renumbered(state, [k for k in range(state.num_parts) if k not in gone], labels, s.logit_init), rec


def record_model(ctx: SelectionContext, state: EMState):
    """The selected model's joint types and rotation angles (before the label passes)."""
    return state, {"rotation_deg": state.angles, "joint_types": list(state.types)}


def relabel_free_space(ctx: SelectionContext, state: EMState):
    """gear.em.relabel on the selected parts (motions unchanged; masks become the hard labels).
    Record: counts of the surfels seen through and moved."""
    s = ctx.s
    if not s.free_space.enabled or ctx.inp.free_space is None:
        return None
    labels, rec = free_space_relabel(ctx.means, state.labels.numpy(), state.transforms(), ctx.inp.free_space,
                                     s.free_space.margin * ctx.inp.scale, s.free_space.views)
    return state.with_labels(labels, s.logit_init), rec


def relabel_unseen(ctx: SelectionContext, state: EMState):
    """gear.em.relabel.unseen_relabel among the selected hinged parts (motions unchanged). Record: counts
    of their unseen surfels and of those moved."""
    s, cloud = ctx.s, ctx.inp.cloud_other
    hinged = np.array([t == "revolute" for t in state.types], dtype=bool)  # [K+1]
    if not s.unseen.enabled or cloud is None or hinged.sum() < 2:
        return None  # fewer than two hinged parts: no label to choose between
    labels, rec = unseen_relabel(ctx.means, state.labels.numpy(), state.transforms(), cloud,
                                 match_radius(cloud, s.geometric.radius, ctx.inp.scale),
                                 ctx.spacing * s.connectivity.radius, hinged,
                                 max(s.geometric.margin * ctx.inp.scale, 0.5 * cloud.spacing), ctx.normals)
    return state.with_labels(labels, s.logit_init), rec


def pivots_both_ways(ctx: SelectionContext, state: EMState):
    """gear.em.pivot on the parts as the relabels left them: each revolute pivot fitted again against both
    states' depth, kept where the held-out views agree. Record: gear.em.pivot.refit_pivots's."""
    if not _snaps(ctx) or not ctx.s.pivot.enabled or "revolute" not in state.types:
        return None
    dtype, labels = state.dqs.dtype, state.labels
    T, rec = refit_pivots(ctx.src[0], ctx.src[1], labels.numpy()[ctx.src[2]], state.transforms(), state.types,
                          ctx.inp.cloud_other, ctx.inp.cloud_canonical, ctx.inp.scale, ctx.s,
                          lambda T: ctx.heldout(labels, T, dtype))
    if not any(p["accepted"] for p in rec["parts"]):
        return state, rec  # every refit given up: the motions exactly as they came
    dqs = project_motions(dq_from_matrix(torch.from_numpy(T)).to(dtype), state.types)
    return EMState(state.logits, dqs, state.types, state.angles), rec


def drop_small_parts(ctx: SelectionContext, state: EMState):
    """Movable parts with fewer than ``prune.min_surfels`` surfels are dropped (their surfels become
    static). Record: one degradation note per dropped part."""
    labels, least = state.labels.numpy(), ctx.s.prune.min_surfels
    keep, notes = [0], []
    for k in range(1, state.num_parts):
        n = int((labels == k).sum())
        if n < least:
            notes.append(f"movable part {k} dropped: {n} surfels after EM (< {least})")
            continue
        keep.append(k)
    if len(keep) == state.num_parts:
        return state, notes
    return _renumbered(state, keep, labels, ctx.s.logit_init), notes


def _renumbered(state: EMState, keep: list[int], labels: np.ndarray, magnitude: float) -> EMState:
    """Only parts ``keep`` (ascending, 0 included), renumbered 0..len-1, with hard masks from ``labels`` [N]
    (a surfel still labelled with a part not kept falls back to static)."""
    remap = np.zeros(state.num_parts, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    return keep_parts(state, keep).with_labels(remap[labels], magnitude)


PASSES: tuple[Pass, ...] = (
    Pass("pruned", "selection", prune_unsupported),
    Pass("spin", "selection", spin_as_slide),
    Pass("axis_snap", "selection", snap_axes),
    Pass("merged_after_snap", "selection", merge_after_snap),
    Pass("split", "selection", split_along_joints),
    Pass("absorbed", "selection", absorb_explained),
    Pass("em", "evidence", record_model),
    Pass("free_space_relabel", "evidence", relabel_free_space),
    Pass("unseen_relabel", "evidence", relabel_unseen),
    Pass("pivot", "selection", pivots_both_ways),
    Pass("dropped_parts", "degraded", drop_small_parts),
)
"""The selection passes, in the order they run."""


def select(ctx: SelectionContext, state: EMState, passes: tuple[Pass, ...] = PASSES) -> Selected:
    """Run ``passes`` in order on ``state`` (the chosen iterate, motions projected onto the joint types)."""
    out = Selected(state)
    for p in passes:
        res = p.run(ctx, out.state)
        if res is None:
            continue
        out.state, record = res
        if p.record_in == "degraded":
            out.degraded.extend(record)
        else:
            getattr(out, p.record_in)[p.key] = record
    return out
