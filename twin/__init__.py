"""twin: sim-ready assets (URDF, MJCF) from one articulated model.

Main entry points::

    from twin.export import export, ExportSettings
    paths = export(obj, "out/cabinet", ExportSettings(collision="coacd"))   # -> AssetPaths
    from twin.from_result import load_articulated
    obj = load_articulated(result_dir)                                        # ArticulationResult -> model

(``twin.export`` stays the module; the function is also available as ``twin.export_asset``.)
"""
from twin.export import AssetPaths, ExportSettings
from twin.export import export as export_asset
from twin.model import ArticulatedObject, Joint, Part

__all__ = ["export_asset", "ExportSettings", "AssetPaths", "ArticulatedObject", "Part", "Joint"]
