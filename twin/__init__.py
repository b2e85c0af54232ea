"""twin: sim-ready assets (URDF, MJCF) from one articulated model.

Main entry points::

    from twin.export import export
    from twin.settings import ExportSettings, CoacdSettings
    paths = export(obj, "out/cabinet", ExportSettings(collision="coacd"))   # -> twin.layout.AssetPaths
    paths.report                                                            # -> twin.report.ExportReport
    from twin.from_result import load_articulated
    obj = load_articulated(result_dir)                                        # ArticulationResult -> model

Modules: ``model`` (ArticulatedObject, Part, Joint), ``settings`` (ExportSettings), ``layout`` (the asset's
bodies, joints, files and geom names), ``report`` (ExportReport, export_report.json), ``export`` (the
exporter), ``urdf`` / ``mjcf`` / ``readme`` (writers of a layout), ``meshes`` / ``collision`` / ``inertia``
(per-part geometry and mass), ``from_result`` (reconstruction result -> model). The package itself imports
nothing, so ``twin.settings`` and the contract modules stay light.
"""
