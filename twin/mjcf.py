"""MJCF writer (lxml) for a ``twin.layout.AssetLayout`` built by ``twin.export``, plus the menagerie-style
``scene.xml`` (floor + light, the asset included).

Composes with a user's model: every body carries an explicit ``<inertial>`` and nothing is set model-wide
that would change the user's own bodies (no ``inertiafromgeom``, no ``angle``: hinge ranges are written in
MuJoCo's default degrees; no ``meshdir``: files are ``assets/...`` relative to this file, which MuJoCo
resolves from the including file's folder too). Defaults live in class ``{asset}`` (the base's
``childclass``): class ``visual`` (mesh geoms, group 2, contype/conaffinity 0, no mass), class
``collision`` (group 3, friction 1) and class ``handle`` (grasp sites, group 4), so a user's bodies keep
MuJoCo's defaults. Bodies nest like the kinematic tree, body frame at the joint pivot, joints with explicit
damping / frictionloss / armature; q = 0 is closed. Keyframes: ``closed`` (all 0), ``open`` (each joint at
its largest observed value), and the observed states (``start``, ``end``). Each part with a known grasp has
a site ``<part>_handle``: x = the direction the fingers close along, z = the approach direction, box
half-sizes (width / 2, length / 2, standoff / 2).
Unless ``self_collision``, non-adjacent body pairs get a ``<contact><exclude>`` (MuJoCo already skips
parent-child pairs below a moving body); base-child pairs are always excluded, since the base is welded
to the world and MuJoCo does not filter those.
"""
from __future__ import annotations

import numpy as np
from lxml import etree

from twin.layout import AssetLayout, JointAsset, PartAsset, geom_names, handle_name

SOLREF_FRICTION, SOLIMP_FRICTION = "0.004 1", "0.99 0.999 0.001"
"""Stiff joint friction: MuJoCo's default soft friction lets a part that gravity loads below its frictionloss
creep (an oven door held open sank 8 degrees in 5 s); this keeps it within a fraction of a degree, like
PyBullet's hard velocity motor."""
FRICTION = (1.0, 0.005, 0.0001)
"""Contact friction of the collision geoms (sliding, torsional, rolling): MuJoCo's default, written out so the
URDF's ``lateral_friction`` can say the same."""


def _v(x) -> str:
    return " ".join(f"{float(a) + 0.0:.9g}" for a in np.asarray(x).reshape(-1))  # + 0.0: no "-0"


def _defaults(root: etree._Element, cls: str) -> None:
    d = etree.SubElement(etree.SubElement(root, "default"), "default", {"class": cls})
    vis = etree.SubElement(d, "default", {"class": "visual"})
    etree.SubElement(vis, "geom", type="mesh", group="2", contype="0", conaffinity="0", density="0")
    col = etree.SubElement(d, "default", {"class": "collision"})
    etree.SubElement(col, "geom", type="mesh", group="3", condim="3", solimp="0.95 0.99 0.001", friction=_v(FRICTION))
    site = etree.SubElement(d, "default", {"class": "handle"})
    etree.SubElement(site, "site", type="box", group="4", rgba="1 0.5 0 0.6")


def _assets(root: etree._Element, layout: AssetLayout, rel: str) -> None:
    a = etree.SubElement(root, "asset")
    for pa in layout.parts:
        names = geom_names(pa)
        for k, piece in enumerate(pa.visuals):
            g = names[k]
            mat = {"name": f"{g}_material", "rgba": _v(piece.rgba), "specular": "0.2", "shininess": "0.2"}
            if piece.texture_file:
                etree.SubElement(a, "texture", name=f"{g}_texture", type="2d", file=f"{rel}/{piece.texture_file}")
                mat["texture"] = f"{g}_texture"
            etree.SubElement(a, "material", mat)
            etree.SubElement(a, "mesh", name=g, file=f"{rel}/{piece.mesh_file}", inertia="shell")
        for k, f in enumerate(pa.collisions):
            etree.SubElement(a, "mesh", name=names[len(pa.visuals) + k], file=f"{rel}/{f}")


def _joint(body: etree._Element, ja: JointAsset) -> None:
    etree.SubElement(body, "joint", name=ja.name, type="hinge" if ja.type == "revolute" else "slide",
                     pos="0 0 0", axis=_v(ja.axis), limited="true",
                     range=_v(np.degrees(ja.limits) if ja.type == "revolute" else ja.limits),
                     damping=f"{ja.damping:.9g}", frictionloss=f"{ja.frictionloss:.9g}",
                     armature=f"{ja.armature:.9g}", solreflimit=f"{ja.limit_timeconst:.6g} 1",
                     solreffriction=SOLREF_FRICTION, solimpfriction=SOLIMP_FRICTION,
                     actuatorfrcrange=f"{-ja.effort:.9g} {ja.effort:.9g}", actuatorfrclimited="true")


def _body(parent_el: etree._Element, pa: PartAsset, parent_pos: np.ndarray, ja: JointAsset | None) -> etree._Element:
    b = etree.SubElement(parent_el, "body", name=pa.name, pos=_v(pa.pos - parent_pos))
    etree.SubElement(b, "inertial", pos=_v(pa.com), mass=f"{pa.mass:.9g}",
                     fullinertia=_v(pa.inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]))
    if ja is not None:
        _joint(b, ja)
    names = geom_names(pa)
    for k, piece in enumerate(pa.visuals):
        etree.SubElement(b, "geom", {"name": names[k], "class": "visual", "mesh": names[k],
                                     "material": f"{names[k]}_material"})
    for k in range(len(pa.collisions)):
        g = names[len(pa.visuals) + k]
        etree.SubElement(b, "geom", {"name": g, "class": "collision", "mesh": g})
    if pa.handle is not None:
        h = pa.handle
        size = [max(h.width, 1e-4) / 2, max(h.length, 1e-4) / 2, max(h.standoff, h.width, 1e-4) / 2]
        etree.SubElement(b, "site", {"name": handle_name(pa.name), "class": "handle", "pos": _v(h.pos),
                                     "xyaxes": _v(np.concatenate([h.frame[:, 0], h.frame[:, 1]])), "size": _v(size)})
    return b


def class_name(layout: AssetLayout) -> str:
    """The asset's top default class (its name, unless that clashes with MuJoCo's or ours)."""
    return f"{layout.name}_asset" if layout.name in ("main", "visual", "collision") else layout.name


def mjcf_tree(layout: AssetLayout, assets_rel: str = "assets") -> etree._ElementTree:
    """The MJCF document (asset.xml) for ``layout``; mesh and texture files under ``assets_rel`` (relative to
    the document)."""
    cls = class_name(layout)
    root = etree.Element("mujoco", model=layout.name)
    etree.SubElement(root, "option", integrator="implicitfast")
    _defaults(root, cls)
    _assets(root, layout, assets_rel)
    world = etree.SubElement(root, "worldbody")
    joint_of = {ja.child: ja for ja in layout.joints}
    by_name = {pa.name: pa for pa in layout.parts}
    els: dict[str, etree._Element] = {}
    for pa in layout.parts:  # depth-first: parents come first
        if pa.parent is None:  # the base: no joint, welded to the world
            els[pa.name] = _body(world, pa, np.zeros(3), None)
            els[pa.name].set("childclass", cls)
        else:
            els[pa.name] = _body(els[pa.parent], pa, by_name[pa.parent].pos, joint_of[pa.name])
    _excludes(root, layout)
    key = etree.SubElement(root, "keyframe")
    etree.SubElement(key, "key", name="closed", qpos=_v([0.0 for _ in layout.joints]))
    etree.SubElement(key, "key", name="open", qpos=_v([ja.open_value for ja in layout.joints]))
    for s in layout.states:
        if s not in ("closed", "open"):
            etree.SubElement(key, "key", name=s, qpos=_v([ja.state_values.get(s, 0.0) for ja in layout.joints]))
    return etree.ElementTree(root)


def _excludes(root: etree._Element, layout: AssetLayout) -> None:
    names = [pa.name for pa in layout.parts if pa.collisions]
    parent = {pa.name: pa.parent for pa in layout.parts}
    pairs = [] if layout.self_collision else [
        (a, b) for i, a in enumerate(names) for b in names[i + 1:] if parent[a] != b and parent[b] != a]
    # MuJoCo skips parent-child contacts only below a moving parent: the base is welded to the world, so
    # its children would collide with it (a drawer inside its carcass's hulls would be stuck) unless excluded
    base = layout.parts[0].name
    pairs += [(base, b) for b in names if parent[b] == base and base in names]
    if pairs:
        c = etree.SubElement(root, "contact")
        for a, b in pairs:
            etree.SubElement(c, "exclude", body1=a, body2=b)


def write_mjcf(layout: AssetLayout, path: str, assets_rel: str = "assets") -> str:
    """Write asset.xml; returns ``path``."""
    mjcf_tree(layout, assets_rel).write(path, pretty_print=True, encoding="utf-8")
    return path


def write_scene(layout: AssetLayout, path: str, asset_file: str = "asset.xml") -> str:
    """Write scene.xml: the asset included (MuJoCo resolves the include and the asset's files from this
    file's folder, so the scene loads from any working folder and can itself be included from another
    one), a checker floor at the object's lowest point that the movable parts do not touch (a door whose
    bottom edge is on the floor line would drag on it; the joint limits already keep them above it), a light
    and a camera framing the object (sizes relative to the object's diagonal)."""
    d = max(layout.diagonal, 1e-6)
    root = etree.Element("mujoco", model=f"{layout.name} scene")
    etree.SubElement(root, "include", file=asset_file)
    etree.SubElement(root, "statistic", center=_v([0, 0, layout.floor_z + 0.3 * d]), extent=f"{d:.6g}")
    vis = etree.SubElement(root, "visual")
    etree.SubElement(vis, "headlight", diffuse="0.6 0.6 0.6", ambient="0.3 0.3 0.3", specular="0 0 0")
    etree.SubElement(vis, "global", azimuth="120", elevation="-20")
    etree.SubElement(vis, "map", znear="0.01", zfar="50")  # × extent
    a = etree.SubElement(root, "asset")
    etree.SubElement(a, "texture", type="skybox", builtin="gradient", rgb1="0.3 0.5 0.7", rgb2="0 0 0",
                     width="512", height="3072")
    etree.SubElement(a, "texture", name="groundplane", type="2d", builtin="checker", mark="edge",
                     rgb1="0.2 0.3 0.4", rgb2="0.1 0.2 0.3", markrgb="0.8 0.8 0.8", width="300", height="300")
    etree.SubElement(a, "material", name="groundplane", texture="groundplane", texuniform="true",
                     texrepeat="5 5", reflectance="0.2")
    w = etree.SubElement(root, "worldbody")
    etree.SubElement(w, "light", name="key", pos=_v([0, 0, layout.floor_z + 3 * d]), dir="0 0 -1",
                     directional="true")
    etree.SubElement(w, "geom", name="floor", type="plane", material="groundplane",
                     pos=_v([0, 0, layout.floor_z]), size=_v([2 * d, 2 * d, 0.05 * d]))
    moving = [pa.name for pa in layout.parts if pa.parent is not None and pa.collisions]
    if moving:  # a door reaching down to the floor line would drag on it; the limits keep parts above it
        c = etree.SubElement(root, "contact")
        for name in moving:
            etree.SubElement(c, "exclude", body1="world", body2=name)
    etree.ElementTree(root).write(path, pretty_print=True, encoding="utf-8")
    return path
