"""gear.init.parallel: one dynamic component read as several bodies sliding along one axis."""
from __future__ import annotations

import numpy as np
import pytest

from gear.init import parallel


def _bowl(T: int, best: int, depth: float, floor: float = 0.3) -> np.ndarray:
    """[T] a column's cost over T lengths: ``floor`` everywhere, ``floor - depth`` at length ``best``."""
    c = np.full(T, floor)
    c[best] -= depth
    return c


def test_choose_lengths_finds_one_length_per_body():
    T = 30
    # three bodies of 10 columns, 5 voxels each; each column's landing is supported at its body's length only
    Cc = np.stack([_bowl(T, b, 1.8) * 5 for b in (5, 12, 20) for _ in range(10)], axis=1)  # [T, 30]
    nv = np.full(30, 5)
    chosen, grp = parallel.choose_lengths(Cc, nv, min_gain=0.5, min_voxels=20, max_lengths=8, iters=5)
    assert sorted(chosen) == [5, 12, 20]
    assert [chosen[g] for g in grp] == [5] * 10 + [12] * 10 + [20] * 10


def test_choose_lengths_needs_a_saving_per_voxel():
    T = 30
    # the second body's columns save only 0.2 per voxel at their own length: not a body of their own
    Cc = np.stack([_bowl(T, 5, 1.8) * 5 for _ in range(10)] + [(_bowl(T, 12, 0.2) + 0.05 * (np.arange(T) == 5)) * 5
                                                            for _ in range(10)], axis=1)
    chosen, _ = parallel.choose_lengths(Cc, np.full(20, 5), min_gain=0.5, min_voxels=20, max_lengths=8, iters=5)
    assert chosen == [5]


def test_choose_lengths_one_voxel_apart_is_one_length():
    T = 30
    # one body whose landing is aliased onto two voxel layers: half its columns prefer 10, half 11
    Cc = np.stack([_bowl(T, 10 + (i % 2), 1.8) * 5 for i in range(20)], axis=1)
    chosen, _ = parallel.choose_lengths(Cc, np.full(20, 5), min_gain=0.5, min_voxels=20, max_lengths=8, iters=5,
                                        min_sep=2)
    assert len(chosen) == 1
    chosen, _ = parallel.choose_lengths(Cc, np.full(20, 5), min_gain=0.5, min_voxels=20, max_lengths=8, iters=5,
                                        min_sep=1)
    assert sorted(chosen) == [10, 11]


def test_untie_gives_tied_columns_the_nearest_decided_length():
    # columns 0..9 along a row; 0-3 decided for length 0, 6-9 for length 1, 4 and 5 tie
    Cm = np.zeros((2, 10))
    Cm[1, :4] = 1.0
    Cm[0, 6:] = 1.0
    cells = np.stack([np.arange(10), np.zeros(10, dtype=int)], axis=1)
    grp = parallel.untie(Cm, cells)
    assert grp.tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1]


def test_join_indifferent_keeps_bodies_that_earn_their_length():
    # a row of voxels: body 0 (x 0-9) and body 1 (x 10-19) touch; body 2 (x 20-24) touches body 1
    idx = np.stack([np.arange(25), np.zeros(25, int), np.zeros(25, int)], axis=1)
    body = np.array([0] * 10 + [1] * 10 + [2] * 5)
    eff = np.full((3, 25), 0.3)  # lengths 0, 1, 2
    eff[0, :10] = -1.5  # body 0 lands supported only at its length 0
    eff[1, 10:20] = -1.5  # body 1 only at length 1
    # body 2 (length 2) is indifferent: its voxels cost the same under every length
    out, length = parallel.join_indifferent(idx, body, np.array([0, 1, 2]), eff, min_gain=0.5)
    assert out.tolist() == [0] * 10 + [1] * 15
    assert length.tolist() == [0, 1]


def test_bodies_cut_a_length_group_into_connected_pieces():
    # two separate blocks of the same length and one block of another, between them
    idx = np.array([[x, 0, 0] for x in range(15)])
    group = np.array([0] * 5 + [1] * 5 + [0] * 5)
    body = parallel.bodies(idx, group, min_voxels=3)
    assert len(np.unique(body)) == 3
    assert len(np.unique(body[:5])) == 1 and len(np.unique(body[10:])) == 1 and body[0] != body[10]
    # pieces under min_voxels join the nearest larger piece
    body = parallel.bodies(idx, np.array([0] * 7 + [1] + [0] * 7), min_voxels=3)
    assert len(np.unique(body)) == 2


def test_columns_are_cells_normal_to_the_axis():
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.2, 0.0, 0.0], [0.0, 0.3, 0.2]])
    col, cells = parallel.columns(pts, np.array([0.0, 1.0, 0.0]), 0.1)
    assert col[0] == col[1] and len({col[0], col[2], col[3]}) == 3
    assert cells.shape == (3, 2)


@pytest.mark.parametrize("turn", [True, False])
def test_a_door_in_one_component_with_a_pulled_drawer_turns(tmp_path, turn):
    """A random 3-unit counter (dev seed 5: a drawer pulled 0.19 beside a door opened 63°, one dynamic
    component, and another door): the parallel-slide reading cuts the component into a slide and a second
    'slide' that is the door; searched again on its own, that body turns. Without it the door is a slide.
    The edge turns are off here: they find this door in the component's own search."""
    from benchgen.families import make_random
    from benchgen.synth import SynthSettings, synthesize
    from gear_twin.bench.init import run_init, score_init

    out = str(tmp_path / "counter-5")
    synthesize(make_random(5, family="counter"), out, SynthSettings(seed=5))
    from gear_twin.build import pipeline_settings
    from gear_twin.config import parse_set

    # without the edge turns (gear.init.hypotheses.edge_turns), which find this door before the reading
    s = pipeline_settings("fast", parse_set([f"init.parallel.turn_bodies={str(turn).lower()}",
                                             "init.search.edge_turns=0"])).init
    init, _ = run_init(out, s)
    sc = score_init(init, out)
    types = sorted(init.joint_types)
    if turn:
        assert types == ["prismatic", "revolute", "revolute"], init.evidence["decisions"]
        assert all(j["status"] == "matched" and j["axis_ang"] <= 2.0 for j in sc["joints"]), sc["joints"]
        assert any(d.get("sources") == ["parallel-slide", "parallel-turn"] for d in init.evidence["decisions"])
    else:
        assert types == ["prismatic", "prismatic", "revolute"], init.evidence["decisions"]
