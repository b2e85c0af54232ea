"""Coarse part / joint initialization (GEAR's voxel module): see gear.init.coarse."""
from gear.init.coarse import Cloud, CoarseInit, InitSettings, coarse_init

__all__ = ["Cloud", "CoarseInit", "InitSettings", "coarse_init"]  # InitSettings lives in gear.init.settings
