"""gear.io.result: result.json round trip, and a result whose version this code cannot read is refused."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from gear.io.result import (RESULT_VERSION, ArticulationResult, JointResult, PartResult, check_version,
                            load_result, save_result)


def _result() -> ArticulationResult:
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.0, 0.0]
    joint = JointResult(1, "prismatic", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), {"start": 0.0, "end": 0.1},
                        tuple(map(tuple, T)))
    parts = (PartResult(0, "static", 10), PartResult(1, "dynamic_1", 5))
    return ArticulationResult("start", parts, (joint,), evidence={"k": np.float64(1.5)}, source="test")


def _written(tmp_path, **change) -> str:
    """A result folder whose result.json has the keys in ``change`` replaced (None: removed)."""
    save_result(_result(), str(tmp_path))
    path = os.path.join(tmp_path, "result.json")
    with open(path) as f:
        d = json.load(f)
    for k, v in change.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    with open(path, "w") as f:
        json.dump(d, f)
    return str(tmp_path)


def test_round_trip_keeps_the_current_version(tmp_path):
    r = load_result(_written(tmp_path))
    assert r.version == RESULT_VERSION
    assert r.joints[0].state_values == {"start": 0.0, "end": 0.1}
    assert r.evidence == {"k": 1.5} and r.parts[1].num_surfels == 5


@pytest.mark.parametrize("version,words", [
    (None, ["no result version", "missing"]),
    (RESULT_VERSION + 1, [f"version {RESULT_VERSION + 1} is newer", "Upgrade gear-twin"]),
    ("1", ["unknown result version '1'"]),
    (0, ["unknown result version 0"]),
    (True, ["unknown result version True"]),
])
def test_a_version_this_code_cannot_read_is_refused(tmp_path, version, words):
    rdir = _written(tmp_path, version=version)
    with pytest.raises(ValueError) as e:
        load_result(rdir)
    msg = str(e.value)
    assert os.path.join(rdir, "result.json") in msg  # where
    assert f"reads result versions 1, {RESULT_VERSION}" in msg  # what this code reads
    assert "gear-twin reconstruct" in msg  # what to do
    for w in words:  # what was found
        assert w in msg


def test_from_json_checks_the_version_itself():
    d = _result().to_json()
    assert ArticulationResult.from_json(d).version == RESULT_VERSION
    with pytest.raises(ValueError, match="newer than this code"):
        ArticulationResult.from_json({**d, "version": RESULT_VERSION + 5}, "mine.json")
    assert check_version(d) == RESULT_VERSION


def test_a_version_1_result_reads_without_handles_or_closed_state(tmp_path):
    d = _result().to_json()
    d["version"] = 1
    del d["handles"]
    for j in d["joints"]:
        del j["closed_state"]
    r = ArticulationResult.from_json(d)
    assert r.version == 1 and r.handles == () and r.joints[0].closed_state is None
