"""The EM loop: E/M alternation (or the seed's 'joint' / 'staged' ablations), joint classification at
``classify_at``, coarse-to-fine resolution, opacity maintenance, and the choice of the iterate with the
lowest held-out render loss (never ground truth), which the selection passes (gear.em.selection) then
turn into the final parts."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import torch
from scipy.spatial import cKDTree

from gear.em.blend import heldout_loss, knn_indices
from gear.em.data import ViewSet
from gear.em.dualquat import dq_from_matrix
from gear.em.estep import connected_cleanup, estep_loss, geometric_relabel, run_estep
from gear.em.icp import orient_normals
from gear.em.merge import merge_alike
from gear.em.mstep import classify_parts, icp_warm_start, project_motions, run_mstep, surfel_normals
from gear.em.selection import SelectionContext, select
from gear.em.settings import EMSettings
from gear.em.state import EMInputs, EMState, logits_from_labels

log = logging.getLogger(__name__)


@dataclass
class EMOutput:
    """Result of the loop: the selected iterate after the selection passes, and their records."""

    state: EMState
    """The final parts (logits [N, K+1], dqs [K+1, 8], joint types, rotation angles)."""
    selection: dict = field(default_factory=dict)
    """Held-out losses per checkpoint, the chosen one, and the selection passes' records."""
    evidence: dict = field(default_factory=dict)
    """'em' (the selected model's joint types and rotation angles), and 'free_space_relabel' /
    'unseen_relabel' when they ran."""
    history: list = field(default_factory=list)
    """Per-phase summaries."""
    notes: list = field(default_factory=list)
    """Degradations (movable parts dropped as too small)."""


def _factor_at(it: int, s: EMSettings) -> float:
    stages = tuple(s.coarse_to_fine) + (s.resolution_scale,)
    share = max(1, s.iterations // len(stages))
    return stages[min(it // share, len(stages) - 1)]


class _Appearance:
    """Optional trainable colours / opacities of the canonical surfels, with the seed's opacity reset
    that skips parts with fewer than ``appearance.opacity_reset_min_surfels`` surfels."""

    def __init__(self, surfels, s: EMSettings):
        self.base, self.s = surfels, s.appearance
        self.on = self.s.train
        self.colors = surfels.colors.detach().clone().requires_grad_(self.on)
        o = surfels.opacities.detach().clamp(1e-4, 1 - 1e-4)
        self.opacity_logit = torch.log(o / (1 - o)).requires_grad_(self.on)

    def surfels(self):
        if not self.on:
            return self.base
        return replace(self.base, colors=self.colors, opacities=torch.sigmoid(self.opacity_logit))

    def params(self) -> list:
        return [{"params": [self.colors, self.opacity_logit], "lr": 2.5e-3}] if self.on else []

    def maybe_reset(self, it: int, labels: torch.Tensor) -> list[int]:
        """Reset opacities at the interval; returns the parts that were skipped as too small."""
        every = self.s.opacity_reset_every
        if not self.on or every <= 0 or it == 0 or it % every:
            return []
        counts = torch.bincount(labels, minlength=int(labels.max()) + 1)
        small = [k for k in range(len(counts)) if counts[k] < self.s.opacity_reset_min_surfels]
        reset = ~torch.isin(labels, torch.tensor(small, dtype=torch.long))
        with torch.no_grad():
            self.opacity_logit[reset] = torch.minimum(self.opacity_logit[reset], torch.tensor(-4.595))  # 0.01
        return small


class _Checkpoints:
    """The held-out loss of every evaluated iterate (the selection record) and the best one so far."""

    def __init__(self, app: _Appearance, inp: EMInputs, s: EMSettings):
        self.app, self.inp, self.s = app, inp, s
        self.records: list[dict] = []
        self.best_loss, self.best = float("inf"), None  # best: (index, EMState) or None

    def add(self, state: EMState, it: int, tag: str) -> None:
        """Evaluate the held-out loss of ``state`` after iteration ``it``, record it, keep the best."""
        loss = heldout_loss(self.app.surfels(), state.labels, project_motions(state.dqs, state.types), self.inp.test,
                            include_state0=self.s.appearance.train)
        entry = {"index": len(self.records), "iteration": it, "after": tag, "heldout_loss": loss}
        self.records.append(entry)
        if loss < self.best_loss or self.best is None:
            kept = EMState(state.logits.detach().clone(), state.dqs.detach().clone(), state.types, state.angles)
            self.best_loss, self.best = loss, (entry["index"], kept)

    def supersede(self) -> None:
        """After parts were merged, earlier iterates (with the duplicates) leave the selection (Occam: fewer
        parts explain the views as well)."""
        for c in self.records:
            c["superseded_by_merge"] = True
        self.best_loss, self.best = float("inf"), None


@dataclass(frozen=True)
class _Loop:
    """What every phase of one run reads."""

    inp: EMInputs
    s: EMSettings
    app: _Appearance
    gen: torch.Generator
    neighbors: torch.Tensor
    """[N, k] long KNN of each surfel."""
    means: np.ndarray
    """[N, 3] float64 surfel centres."""
    spacing: float
    """Median surfel spacing."""
    normals: np.ndarray | None
    """[N, 3] float64 surfel normals oriented outwards (None without the canonical depth to orient them)."""
    src: tuple
    """ICP source (points [M, 3], normals [M, 3], surfel index [M]), fixed for the whole run."""


def _phases(s: EMSettings) -> list[tuple[str, int, int]]:
    """(kind, start, length) of each phase: 'E', 'M' or 'J' (joint)."""
    out, it, n = [], 0, max(1, s.alternate_every)
    if s.schedule == "staged":
        half = s.iterations // 2
        return [("E", 0, half)] + [("M", half + i, min(n, s.iterations - half - i)) for i in range(0, s.iterations - half, n)]
    kinds = ("J",) if s.schedule == "joint" else (("M", "E") if s.first_step == "M" else ("E", "M"))
    while it < s.iterations:
        for kind in kinds:
            if it >= s.iterations:
                break
            out.append((kind, it, min(n, s.iterations - it)))
            it += n
    return out


def run_em(inp: EMInputs, s: EMSettings, progress: Callable[[str], None] | None = None) -> EMOutput:
    """Run the configured schedule, take the iterate with the lowest held-out render loss and run the
    selection passes (gear.em.selection) on it."""
    loop = _setup(inp, s)
    k1 = inp.transforms.shape[0]
    dqs = dq_from_matrix(torch.from_numpy(np.asarray(inp.transforms, dtype=np.float64))).float()  # [K+1, 8]
    state = EMState(logits_from_labels(inp.labels, k1, s.logit_init), dqs, (None,) * k1, [])
    init_types, checks, history = inp.init_types, _Checkpoints(loop.app, inp, s), []
    for kind, start, length in _phases(s):
        if not state.angles and start >= s.classify_at:
            types, angles = classify_parts(state.dqs, s.prismatic_threshold_deg)
            state = EMState(state.logits, project_motions(state.dqs, types), types, angles)
            history.append({"classified_at": start, "types": list(types), "rotation_deg": angles})
        train = inp.train_at(_factor_at(start, s))
        rec: dict = {"phase": kind, "start": start, "iters": length, "factor": train[0].rgb.shape[1]}
        if kind == "E":
            state, hist = _e_phase(loop, state, train, length, rec)
        elif kind == "M":
            state, hist, init_types = _m_phase(loop, state, train, length, rec, init_types, checks, start)
        else:
            state, hist = _run_joint(loop, state, train, length)
        for it in range(start, start + length):
            skipped = loop.app.maybe_reset(it, state.labels)
            if skipped:
                rec.setdefault("opacity_reset_skipped_parts", skipped)
        rec["loss_first"], rec["loss_last"] = (hist[0]["loss"], hist[-1]["loss"]) if hist else (None, None)
        history.append(rec)
        if progress:
            progress(f"{kind}-step {start}+{length}: loss {rec['loss_last']}")
        if kind in ("M", "J") or s.select_after_estep:
            checks.add(state, start + length, kind)
    if checks.best is None:  # no M-step ran (e.g. zero iterations): the initial iterate
        checks.add(state, s.iterations, "final")
    index, chosen = checks.best
    angles = state.angles  # the run's classification (the chosen iterate may precede it)
    if not angles or any(t is None for t in chosen.types[1:]):
        # the chosen iterate precedes the classification (or none ran): classify its own motions
        types, chosen_angles = classify_parts(chosen.dqs, s.prismatic_threshold_deg)
        chosen = replace(chosen, types=types)
        angles = angles or chosen_angles
    chosen = EMState(chosen.logits, project_motions(chosen.dqs, chosen.types), chosen.types, angles)
    sel = {"criterion": "held-out render loss (test views)", "checkpoints": checks.records, "chosen": index}
    ctx = SelectionContext(inp, s, loop.app.surfels(), loop.means, loop.spacing, loop.normals, loop.src)
    out = select(ctx, chosen)
    # the final model's held-out loss (after every selection pass): what a retried build compares attempts by
    final = heldout_loss(ctx.surfels, out.state.labels, out.state.dqs, inp.test, include_state0=s.appearance.train)
    return EMOutput(out.state, {**sel, **out.selection, "heldout_final": round(final, 6)}, out.evidence, history,
                    out.degraded)


def _setup(inp: EMInputs, s: EMSettings) -> _Loop:
    """The fixed inputs of every phase: KNN, surfel spacing, oriented normals, ICP source."""
    gen = torch.Generator().manual_seed(s.seed)
    app = _Appearance(inp.surfels, s)
    neighbors = knn_indices(inp.surfels.means, s.knn.neighbors)
    spacing = float(np.median((inp.surfels.means - inp.surfels.means[neighbors[:, 0]]).norm(dim=1)))
    means = inp.surfels.means.detach().double().numpy()
    normals = surfel_normals(inp.surfels.quats.detach().double()).numpy()
    if inp.cloud_canonical is not None:
        normals = orient_normals(means, normals, inp.cloud_canonical)
    src = _icp_source(inp, means, normals, s)  # the ICP / depth-test points, fixed for the whole run
    outward = normals if inp.cloud_canonical is not None else None
    return _Loop(inp, s, app, gen, neighbors, means=means, spacing=spacing, normals=outward, src=src)


def _boost(types: tuple, s: EMSettings) -> torch.Tensor:
    """[K+1] region-vote weight per part: γ for prismatic parts, 1 otherwise."""
    return torch.tensor([s.regions.prismatic_vote_boost if t == "prismatic" else 1.0 for t in types])


def _e_phase(loop: _Loop, state: EMState, train, length: int, rec: dict) -> tuple[EMState, list]:
    """Geometric warm start of the labels, E-step iterations (masks only), connectivity cleanup."""
    s, inp = loop.s, loop.inp
    if s.geometric.enabled and inp.cloud_other is not None:
        new, changed = geometric_relabel(loop.means, state.labels.numpy(), state.transforms(), inp.cloud_other,
                                         inp.scale, s, loop.normals)
        rec["geometric_relabelled"] = changed
        if changed:
            state = state.with_labels(new, s.logit_init)
    logits = state.logits.clone()  # optimized in place by the E-step
    hist = run_estep(loop.app.surfels, logits, state.dqs, train, length, _boost(state.types, s), loop.neighbors, s,
                     loop.gen, loop.app.params())
    state = replace(state, logits=logits)
    if s.connectivity.enabled:
        new, changed = connected_cleanup(loop.means, state.labels.numpy(), loop.spacing * s.connectivity.radius)
        rec["connectivity_relabelled"] = changed
        if changed:
            state = state.with_labels(new, s.logit_init)
    return state, hist


def _m_phase(loop: _Loop, state: EMState, train, length: int, rec: dict, init_types, checks: _Checkpoints,
             start: int) -> tuple[EMState, list, tuple | None]:
    """ICP warm start (a checkpoint of its own), M-step iterations (motions only), then parts that move
    alike are merged. Returns (state, loss records, the coarse init's types of the kept parts)."""
    s, inp, labels = loop.s, loop.inp, state.labels
    if s.icp.warm_start and inp.cloud_other is not None:
        icp_types = state.types if state.angles or init_types is None else init_types
        dqs, icp_info = icp_warm_start(loop.src[0], loop.src[1], labels.numpy()[loop.src[2]], state.dqs.double(),
                                       icp_types, inp.cloud_other, inp.scale, s, inp.free_space)
        state = replace(state, dqs=dqs.float())
        for row in icp_info:
            if "refused" in row:
                log.info("EM: part %d keeps its motion: ICP's puts %d of its %d points where the other state "
                         "sees through (the start: %d)", row["part"], row["seen_through_icp"], row["points"],
                         row["seen_through_start"])
        rec["icp"] = icp_info
        checks.add(state, start, "icp")
    dqs, hist = run_mstep(loop.app.surfels, labels, state.dqs, state.types, train, length, inp.scale, s, loop.gen,
                          loop.app.params())
    state = replace(state, dqs=dqs)
    if s.merge.tol > 0 and state.num_parts > 2:
        state, merges = merge_alike(state, loop.means, loop.spacing, loop.src, inp.cloud_other, inp.scale, s)
        if merges:
            rec["merged"] = merges
            for m in merges if init_types is not None else ():  # the coarse init's types follow the kept parts
                init_types = tuple(t for k, t in enumerate(init_types) if k != m["removed"])
            checks.supersede()
            log.info("EM merged parts that move alike: %s", ", ".join(
                f"{m['removed']} into {m['kept']} (by {m['by']}, gap {m['gap_rel']:.4f})" for m in merges))
    return state, hist, init_types


def _icp_source(inp: EMInputs, means, normals, s: EMSettings):
    """ICP source (points [M, 3], normals [M, 3], index of the nearest surfel [M]): the canonical state's
    observed depth (the measurement, not the fitted surfels), or the surfels themselves. A point's part
    is its surfel's: ``labels[index]``."""
    c = inp.cloud_canonical
    if not s.icp.from_depth or c is None:
        return means, normals, np.arange(len(means))
    d, idx = cKDTree(means).query(c.points)
    near = np.nonzero(d < 3.0 * max(c.spacing, 1e-12) + float(np.median(d)))[0]
    if len(near) > s.icp.max_points:  # evenly strided subset, deterministic
        near = near[np.linspace(0, len(near) - 1, s.icp.max_points).astype(np.int64)]
    return c.points[near], c.normals[near], idx[near]


def _run_joint(loop: _Loop, state: EMState, train: tuple[ViewSet, ViewSet], iters: int) -> tuple[EMState, list]:
    """The 'joint' ablation: masks and motions optimized together through the soft blend."""
    s, app, gen = loop.s, loop.app, loop.gen
    logits = state.logits.clone().requires_grad_(True)
    start = project_motions(state.dqs, state.types)
    p_r = start[:, :4].clone().requires_grad_(True)  # [K+1, 4]
    p_d = start[:, 4:].clone().requires_grad_(True)  # [K+1, 4]
    opt = torch.optim.Adam([{"params": [logits], "lr": s.lr.mask}, {"params": [p_r], "lr": s.lr.rotation},
                            {"params": [p_d], "lr": s.lr.translation * loop.inp.scale}] + app.params())
    boost, hist = _boost(state.types, s), []
    for _ in range(iters):
        i0 = int(torch.randint(len(train[0]), (1,), generator=gen))
        i1 = int(torch.randint(len(train[1]), (1,), generator=gen))
        opt.zero_grad(set_to_none=True)
        p = torch.cat([p_r, p_d], dim=1)
        loss, info = estep_loss(app.surfels(), logits, p, train, (i0, i1), boost, loop.neighbors, s,
                                detach_motion=False)
        loss.backward()
        p_r.grad[0] = 0.0
        p_d.grad[0] = 0.0
        opt.step()
        with torch.no_grad():
            proj = project_motions(torch.cat([p_r, p_d], dim=1), state.types)
            p_r.copy_(proj[:, :4])
            p_d.copy_(proj[:, 4:])
        hist.append({"loss": float(loss.detach()), **info})
    logits.requires_grad_(False)
    return replace(state, logits=logits, dqs=torch.cat([p_r, p_d], dim=1).detach()), hist
