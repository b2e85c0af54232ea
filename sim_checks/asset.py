"""The asset under check: its files on disk (``resolve_asset``) and what each loader made of them
(``load_all``, stage 1 of ``validate``): the MJCF and the URDF in MuJoCo, the URDF in PyBullet (DIRECT),
the scene. Any loader error, compiler warning or printed text is a failing row carrying that text.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from sim_checks import mujoco as mj
from sim_checks import pybullet as pb
from sim_checks.report import Check, flag
from twin.layout import AssetPaths
from twin.report import ExportReport


@dataclass(frozen=True)
class AssetFiles:
    """An asset folder as found on disk."""

    urdf: str
    mjcf: str
    folder: str
    export_report: ExportReport | None
    """export_report.json written by twin.export (None when absent)."""
    world_from_capture: np.ndarray
    """[4, 4] asset frame from the capture frame (identity unless the asset was recentred)."""


def resolve_asset(asset: AssetPaths | AssetFiles | str | os.PathLike) -> AssetFiles:
    """AssetPaths, a URDF path, an MJCF path or an asset folder -> AssetFiles. The MJCF sits beside the
    URDF with the same stem (or is asset.xml)."""
    if isinstance(asset, (AssetPaths, AssetFiles)):
        urdf, mjcf = asset.urdf, asset.mjcf
    else:
        p = os.fspath(asset)
        if os.path.isdir(p):
            p = os.path.join(p, "asset.urdf")
        stem, ext = os.path.splitext(p)
        urdf = p if ext == ".urdf" else stem + ".urdf"
        mjcf = p if ext == ".xml" else stem + ".xml"
        if not os.path.isfile(mjcf) and os.path.isfile(os.path.join(os.path.dirname(p), "asset.xml")):
            mjcf = os.path.join(os.path.dirname(p), "asset.xml")
    folder = os.path.dirname(os.path.abspath(urdf))
    rp = os.path.join(folder, "export_report.json")
    rep = ExportReport.load(rp) if os.path.isfile(rp) else None
    W = np.asarray(rep.world_from_capture, float) if rep else np.eye(4)
    return AssetFiles(urdf, mjcf, folder, rep, W)


@dataclass
class Loaded:
    """What each loader gave (None where it failed)."""

    mj_mjcf: object
    """mujoco.MjModel of the MJCF, or None."""
    mj_urdf: object
    """mujoco.MjModel of the URDF, or None."""
    pb: pb.Session | None
    """The PyBullet session with the URDF loaded, or None."""
    messages: list
    """Every loader's text."""


def load_all(files: AssetFiles, checks: list[Check], pybullet_timestep: float = 1.0 / 240.0) -> Loaded:
    """Stage 1: every loader, each a pass/fail row carrying the loader's text."""
    msgs: list[str] = []
    models = {}
    for label, path in (("mujoco-mjcf", files.mjcf), ("mujoco-urdf", files.urdf)):
        if not os.path.isfile(path):
            res = mj.Loaded(None, (f"no such file: {path}",))
        else:
            res = mj.load(path)
        models[label] = res.model
        checks.append(flag("load", label, res.model is not None and not res.messages, "; ".join(res.messages)))
        msgs += res.messages
    sess = pb.connect_and_load(files.urdf, pybullet_timestep) if os.path.isfile(files.urdf) else None
    text = list(sess.messages) if sess else [f"no such file: {files.urdf}"]
    ok = sess is not None and sess.body >= 0
    checks.append(flag("load", "pybullet-urdf", ok and not text, "; ".join(text)))
    msgs += text
    if sess is not None and not ok:
        sess.close()
        sess = None
    scene = os.path.join(files.folder, "scene.xml")
    if os.path.isfile(scene):
        res = mj.load(scene)
        checks.append(flag("load", "mujoco-scene", res.model is not None and not res.messages, "; ".join(res.messages)))
        msgs += res.messages
    return Loaded(models["mujoco-mjcf"], models["mujoco-urdf"], sess, msgs)
