"""README.md of an exported asset folder (menagerie style): files, usage, source, joint table,
derivation per part, degradations, frames, naming, settings."""
from __future__ import annotations

import os

import numpy as np

from twin.layout import AssetLayout, AssetPaths
from twin.model import ArticulatedObject
from twin.report import ExportReport
from twin.settings import ExportSettings, flat_items


def write_readme(obj: ArticulatedObject, layout: AssetLayout, settings: ExportSettings, report: ExportReport,
                 paths: AssetPaths) -> None:
    """README.md of the asset folder: files, usage, source, joints, derivation, frames, naming, settings
    (every field, nested ones dotted as ``--set export.`` takes them)."""
    meta = obj.meta or {}
    T = np.asarray(report.world_from_capture)
    urdf, mjcf = os.path.basename(paths.urdf), os.path.basename(paths.mjcf)
    L = [f"# {layout.name}", "", "Sim-ready articulated asset written by `twin.export` (gear-twin).", "",
         "| file | content |", "|---|---|", f"| `{urdf}` | URDF (fixed base link, one link per movable part) |",
         f"| `{mjcf}` | MJCF, keyframes " + ", ".join(f"`{s}`" for s in layout.states) + " |",
         f"| `scene.xml` | MJCF scene: floor + light, includes `{mjcf}` |",
         "| `assets/` | visual OBJ (+MTL/PNG) and collision hull OBJ per part |",
         "| `export_report.json` | per-part/joint numbers, degradations, geom -> part map, frame transform |", "",
         "## Usage", "", "```python", "import mujoco", "m = mujoco.MjModel.from_xml_path('scene.xml')",
         "d = mujoco.MjData(m); mujoco.mj_resetDataKeyframe(m, d, m.key('end').id)", "",
         "import pybullet as p", "p.connect(p.DIRECT)",
         f"body = p.loadURDF('{urdf}', useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)", "```", "",
         "## Source", ""]
    L += [f"- {k}: `{v}`" for k, v in sorted(meta.items())] or ["- (no provenance recorded)"]
    L += ["", "## Joints", "", "| joint | type | parent → child | axis | origin (asset frame) | limits | "
          + " | ".join(layout.states) + " |", "|---" * (6 + len(layout.states)) + "|"]
    for ja in layout.joints:
        r = report.joints[ja.name]
        unit = "rad" if ja.type == "revolute" else "units"
        vals = " | ".join(f"{ja.state_values.get(s, float('nan')):.4f}" for s in layout.states)
        L.append(f"| `{ja.name}` | {ja.type} | {ja.parent} → {ja.child} | {_fmt(ja.axis)} | {_fmt(r.origin)} | "
                 f"[{ja.limits[0]:.4f}, {ja.limits[1]:.4f}] {unit} | {vals} |")
    L += ["", "Joint dynamics (written explicitly in both files; URDF has no armature field):", ""]
    L += [f"- `{ja.name}`: damping {ja.damping:.4g}, frictionloss {ja.frictionloss:.4g}, armature {ja.armature:.4g}, "
          f"effort {ja.effort:.4g}, velocity {ja.velocity:.4g}" for ja in layout.joints]
    L += ["", "## Derivation", "", "| part | visual faces (in → out) | texture | collision | hulls | mass | mass from |",
          "|---|---|---|---|---|---|---|"]
    for name, p in report.parts.items():
        L.append(f"| {name} | {p.input_faces} → {p.visual_faces} | {'yes' if p.textured else 'no'} | "
                 f"{p.collision} | {p.hulls} | {p.mass:.4g} | {p.mass_source} |")
    L += ["", "Degradations: " + ("none" if not report.degraded else ""), *[f"- {d}" for d in report.degraded]]
    L += ["", "## Frames", "", "Body/link frames sit at each joint's origin (pivot) with world orientation; meshes are "
          "stored in their body frame; joint axes are given in the joint frame.",
          "Asset world from capture frame (" + ("recentred: base bottom centre at the origin" if settings.recenter
                                                else "identity: the capture's world frame is kept") + "):", "", "```",
          *[" ".join(f"{v + 0.0: .6f}" for v in np.round(row, 9)) for row in T], "```", "",
          "## Naming", "", "body / link = part name; visual geoms `{part}_visual[_k]`; collision geoms "
          "`{part}_collision_{k}`; export_report.json `geom_part` maps every geom to its part.", "",
          "## Settings", "", "```", *[f"{k} = {v!r}" for k, v in flat_items(settings)], "```", ""]
    with open(paths.readme, "w") as f:
        f.write("\n".join(L))


def _fmt(v) -> str:
    return "(" + ", ".join(f"{round(float(x), 6) + 0.0:.4f}" for x in v) + ")"
