"""sim_checks: load a built asset in MuJoCo and PyBullet, drive it, compare with the observations.

    from sim_checks import validate, CheckSettings
    report = validate("out/asset.urdf", "data/cabinet_door", CheckSettings(), out_dir="out/check")
    report.passed, report.failures, report.summary()

Modules: ``validate`` (entry point, CheckSettings), ``kinematics`` / ``observed`` / ``physics`` (the stages),
``mujoco`` / ``pybullet`` (simulator access), ``compare`` (pure math), ``report`` (CheckReport, json, rich
table, html section), ``render`` (offscreen rendering of an asset from dataset cameras).
"""
from sim_checks.report import Check, CheckReport, html_section, load_report, rich_table, save_report
from sim_checks.validate import CheckSettings, resolve_asset, validate

__all__ = ["Check", "CheckReport", "CheckSettings", "html_section", "load_report", "resolve_asset", "rich_table",
           "save_report", "validate"]
