"""gear.em.icp.point_residuals / gear.em.estep.geometric_relabel: the geometric E-step evidence. A panel's
hidden back face, moved back by a neighbour's slightly smaller opening, lands on its own seen front; only
the normals tell that this is no support (at any scale)."""
import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from gear.em.estep import geometric_relabel
from gear.em.icp import DepthCloud, point_residuals
from gear.em.settings import EMSettings


def _about_hinge(angle_deg: float, hinge: np.ndarray) -> np.ndarray:
    """[4, 4] rotation by ``angle_deg`` about the vertical line through ``hinge`` [3]."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", angle_deg, degrees=True).as_matrix()
    T[:3, 3] = hinge - T[:3, :3] @ hinge
    return T


def _faces(scale: float, step: float = 0.005):
    """A closed door (x in [0, 0.6], z in [0, 0.6], 3 cm thick, hinge on its x = 0.6 front edge), times
    ``scale``: its front face (y = -t, facing -y) and its back face (y = 0, facing the carcass, +y)."""
    x, z = np.meshgrid(np.arange(0.0, 0.6, step), np.arange(0.0, 0.6, step))
    back = np.stack([x.ravel(), np.zeros(x.size), z.ravel()], 1) * scale
    front = back + [0.0, -0.03 * scale, 0.0]
    return front, back, np.array([0.6, -0.03, 0.0]) * scale


@pytest.mark.parametrize("scale", [0.3, 1.0, 3.0])
def test_a_back_face_moved_short_of_closed_is_no_support_for_the_smaller_opening(scale):
    """Canonical state: the door open 88 degrees. The other state sees only the closed door's front. Part 1
    (the door's own motion) puts the open door's front on that front; part 2 (a neighbour opening 77
    degrees) puts a strip of its back face a few millimetres from it, facing the other way."""
    front, back, hinge = _faces(scale)
    cloud = DepthCloud(front, np.tile([0.0, -1.0, 0.0], (len(front), 1)), cKDTree(front), 0.005 * scale)
    opened = _about_hinge(88.0, hinge)
    means = np.concatenate([front, back]) @ opened[:3, :3].T + opened[:3, 3]  # [N, 3] canonical (open)
    normals = np.concatenate([np.tile([0.0, -1.0, 0.0], (len(front), 1)),
                              np.tile([0.0, 1.0, 0.0], (len(back), 1))]) @ opened[:3, :3].T
    transforms = np.stack([np.eye(4), np.linalg.inv(opened), np.linalg.inv(_about_hinge(77.0, hinge))])
    radius = 0.01 * scale
    is_back = np.arange(len(means)) >= len(front)
    plain = point_residuals(means, transforms, cloud, radius)
    assert (plain[is_back, 2] < 0.5 * radius).sum() > 50  # the trap: the back face near the front
    faced = point_residuals(means, transforms, cloud, radius, normals)
    assert (faced[is_back] >= radius).all()  # hidden when closed: no motion shows it
    assert (faced[~is_back, 1] < 1e-6 * scale).all()  # the front keeps its support
    labels = np.ones(len(means), dtype=np.int64)
    s = EMSettings()
    moved, changed = geometric_relabel(means, labels, transforms, cloud, scale, s)
    assert (moved[is_back] == 2).sum() > 50 and (moved[~is_back] == 1).all()  # back-face strip taken by part 2
    kept, changed = geometric_relabel(means, labels, transforms, cloud, scale, s, normals)
    assert changed == 0 and (kept == 1).all()
