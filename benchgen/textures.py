"""Procedural texture images for the benchmark objects (seeded, numpy only).

Every generator returns an ``[S, S, 3]`` uint8 image. ``part_texture`` picks a pattern and a base
colour for one part from the object's material class:

- ``'textured'``: saturated base colour with a strong pattern (wood grain, value noise, stripes,
  checker) so photometric losses have gradients to hold on to;
- ``'plain'``: the base colour with faint noise only (a low-texture object);
- ``'dark'``: dark, low-contrast colours (the hard case for RGB and for depth sensors alike).
"""
from __future__ import annotations

import colorsys

import cv2
import numpy as np
import trimesh
from PIL import Image

MATERIALS = ("textured", "plain", "dark")
"""Material classes accepted by ``part_texture``."""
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


def part_texture(rng: np.random.Generator, index: int, count: int, material: str = "textured",
                 size: int = 256, hue_offset: float = 0.0) -> np.ndarray:
    """[S, S, 3] uint8 texture for part ``index`` of ``count``: hues spread evenly around the colour
    wheel (distinct parts), pattern cycling through ``PATTERNS`` (textured material only)."""
    if material not in MATERIALS:
        raise ValueError(f"unknown material {material!r}; expected one of {MATERIALS}")
    hue = hue_offset + index / max(count, 1) + rng.uniform(-0.03, 0.03)
    base = base_colour(rng, hue, material)
    if material == "textured":
        kind = PATTERNS[(index + int(rng.integers(0, len(PATTERNS)))) % len(PATTERNS)]
        return colourise(_pattern(rng, kind, size), base, contrast=0.45)
    contrast = 0.06 if material == "plain" else 0.12
    return colourise(value_noise(rng, size, octaves=3), base, contrast=contrast)


def textured_mesh(solids: list, image: np.ndarray):
    """Concatenate closed primitive meshes into one part mesh with box-projected UVs and ``image`` as
    its texture (``trimesh.visual.TextureVisuals``).

    Every face gets its own three vertices (flat shading, UV seams per face); UVs are the two world
    coordinates orthogonal to the face's dominant normal axis, divided by the part's largest extent,
    so the texel density is the same on every face. ``mesh.metadata['solid_faces']`` keeps the face
    count of each input solid, so ``split_solids`` can recover the closed primitives.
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
    visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(image))
    mesh = trimesh.Trimesh(verts, faces, visual=visual, process=False)
    mesh.metadata["solid_faces"] = [int(len(s.faces)) for s in solids]
    return mesh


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
