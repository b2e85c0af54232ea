"""End to end on a small synthesized cabinet_door (low resolution, few iterations): the pipeline finds
one revolute joint whose axis is within 2° of ground truth (read here, in the test only), writes a
loadable result with part meshes for both states and a selection record."""
import os

import numpy as np
import pytest


@pytest.fixture(scope="module")
def cabinet(tmp_path_factory):
    from sim_checks.synth import SynthSettings, synthesize

    out = str(tmp_path_factory.mktemp("rec") / "cabinet_door")
    synthesize("cabinet_door", out, SynthSettings(views=16, test_views=2, res=96, seed=0))
    return out


def test_cabinet_door_end_to_end(cabinet, tmp_path):
    from gear.io import load_scene
    from gear.io.gt import load_gt
    from gear.io.result import load_result, save_result
    from gear.reconstruct import pipeline_settings, reconstruct

    fast = {"recon": {"iterations": 40}, "em": {"iterations": 30, "alternate_every": 10, "classify_at": 10,
                                                "resolution_scale": 1.0, "test_views": 2},
            "mesh": {"voxel_frac": 0.012, "sdf_trunc_frac": 0.04, "max_views": 6, "resolution_scale": 1.0}}
    settings = pipeline_settings("fast", fast, seed=0)
    result, meshes = reconstruct(load_scene(cabinet), settings, out_dir=str(tmp_path))
    save_result(result, str(tmp_path), meshes)
    back = load_result(str(tmp_path))
    assert len(back.joints) == 1 and back.joints[0].type == "revolute"
    gt = load_gt(cabinet).joints[0]
    cos = abs(float(np.dot(back.joints[0].axis, gt.axis)) / np.linalg.norm(gt.axis))
    assert np.degrees(np.arccos(min(1.0, cos))) < 2.0
    assert back.region_source == "builtin" and any("built-in" in d for d in back.degraded)
    assert back.selection["criterion"].startswith("held-out") and back.selection["checkpoints"]
    assert back.settings["em"]["iterations"] == 30 and "em" in back.timings
    for state in ("start", "end"):
        for p in back.parts:
            assert os.path.isfile(os.path.join(str(tmp_path), p.meshes[state]))
    assert os.listdir(os.path.join(str(tmp_path), "renders"))
