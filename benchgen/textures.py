"""Procedural texture images for the benchmark objects (seeded, numpy only).

Every generator returns an ``[S, S, 3]`` uint8 image. ``part_texture`` picks a pattern and a base
colour for one part from the object's material class:

- ``'textured'``: saturated base colour with a strong pattern (wood grain, value noise, stripes,
  checker) so photometric losses have gradients to hold on to;
- ``'plain'``: the base colour with faint noise only (a low-texture object);
- ``'dark'``: dark, low-contrast colours (the hard case for RGB and for depth sensors alike).

Furniture surfaces (``SURFACES``, what ``benchgen.families`` draws; ``procedural.make`` takes them too):
``'wood_light'`` / ``'wood_dark'`` (grain), ``'paint'`` (flat colour, often white or grey), ``'metal'``
(brushed: horizontal streaks), ``'black'`` (near-black), ``'glossy'`` (lacquer with a baked soft sheen:
the renders are Lambertian, MuJoCo specular is one global override in ``SynthSettings.specular``, so
glossy is a shiny-looking texture only). ``textured_mesh`` can give some solids of a part a flat accent
colour (handles, grooves, windows) from a strip appended to the part's image.
"""
from __future__ import annotations

import colorsys

import cv2
import numpy as np
import trimesh
from PIL import Image

SURFACES = ("wood_light", "wood_dark", "paint", "metal", "black", "glossy")
"""Furniture surface materials (see the module docstring)."""
MATERIALS = ("textured", "plain", "dark") + SURFACES
"""Material classes accepted by ``part_texture``."""
ACCENT_PX = 16
"""Width of one flat accent-colour column appended to a part image by ``textured_mesh``."""
PATTERNS = ("wood", "noise", "stripes", "checker")
"""Patterns used by the 'textured' material."""


def value_noise(rng: np.random.Generator, size: int, octaves: int = 4, base_cells: int = 4) -> np.ndarray:
    """[S, S] fractal value noise in [0, 1] (bilinear upsampled random grids, halving amplitude)."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = base_cells * 2 ** o
        grid = rng.random((cells + 1, cells + 1)).astype(np.float32)  # [c+1, c+1]
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def _pattern(rng: np.random.Generator, kind: str, size: int) -> np.ndarray:
    """[S, S] pattern intensity in [0, 1]."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size  # [S, S] each
    n = value_noise(rng, size)
    if kind == "wood":
        freq = rng.uniform(10, 22)
        warp = value_noise(rng, size, octaves=3, base_cells=2)
        rings = np.sin(2 * np.pi * (freq * (v + 0.15 * warp) + 2.0 * n))
        return 0.5 + 0.35 * rings + 0.15 * (n - 0.5)
    if kind == "noise":
        return n
    if kind == "stripes":
        freq, ang = rng.uniform(6, 14), rng.uniform(0, np.pi)
        t = np.cos(ang) * u + np.sin(ang) * v
        return 0.5 + 0.35 * np.sign(np.sin(2 * np.pi * freq * t)) + 0.3 * (n - 0.5)
    if kind == "checker":
        cells = int(rng.integers(5, 11))
        c = ((np.floor(u * cells) + np.floor(v * cells)) % 2).astype(np.float32)
        return 0.25 + 0.5 * c + 0.25 * n
    raise ValueError(f"unknown pattern {kind!r}; expected one of {PATTERNS}")


def colourise(intensity: np.ndarray, base: np.ndarray, contrast: float) -> np.ndarray:
    """[S, S] intensity in [0, 1] + [3] base RGB in [0, 1] -> [S, S, 3] uint8.
    ``contrast`` scales how far the pattern darkens/lightens the base colour."""
    shade = 1.0 + contrast * (np.clip(intensity, 0, 1) - 0.5) * 2.0  # [S, S]
    rgb = np.clip(base[None, None, :] * shade[..., None], 0.0, 1.0)  # [S, S, 3]
    return np.rint(rgb * 255).astype(np.uint8)


def base_colour(rng: np.random.Generator, hue: float, material: str) -> np.ndarray:
    """[3] RGB in [0, 1] for one part, from a hue in [0, 1) and a material class."""
    if material == "dark":
        sat, val = rng.uniform(0.2, 0.5), rng.uniform(0.10, 0.2)
    elif material == "plain":
        sat, val = rng.uniform(0.35, 0.6), rng.uniform(0.6, 0.8)
    else:
        sat, val = rng.uniform(0.5, 0.8), rng.uniform(0.6, 0.9)
    return np.array(colorsys.hsv_to_rgb(hue % 1.0, sat, val))


def surface_colour(rng: np.random.Generator, material: str, hue: float | None = None) -> tuple[np.ndarray, float]:
    """([3] base RGB in [0, 1], pattern contrast) of one furniture surface (``SURFACES``); ``hue`` (in
    [0, 1)) picks the colour of paint / glossy, drawn when None (woods, metal and black ignore it)."""
    hue = float(rng.uniform(0, 1)) if hue is None else hue
    neutral = rng.random() < 0.4  # paint and lacquer are often white / grey
    if material == "wood_light":
        hsv, contrast = (rng.uniform(0.08, 0.12), rng.uniform(0.3, 0.5), rng.uniform(0.72, 0.9)), rng.uniform(0.12, 0.22)
    elif material == "wood_dark":
        hsv, contrast = (rng.uniform(0.03, 0.08), rng.uniform(0.5, 0.75), rng.uniform(0.22, 0.4)), rng.uniform(0.18, 0.3)
    elif material == "metal":
        hsv, contrast = (rng.uniform(0.5, 0.65), rng.uniform(0.0, 0.05), rng.uniform(0.55, 0.78)), 0.12
    elif material == "black":
        hsv, contrast = (hue % 1.0, rng.uniform(0.0, 0.15), rng.uniform(0.04, 0.09)), 0.15
    elif material in ("paint", "glossy"):
        sat = rng.uniform(0.0, 0.06) if neutral else rng.uniform(0.2, 0.6)
        val = rng.uniform(0.7, 0.95) if neutral or material == "paint" else rng.uniform(0.45, 0.85)
        hsv, contrast = (hue % 1.0, sat, val), 0.04
    else:
        raise ValueError(f"unknown surface {material!r}; expected one of {SURFACES}")
    return np.array(colorsys.hsv_to_rgb(*hsv)), float(contrast)


def _grain(rng: np.random.Generator, size: int) -> np.ndarray:
    """[S, S] wood grain in [0, 1]: fine, gently warped growth lines along u plus fibre streaks."""
    v, _ = np.mgrid[0:size, 0:size].astype(np.float32) / size  # [S, S]
    warp = value_noise(rng, size, octaves=3, base_cells=2)
    lines = np.sin(2 * np.pi * (rng.uniform(18, 40) * (v + 0.05 * warp) + 1.5 * warp))
    fibres = cv2.blur(rng.random((size, size)).astype(np.float32), (61, 1))  # [S, S] streaks along u
    return np.clip(0.5 + 0.3 * np.sign(lines) * np.abs(lines) ** 3 + 1.5 * (fibres - 0.5), 0, 1)


def surface_texture(rng: np.random.Generator, material: str, rgb: np.ndarray, contrast: float,
                    size: int = 256) -> np.ndarray:
    """[S, S, 3] uint8 image of a furniture surface with base colour ``rgb`` [3]: wood grain, brushed
    streaks (metal), faint noise (paint, black) or a faint noise plus a baked diagonal sheen (glossy)."""
    if material in ("wood_light", "wood_dark"):
        return colourise(_grain(rng, size), rgb, contrast)
    if material == "metal":
        rows = cv2.GaussianBlur(rng.random((size, 1)).astype(np.float32), (1, 5), 0)  # [S, 1] per-row streaks
        fine = rng.random((size, size)).astype(np.float32)
        streaks = cv2.blur(fine, (31, 1))  # [S, S] smeared along x (the brushing direction)
        return colourise(0.5 * rows + 0.5 * streaks, rgb, contrast)
    img = colourise(value_noise(rng, size, octaves=3), rgb, contrast).astype(np.float32) / 255.0
    if material == "glossy":
        v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size  # [S, S] each
        ang = rng.uniform(0.6, 1.0)
        d = np.cos(ang) * u + np.sin(ang) * v - rng.uniform(0.3, 0.7)
        sheen = rng.uniform(0.25, 0.45) * np.exp(-(d / rng.uniform(0.06, 0.12)) ** 2)  # [S, S] soft highlight band
        img = img + sheen[..., None] * (1.0 - img)
    return np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8)


def part_texture(rng: np.random.Generator, index: int, count: int, material: str = "textured",
                 size: int = 256, hue_offset: float = 0.0) -> np.ndarray:
    """[S, S, 3] uint8 texture for part ``index`` of ``count``: hues spread evenly around the colour
    wheel (distinct parts), pattern cycling through ``PATTERNS`` (textured material only)."""
    if material not in MATERIALS:
        raise ValueError(f"unknown material {material!r}; expected one of {MATERIALS}")
    hue = hue_offset + index / max(count, 1) + rng.uniform(-0.03, 0.03)
    if material in SURFACES:
        rgb, contrast = surface_colour(rng, material, hue)
        return surface_texture(rng, material, rgb, contrast, size)
    base = base_colour(rng, hue, material)
    if material == "textured":
        kind = PATTERNS[(index + int(rng.integers(0, len(PATTERNS)))) % len(PATTERNS)]
        return colourise(_pattern(rng, kind, size), base, contrast=0.45)
    contrast = 0.06 if material == "plain" else 0.12
    return colourise(value_noise(rng, size, octaves=3), base, contrast=contrast)


def textured_mesh(solids: list, image: np.ndarray, accent: list[int] | None = None,
                  accent_rgb: list | None = None):
    """Concatenate closed primitive meshes into one part mesh with box-projected UVs and ``image`` as
    its texture (``trimesh.visual.TextureVisuals``).

    Every face gets its own three vertices (flat shading, UV seams per face); UVs are the two world
    coordinates orthogonal to the face's dominant normal axis, divided by the part's largest extent,
    so the texel density is the same on every face. ``mesh.metadata['solid_faces']`` keeps the face
    count of each input solid, so ``split_solids`` can recover the closed primitives.

    ``accent`` ([len(solids)] ints, -1 = the part image) gives solid i the flat colour
    ``accent_rgb[accent[i]]`` (RGB in [0, 1]): the image gets one ``ACCENT_PX`` column per accent colour
    on its right and every corner of that solid maps to the middle of its column.
    """
    tris = np.concatenate([np.asarray(s.triangles) for s in solids])  # [F, 3, 3]
    normals = np.concatenate([np.asarray(s.face_normals) for s in solids])  # [F, 3]
    verts = tris.reshape(-1, 3)  # [3F, 3]
    faces = np.arange(len(verts)).reshape(-1, 3)  # [F, 3]
    lo = verts.min(0)
    ext = float((verts.max(0) - lo).max())
    dom = np.repeat(np.abs(normals).argmax(1), 3)  # [3F] dominant axis per corner
    rel = (verts - lo) / max(ext, 1e-12)  # [3F, 3] in [0, 1]
    ua = np.array([1, 0, 0])[dom]  # first in-plane axis: x->y, y->x, z->x
    va = np.array([2, 2, 1])[dom]  # second in-plane axis: x->z, y->z, z->y
    uv = np.stack([rel[np.arange(len(rel)), ua], rel[np.arange(len(rel)), va]], axis=1)  # [3F, 2]
    uv = 0.01 + 0.98 * uv
    if accent is not None and accent_rgb:
        image, uv = _with_accents(solids, image, uv, accent, accent_rgb)
    visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(image))
    mesh = trimesh.Trimesh(verts, faces, visual=visual, process=False)
    mesh.metadata["solid_faces"] = [int(len(s.faces)) for s in solids]
    return mesh


def _with_accents(solids: list, image: np.ndarray, uv: np.ndarray, accent: list[int], accent_rgb: list):
    """(image [S, S + k·ACCENT_PX, 3], uv [3F, 2]) with k flat accent columns appended and the corners of
    accented solids moved onto their column (see ``textured_mesh``)."""
    S, W = image.shape[0], image.shape[1]
    cols = [np.full((S, ACCENT_PX, 3), np.rint(np.clip(np.asarray(c, float), 0, 1) * 255), np.uint8) for c in accent_rgb]
    out = np.concatenate([image] + cols, axis=1)  # [S, W + k·P, 3]
    total = out.shape[1]
    uv = uv.copy()
    uv[:, 0] *= W / total  # the part image keeps its left W columns
    corner = np.repeat(np.repeat(np.asarray(accent, int), [len(s.faces) for s in solids]), 3)  # [3F]
    hit = corner >= 0
    uv[hit, 0] = (W + (corner[hit] + 0.5) * ACCENT_PX) / total
    uv[hit, 1] = 0.5
    return out, uv


def split_solids(mesh) -> list:
    """The closed primitives of a mesh built by ``textured_mesh`` (vertices re-merged, watertight);
    a mesh without ``solid_faces`` metadata is returned whole (merged)."""
    counts = mesh.metadata.get("solid_faces") or [len(mesh.faces)]
    out, start = [], 0
    for n in counts:
        f = mesh.faces[start:start + n]
        m = trimesh.Trimesh(mesh.vertices, f, process=False)
        m.remove_unreferenced_vertices()
        m.merge_vertices(merge_tex=True, merge_norm=True)
        out.append(m)
        start += n
    return out
