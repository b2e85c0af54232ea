"""twin.meshes: decimation to a face budget keeping uv / colours, vertex-colour baking, OBJ writing,
that MuJoCo renders the written textures the right way up, and that faces marked unseen go to
collision and inertia but not to the exported visual mesh."""
from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh
from PIL import Image

from twin.meshes import bake_corner_colours, decimate, write_visual


def textured_sphere(sub: int = 4):
    m = trimesh.creation.icosphere(subdivisions=sub, radius=0.3)
    uv = np.stack([0.5 + 0.5 * m.vertices[:, 0] / 0.3, 0.5 + 0.5 * m.vertices[:, 2] / 0.3], axis=1)
    img = np.zeros((32, 32, 3), np.uint8)
    img[:16] = [255, 0, 0]  # top half of the image (v > 0.5) red
    img[16:] = [0, 0, 255]
    m.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img))
    return m, uv


def test_decimate_respects_budget_and_keeps_uv():
    m, uv = textured_sphere()
    d = decimate(m, 1000)
    assert len(d.faces) <= 1000 and d.visual.kind == "texture"
    # the surviving uv still follows the projection it was made with (x, z -> u, v)
    r = np.linalg.norm(d.vertices, axis=1, keepdims=True)
    proj = np.stack([0.5 + 0.5 * d.vertices[:, 0] / r[:, 0], 0.5 + 0.5 * d.vertices[:, 2] / r[:, 0]], axis=1)
    assert np.abs(d.visual.uv - proj).max() < 0.08
    assert decimate(m, 10 ** 6) is m  # within budget: untouched


def test_decimate_vertex_colours_follow_positions():
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    col = np.where(m.vertices[:, 2:3] > 0, [[255, 0, 0, 255]], [[0, 255, 0, 255]]).astype(np.uint8)
    m.visual = trimesh.visual.ColorVisuals(m, vertex_colors=col)
    d = decimate(m, 500)
    vc = np.asarray(d.visual.vertex_colors)
    far = np.abs(d.vertices[:, 2]) > 0.2
    assert ((vc[far, 0] == 255) == (d.vertices[far, 2] > 0)).all()


def test_bake_corner_colours_reproduces_corners():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(30, 3))
    F = rng.integers(0, 30, size=(40, 3))
    corner = rng.integers(0, 256, size=(40, 3, 4)).astype(np.uint8)
    uv, fuv, img = bake_corner_colours(V, F, corner, cell_px=8)
    H, W = img.shape[:2]
    px = uv[fuv]  # [F, 3, 2]
    x = np.clip((px[..., 0] * W).astype(int), 0, W - 1)
    y = np.clip(((1 - px[..., 1]) * H).astype(int), 0, H - 1)
    got = img[y, x].astype(float)  # [F, 3, 3]
    # corner pixels are within one pixel's blend of the exact corner colour
    err = np.abs(got - corner[..., :3]).mean()
    assert err < 0.2 * 255 * (2 / 8) + 1e-9


def test_flat_face_colours_become_materials(tmp_path):
    m = trimesh.creation.box(extents=[1, 1, 1])
    fc = np.tile([[200, 10, 10, 255]], (12, 1))
    fc[:4] = [10, 200, 10, 255]
    m.visual = trimesh.visual.ColorVisuals(m, face_colors=fc)
    pieces = write_visual(m, str(tmp_path), "p_visual")
    assert len(pieces) == 2 and not any(p.texture_file for p in pieces)
    assert sorted(p.num_faces for p in pieces) == [4, 8]
    rgbas = sorted(tuple(round(c * 255) for c in p.rgba) for p in pieces)
    assert rgbas == [(10, 200, 10, 255), (200, 10, 10, 255)]


def _render_front(xml: str, size=(96, 96)):
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, *size) as r:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [0, 0, 0]
        cam.distance, cam.azimuth, cam.elevation = 1.6, 90.0, 0.0  # looking along +y
        r.update_scene(data, cam)
        return r.render()


@pytest.mark.parametrize("kind", ["texture", "baked"])
def test_mujoco_renders_written_obj_texture_upright(tmp_path, kind):
    """A quad in the x-z plane: texture red on top (image row 0) / blue at the bottom, or vertex
    colours red on top / blue at the bottom baked into an atlas; MuJoCo must show red above blue."""
    quad = trimesh.Trimesh([[-0.4, 0, -0.4], [0.4, 0, -0.4], [0.4, 0, 0.4], [-0.4, 0, 0.4]],
                           [[0, 1, 2], [0, 2, 3]], process=False)  # normal -y, towards the camera
    quad = quad.subdivide().subdivide()
    if kind == "texture":
        img = np.zeros((16, 16, 3), np.uint8)
        img[:8], img[8:] = [255, 0, 0], [0, 0, 255]
        uv = np.stack([quad.vertices[:, 0] + 0.5, quad.vertices[:, 2] + 0.5], axis=1)
        quad.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img))
    else:
        top = (quad.vertices[:, 2:3] > 0.05)
        quad.visual = trimesh.visual.ColorVisuals(
            quad, vertex_colors=np.where(top, [[255, 0, 0, 255]], [[0, 0, 255, 255]]).astype(np.uint8))
    pieces = write_visual(quad, str(tmp_path), "q")
    assert len(pieces) == 1 and pieces[0].texture_file and os.path.isfile(tmp_path / pieces[0].texture_file)
    xml = f"""<mujoco><compiler meshdir="{tmp_path}" texturedir="{tmp_path}"/>
      <visual><headlight ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/></visual>
      <asset><texture name="t" type="2d" file="{pieces[0].texture_file}"/><material name="m" texture="t"/>
      <mesh name="q" file="{pieces[0].mesh_file}" inertia="shell"/></asset>
      <worldbody><geom type="mesh" mesh="q" material="m" contype="0" conaffinity="0"/></worldbody></mujoco>"""
    rgb = _render_front(xml).astype(int)
    h = rgb.shape[0]
    upper, lower = rgb[h // 2 - 25: h // 2 - 10, 40:56].reshape(-1, 3), rgb[h // 2 + 10: h // 2 + 25, 40:56].reshape(-1, 3)
    assert (upper[:, 0] > 150).mean() > 0.9 and (upper[:, 2] < 80).mean() > 0.9
    assert (lower[:, 2] > 150).mean() > 0.9 and (lower[:, 0] < 80).mean() > 0.9


def test_unseen_faces_go_to_collision_and_inertia_not_to_the_visual_mesh(tmp_path):
    """A part whose back half is marked never seen (alpha 0, gear.mesh.complete's sweep): its visual
    mesh is the seen half only; its collision hull and mass span the whole part."""
    import trimesh

    from gear.io.result import UNSEEN_ALPHA
    from twin.model import ArticulatedObject, Joint, Part

    box = trimesh.creation.box(bounds=[[-0.2, -0.3, 0.05], [0.2, 0.3, 0.25]]).subdivide().subdivide()
    cols = np.full((len(box.vertices), 4), 180, np.uint8)
    cols[box.vertices[:, 1] > 0.05, 3] = UNSEEN_ALPHA  # y > 0.05: inside the carcass in both states
    box.visual = trimesh.visual.ColorVisuals(box, vertex_colors=cols)
    base = trimesh.creation.box(bounds=[[-0.3, -0.4, 0], [0.3, 0.4, 0.04]])
    j = Joint("slide", "prismatic", 0, 1, np.array([0, -1.0, 0]), np.array([0, 0, 0.15]), (0.0, 0.2),
              {"start": 0.0, "end": 0.2})
    obj = ArticulatedObject("drawer", (Part("base", base), Part("drawer", box)), (j,))
    from twin.export import export
    from twin.settings import ExportSettings

    paths = export(obj, str(tmp_path / "drawer"), ExportSettings(collision="convex_hull"))
    rep = paths.report.parts["drawer"]
    vis = trimesh.util.concatenate([trimesh.load(os.path.join(paths.assets_dir, f), force="mesh")
                                    for f in rep.visual_files])
    hull = trimesh.load(os.path.join(paths.assets_dir, "drawer_collision_0.obj"), force="mesh")
    assert np.ptp(vis.vertices[:, 1]) < 0.4 and np.ptp(hull.vertices[:, 1]) == pytest.approx(0.6, abs=1e-3)
    assert any("never seen" in n for n in paths.report.notes)
