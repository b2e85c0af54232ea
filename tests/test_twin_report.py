"""twin.report / twin.settings: the typed export report round-trips through export_report.json (without
settings), nested export settings take dotted overrides, and the settings module stays light."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from benchgen import procedural
from gear_twin.config import apply_overrides, parse_set
from twin.export import export
from twin.report import ExportReport, HandleRecord, JointRecord, PartRecord
from twin.settings import CoacdSettings, DynamicsSettings, ExportSettings, flat_items, validate_settings


@pytest.fixture(scope="module")
def drawer(tmp_path_factory):
    obj = procedural.make("drawer", seed=0)
    return obj, export(obj, str(tmp_path_factory.mktemp("drawer")), ExportSettings(collision="convex_hull"))


def test_report_round_trips_through_its_json(drawer):
    obj, paths = drawer
    path = paths.readme.replace("README.md", "export_report.json")
    raw = json.load(open(path))
    assert list(raw) == ["meta", "degraded", "notes", "parts", "joints", "world_from_capture", "geom_part", "handles"]
    back = ExportReport.load(path)
    assert back.to_json() == paths.report.to_json() == raw
    assert isinstance(back.parts["drawer"], PartRecord) and isinstance(back.joints[obj.joints[0].name], JointRecord)
    assert back.world_from_capture.shape == (4, 4)
    assert back.states() == {s: obj.qpos(s) for s in obj.states}
    assert isinstance(back.handles["drawer_handle"], HandleRecord) and back.handles["drawer_handle"].part == "drawer"


def test_report_from_older_json_ignores_the_settings_it_carried(drawer):
    _, paths = drawer
    old = {"settings": {"collision": "coacd", "coacd_threshold": 0.08}, **paths.report.to_json()}
    assert ExportReport.from_json(old).to_json() == paths.report.to_json()


def test_readme_lists_nested_settings_dotted(drawer):
    _, paths = drawer
    text = open(paths.readme).read()
    assert "coacd.threshold = 0.05" in text and "dynamics.damping_time_s = 0.5" in text and "max_convex_hull = 32" in text
    assert "mass.density = 600.0" in text and "slabs.plane_tol = 0.004" in text
    assert "limits.margin_deg = 3.0" in text


def test_nested_settings_take_tables_and_dotted_sets():
    s = apply_overrides(ExportSettings(), {"coacd": {"threshold": 0.02},
                                           **parse_set(["export.dynamics.damping_time_s=0.25"])["export"]})
    assert s.coacd == CoacdSettings(threshold=0.02) and s.dynamics == DynamicsSettings(damping_time_s=0.25)
    s = apply_overrides(ExportSettings(), {"coacd.time_limit_s": "5"})
    assert s.coacd.time_limit_s == 5.0
    with pytest.raises(ValueError, match="time_limt_s"):
        apply_overrides(ExportSettings(), {"coacd": {"time_limt_s": 1.0}})
    names = [k for k, _ in flat_items(ExportSettings())]
    assert "coacd.workers" in names and "dynamics.limit_timeconst" in names and len(names) == len(set(names))


def test_invalid_nested_settings_are_named_dotted():
    bad = ExportSettings(coacd=CoacdSettings(time_limit_s=0.0, workers=0), dynamics=DynamicsSettings(friction=-1.0))
    with pytest.raises(ValueError) as e:
        validate_settings(bad)
    msg = str(e.value)
    assert "coacd.time_limit_s" in msg and "coacd.workers" in msg and "dynamics.friction" in msg


def _loaded(imports: str, watch: tuple[str, ...]) -> list[str]:
    """Which of ``watch`` a fresh interpreter has loaded after ``import {imports}``."""
    code = f"import sys, {imports}; print(','.join(m for m in {watch!r} if m in sys.modules))"
    return [m for m in subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                      check=True).stdout.strip().split(",") if m]


def test_settings_are_light_and_the_contract_needs_no_exporter():
    assert _loaded("twin.settings", ("trimesh", "lxml", "gear", "twin.export")) == []
    assert _loaded("twin.layout, twin.report", ("twin.export", "twin.meshes", "twin.collision")) == []
    assert np.array_equal(ExportReport().world_from_capture, np.eye(4))
