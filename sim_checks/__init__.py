"""sim_checks: load a built asset in MuJoCo and PyBullet, drive it, compare with the observations.

    from sim_checks import validate, CheckSettings
    report = validate("out/asset.urdf", "data/cabinet_door", CheckSettings(), out_dir="out/check")
    report.passed, report.failures, report.summary()

Modules: ``validate`` (entry point), ``settings`` (CheckSettings and its per-stage groups), ``asset`` (the
asset's files, its export report and loading it), ``kinematics`` / ``observed`` / ``physics`` /
``interaction_dynamics`` (the stages),
``mujoco`` / ``pybullet`` (simulator access), ``stdio`` (capturing what simulators print), ``compare`` (pure
math), ``report`` (CheckReport, json, rich table, html section), ``render`` (offscreen rendering of an asset
from dataset cameras). An asset is read through twin's contract modules (``twin.layout``, ``twin.report``),
never through the exporter.

Rendering is headless: ``MUJOCO_GL`` defaults to ``egl``, set here before any submodule imports mujoco.
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless by default; must precede the first `import mujoco`

from sim_checks.asset import resolve_asset  # noqa: E402
from sim_checks.report import Check, CheckReport, html_section, load_report, rich_table, save_report  # noqa: E402
from sim_checks.settings import CheckSettings  # noqa: E402
from sim_checks.validate import validate  # noqa: E402

__all__ = ["Check", "CheckReport", "CheckSettings", "html_section", "load_report", "resolve_asset", "rich_table",
           "save_report", "validate"]
