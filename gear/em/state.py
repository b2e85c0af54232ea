"""What the EM reads (EMInputs) and the part model it refines (EMState): the seam between the loop
(gear.em.schedule), the part merges (gear.em.merge) and the selection passes (gear.em.selection)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import torch

from gear.em.data import ViewSet
from gear.em.dualquat import dq_to_matrix
from gear.em.icp import DepthCloud
from gear.freespace import DepthViews


@dataclass(frozen=True)
class EMInputs:
    """Everything the loop reads; ``train_at(factor)`` returns the (state 0, state 1) train ViewSets at a
    resolution factor (cached by the caller)."""

    surfels: object
    """Canonical surfels G0 (gear.render.Surfels, detached)."""
    labels: torch.Tensor
    """[N] long initial part labels (0 = static)."""
    transforms: np.ndarray
    """[K+1, 4, 4] initial part motions canonical -> other state (part 0 = identity)."""
    train_at: Callable[[float], tuple[ViewSet, ViewSet]]
    """Resolution factor -> (canonical, other) train views."""
    test: tuple[ViewSet, ViewSet]
    """Held-out views (canonical, other) for model selection."""
    cloud_other: DepthCloud | None
    """The other state's fused depth (ICP warm start, geometric E-step); None disables both."""
    scale: float
    """Object size (bounding diagonal) in scene units."""
    cloud_canonical: DepthCloud | None = None
    """The canonical state's fused depth: orients surfel normals outwards for ICP."""
    init_types: tuple | None = None
    """Coarse init's guessed type per part (index 0 None): the ICP mode before classification."""
    free_space: DepthViews | None = None
    """The other state's train depth as free-space queries (gear.freespace): enables the free-space
    relabel of the selected iterate; None skips it."""
    num_parts: int | None = None
    """K when the caller gave it (``--num-parts``): the split pass adds no part beyond it."""


@dataclass(frozen=True)
class EMState:
    """The part model of one EM iterate: soft part masks, one rigid motion per part, joint types and
    rotation angles. Part 0 is the static body; every pass that adds, drops or merges parts keeps the
    four in step (``drop_part``)."""

    logits: torch.Tensor
    """[N, K+1] per-surfel part-mask logits."""
    dqs: torch.Tensor
    """[K+1, 8] part motions canonical -> other state (unit dual quaternions, part 0 = identity)."""
    types: tuple
    """[K+1] per part: None (static / unclassified) or 'revolute' / 'prismatic'."""
    angles: list
    """[K+1] rotation angle per part at classification (degrees); empty before it."""

    @property
    def labels(self) -> torch.Tensor:
        """[N] long hard part label per surfel (argmax of the logits)."""
        return self.logits.argmax(dim=1)

    @property
    def num_parts(self) -> int:
        """K+1, the static body included."""
        return int(self.dqs.shape[0])

    def transforms(self) -> np.ndarray:
        """[K+1, 4, 4] float64 part motions."""
        return dq_to_matrix(self.dqs.double()).numpy()

    def with_labels(self, labels: np.ndarray, magnitude: float) -> EMState:
        """The same parts with hard masks: logits [N, K+1] of ``magnitude`` on each surfel's part in
        ``labels`` [N] (as the EM sets them after every relabel)."""
        return replace(self, logits=logits_from_labels(torch.from_numpy(np.asarray(labels)).long(), self.num_parts,
                                                       magnitude))


def logits_from_labels(labels: torch.Tensor, num_parts: int, magnitude: float) -> torch.Tensor:
    """[N] long -> [N, K+1] logits with ``magnitude`` on the labelled part, 0 elsewhere."""
    out = torch.zeros(len(labels), num_parts)
    out[torch.arange(len(labels)), labels] = magnitude
    return out


def drop_part(state: EMState, drop: int, into: int) -> EMState:
    """Remove part ``drop`` (>= 1); its surfels join part ``into`` (mask logit = log-sum-exp of both).
    logits [N, K+1], dqs [K+1, 8] -> [N, K], [K, 8]; types / angles lose the entry when they have one."""
    logits = state.logits.clone()
    logits[:, into] = torch.logsumexp(torch.stack([logits[:, into], logits[:, drop]]), dim=0)
    cols = [k for k in range(logits.shape[1]) if k != drop]
    return keep_parts(EMState(logits, state.dqs, state.types, state.angles), cols)


def keep_parts(state: EMState, cols: list[int]) -> EMState:
    """Only parts ``cols`` (ascending, 0 included) and their logit columns; types / angles follow when
    they have an entry per part."""
    logits, dqs = state.logits[:, cols].contiguous(), state.dqs[cols].contiguous()
    types = tuple(state.types[k] for k in cols) if len(state.types) > max(cols) else state.types
    angles = [state.angles[k] for k in cols] if len(state.angles) > max(cols) else state.angles
    return EMState(logits, dqs, types, angles)
