"""Per-state 2D Gaussian surfel reconstruction (GEAR stage 1): see gear.recon.fit."""
from gear.recon.fit import FitReport, ReconSettings, fit_state, fit_state_report
from gear.recon.losses import LossSettings, render_loss, render_loss_terms, ssim

__all__ = ["FitReport", "LossSettings", "ReconSettings", "fit_state", "fit_state_report", "render_loss",
           "render_loss_terms", "ssim"]
