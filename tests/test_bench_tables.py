"""The suite's summary (gear_twin.bench.tables): success by the number of moving parts, how often the
check agrees with success (whole verdict and reconstruction rows alone), never passing a wrong count."""
from __future__ import annotations

import pytest

from gear_twin.bench.tables import summary


def _row(name, family, true, found, success, check, check_recon, ang=0.01):
    joint = {"status": "matched", "type": "revolute", "axis_ang": ang, "axis_pos": 0.001, "geo_dist": 0.01}
    return {"name": name, "family": family, "parts_true": true, "parts_found": found, "success": success,
            "check": check, "check_recon": check_recon, "agree": (check == "PASS") == success,
            "agree_recon": (check_recon == "PASS") == success, "wall_s": 100.0 * true,
            "metrics": {"joints": [joint] * found, "cd_m": {"mean": 0.5}}}


def test_summary_counts_success_and_both_agreements():
    rows = [_row("a", "lid", 1, 1, True, "FAIL", "PASS"),  # right; only export rows failed
            _row("b", "lid", 1, 1, True, "PASS", "PASS"),
            _row("c", "counter", 5, 4, False, "FAIL", "FAIL", ang=3.0),
            _row("d", "drawer_stack", 3, 3, True, "FAIL", "PASS")]
    s = summary(rows)
    assert s["success_single"] == 100.0 and s["success_multi"] == 50.0 and s["n_3plus"] == 2
    assert s["check_agreement"] == pytest.approx(50.0) and s["check_agreement_recon"] == pytest.approx(100.0)
    assert s["check_passed_wrong_count"] == [] and s["per_family"]["lid"] == "2/2"
    assert s["median_axis_ang"] == pytest.approx(0.01) and s["median_build_s_5plus"] == 500.0
    rows.append(_row("e", "counter", 5, 6, False, "PASS", "PASS"))
    assert summary(rows)["check_passed_wrong_count"] == ["e"]


def test_the_title_names_the_split_or_the_given_folders():
    """suite.md's title says which objects it scored: a split, or capture folders given with --objects (not
    the dev split a bare default would name)."""
    from gear_twin.bench.options import SuiteOptions
    from gear_twin.bench.tables import suite_markdown

    rows = [_row("a", "lid", 1, 1, True, "PASS", "PASS")]
    s = summary(rows)
    assert suite_markdown(rows, s, SuiteOptions(split="test")).startswith("# gear-twin bench suite: test split, 1 ")
    title = suite_markdown(rows, s, SuiteOptions(objects=("data/fridge",))).splitlines()[0]
    assert "given capture folders" in title and "split" not in title


def test_the_gt_diagonal_reads_a_capture_given_by_a_relative_path(tmp_path, monkeypatch):
    """A suite's captures folder may be given relative to the working directory (``-o suites/x``)."""
    import trimesh

    from gear.io.gt import GTJoint, save_gt
    from gear_twin.bench.score import gt_diagonal

    obj = tmp_path / "obj"
    box = trimesh.creation.box(extents=(1.0, 2.0, 2.0))
    door = trimesh.creation.box(extents=(0.1, 1.0, 1.0))
    joint = GTJoint("revolute", (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.0, 1.0)
    save_gt(str(obj), [joint], {"start": [box, door], "end": [box, door]})
    monkeypatch.chdir(tmp_path)
    assert gt_diagonal(str(obj)) == pytest.approx(3.0, rel=1e-6)
    assert gt_diagonal("obj") == pytest.approx(3.0, rel=1e-6)


def test_given_folders_take_their_family_from_the_synth_record(tmp_path):
    """``--objects`` folders made by ``gear-twin synth --random`` are counted under their family (the name in
    gt/synth.json); a folder without that record, or with a record that names none, is '-'."""
    import json

    from gear_twin.bench.options import SuiteOptions
    from gear_twin.bench.suite import plan

    made, bare, plain = tmp_path / "made", tmp_path / "bare", tmp_path / "plain"
    for d in (made, bare, plain):
        d.mkdir()
    (made / "gt").mkdir()
    (made / "gt" / "synth.json").write_text(json.dumps({"object": "counter_7", "family": "counter"}))
    (plain / "gt").mkdir()
    (plain / "gt" / "synth.json").write_text(json.dumps({"object": "fridge"}))
    objs = plan(SuiteOptions(objects=(str(made), str(bare), str(plain))), str(tmp_path / "out"))
    assert [o.family for o in objs] == ["counter", "-", "-"]
    assert all(o.seed is None for o in objs)  # a given folder is never synthesized
