"""A panel that turned about its own face normal, read as the slide it may as well have been
(``gear.em.settings.SpinSettings``).

A rectangular panel turned half round about its face normal, through the middle of the path between its two
poses, lands exactly where the same panel slid along that path: with two states, the data cannot tell a
sliding door from that turn, and the coarse init may hand the EM either. Furniture slides its panels; a
panel spinning in its own plane by a large angle is a turntable or a dial, not a door. So a revolute part
whose axis is within ``normal_deg`` of its thinnest direction (the part is a panel: ``flatness``) and which
turned by at least ``min_angle_deg`` is refit as a translation (from the shift of its centroid, refined by
translation-only ICP), and the slide is kept when it fits the other state's depth about as well, point to
point (a slide in the panel's plane leaves point-to-plane residuals blind), and renders the held-out views
about as well. A handle off the panel's centre breaks the symmetry; then the slide, being the true motion,
fits better, or the turn fits better and stays.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gear.em.icp import DepthCloud, icp_refine, match_radius, point_residuals
from gear.maths import rotation_angle


def panel_normal(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit thinnest direction [3], spread along it ÷ spread along the middle direction) of points [N, 3]."""
    x = points - points.mean(0)
    _, sv, vt = np.linalg.svd(x, full_matrices=False)
    return vt[2], float(sv[2] / max(sv[1], 1e-12))


def slide_for_spin(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, scale: float, s,
                   radii: tuple[float, ...]) -> tuple[np.ndarray | None, dict]:
    """(the slide [4, 4] that replaces the turn ``T`` [4, 4] of the part's depth points ``src`` [M, 3] with
    normals ``src_n`` [M, 3], or None; the record). ``s``: ``SpinSettings``; ``radii``: the ICP's."""
    angle = rotation_angle(T)
    rec = {"angle_deg": round(float(np.degrees(angle)), 3)}
    if angle < np.radians(s.min_angle_deg):
        return None, {**rec, "decision": "small turn"}
    if len(src) < 20:
        return None, {**rec, "decision": "too few depth points"}
    normal, flat = panel_normal(src)
    axis = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    axis = axis / max(np.linalg.norm(axis), 1e-12)
    tilt = float(np.degrees(np.arccos(min(1.0, abs(float(axis @ normal))))))
    rec.update(flatness=round(flat, 4), axis_to_normal_deg=round(tilt, 3))
    if flat > s.flatness or tilt > s.normal_deg:
        return None, {**rec, "decision": "no panel spinning in its plane"}
    T0 = np.eye(4)
    T0[:3, 3] = (src @ T[:3, :3].T + T[:3, 3]).mean(0) - src.mean(0)  # the centroid's shift
    slide = icp_refine(src, src_n, cloud, T0, scale, radii, translation_only=True).transform
    radius = match_radius(cloud, s.radius, scale)
    cost = point_residuals(src, np.stack([T, slide]), cloud, radius, normals=src_n, point_to_point=True).mean(0)
    rec.update(cost_turn=round(float(cost[0]), 7), cost_slide=round(float(cost[1]), 7),
               slide=[round(float(v), 6) for v in slide[:3, 3]])
    if cost[1] > cost[0] * (1.0 + s.tolerance):
        return None, {**rec, "decision": "the turn fits better"}
    return slide, {**rec, "decision": "slide fits as well"}
