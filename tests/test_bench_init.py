"""`gear-twin bench init` (gear_twin.bench.init): the coarse init alone, scored against gt/."""
from __future__ import annotations

import json
import os
from types import SimpleNamespace

import numpy as np
import pytest

from gear_twin.bench.init import bench_init, score_init
from gear_twin.bench.options import SuiteOptions


@pytest.fixture(scope="module")
def lid(tmp_path_factory):
    """A random laptop / box lid at low resolution (one revolute joint)."""
    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize

    out = str(tmp_path_factory.mktemp("bench_init") / "lid-0")
    synthesize(make_random(0, family="lid"), out, SynthSettings(views=16, test_views=0, res=96, seed=0))
    return out


def _gt_init(obj_dir: str, canonical: int, sign: float, amount_scale: float = 1.0):
    """A stand-in CoarseInit holding the true joints (motion reversed when the canonical state is 'end')."""
    from gear.io.gt import load_gt

    js = load_gt(obj_dir).joints
    return SimpleNamespace(canonical=canonical, num_parts=len(js), joint_types=tuple(j.type for j in js),
                           axes=[np.asarray(j.axis) for j in js], origins=[np.asarray(j.origin) for j in js],
                           amounts=[sign * amount_scale * j.motion for j in js])


def test_an_end_canonical_init_reads_its_motion_reversed(lid):
    assert score_init(_gt_init(lid, 0, 1.0), lid)["right"]
    assert score_init(_gt_init(lid, 1, -1.0), lid)["right"]
    wrong = score_init(_gt_init(lid, 1, 1.0), lid)  # same amount, wrong sense: twice the angle off
    assert not wrong["right"] and wrong["geo_rev_deg"] > 90.0


def test_a_missing_or_extra_part_or_a_short_motion_is_not_right(lid):
    init = _gt_init(lid, 0, 1.0)
    extra = SimpleNamespace(**vars(init))
    extra.num_parts, extra.joint_types = 2, init.joint_types + ("prismatic",)
    extra.axes, extra.origins, extra.amounts = init.axes * 2, init.origins * 2, init.amounts + [0.1]
    assert not score_init(extra, lid)["right"]
    assert not score_init(_gt_init(lid, 0, 1.0, amount_scale=0.8), lid)["right"]  # 20% short of a ~90° turn


def test_bench_init_finds_the_lid_and_writes_its_table(lid, tmp_path):
    out = str(tmp_path / "run")
    lines = []
    run = bench_init(SuiteOptions(objects=(lid,)), out, say=lines.append)
    row = run["rows"][0]
    assert row["parts_true"] == 1 and row["parts_found"] == 1 and row["right"], row
    assert run["summary"]["right_single"] == 100.0 and lines and "right yes" in lines[-1]
    with open(os.path.join(out, "init.json")) as f:
        assert json.load(f)["rows"][0]["name"] == "lid-0"
    assert "| lid-0 | 1/1 | rev | yes |" in open(os.path.join(out, "init.md")).read()
    with pytest.raises(ValueError, match="only init"):
        bench_init(SuiteOptions(objects=(lid,), sets=("em.iterations=3",)), out, say=lines.append)
