"""Shared helpers for EM / mesh tests: surfels sampled on a known mesh, cameras on a sphere."""
import numpy as np

from gear.maths import rotation_about_line
import torch


def surfels_on_mesh(mesh, n: int, seed: int = 0, color=None):
    """Surfels on the surface of a trimesh (normal = face normal), tangent scale from the spacing."""
    from gear.render import Surfels, rotmat_to_quat

    pts, fid = mesh.sample(n, return_index=True, seed=seed) if "seed" in mesh.sample.__code__.co_varnames else \
        mesh.sample(n, return_index=True)
    nrm = mesh.face_normals[fid]
    a = np.where(np.abs(nrm[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    tu = np.cross(nrm, a)
    tu /= np.linalg.norm(tu, axis=1, keepdims=True)
    tv = np.cross(nrm, tu)
    R = np.stack([tu, tv, nrm], axis=-1)  # columns
    q = rotmat_to_quat(torch.from_numpy(R))
    spacing = np.sqrt(mesh.area / n)
    cols = np.tile(np.asarray(color if color is not None else [0.6, 0.4, 0.2]), (n, 1)) if color is not None or True else None
    return Surfels(torch.from_numpy(pts).float(), q.float(), torch.full((n, 2), 0.8 * spacing),
                   torch.full((n,), 0.95), torch.from_numpy(cols).float())


def ring_cameras(center, radius: float, n: int, size: int, fov_deg: float = 50.0, elev_deg: float = 25.0):
    """n OpenCV cameras on a ring looking at ``center``."""
    from gear.io.types import Camera

    f = size / 2 / np.tan(np.radians(fov_deg) / 2)
    cams = []
    for i in range(n):
        az = 2 * np.pi * i / n
        el = np.radians(elev_deg if i % 2 == 0 else -elev_deg * 0.5)
        eye = np.asarray(center) + radius * np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        z = np.asarray(center) - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, [0, 0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        c2w = np.eye(4)
        c2w[:3, :3] = np.stack([x, y, z], axis=1)
        c2w[:3, 3] = eye
        cams.append(Camera(size, size, f, f, size / 2, size / 2, c2w))
    return cams


def textured_colors(points: np.ndarray, base) -> np.ndarray:
    """A deterministic stripy texture so photometric losses have something to hold on to."""
    s = 0.5 + 0.5 * np.sin(points @ np.array([23.0, 17.0, 29.0])) * np.cos(points @ np.array([-11.0, 31.0, 7.0]))
    return np.clip(np.asarray(base)[None] * (0.55 + 0.45 * s[:, None]), 0, 1)


def rotation_about(axis, angle, pivot):
    """[4, 4] turn by ``angle`` radians about the line (pivot, axis)."""
    return rotation_about_line(axis, pivot, angle)


def toy_cabinet(n_static=2500, n_door=1200, seed=0):
    """Open-front box + door panel hinged on its left edge. Returns (surfels, labels, hinge pivot, axis)."""
    import trimesh

    from gear.render import Surfels

    W, D, H, t = 0.6, 0.4, 0.7, 0.03
    panels = [trimesh.creation.box(extents=e, transform=trimesh.transformations.translation_matrix(c)) for e, c in [
        ([t, D, H], [-W / 2 + t / 2, 0, H / 2]), ([t, D, H], [W / 2 - t / 2, 0, H / 2]), ([W, t, H], [0, D / 2 - t / 2, H / 2]),
        ([W, D, t], [0, 0, t / 2]), ([W, D, t], [0, 0, H - t / 2])]]
    body = trimesh.util.concatenate(panels)
    door = trimesh.creation.box(extents=[W, t, H], transform=trimesh.transformations.translation_matrix([0, -D / 2 - t / 2 - 0.005, H / 2]))
    gs = surfels_on_mesh(body, n_static, seed=seed)
    gd = surfels_on_mesh(door, n_door, seed=seed + 1)
    g = Surfels.cat([gs, gd])
    cols = np.concatenate([textured_colors(gs.means.numpy(), [0.8, 0.7, 0.5]), textured_colors(gd.means.numpy(), [0.3, 0.5, 0.9])])
    from dataclasses import replace
    g = replace(g, colors=torch.from_numpy(cols).float())
    labels = np.concatenate([np.zeros(n_static, int), np.ones(n_door, int)])
    pivot = np.array([-W / 2, -D / 2 - t - 0.005, 0.0])
    return g, labels, pivot, np.array([0.0, 0.0, 1.0])


def render_views(surfels, cams):
    """Views of ``surfels`` rendered by our renderer (rgb un-premultiplied, depth where alpha > 0.5)."""
    from gear.io.types import Views
    from gear.render import render

    rgb, alpha, depth = [], [], []
    with torch.no_grad():
        for c in cams:
            o = render(surfels, c)
            a = o.alpha[..., 0].numpy()
            rgb.append(np.clip(o.rgb.numpy() / np.maximum(a[..., None], 1e-6), 0, 1))
            alpha.append((a > 0.5).astype(np.float32))
            depth.append(np.where(a > 0.5, o.depth[..., 0].numpy(), 0.0))
    return Views(tuple(cams), np.stack(rgb).astype(np.float32), np.stack(alpha), np.stack(depth).astype(np.float32))


def toy_cabinet_scene(angle_deg=60.0, size=48, n_train=10, n_test=2, **kw):
    """In-memory two-state Scene of ``toy_cabinet``: state 0 door open by ``angle_deg`` (canonical),
    state 1 closed. Returns (scene, canonical surfels, gt labels, T_gt canonical->other)."""
    from dataclasses import replace

    from gear.io.types import Scene, StateData
    from gear.render import transform_by_matrix

    g, labels, pivot, axis = toy_cabinet(**kw)
    T_open = rotation_about(axis, -np.radians(angle_deg), pivot)
    sel = torch.from_numpy(labels == 1)
    T_per = torch.from_numpy(np.where((labels == 1)[:, None, None], T_open[None], np.eye(4)[None])).float()
    g_open = transform_by_matrix(g, T_per)
    g_open = replace(g_open, quats=g_open.quats / g_open.quats.norm(dim=1, keepdim=True))
    center = [0.0, -0.1, 0.35]
    cams = ring_cameras(center, 1.9, n_train + n_test, size, fov_deg=45.0, elev_deg=30.0)
    states = []
    for name, gg in (("start", g_open), ("end", g)):
        train = render_views(gg, cams[:n_train])
        test = render_views(gg, cams[n_train:])
        states.append(StateData(name, train, test))
    scene = Scene("", tuple(states))
    return scene, g_open, labels, np.linalg.inv(T_open), sel


def box_between(lo, hi):
    """Axis-aligned trimesh box from corner lo to corner hi."""
    import trimesh

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def depth_views_of(meshes, cams):
    """Ray-cast z-depth [N, H, W] and alpha of the union of ``meshes`` from each camera."""
    from gear.freespace import DepthViews

    depth = depth_maps_of(meshes, cams)
    return DepthViews.from_views(cams, depth, (depth > 0).astype(np.float32))


def depth_maps_of(meshes, cams) -> np.ndarray:
    """Ray-cast z-depth [N, H, W] (0 = background) of the union of ``meshes`` from each camera."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(m.vertices, np.float32)), o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    depths = []
    for cam in cams:
        u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        d_cam = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1)  # z = 1 rays
        d_w = d_cam @ cam.c2w[:3, :3].T
        rays = np.concatenate([np.broadcast_to(cam.center, d_w.shape), d_w], -1).reshape(-1, 6).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(cam.height, cam.width)
        depths.append(np.where(np.isfinite(t), t, 0.0).astype(np.float32))  # t along a z=1 ray is z-depth
    return np.stack(depths)
