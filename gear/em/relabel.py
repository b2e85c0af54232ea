"""Label passes on the selected iterate's surfels (numpy + scipy): the free-space relabel and the
unseen-surfel relabel.

A surfel whose part's motion puts it, in the other state, where that state's cameras see through
(gear.freespace) cannot belong to that part. Surfaces that one state hides get no render or depth
evidence for their label, so the E-step's smoothness can carry a neighbour's label onto them: the body
of drawers_flush's top drawer took the middle drawer's (its 0.09 m pull put 70% of those surfels in
seen-through space; the top drawer's own 0.137 m put none there). Such a surfel moves to the part,
among those whose motion leaves it out of seen-through space, that has surfels nearest to it in the
canonical state. Motions are not changed; part meshes, surfel counts and pivots use the new labels.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix, diags
from scipy.sparse.linalg import factorized
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud, point_residuals
from gear.freespace import DepthViews, seen_through


def free_space_relabel(means: np.ndarray, labels: np.ndarray, transforms: np.ndarray, other: DepthViews,
                       margin: float, min_views: int) -> tuple[np.ndarray, dict]:
    """Labels [N] of canonical surfels ``means`` [N, 3] after moving every surfel that its part's motion
    (``transforms`` [K+1, 4, 4], canonical -> other) puts in space seen through by at least
    ``min_views`` views of the other state (``margin`` scene units of depth) to the nearest part whose
    motion puts it in none. Returns (labels, record with the counts per transition)."""
    K1 = len(transforms)
    seen = np.stack([seen_through(means @ T[:3, :3].T + T[:3, 3], other, margin) for T in transforms], 1)  # [N, K+1]
    bad = np.flatnonzero(seen[np.arange(len(labels)), labels] >= min_views)
    out = labels.copy()
    if len(bad):
        dist = np.full((len(bad), K1), np.inf)  # [B, K+1] to each part's nearest surfel
        for k in range(K1):
            if (labels == k).any():
                dist[:, k] = cKDTree(means[labels == k]).query(means[bad])[0]
        dist[seen[bad] > 0] = np.inf  # only parts whose motion leaves the surfel out of seen-through space
        best = dist.argmin(1)
        ok = np.isfinite(dist[np.arange(len(bad)), best])
        out[bad[ok]] = best[ok]
    return out, {"seen_through": int(len(bad)), **_transitions(labels, out, K1)}


def _transitions(before: np.ndarray, after: np.ndarray, parts: int) -> dict:
    """The record of a relabel: surfels relabelled, and how many went from part a to part b ('a->b')."""
    moves = {f"{a}->{b}": int(((before == a) & (after == b)).sum()) for a in range(parts) for b in range(parts)
             if a != b and ((before == a) & (after == b)).any()}
    return {"relabelled": int((after != before).sum()), "moves": moves}


def unseen_relabel(means: np.ndarray, labels: np.ndarray, transforms: np.ndarray, cloud: DepthCloud,
                   radius: float, graph_radius: float, eligible: np.ndarray, margin: float = 0.0,
                   normals: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Labels [N] of canonical surfels ``means`` [N, 3] of the ``eligible`` parts ([K+1] bool) after
    re-reading them from the evidence. An eligible part's motion (``transforms`` [K+1, 4, 4], canonical ->
    other) shows a surfel when it puts it within ``radius`` of the other state's ``cloud``, on a surface its
    cameras saw (facing the same way when the outward ``normals`` [N, 3] are given), nearer than every other
    eligible part's motion does by ``margin`` (distances to the nearest cloud point). A shown surfel takes
    the part that shows it. One that no motion shows has no data term that decides its label: the inside
    face of a closed door (hidden under every motion), or the strip along a hinge line that two doors share
    (every motion there moves it by under ``margin``). Its label is only what the E-step's smoothness
    carried there, and a neighbouring door on the same hinge line can claim a whole face or the whole hinge
    strip; it is re-read from the shown surfels around it along the graph of surfels within
    ``graph_radius`` (``_propagate``). Returns (labels, record with the counts per transition)."""
    N = len(labels)
    res = point_residuals(means, transforms, cloud, radius, normals, point_to_point=True)  # [N, K+1] capped
    moved = [means @ T[:3, :3].T + T[:3, 3] for T in transforms]
    on_surface = np.stack([cloud.visible(p, radius) for p in moved], 1) & (res < 0.5 * radius)  # [N, K+1]
    shown = np.zeros_like(on_surface)  # [N, K+1] the part's motion shows the surfel, decisively
    for k in np.flatnonzero(eligible):
        rivals = np.delete(res[:, eligible], int(eligible[:k].sum()), axis=1)  # [N, E-1]
        best_rival = rivals.min(1) if rivals.shape[1] else np.full(N, np.inf)
        shown[:, k] = on_surface[:, k] & (res[:, k] + margin < best_rival)
    mine = eligible[labels]  # [N] surfels of eligible parts
    seen = mine & shown.any(1)
    unseen = mine & ~seen
    given = np.where(seen, shown.argmax(1), labels)  # [N] shown surfels take the part that shows them
    out = given
    if seen.any() and unseen.any():
        out = _propagate(means, given, eligible, unseen, graph_radius)
    return out, {"unseen": int(unseen.sum()), **_transitions(labels, out, len(transforms))}


def _propagate(means: np.ndarray, labels: np.ndarray, eligible: np.ndarray, unseen: np.ndarray,
               graph_radius: float, prior: float = 1e-3) -> np.ndarray:
    """Labels [N] with those of the ``unseen`` [N] surfels re-read from their eligible neighbours: the
    harmonic solution of the surfel graph (every eligible surfel linked to those within ``graph_radius``),
    with every other eligible surfel clamped to its label: the fixed point of the KNN smoothness prior.
    Each unseen surfel takes the part that a random walk from it along the graph most likely reaches
    first, so a few stray labels among many others carry little weight (the nearest labelled surfel alone
    would let each one claim a whole neighbourhood). ``prior`` (in links: each link weighs 1) keeps
    an unseen patch that no clamped surfel reaches at its own labels."""
    parts = np.flatnonzero(eligible)  # [E]
    nodes = np.flatnonzero(eligible[labels])  # [M] surfels of eligible parts
    local = np.full(len(labels), -1)
    local[nodes] = np.arange(len(nodes))
    pairs = cKDTree(means[nodes]).query_pairs(graph_radius, output_type="ndarray")  # [P, 2] local indices
    m = len(nodes)
    adj = coo_matrix((np.ones(2 * len(pairs)), (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]])),
                     shape=(m, m)).tocsr()
    u = local[np.flatnonzero(unseen)]  # [U] unknowns
    c = np.setdiff1d(np.arange(m), u)  # [C] clamped
    onehot = (labels[nodes][:, None] == parts[None, :]).astype(np.float64)  # [M, E]
    adj_u = adj[u]  # [U, M] links of the unknowns
    deg = np.asarray(adj_u.sum(1)).ravel() + prior  # [U]
    system = (diags(deg) - adj_u[:, u]).tocsc()
    rhs = adj_u[:, c] @ onehot[c] + prior * onehot[u]  # [U, E]
    solve = factorized(system)
    f = np.stack([solve(rhs[:, e]) for e in range(len(parts))], 1)  # [U, E]
    out = labels.copy()
    out[nodes[u]] = parts[f.argmax(1)]
    return out
