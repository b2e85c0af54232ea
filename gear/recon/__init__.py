"""Per-state 2D Gaussian surfel reconstruction (GEAR stage 1): see gear.recon.fit."""
from gear.recon.fit import FitReport, fit_state, fit_state_report
from gear.recon.losses import LossSettings, render_loss, render_loss_terms, ssim
from gear.recon.settings import DensifySettings, LearningRates, LossWeights, ReconSettings, SurfelInitSettings

__all__ = ["DensifySettings", "FitReport", "LearningRates", "LossSettings", "LossWeights", "ReconSettings",
           "SurfelInitSettings", "fit_state", "fit_state_report", "render_loss", "render_loss_terms", "ssim"]
