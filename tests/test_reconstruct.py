"""End to end on a small synthesized cabinet_door (low resolution, few iterations): the pipeline finds
one revolute joint whose axis is within 2° of ground truth (read here, in the test only), writes a
loadable result with part meshes for both states and a selection record."""
import os

import numpy as np
import pytest


@pytest.fixture(scope="module")
def cabinet(tmp_path_factory):
    from benchgen.synth import SynthSettings, synthesize

    out = str(tmp_path_factory.mktemp("rec") / "cabinet_door")
    synthesize("cabinet_door", out, SynthSettings(views=16, test_views=2, res=96, seed=0))
    return out


def test_cabinet_door_end_to_end(cabinet, tmp_path):
    from gear.io import load_scene
    from gear.io.gt import load_gt
    from gear.io.result import load_result, save_result
    from gear.reconstruct import reconstruct
    from gear_twin.build import pipeline_settings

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
    assert back.joints[0].closed_state == "start"  # the shut door, from the meshes
    (h,) = back.handles  # a grasp on the door, in the canonical frame (the low-res bar may be smeared flat)
    assert h.part == 1 and h.source in ("protrusion", "far_edge") and "dynamic_1" in back.evidence["handles"]
    for state in ("start", "end"):
        for p in back.parts:
            assert os.path.isfile(os.path.join(str(tmp_path), p.meshes[state]))
    assert os.listdir(os.path.join(str(tmp_path), "renders"))


def test_drawer_end_to_end_completes_the_hidden_box(tmp_path_factory, tmp_path):
    """A small drawer: one prismatic joint along the slide, and its mesh swept back into the carcass
    (the back of the box is hidden in both states): the fused surface covers under 3/4 of the GT box's
    depth (read here only), the completed mesh over 85% of it."""
    from gear.io import load_scene
    from gear.io.gt import load_gt
    from gear.reconstruct import reconstruct
    from gear_twin.build import pipeline_settings
    from benchgen.synth import SynthSettings, synthesize

    data = str(tmp_path_factory.mktemp("rec") / "drawer")
    # 128 px / 24 views: at 96 px / 16 views the coarse init adds a spurious 128-surfel hinge part
    synthesize("drawer", data, SynthSettings(views=24, test_views=2, res=128, seed=0))
    fast = {"recon": {"iterations": 40}, "em": {"iterations": 30, "alternate_every": 10, "classify_at": 10,
                                                "resolution_scale": 1.0, "test_views": 2},
            "mesh": {"voxel_frac": 0.012, "sdf_trunc_frac": 0.04, "max_views": 6, "resolution_scale": 1.0}}
    result, meshes = reconstruct(load_scene(data), pipeline_settings("fast", fast, seed=0), out_dir=str(tmp_path))
    gt = load_gt(data)
    assert len(result.joints) == 1 and result.joints[0].type == "prismatic"
    assert result.joints[0].closed_state == "start" and [h.part for h in result.handles] == [1]  # pushed in
    cos = abs(float(np.dot(result.joints[0].axis, gt.joints[0].axis)) / np.linalg.norm(gt.joints[0].axis))
    assert np.degrees(np.arccos(min(1.0, cos))) < 2.0
    sweeps = result.evidence["mesh_completion"]["dynamic_1"]
    assert max(s["length"] for s in sweeps) > 0 and min(s["length"] for s in sweeps) == 0.0
    import trimesh

    state = result.canonical_state
    gt_mesh = trimesh.load(os.path.join(data, gt.mesh_path(state, 1)), process=False)
    axis = np.asarray(result.joints[0].axis)
    extent = lambda v: float(np.ptp(np.asarray(v) @ axis))  # depth of the box along the slide
    # the fused surface alone covers the pulled-out part of the box; the sweep, nearly all of it
    assert sweeps[0]["seen_extent"] < 0.75 * extent(gt_mesh.vertices)
    assert extent(meshes[(1, state)].vertices) > 0.85 * extent(gt_mesh.vertices)


def test_three_drawer_stack_end_to_end(tmp_path_factory):
    """A small randomized chest of three drawers (dev seed 13, pulled 7, 16 and 23 cm: clearly different
    amounts, as the README asks of a capture) at 128 px: three slides, each matched to its true drawer with
    the axis within 1° and the pull within 5% (truth read here, in the test only)."""
    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize
    from gear.io import load_scene
    from gear.io.gt import load_gt
    from gear.metrics import JointMotion, match_joints
    from gear.reconstruct import reconstruct
    from gear_twin.build import pipeline_settings

    data = str(tmp_path_factory.mktemp("rec") / "drawers3")
    obj = make_random(13, "drawer_stack", drawers=3, columns=1, still_prob=0.0)
    synthesize(obj, data, SynthSettings(views=24, test_views=2, res=128, seed=13))
    fast = {"recon": {"iterations": 40}, "em": {"iterations": 30, "alternate_every": 10, "classify_at": 10,
                                                "resolution_scale": 1.0, "test_views": 2},
            "mesh": {"voxel_frac": 0.012, "sdf_trunc_frac": 0.04, "max_views": 6, "resolution_scale": 1.0}}
    result, _ = reconstruct(load_scene(data), pipeline_settings("fast", fast, seed=0))
    assert [j.type for j in result.joints] == ["prismatic"] * 3
    other = next(st for st in result.joints[0].state_values if st != result.canonical_state)
    pred = [JointMotion(j.type, np.array(j.axis), np.array(j.origin), j.state_values[other]) for j in result.joints]
    truth = [JointMotion(j.type, np.array(j.axis), np.array(j.origin), j.end - j.start) for j in load_gt(data).joints]
    for rec in match_joints(pred, truth):
        assert rec["status"] == "matched" and rec["axis_ang"] < 1.0
        p, g = abs(pred[rec["pred"]].motion), abs(truth[rec["gt"]].motion)
        assert abs(p - g) < 0.05 * g


def test_two_drawers_pulled_nearly_alike_are_two_parts(tmp_path_factory):
    """The same chest with its lower two drawers pulled 15 and 16 cm (1 cm apart: under a coarse-init
    voxel, so the init takes them as one part): the split along the joint (gear.em.split) makes them two,
    each pull within 3 mm (truth read here, in the test only)."""
    import dataclasses

    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize
    from gear.io import load_scene
    from gear.io.gt import load_gt
    from gear.metrics import JointMotion, match_joints
    from gear.reconstruct import reconstruct
    from gear_twin.build import pipeline_settings

    data = str(tmp_path_factory.mktemp("rec") / "drawers3_alike")
    obj = make_random(13, "drawer_stack", drawers=3, columns=1, still_prob=0.0)
    pulls = {"drawer_1_slide": 0.15, "drawer_2_slide": 0.16}
    obj = dataclasses.replace(obj, joints=tuple(
        dataclasses.replace(j, state_values={**j.state_values, "end": j.state_values["start"] + pulls[j.name]})
        if j.name in pulls else j for j in obj.joints))
    synthesize(obj, data, SynthSettings(views=24, test_views=2, res=128, seed=13))
    fast = {"recon": {"iterations": 40}, "em": {"iterations": 30, "alternate_every": 10, "classify_at": 10,
                                                "resolution_scale": 1.0, "test_views": 2},
            "mesh": {"voxel_frac": 0.012, "sdf_trunc_frac": 0.04, "max_views": 6, "resolution_scale": 1.0}}
    result, _ = reconstruct(load_scene(data), pipeline_settings("fast", fast, seed=0))
    assert [j.type for j in result.joints] == ["prismatic"] * 3, result.selection.get("split")
    assert any(r["split"] for r in result.selection["split"])
    other = next(st for st in result.joints[0].state_values if st != result.canonical_state)
    pred = [JointMotion(j.type, np.array(j.axis), np.array(j.origin), j.state_values[other]) for j in result.joints]
    truth = [JointMotion(j.type, np.array(j.axis), np.array(j.origin), j.end - j.start) for j in load_gt(data).joints]
    for rec in match_joints(pred, truth):
        assert rec["status"] == "matched" and rec["axis_ang"] < 1.0
        assert abs(abs(pred[rec["pred"]].motion) - abs(truth[rec["gt"]].motion)) < 0.003
