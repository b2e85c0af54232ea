"""URDF writer (lxml) for a ``twin.layout.AssetLayout`` built by ``twin.export``.

One link per part (base first), one joint per movable part with its origin at the pivot (relative to
the parent link frame, no rotation), the axis in the joint frame, limits (q = 0 closed, opening positive),
effort/velocity and ``<dynamics damping friction>`` (SI units); one ``<collision>`` per convex hull and the
contact friction PyBullet reads (``<contact><lateral_friction>``, the MJCF's sliding friction). A part's
grasp is a fixed child link ``<part>_handle`` (joint ``<part>_handle_joint``): its frame's x = the direction
the fingers close along, z = the approach direction; it carries a negligible inertial (1 g) so every
loader keeps it as a link. Mesh paths are relative to the URDF (``assets/...``). PyBullet: load with
``twin.sim.load_pybullet``, which frees the joints from PyBullet's default motors and applies the joint
friction. A ``<mujoco><compiler .../></mujoco>`` extension element lets MuJoCo's URDF
importer find the meshes and keep our inertials; other parsers ignore it.
"""
from __future__ import annotations

import numpy as np
from lxml import etree

from twin.layout import AssetLayout, PartAsset, geom_names, handle_name
from twin.mjcf import FRICTION

HANDLE_MASS = 1e-3
"""Mass (kg) of a handle's marker link: negligible beside any part, and non-zero so no loader drops it."""


def _v(x) -> str:
    return " ".join(f"{float(a) + 0.0:.9g}" for a in np.asarray(x).reshape(-1))  # + 0.0: no "-0"


def _inertial(link: etree._Element, pa: PartAsset) -> None:
    e = etree.SubElement(link, "inertial")
    etree.SubElement(e, "origin", xyz=_v(pa.com), rpy="0 0 0")
    etree.SubElement(e, "mass", value=f"{pa.mass:.9g}")
    I = pa.inertia
    etree.SubElement(e, "inertia", ixx=f"{I[0, 0]:.9g}", ixy=f"{I[0, 1]:.9g}", ixz=f"{I[0, 2]:.9g}",
                     iyy=f"{I[1, 1]:.9g}", iyz=f"{I[1, 2]:.9g}", izz=f"{I[2, 2]:.9g}")


def _link(robot: etree._Element, pa: PartAsset, assets_rel: str) -> None:
    link = etree.SubElement(robot, "link", name=pa.name)
    _inertial(link, pa)
    names = geom_names(pa)
    for k, piece in enumerate(pa.visuals):
        vis = etree.SubElement(link, "visual", name=names[k])
        etree.SubElement(vis, "origin", xyz="0 0 0", rpy="0 0 0")
        geo = etree.SubElement(vis, "geometry")
        etree.SubElement(geo, "mesh", filename=f"{assets_rel}/{piece.mesh_file}", scale="1 1 1")
        mat = etree.SubElement(vis, "material", name=f"{names[k]}_material")
        etree.SubElement(mat, "color", rgba=_v(piece.rgba))
        if piece.texture_file:
            etree.SubElement(mat, "texture", filename=f"{assets_rel}/{piece.texture_file}")
    if pa.collisions:
        etree.SubElement(etree.SubElement(link, "contact"), "lateral_friction", value=f"{FRICTION[0]:.9g}")
    for k, f in enumerate(pa.collisions):
        col = etree.SubElement(link, "collision", name=names[len(pa.visuals) + k])
        etree.SubElement(col, "origin", xyz="0 0 0", rpy="0 0 0")
        geo = etree.SubElement(col, "geometry")
        etree.SubElement(geo, "mesh", filename=f"{assets_rel}/{f}", scale="1 1 1")


def urdf_tree(layout: AssetLayout, assets_rel: str = "assets") -> etree._ElementTree:
    """The URDF document for ``layout``."""
    robot = etree.Element("robot", name=layout.name)
    mj = etree.SubElement(robot, "mujoco")
    etree.SubElement(mj, "compiler", strippath="false", discardvisual="true", balanceinertia="false",
                     fusestatic="false", angle="radian")
    pos = {pa.name: pa.pos for pa in layout.parts}
    for pa in layout.parts:
        _link(robot, pa, assets_rel)
    for ja in layout.joints:
        j = etree.SubElement(robot, "joint", name=ja.name, type=ja.type)
        etree.SubElement(j, "parent", link=ja.parent)
        etree.SubElement(j, "child", link=ja.child)
        etree.SubElement(j, "origin", xyz=_v(pos[ja.child] - pos[ja.parent]), rpy="0 0 0")
        etree.SubElement(j, "axis", xyz=_v(ja.axis))
        etree.SubElement(j, "limit", lower=f"{ja.limits[0]:.9g}", upper=f"{ja.limits[1]:.9g}",
                         effort=f"{ja.effort:.9g}", velocity=f"{ja.velocity:.9g}")
        etree.SubElement(j, "dynamics", damping=f"{ja.damping:.9g}", friction=f"{ja.frictionloss:.9g}")
    for pa in layout.parts:
        if pa.handle is not None:
            _handle_link(robot, pa)
    return etree.ElementTree(robot)


def _handle_link(robot: etree._Element, pa: PartAsset) -> None:
    """The fixed link marking ``pa``'s grasp frame."""
    name = handle_name(pa.name)
    link = etree.SubElement(robot, "link", name=name)
    e = etree.SubElement(link, "inertial")
    etree.SubElement(e, "origin", xyz="0 0 0", rpy="0 0 0")
    etree.SubElement(e, "mass", value=f"{HANDLE_MASS:.9g}")
    i = HANDLE_MASS * 1e-4
    etree.SubElement(e, "inertia", ixx=f"{i:.9g}", ixy="0", ixz="0", iyy=f"{i:.9g}", iyz="0", izz=f"{i:.9g}")
    j = etree.SubElement(robot, "joint", name=f"{name}_joint", type="fixed")
    etree.SubElement(j, "parent", link=pa.name)
    etree.SubElement(j, "child", link=name)
    etree.SubElement(j, "origin", xyz=_v(pa.handle.pos), rpy=_v(rpy(pa.handle.frame)))


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF (roll, pitch, yaw) of a rotation [3, 3]: R = Rz(yaw) Ry(pitch) Rx(roll); roll = 0 at gimbal lock."""
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    if abs(np.cos(pitch)) > 1e-9:
        return float(np.arctan2(R[2, 1], R[2, 2])), pitch, float(np.arctan2(R[1, 0], R[0, 0]))
    return 0.0, pitch, float(np.arctan2(-R[0, 1], R[1, 1]))


def write_urdf(layout: AssetLayout, path: str, assets_rel: str = "assets") -> str:
    """Write the URDF to ``path`` (mesh paths relative to it); returns ``path``."""
    urdf_tree(layout, assets_rel).write(path, pretty_print=True, xml_declaration=True, encoding="utf-8")
    return path
