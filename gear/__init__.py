"""gear: GEAR articulated-object reconstruction (2D Gaussian surfels + EM over part masks and motions).

Import direction: gear.io and gear.render are leaves; gear's stages use them and never import
twin or sim_checks. Only the application package gear_twin composes them.
"""
__version__ = "0.1.0"
