"""twin: sim-ready assets (URDF, MJCF) from one articulated model.

Main entry points::

    from twin.export import export
    from twin.settings import ExportSettings, CoacdSettings
    paths = export(obj, "out/cabinet", ExportSettings(collision="coacd"))   # -> twin.layout.AssetPaths
    paths.report                                                            # -> twin.report.ExportReport
    from twin.from_result import load_articulated
    obj = load_articulated(result_dir)                                        # ArticulationResult -> model
    from twin.sim import load_pybullet
    body = load_pybullet("out/cabinet/asset.urdf")                            # joints free but for friction

Modules: ``model`` (ArticulatedObject, Part, Joint, Handle), ``settings`` (ExportSettings), ``layout`` (the
asset's bodies, joints, sites, files and geom names), ``report`` (ExportReport, export_report.json),
``export`` (the exporter), ``urdf`` / ``mjcf`` / ``readme`` (writers of a layout), ``meshes`` / ``collision``
/ ``inertia`` (per-part geometry and mass), ``joints`` / ``dynamics`` / ``headroom`` (joint parameters by one
rule, ranges beyond the observation), ``naming`` (names by role and place, renames), ``from_result``
(reconstruction result -> model, q = 0 closed), ``sim`` (``load_pybullet``). The package itself imports
nothing, so ``twin.settings`` and the contract modules stay light; that is why ``load_pybullet`` is
imported from ``twin.sim`` (which imports PyBullet, and PyBullet prints a banner on import) rather than
from ``twin``.
"""
