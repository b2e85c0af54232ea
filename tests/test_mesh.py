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


def _sphere_cameras(n: int, radius: float, size: int, seed: int = 0):
    """n OpenCV cameras at random directions on a sphere, looking at the origin."""
    from gear.io.types import Camera

    rng = np.random.default_rng(seed)
    cams = []
    for _ in range(n):
        eye = rng.normal(size=3)
        eye *= radius / np.linalg.norm(eye)
        z = -eye / radius
        x = np.cross(z, [0, 0, 1.0] if abs(z[2]) < 0.95 else [0, 1.0, 0])
        x /= np.linalg.norm(x)
        c2w = np.eye(4)
        c2w[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        c2w[:3, 3] = eye
        cams.append(Camera(size, size, 1.1 * size, 1.1 * size, size / 2, size / 2, c2w))
    return cams


def test_a_panel_thinner_than_the_truncation_keeps_its_thickness():
    """Views of a panel's far side must not thicken it: the symmetric TSDF does (about truncation −
    thickness on each face), the free-space-first one keeps each face within a fifth of a voxel."""
    from _surfel_helpers import depth_maps_of
    from gear.mesh.tsdf import fuse_depth

    t = 0.025
    panel = trimesh.creation.box(extents=[0.6, t, 0.5])
    cams = _sphere_cameras(32, 1.4, 128)
    depths = list(depth_maps_of([panel], cams))
    colors = [np.full(d.shape + (3,), 0.5) for d in depths]
    voxel, trunc = 0.0105, 0.044  # truncation 1.8 x the thickness, as in the fast preset on a metre-sized cabinet

    def faces(behind):
        f = fuse_depth(depths, colors, cams, panel.bounds, voxel, trunc, 8_000_000, behind)
        v = f.vertices[(np.abs(f.vertices[:, 0]) < 0.2) & (np.abs(f.vertices[:, 2]) < 0.15)]
        return v[v[:, 1] > 0, 1].mean(), -v[v[:, 1] < 0, 1].mean(), trimesh.Trimesh(f.vertices, f.faces)

    front, back, _ = faces(None)
    assert front > t / 2 + 0.1 * voxel and back > t / 2 + 0.1 * voxel, (front, back)  # the symmetric TSDF thickens
    front, back, mesh = faces(2 * voxel)
    assert abs(front - t / 2) < 0.2 * voxel and abs(back - t / 2) < 0.2 * voxel, (front, back)
    assert abs(mesh.volume / panel.volume - 1) < 0.15, mesh.volume / panel.volume  # outward faces, no hollow


def test_a_solid_block_stays_solid():
    """A block many truncations thick fuses to its own volume with outward normals (the inside, which no
    view sees as free, keeps its deep writes)."""
    from _surfel_helpers import depth_maps_of
    from gear.mesh.tsdf import fuse_depth

    block = trimesh.creation.box(extents=[0.4, 0.3, 0.35])
    cams = _sphere_cameras(24, 1.4, 96, seed=1)
    depths = list(depth_maps_of([block], cams))
    f = fuse_depth(depths, [np.full(d.shape + (3,), 0.5) for d in depths], cams, block.bounds, 0.01, 0.03,
                   8_000_000, 0.02)
    mesh = trimesh.Trimesh(f.vertices, f.faces)
    assert abs(mesh.volume / block.volume - 1) < 0.1, mesh.volume / block.volume
    assert len(mesh.split(only_watertight=False)) == 1
