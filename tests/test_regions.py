"""Region proposals and the seed's region aggregation (sim(u,k) = Σ S^u ⊙ M^k, prismatic boost γ)."""
import numpy as np
import torch

from gear.em.regions import (aggregate_regions, builtin_regions, compact_regions, depth_edges, mask_cross_entropy,
                             propose_regions)


def _two_panels(h=48, w=64):
    """Left panel near (depth 1), right panel far (depth 1.5), same colour; background top rows."""
    rgb = np.full((h, w, 3), 0.5, np.float32)
    depth = np.where(np.arange(w)[None, :] < w // 2, 1.0, 1.5).astype(np.float32) * np.ones((h, 1), np.float32)
    alpha = np.ones((h, w), np.float32)
    alpha[:4] = 0
    depth[:4] = 0
    return rgb, depth, alpha


def test_depth_edges_are_relative():
    _, d, _ = _two_panels()
    e1 = depth_edges(d, 0.03)
    e2 = depth_edges(d * 100.0, 0.03)  # same scene in centimetres: same edges
    assert np.array_equal(e1, e2)
    assert e1[10, 31] and e1[10, 32] and not e1[10, 10]


def test_builtin_regions_split_at_depth_discontinuity():
    rgb, d, a = _two_panels()
    reg = builtin_regions(rgb, d, a)
    assert (reg[:4] == -1).all()  # background has no region
    left, right = set(np.unique(reg[10:, :30])) - {-1}, set(np.unique(reg[10:, 34:])) - {-1}
    assert left and right and not (left & right)  # uniform colour, yet split by the depth jump


def test_propose_regions_prefers_scene_maps_and_records_source():
    rgb, d, a = _two_panels()
    scene = np.zeros((1,) + d.shape, np.int32)
    scene[0, :, 20:] = 7
    rp = propose_regions(rgb[None], d[None], a[None], scene)
    assert rp.source == "scene" and (rp.maps[0, :4] == -1).all() and rp.maps[0, 10, 25] == 7
    rp2 = propose_regions(rgb[None], d[None], a[None], None, sam_checkpoint="/nonexistent/sam.pth")
    assert rp2.source == "builtin" and rp2.notes  # SAM unavailable: degraded, recorded, not silent


def test_aggregation_assigns_each_region_to_its_best_part_with_prismatic_boost():
    h, w = 8, 12
    regions = np.full((h, w), -1)
    regions[:, :4], regions[:, 4:8], regions[:, 8:] = 0, 1, 2
    masks = torch.zeros(3, h, w)
    masks[0, :, :4] = 1.0  # region 0 -> static
    masks[1, :, 4:8] = 0.9  # region 1 -> part 1
    masks[0, :, 4:8] = 0.1
    masks[0, :, 8:] = 0.6  # region 2: static wins without boost...
    masks[2, :, 8:] = 0.4
    comp = compact_regions(regions)
    F = aggregate_regions(comp, masks, torch.ones(3))
    assert (F[:, :4] == 0).all() and (F[:, 4:8] == 1).all() and (F[:, 8:] == 0).all()
    F2 = aggregate_regions(comp, masks, torch.tensor([1.0, 1.0, 4.0]))  # ...but part 2 is prismatic: γ = 4
    assert (F2[:, 8:] == 2).all() and (F2[:, 4:8] == 1).all()


def test_cross_entropy_rewards_agreement():
    target = torch.zeros(4, 4, dtype=torch.long)
    target[:, 2:] = 1
    target[0, 0] = -1  # ignored
    good = torch.stack([(target == 0).float(), (target == 1).float()]) * 0.98 + 0.01
    bad = good.flip(0)
    assert float(mask_cross_entropy(good, target)) < 0.05 < float(mask_cross_entropy(bad, target))
