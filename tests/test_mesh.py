"""TSDF part meshes: fused surfaces lie on the known geometry (relative to its size), each part meshed
in both states with the rigid part motion, vertex colours carried, largest component kept."""
import numpy as np
import trimesh

from _surfel_helpers import ring_cameras, rotation_about, surfels_on_mesh
from gear.mesh.tsdf import MeshSettings, part_meshes


def test_two_part_meshes_lie_on_the_geometry_in_both_states():
    from gear.render import Surfels

    body = trimesh.creation.box(extents=[0.6, 0.4, 0.3])
    lid = trimesh.creation.box(extents=[0.3, 0.3, 0.04], transform=trimesh.transformations.translation_matrix([0, 0, 0.3]))
    g = Surfels.cat([surfels_on_mesh(body, 1500, color=[0.8, 0.2, 0.2]), surfels_on_mesh(lid, 500, color=[0.1, 0.3, 0.9])])
    labels = np.r_[np.zeros(1500, int), np.ones(500, int)]
    T = rotation_about([1.0, 0, 0], np.radians(40.0), [0, -0.15, 0.3])
    cams = ring_cameras([0, 0, 0.1], 1.4, 6, 56)
    diag = float(np.linalg.norm(body.extents))
    s = MeshSettings(voxel_frac=0.01, sdf_trunc_frac=0.03)
    out, notes = part_meshes(g, labels, np.stack([np.eye(4), T]), cams, cams[:4], diag, s)
    assert set(out) == {0, 1} and not notes
    for k, gt in ((0, body), (1, lid)):
        canon, other = out[k]
        d = np.abs(trimesh.proximity.signed_distance(gt, canon.vertices[::7]))
        assert np.mean(d) < 0.015 * diag and np.percentile(d, 95) < 0.05 * diag, (np.mean(d) / diag, np.percentile(d, 95) / diag)
        np.testing.assert_allclose(other.vertices, canon.vertices @ (T if k else np.eye(4))[:3, :3].T
                                   + (T if k else np.eye(4))[:3, 3], atol=1e-9)
        assert len(canon.split(only_watertight=False)) == 1  # largest component only
    cols = out[1][0].visual.vertex_colors[:, :3].mean(0) / 255.0
    assert cols[2] > cols[0] + 0.3  # the lid's blue survives fusion
