"""Coarse part / joint initialization (GEAR's voxel module): see gear.init.coarse."""
from gear.init.coarse import Cloud, CoarseInit, coarse_init
from gear.init.settings import InitSettings

__all__ = ["Cloud", "CoarseInit", "InitSettings", "coarse_init"]
