"""Visual meshes for simulator assets: clean-up, decimation to a face budget, OBJ writing with a
texture PNG (or a flat material colour) that MuJoCo and PyBullet both read.

MuJoCo ignores vertex colours, so colour always travels as a texture or a material rgba:

- ``TextureVisuals`` with uv + image: the image is written as PNG and the uv as OBJ ``vt``;
- per-vertex / per-face colours with few distinct colours: one OBJ + rgba material per colour;
- otherwise the colours are *baked*: every face gets a small cell of a texture atlas, filled by
  barycentric interpolation of its corner colours, faces ordered along a Morton curve so that
  neighbouring cells hold neighbouring faces (mip-map blending then stays local);
- no colour at all: one OBJ with a grey material.
"""
from __future__ import annotations

import logging
import os

import fast_simplification
import numpy as np
import trimesh
from PIL import Image
from scipy.spatial import cKDTree

from gear.io.result import UNSEEN_ALPHA
from twin.layout import VisualPiece

log = logging.getLogger(__name__)

DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)


def seen_faces(mesh) -> np.ndarray:
    """[F] bool: faces with no vertex marked unseen (alpha ``gear.io.result.UNSEEN_ALPHA``: geometry
    no view saw, e.g. a swept drawer box, which goes into collision and inertia but not into the visual
    mesh); all True for meshes with texture or face colours."""
    vis = getattr(mesh, "visual", None)
    if vis is None or getattr(vis, "kind", None) != "vertex":
        return np.ones(len(mesh.faces), bool)
    alpha = np.asarray(vis.vertex_colors)[:, 3]
    return ~(alpha[mesh.faces] == UNSEEN_ALPHA).any(axis=1)


def clean_mesh(mesh, rel_tol: float = 1e-7):
    """A copy with duplicate vertices merged (tolerance ``rel_tol`` × bounding diagonal; uv seams kept),
    degenerate and duplicate faces and unreferenced vertices removed."""
    m = mesh.copy()
    diag = float(np.linalg.norm(m.extents)) if len(m.vertices) else 1.0
    digits = int(max(0, -np.floor(np.log10(max(diag * rel_tol, 1e-12)))))
    m.merge_vertices(merge_tex=False, merge_norm=True, digits_vertex=digits)
    keep = m.nondegenerate_faces(height=diag * rel_tol) & _unique_faces(m.faces)
    if not keep.all():
        m.update_faces(keep)
    m.remove_unreferenced_vertices()
    return m


def _unique_faces(faces: np.ndarray) -> np.ndarray:
    """[F] bool, False for the second and later copies of a face (any winding)."""
    key = np.sort(faces, axis=1)  # [F, 3]
    _, first = np.unique(key, axis=0, return_index=True)
    mask = np.zeros(len(faces), bool)
    mask[first] = True
    return mask


def solid_components(mesh) -> list:
    """Closed pieces of a mesh, vertices merged by position only (uv seams ignored): the face groups in
    ``mesh.metadata['solid_faces']`` when present (meshes made of primitives), else its connected
    components. The caller checks watertightness."""
    counts = mesh.metadata.get("solid_faces") if isinstance(getattr(mesh, "metadata", None), dict) else None
    if not counts or sum(counts) != len(mesh.faces):
        m = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=True)
        return list(m.split(only_watertight=False, repair=False))
    out, start = [], 0
    for n in counts:
        out.append(trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces[start:start + n]), process=True))
        start += n
    return out


def decimate(mesh, max_faces: int, seed: int = 0):
    """Quadric decimation (fast-simplification) down to ``max_faces``; uv and vertex colours follow
    the surviving vertices. Returns the mesh unchanged when it is within budget."""
    if len(mesh.faces) <= max_faces:
        return mesh
    V = np.asarray(mesh.vertices, np.float64)  # [V, 3]
    F = np.asarray(mesh.faces, np.int64)  # [F, 3]
    _, _, collapses = fast_simplification.simplify(V, F, target_count=int(max_faces), return_collapses=True)
    V2, F2, mapping = fast_simplification.replay_simplification(V.astype(np.float32), F.astype(np.int32), collapses)
    V2 = np.asarray(V2, np.float64)
    mapping = np.asarray(mapping, np.int64)  # [V] old -> new (-1: dropped)
    out = trimesh.Trimesh(V2, np.asarray(F2, np.int64), process=False)
    kind = _colour_kind(mesh)
    if kind == "texture":
        uv = _survivor_attr(V, V2, mapping, np.asarray(mesh.visual.uv, np.float64))
        out.visual = trimesh.visual.TextureVisuals(uv=uv, material=mesh.visual.material)
    elif kind == "vertex":
        vc = _survivor_attr(V, V2, mapping, np.asarray(mesh.visual.vertex_colors, np.float64))
        out.visual = trimesh.visual.ColorVisuals(out, vertex_colors=np.clip(vc, 0, 255).astype(np.uint8))
    elif kind == "face":
        log.info("decimation: face colours are re-sampled from the nearest original face centre")
        _, idx = cKDTree(mesh.triangles_center).query(out.triangles_center)
        out.visual = trimesh.visual.ColorVisuals(out, face_colors=np.asarray(mesh.visual.face_colors)[idx])
    log.info("decimated %d -> %d faces", len(F), len(out.faces))
    return out


def _survivor_attr(V: np.ndarray, V2: np.ndarray, mapping: np.ndarray, attr: np.ndarray) -> np.ndarray:
    """[V2, C] per new vertex: the attribute of the original vertex closest to it among those mapped
    onto it (the collapse survivor)."""
    ok = mapping >= 0
    src = np.nonzero(ok)[0]
    dst = mapping[ok]
    d = np.linalg.norm(V[src] - V2[dst], axis=1)
    order = np.lexsort((d, dst))  # by destination, closest first
    dst_sorted = dst[order]
    first = np.ones(len(order), bool)
    first[1:] = dst_sorted[1:] != dst_sorted[:-1]
    out = np.zeros((len(V2), attr.shape[1]), np.float64)
    out[dst_sorted[first]] = attr[src[order][first]]
    return out


def _colour_kind(mesh) -> str:
    """'texture' | 'vertex' | 'face' | 'none' for a trimesh visual."""
    vis = mesh.visual
    if getattr(vis, "kind", None) == "texture":
        if getattr(vis, "uv", None) is not None and len(vis.uv) == len(mesh.vertices) and _image(mesh) is not None:
            return "texture"
        return "none"
    if getattr(vis, "kind", None) == "vertex":
        return "vertex"
    if getattr(vis, "kind", None) == "face":
        return "face"
    return "none"


def _image(mesh):
    """The texture image of a TextureVisuals (Simple or PBR material), or None."""
    mat = getattr(mesh.visual, "material", None)
    img = getattr(mat, "image", None)
    return img if img is not None else getattr(mat, "baseColorTexture", None)


def _material_rgba(mesh) -> tuple[float, float, float, float]:
    """Flat colour of an untextured mesh's material (grey when it has none)."""
    mat = getattr(mesh.visual, "material", None)
    c = getattr(mat, "main_color", None)
    if c is None:
        return DEFAULT_RGBA
    return tuple(float(v) / 255.0 for v in np.asarray(c, np.float64)[:4])


def write_visual(mesh, assets_dir: str, stem: str, max_materials: int = 8, cell_px: int = 4) -> list[VisualPiece]:
    """Write ``mesh`` (already in its body frame) as OBJ (+ MTL + PNG) files ``{stem}*.obj`` in
    ``assets_dir``. Returns one ``VisualPiece`` per file written."""
    kind = _colour_kind(mesh)
    V = np.asarray(mesh.vertices, np.float64)  # [V, 3]
    F = np.asarray(mesh.faces, np.int64)  # [F, 3]
    if kind == "texture":
        img = _image(mesh)
        img = img if isinstance(img, Image.Image) else Image.fromarray(np.asarray(img))
        png = f"{stem}.png"
        img.convert("RGB").save(os.path.join(assets_dir, png))
        uv = np.asarray(mesh.visual.uv, np.float64)  # [V, 2]
        _write_obj(os.path.join(assets_dir, f"{stem}.obj"), V, F, uv, F, png, (1, 1, 1, 1))
        return [VisualPiece(f"{stem}.obj", png, (1.0, 1.0, 1.0, 1.0), len(F))]
    if kind == "none":
        rgba = _material_rgba(mesh)
        _write_obj(os.path.join(assets_dir, f"{stem}.obj"), V, F, None, None, None, rgba)
        return [VisualPiece(f"{stem}.obj", None, rgba, len(F))]
    corner = _corner_colours(mesh, kind)  # [F, 3, 4] uint8
    face_key = corner.reshape(len(F), -1)
    flat = (corner == corner[:, :1]).all(axis=(1, 2))  # [F] one colour per face
    keys, inverse = np.unique(face_key[:, :4], axis=0, return_inverse=True)
    if flat.all() and len(keys) <= max_materials:
        pieces = []
        for k, key in enumerate(keys):
            sel = np.asarray(inverse).reshape(-1) == k
            rgba = tuple(float(c) / 255.0 for c in key)
            name = f"{stem}.obj" if len(keys) == 1 else f"{stem}_{k}.obj"
            _write_obj(os.path.join(assets_dir, name), V, F[sel], None, None, None, rgba)
            pieces.append(VisualPiece(name, None, rgba, int(sel.sum())))
        return pieces
    png = f"{stem}.png"
    uv, face_uv, image = bake_corner_colours(V, F, corner, cell_px)
    Image.fromarray(image).save(os.path.join(assets_dir, png))
    _write_obj(os.path.join(assets_dir, f"{stem}.obj"), V, F, uv, face_uv, png, (1, 1, 1, 1))
    return [VisualPiece(f"{stem}.obj", png, (1.0, 1.0, 1.0, 1.0), len(F))]


def _corner_colours(mesh, kind: str) -> np.ndarray:
    """[F, 3, 4] uint8 RGBA colour at each face corner."""
    if kind == "vertex":
        vc = np.asarray(mesh.visual.vertex_colors, np.uint8)  # [V, 4]
        return vc[np.asarray(mesh.faces)]
    fc = np.asarray(mesh.visual.face_colors, np.uint8)  # [F, 4]
    return np.repeat(fc[:, None], 3, axis=1)


def bake_corner_colours(V: np.ndarray, F: np.ndarray, corner: np.ndarray, cell_px: int = 4):
    """Bake per-corner colours into a texture atlas.

    V [V, 3], F [F, 3], corner [F, 3, 4] uint8. Returns (uv [3F, 2], face_uv [F, 3] indices into uv,
    image [H, W, 3] uint8). Face f owns a ``cell_px``² cell; its corners sit at the cell's corners
    (inset by half a pixel) and each pixel holds the barycentric blend of the three corner colours.
    """
    nF = len(F)
    c = int(max(2, cell_px))
    order = _morton_order(V[F].mean(axis=1))  # [F] faces along a space-filling curve
    slot = np.empty(nF, np.int64)
    slot[order] = np.arange(nF)
    cols = int(np.ceil(np.sqrt(nF)))
    rows = int(np.ceil(nF / cols))
    W, H = cols * c, rows * c
    cx, cy = slot % cols, slot // cols  # [F] cell coordinates
    # pixel (i, j) inside a cell -> barycentric weights; corner 0 at (0,0), 1 at (c,0), 2 at (0,c)
    jj, ii = np.meshgrid(np.arange(c), np.arange(c), indexing="ij")  # [c, c] row j, column i
    a = (ii + 0.5) / c
    b = (jj + 0.5) / c
    s = np.maximum(a + b, 1.0)  # pixels beyond the diagonal are pulled onto it
    w = np.stack([1 - (a + b) / s, a / s, b / s], axis=-1)  # [c, c, 3]
    col = np.einsum("yxk,fkc->fyxc", w, corner[..., :3].astype(np.float32))  # [F, c, c, 3]
    image = np.zeros((H, W, 3), np.uint8)
    ys = (cy[:, None, None] * c + jj[None]).reshape(-1)
    xs = (cx[:, None, None] * c + ii[None]).reshape(-1)
    image[ys, xs] = np.clip(np.rint(col.reshape(-1, 3)), 0, 255).astype(np.uint8)
    half = 0.5
    corners_px = np.array([[half, half], [c - half, half], [half, c - half]])  # [3, 2] (x, y) in a cell
    px = np.stack([cx, cy], axis=1)[:, None, :] * c + corners_px[None]  # [F, 3, 2]
    uv = np.empty((nF, 3, 2))
    uv[..., 0] = px[..., 0] / W
    uv[..., 1] = 1.0 - px[..., 1] / H  # image row 0 is the top (v = 1)
    face_uv = np.arange(3 * nF).reshape(nF, 3)
    return uv.reshape(-1, 2), face_uv, image


def _morton_order(p: np.ndarray) -> np.ndarray:
    """[N] indices sorting points [N, 3] along a 10-bit-per-axis Morton (Z-order) curve."""
    lo, hi = p.min(0), p.max(0)
    q = ((p - lo) / np.maximum(hi - lo, 1e-30) * 1023).astype(np.uint64)  # [N, 3]
    code = np.zeros(len(p), np.uint64)
    for bit in range(10):
        for ax in range(3):
            code |= ((q[:, ax] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + ax)
    return np.argsort(code, kind="stable")


def write_obj_plain(path: str, mesh) -> None:
    """Write geometry only (no material), e.g. a collision hull."""
    _write_obj(path, np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), None, None, None, None)


def _write_obj(path: str, V: np.ndarray, F: np.ndarray, uv: np.ndarray | None, face_uv: np.ndarray | None,
               texture: str | None, rgba) -> None:
    """Write an OBJ (1-based, ``f v/vt``) and, unless ``rgba`` is None, its MTL. Only vertices used by
    ``F`` are written."""
    used, Fi = np.unique(F, return_inverse=True)
    Fi = Fi.reshape(F.shape) + 1  # [F, 3]
    stem = os.path.splitext(os.path.basename(path))[0]
    lines = ([f"mtllib {stem}.mtl"] if rgba is not None else []) + [f"o {stem}"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V[used]]
    if uv is not None:
        if face_uv is F:  # per-vertex uv: keep only the used vertices, same indices as v
            uv, Ti = uv[used], Fi
        else:
            usedt, Ti = np.unique(face_uv, return_inverse=True)
            uv, Ti = uv[usedt], Ti.reshape(F.shape) + 1
        lines += [f"vt {u:.7g} {v:.7g}" for u, v in uv]
        lines.append(f"usemtl {stem}")
        lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in zip(Fi, Ti)]
    else:
        lines += [f"usemtl {stem}"] if rgba is not None else []
        lines += [f"f {a} {b} {c}" for a, b, c in Fi]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    if rgba is None:
        return
    mtl = [f"newmtl {stem}", "Ka 0 0 0", "Kd {:.6g} {:.6g} {:.6g}".format(*rgba[:3]), "Ks 0 0 0", f"d {rgba[3]:.6g}"]
    if texture:
        mtl.append(f"map_Kd {texture}")
    with open(os.path.join(os.path.dirname(path), f"{stem}.mtl"), "w") as f:
        f.write("\n".join(mtl) + "\n")
