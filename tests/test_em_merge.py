"""gear.em.merge: adjacent parts with the same motion become one; different or separate parts stay."""
import numpy as np
import torch

from gear.em.dualquat import dq_from_matrix
from gear.em.merge import duplicate_pairs, merge_duplicates, motion_gap
from gear.em.state import EMState


def _rot_z(deg: float, pivot=(0.0, 0.0, 0.0)) -> np.ndarray:
    a = np.radians(deg)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    p = np.asarray(pivot)
    T[:3, 3] = p - T[:3, :3] @ p
    return T


def _scene(scale: float):
    """Static slab plus two lid halves side by side (touching) and a far third piece, in metres x scale."""
    rng = np.random.default_rng(0)
    static = rng.uniform([-1, -1, -0.1], [1, 1, 0.0], (400, 3))
    a = rng.uniform([-1, 0, 0], [0, 1, 0.05], (300, 3))
    b = rng.uniform([0, 0, 0], [1, 1, 0.05], (300, 3))
    c = rng.uniform([3, 3, 0], [4, 4, 0.05], (300, 3))
    means = scale * np.concatenate([static, a, b, c])
    labels = np.repeat([0, 1, 2, 3], [400, 300, 300, 300])
    return means, labels


def _logits(labels, k1):
    return torch.nn.functional.one_hot(torch.from_numpy(labels), k1).float() * 4.0


def test_motion_gap_is_rms_displacement():
    pts = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    T = np.eye(4)
    T[:3, 3] = [0.3, 0, 0]
    assert abs(motion_gap(pts, T, np.eye(4)) - 0.3) < 1e-12


def test_same_motion_adjacent_parts_merge_at_any_scale():
    for scale in (0.3, 1.0, 4.0):
        means, labels = _scene(scale)
        T = np.stack([np.eye(4), _rot_z(40.0), _rot_z(40.2), _rot_z(40.0)])
        T[:, :3, 3] *= 1.0  # pivot at the origin: translation-free at every scale
        dqs = dq_from_matrix(torch.from_numpy(T)).float()
        diag = float(np.linalg.norm(means.max(0) - means.min(0)))
        pairs = duplicate_pairs(means, labels, T, diag, 0.01, 0.2 * scale)
        assert [(p["a"], p["b"]) for p in pairs] == [(1, 2)]  # 3 moves alike but is far away
        out, merges = merge_duplicates(means, EMState(_logits(labels, 4), dqs, (None,) * 4, []), diag, 0.01,
                                       0.2 * scale)
        assert len(merges) == 1 and out.dqs.shape == (3, 8) and out.logits.shape == (len(means), 3)
        new = out.labels.numpy()
        assert set(new[labels == 1]) == set(new[labels == 2]) and len(set(new[labels == 3])) == 1
        assert new[labels == 3][0] != new[labels == 1][0] and (new[labels == 0] == 0).all()


def test_different_motions_stay_apart():
    means, labels = _scene(1.0)
    T = np.stack([np.eye(4), _rot_z(40.0), _rot_z(50.0), _rot_z(40.0)])
    dqs = dq_from_matrix(torch.from_numpy(T)).float()
    state = EMState(_logits(labels, 4), dqs, (None, "r", "r", "r"), [0.0, 40.0, 50.0, 40.0])
    out, merges = merge_duplicates(means, state, 5.0, 0.01, 0.2)
    assert merges == [] and out.dqs.shape == (4, 8) and out.types == (None, "r", "r", "r")


def test_depth_evidence_merges_a_spun_piece_but_never_a_far_one():
    """A piece whose own motion differs (a round porthole spun by ICP) is merged when the depth says the
    bigger neighbour's motion explains it; the separate far piece is never asked about."""
    means, labels = _scene(1.0)
    T = np.stack([np.eye(4), _rot_z(40.0), _rot_z(75.0), _rot_z(75.0)])
    asked = []

    def explains(big, small, transforms, lab):
        asked.append((big, small))
        return (big, small) == (1, 2) and (lab == small).sum() == 300

    pairs = duplicate_pairs(means, labels, T, 5.0, 0.01, 0.2, explains)
    assert [(p["a"], p["b"], p["by"]) for p in pairs] == [(1, 2, "depth")]
    assert all(3 not in q for q in asked)
    dqs = dq_from_matrix(torch.from_numpy(T)).float()
    out, merges = merge_duplicates(means, EMState(_logits(labels, 4), dqs, (None,) * 4, []), 5.0, 0.01, 0.2, explains)
    assert [(m["kept"], m["removed"], m["by"]) for m in merges] == [(1, 2, "depth")] and out.dqs.shape == (3, 8)


def _plane_points(y: float, n: int, step: float, z0: float = 0.0):
    """Points [n*n, 3] on the plane y = const (x, z from 0 / z0), normals facing -y."""
    g = (np.arange(n) + 0.5) * step
    X, Z = np.meshgrid(g, z0 + g, indexing="ij")
    p = np.stack([X.ravel(), np.full(X.size, y), Z.ravel()], 1)
    return p, np.tile([0.0, -1.0, 0.0], (len(p), 1))


def test_depth_says_nothing_when_the_small_part_own_motion_barely_fits():
    """Two neighbouring drawers slide along y; the small one's motion is 1 cm short, so its front lands on
    nothing but a few stray points, which the big one's (7 cm farther) motion lands as well. That is no
    evidence that the big motion explains the small part: no depth merge. Its own motion a fit: merged."""
    from scipy.spatial import cKDTree

    from gear.em.icp import DepthCloud
    from gear.em.merge import depth_explains
    from gear.em.settings import EMSettings

    step, scale = 0.002, 1.0  # match radius: 3 x the spacing = 6 mm
    front, front_n = _plane_points(-0.30, 40, step)  # the small part's front, canonical (pulled)
    stray, stray_n = _plane_points(-0.30, 4, step, z0=0.25)  # a strip that lands on a surface under both motions
    src_p, src_n = np.concatenate([front, stray]), np.concatenate([front_n, stray_n])
    surf = np.arange(len(src_p))
    labels = np.full(len(src_p), 2)

    def slide(d):
        T = np.eye(4)
        T[1, 3] = d
        return T

    closed, closed_n = _plane_points(0.0, 40, step)  # the front closed (slid 0.30)
    strip = np.concatenate([stray + [0, d, 0] for d in (0.29, 0.36)])  # the strip's landing spots
    pts = np.concatenate([closed, strip])
    nrm = np.concatenate([closed_n, np.tile([0.0, -1.0, 0.0], (len(strip), 1))])
    s = EMSettings()
    explains = depth_explains(DepthCloud(pts, nrm, cKDTree(pts), step), (src_p, src_n, surf), scale, s)
    short = np.stack([np.eye(4), slide(0.36), slide(0.29)])  # [static, big, small]
    assert not explains(1, 2, short, labels)
    right = np.stack([np.eye(4), slide(0.30), slide(0.30)])  # the small part's own motion fits: depth can tell
    assert explains(1, 2, right, labels)
