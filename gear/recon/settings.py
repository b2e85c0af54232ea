"""Settings of the per-state surfel fit (preset table ``[recon]``), grouped by what they steer.

``ReconSettings`` keeps the run-wide fields (steps, resolution, surfel budget, views, device, seed) and
nests one frozen dataclass per stage of the fit: ``init`` (depth initialisation, table
``[recon.init]``), ``lr`` (Adam learning rates, ``[recon.lr]``), ``loss`` (render-loss weights,
``[recon.loss]``) and ``densify`` (adaptive density control, ``[recon.densify]``). Its own module so the
fit (gear.recon.fit) and the density control (gear.recon.densify) can both name the groups they read.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from gear.recon.losses import LossSettings


@dataclass(frozen=True)
class SurfelInitSettings:
    """Surfels initialised from the captured depth (gear.recon.init_from_depth)."""

    voxel_frac: float = 0.006
    """Depth fusion voxel as a fraction of the bounding diagonal (grown to respect max_surfels)."""
    scale_mult: float = 0.7
    """Initial tangent std = this × max(fusion voxel, pixel footprint)."""
    opacity: float = 0.9
    """Initial opacity."""


@dataclass(frozen=True)
class LearningRates:
    """Adam learning rates, one per surfel parameter group (gear.recon.densify.make_optimizer)."""

    means: float = 2e-4
    """Adam learning rate of centres, × bounding diagonal (decays ×0.1 over the run)."""
    quats: float = 2e-3
    """Adam learning rate of rotations."""
    scales: float = 1e-2
    """Adam learning rate of log tangent scales."""
    opacity: float = 5e-2
    """Adam learning rate of opacity logits."""
    colors: float = 1e-2
    """Adam learning rate of colours."""


@dataclass(frozen=True)
class LossWeights:
    """Weights of the render loss (gear.recon.losses) in the per-state fit."""

    w_l1: float = 0.8
    """Colour L1 weight (seed 0.8)."""
    w_dssim: float = 0.2
    """D-SSIM weight (seed 0.2)."""
    w_depth: float = 1.0
    """Depth log-L1 weight (seed 1.0); depth errors are relative to the bounding diagonal."""
    w_alpha: float = 0.1
    """Foreground L1 weight."""

    def loss_settings(self, diagonal: float) -> LossSettings:
        """The loss with these weights and depth errors measured relative to ``diagonal``."""
        return LossSettings(self.w_l1, self.w_dssim, self.w_depth, self.w_alpha, depth_scale=float(diagonal))


@dataclass(frozen=True)
class DensifySettings:
    """Adaptive density control: when surfels are split and which are pruned (gear.recon.densify)."""

    every: int = 100
    """Densify / prune every this many steps ..."""
    start: int = 100
    """... starting at this step ..."""
    until_frac: float = 0.6
    """... until this fraction of the run."""
    split_frac: float = 0.05
    """Fraction of surfels (largest accumulated gradient) split per densification."""
    prune_opacity: float = 0.05
    """Surfels below this opacity are pruned."""
    max_scale_frac: float = 0.05
    """Surfels with a tangent std above this fraction of the diagonal are pruned."""


@dataclass(frozen=True)
class ReconSettings:
    """Per-state fit settings (preset table ``[recon]``)."""

    iterations: int = 300
    """Optimisation steps (one train view each). Defaults = the fast preset; paper preset: 30000."""
    resolution_scale: float = 0.5
    """Images and cameras are resized by this factor for fitting (1.0 = full resolution)."""
    max_surfels: int = 20000
    """Upper bound on the surfel count (initial fusion and densification)."""
    max_views: int | None = None
    """Use at most this many train views (evenly spread); None = all."""
    init: SurfelInitSettings = field(default_factory=SurfelInitSettings)
    """Depth initialisation (table ``[recon.init]``)."""
    lr: LearningRates = field(default_factory=LearningRates)
    """Adam learning rates (table ``[recon.lr]``)."""
    loss: LossWeights = field(default_factory=LossWeights)
    """Render-loss weights (table ``[recon.loss]``)."""
    densify: DensifySettings = field(default_factory=DensifySettings)
    """Densification and pruning schedule (table ``[recon.densify]``)."""
    eval_views: int | None = None
    """Held-out views evaluated in the report (None = all test views)."""
    backend: str = "auto"
    """Render backend ('auto', 'torch', 'cpp', 'gsplat')."""
    device: str = "cpu"
    """Torch device."""
    seed: int = 0
    """Seed for view order and densification."""
    progress: bool = True
    """Show a rich progress bar with the loss."""
