"""twin: sim-ready assets (URDF, MJCF) from one articulated model.

Main entry points::

    from twin import export, ExportSettings
    paths = export(obj, "out/cabinet", ExportSettings(collision="coacd"))   # AssetPaths
    obj = twin.from_result.load_articulated(result_dir)                      # ArticulationResult -> model
"""
from twin.export import AssetPaths, ExportSettings, export  # noqa: F401
from twin.model import ArticulatedObject, Joint, Part  # noqa: F401

__all__ = ["export", "ExportSettings", "AssetPaths", "ArticulatedObject", "Part", "Joint"]
