"""Pure comparisons: rigid-motion errors, kinematic chains, silhouettes, depth, side-by-side images.

Conventions: a *motion* is a [4, 4] world-frame rigid transform mapping a link from one configuration
to another (``X_b @ inv(X_a)`` for link poses X); it does not depend on where a simulator puts the link
frame, so MJCF bodies, URDF links and reconstructed parts compare directly. Rotation error = angle of
``M_sim @ inv(M_ref)`` in degrees; translation error = how far that error transform moves the link's
centre (scene units).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from gear.maths import joint_transform, rotation_angle


@dataclass(frozen=True)
class RefJoint:
    """One joint of the expected kinematics, world frame at q = 0 (as twin.model.Joint, by link name)."""

    name: str
    """Joint name (the same in MJCF and URDF)."""
    type: str
    """'revolute' or 'prismatic'."""
    parent: str
    """Parent link name ('' = world / base)."""
    child: str
    """Child link name."""
    axis: np.ndarray
    """[3] unit axis, world frame at q = 0."""
    origin: np.ndarray
    """[3] point on the axis, world frame at q = 0."""
    limits: tuple[float, float] = (-np.inf, np.inf)
    """Declared (lower, upper) range."""
    values: dict[str, float] = field(default_factory=dict)
    """Joint value per observed state (radians / scene units)."""


def inv(T: np.ndarray) -> np.ndarray:
    """[4, 4] rigid inverse."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def pose(pos, quat_wxyz) -> np.ndarray:
    """[4, 4] from a position [3] and a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64) / np.linalg.norm(quat_wxyz)
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = pos
    return T


def chain_motions(joints: list[RefJoint], q: dict[str, float]) -> dict[str, np.ndarray]:
    """Link name -> [4, 4] world motion from q = 0 to joint values ``q``, composed down the tree."""
    by_child = {j.child: j for j in joints}
    out: dict[str, np.ndarray] = {}

    def resolve(link: str, depth: int = 0) -> np.ndarray:
        if link not in by_child:
            return np.eye(4)
        if depth > len(joints):
            raise ValueError(f"kinematic loop at link {link!r}")
        if link not in out:
            j = by_child[link]
            out[link] = resolve(j.parent, depth + 1) @ joint_transform(j.type, j.axis, j.origin, q.get(j.name, 0.0))
        return out[link]

    for j in joints:
        resolve(j.child)
    return out


def motion_between(X_a: np.ndarray, X_b: np.ndarray) -> np.ndarray:
    """World motion taking a link from pose X_a to pose X_b."""
    return X_b @ inv(X_a)


def motion_error(M: np.ndarray, M_ref: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
    """(rotation error deg, translation error scene units) between two world motions of a link whose
    centre (in the common start configuration) is ``centre`` [3]."""
    E = M @ inv(M_ref)
    p = M_ref[:3, :3] @ centre + M_ref[:3, 3]  # where the reference puts the centre
    return float(np.degrees(rotation_angle(E))), float(np.linalg.norm(E[:3, :3] @ p + E[:3, 3] - p))


def screw_pitch(M: np.ndarray) -> float:
    """Translation of motion M along its own rotation axis (scene units; 0 for a pure rotation about a line
    or a pure translation). A revolute joint cannot reproduce it."""
    R = M[:3, :3]
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.linalg.norm(w) < 1e-9:
        return 0.0
    return float(M[:3, 3] @ (w / np.linalg.norm(w)))


def silhouette_iou(a: np.ndarray, b: np.ndarray, thresh: float = 0.5) -> float:
    """IoU of two [H, W] foregrounds (alpha > thresh). Both empty -> 1."""
    A, B = a > thresh, b > thresh
    union = np.logical_or(A, B).sum()
    return 1.0 if union == 0 else float(np.logical_and(A, B).sum() / union)


def depth_edges(d_sim: np.ndarray, a_sim: np.ndarray, radius: int, slope: float, focal: float,
                thresh: float = 0.5) -> np.ndarray:
    """[H, W] bool: simulated foreground pixels within ``radius`` px of a depth discontinuity or of the
    silhouette's border (background counts as infinitely far). A discontinuity is a depth range inside the
    (2 radius + 1)² window above ``slope`` × the window's width in scene units at that depth (z 2r / f):
    surfaces steeper than atan(slope) to the image plane count as edges too."""
    if radius <= 0:
        return np.zeros(d_sim.shape, bool)
    fg = a_sim > thresh
    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    far = np.where(fg, d_sim, 1e30).astype(np.float32)  # background: far beyond any jump
    hi = cv2.dilate(far, k, borderType=cv2.BORDER_REPLICATE)  # window max (1e30 next to background)
    lo = cv2.erode(far, k, borderType=cv2.BORDER_REPLICATE)  # window min
    return fg & ~((hi - lo) <= slope * 2 * radius * lo / focal)


def depth_mae(d_obs: np.ndarray, d_sim: np.ndarray, a_sim: np.ndarray, thresh: float = 0.5,
              skip: np.ndarray | None = None) -> tuple[float, int]:
    """(mean |d_sim - d_obs|, pixel count) over pixels measured in both: observed depth > 0 and simulated
    foreground, minus ``skip`` ([H, W] bool, e.g. ``depth_edges``). [H, W] each; NaN when no pixel overlaps."""
    m = (d_obs > 0) & (a_sim > thresh) & (d_sim > 0)
    if skip is not None:
        m &= ~skip
    n = int(m.sum())
    return (float(np.abs(d_sim[m] - d_obs[m]).mean()) if n else float("nan")), n


def disagreement_region(a_obs: np.ndarray, d_obs: np.ndarray, a_sim: np.ndarray, d_sim: np.ndarray,
                        depth_tol: float, open_px: int = 1, thresh: float = 0.5) -> float:
    """The largest connected region where the render and the capture disagree, as a share of the union of
    both foregrounds ([H, W] each; 0 when neither sees the object).

    A pixel disagrees when one side sees the object and the other does not, or when both do, both have depth
    and the depths differ by more than ``depth_tol`` (scene units). A morphological opening of radius
    ``open_px`` first removes the one- and two-pixel seams along silhouettes and depth edges, which a
    sub-pixel camera or mesh error leaves everywhere. Means over the whole view dilute a part that is in the
    wrong place (a drawer left shut in the render while the capture shows it open); one connected region
    does not."""
    A, B = a_obs > thresh, a_sim > thresh
    union = int((A | B).sum())
    if union == 0:
        return 0.0
    both = A & B & (d_obs > 0) & (d_sim > 0)
    wrong = ((A ^ B) | (both & (np.abs(d_sim - d_obs) > depth_tol))).astype(np.uint8)
    if open_px > 0:
        wrong = cv2.morphologyEx(wrong, cv2.MORPH_OPEN, np.ones((2 * open_px + 1,) * 2, np.uint8))
    n, _, stats, _ = cv2.connectedComponentsWithStats(wrong, connectivity=8)
    return float(stats[1:, cv2.CC_STAT_AREA].max()) / union if n > 1 else 0.0


def error_map(a_obs: np.ndarray, a_sim: np.ndarray, d_obs: np.ndarray, d_sim: np.ndarray,
              depth_scale: float, thresh: float = 0.5) -> np.ndarray:
    """[H, W, 3] uint8 error visualisation: red = simulated only, blue = observed only, grey-to-yellow =
    depth error where both see the object (saturating at ``depth_scale`` scene units), black = background."""
    A, B = a_obs > thresh, a_sim > thresh
    out = np.zeros(a_obs.shape + (3,), dtype=np.float32)
    both = A & B
    e = np.clip(np.abs(d_sim - d_obs) / max(depth_scale, 1e-12), 0, 1) * (d_obs > 0)
    out[both] = np.stack([0.3 + 0.7 * e[both], 0.3 + 0.7 * e[both], 0.3 * (1 - e[both])], -1)
    out[B & ~A] = (1.0, 0.0, 0.0)
    out[A & ~B] = (0.0, 0.3, 1.0)
    return (out * 255).round().astype(np.uint8)


def side_by_side(obs_rgb: np.ndarray, obs_alpha: np.ndarray, sim_rgb: np.ndarray, sim_alpha: np.ndarray,
                 err: np.ndarray) -> np.ndarray:
    """[H, 3W + 2, 3] uint8: observed (on white) | simulated (on white) | error map, 1-px separators."""
    def on_white(rgb, alpha):
        a = np.clip(alpha, 0, 1)[..., None]
        return (np.clip(rgb, 0, 1) * a + (1 - a)) * 255

    h = obs_rgb.shape[0]
    sep = np.full((h, 1, 3), 128.0)
    img = np.concatenate([on_white(obs_rgb, obs_alpha), sep, on_white(sim_rgb, sim_alpha), sep,
                          err.astype(np.float32)], axis=1)
    return img.round().clip(0, 255).astype(np.uint8)


@dataclass(frozen=True)
class Run:
    """What a physics sanity run saw in either simulator, per joint (by name)."""

    finite: bool
    """No NaN / inf in qpos or qvel at any step."""
    max_speed: dict[str, float]
    """Largest |joint velocity| (rad/s or scene units/s)."""
    q_min: dict[str, float]
    """Smallest joint displacement reached."""
    q_max: dict[str, float]
    """Largest joint displacement reached."""
    warnings: tuple[str, ...]
    """Simulator warnings raised during the run."""
