"""README.md of an exported asset folder (menagerie style): files, units and joint convention, usage in MuJoCo
and PyBullet, joints with their headroom, the dynamics rule with the numbers the model carries, handles,
source, derivation per part, degradations, frames, naming, settings."""
from __future__ import annotations

import os

import numpy as np

from twin.dynamics import rule_lines
from twin.layout import AssetLayout, AssetPaths, handle_name
from twin.model import ArticulatedObject
from twin.report import ExportReport
from twin.settings import ExportSettings, flat_items


def write_readme(obj: ArticulatedObject, layout: AssetLayout, settings: ExportSettings, report: ExportReport,
                 paths: AssetPaths) -> None:
    """README.md of the asset folder (every settings field, nested ones dotted as ``--set export.`` takes them)."""
    L = _files(layout, paths) + _usage(layout, report, paths) + _joints(layout, report)
    L += _dynamics(layout, report, settings) + _handles(report) + ["## Source", ""]
    L += [f"- {k}: `{v}`" for k, v in sorted((obj.meta or {}).items())] or ["- (no provenance recorded)"]
    L += [""] + _derivation(report) + _frames(report, settings)
    L += ["## Settings", "", "```", *[f"{k} = {v!r}" for k, v in flat_items(settings)], "```", ""]
    with open(paths.readme, "w") as f:
        f.write("\n".join(L))


def _files(layout: AssetLayout, paths: AssetPaths) -> list[str]:
    urdf, mjcf = os.path.basename(paths.urdf), os.path.basename(paths.mjcf)
    keys = ["closed", "open"] + [s for s in layout.states if s not in ("closed", "open")]
    return [f"# {layout.name}", "", "Sim-ready articulated asset written by `twin.export` (gear-twin).", "",
            "| file | content |", "|---|---|",
            f"| `{urdf}` | URDF (fixed base link, one link per movable part, a fixed `<part>_handle` link per grasp) |",
            f"| `{mjcf}` | MJCF, keyframes " + ", ".join(f"`{s}`" for s in keys) + ", sites `<part>_handle` |",
            f"| `scene.xml` | MJCF scene: floor + light, includes `{mjcf}` |",
            "| `assets/` | visual OBJ (+MTL/PNG) and collision hull OBJ per part |",
            "| `export_report.json` | per-part/joint numbers, handles, degradations, geom -> part map, frame transform |",
            "", "Units: SI throughout — metres, kilograms, seconds, radians (MJCF hinge ranges in degrees, MuJoCo's "
            "default). The capture's lengths are taken as metres. Joint convention: **q = 0 is closed** (the state "
            "in which the part sits nearest the base) and opening is positive, so `mj_resetData` gives a closed "
            "object; keyframe `closed` is all zeros, `open` puts every joint at its largest observed value, "
            "`start` / `end` are the observed states.", ""]


def _usage(layout: AssetLayout, report: ExportReport, paths: AssetPaths) -> list[str]:
    urdf = os.path.basename(paths.urdf)
    ja = layout.joints[0] if layout.joints else None
    site = handle_name(ja.child) if ja is not None and handle_name(ja.child) in report.handles else None
    L = ["## Usage", "", "```python", "import mujoco", "",
         "m = mujoco.MjModel.from_xml_path('scene.xml')  # or <include file=\".../scene.xml\"/> in your own model",
         "d = mujoco.MjData(m)  # q = 0: closed", "mujoco.mj_resetDataKeyframe(m, d, m.key('open').id)"]
    if site:
        L += [f"grasp = m.site('{site}').id  # frame: z = approach (into the face), x = where the fingers close",
              "mujoco.mj_forward(m, d); point, frame = d.site_xpos[grasp], d.site_xmat[grasp].reshape(3, 3)"]
    L += ["", "import pybullet as p", "from twin.sim import load_pybullet  # gear-twin", "", "p.connect(p.DIRECT)",
          f"body = load_pybullet('{urdf}')  # joints free but for their friction, as in MuJoCo", "```", "",
          "Without gear-twin, `load_pybullet` is: `loadURDF(urdf, useFixedBase=True, "
          "flags=URDF_USE_INERTIA_FROM_FILE)`, then `changeDynamics(body, link, linearDamping=0, "
          "angularDamping=0)` for every link and, for every revolute / prismatic joint, "
          "`setJointMotorControl2(body, j, VELOCITY_CONTROL, targetVelocity=0, force=<its URDF friction>)`: "
          "PyBullet's default motors would otherwise lock the joints.", ""]
    return L


def _joints(layout: AssetLayout, report: ExportReport) -> list[str]:
    L = ["## Joints", "", "| joint | type | parent → child | axis | origin (asset frame) | limits | "
         + " | ".join(layout.states) + " | headroom |", "|---" * (7 + len(layout.states)) + "|"]
    for ja in layout.joints:
        r = report.joints[ja.name]
        unit, f = ("rad", np.degrees) if ja.type == "revolute" else ("m", lambda x: x)
        vals = " | ".join(f"{ja.state_values.get(s, float('nan')):.4f}" for s in layout.states)
        room = f"+{r.headroom:.4f} {unit} ({r.headroom_source})" if r.headroom_source else "—"
        lim = f"[{ja.limits[0]:.4f}, {ja.limits[1]:.4f}] {unit}" + (
            f" ({f(ja.limits[1]):.1f}°)" if ja.type == "revolute" else "")
        L.append(f"| `{ja.name}` | {ja.type} | {ja.parent} → {ja.child} | {_fmt(ja.axis)} | {_fmt(r.origin)} | "
                 f"{lim} | {vals} | {room} |")
    return L + [""]


def _dynamics(layout: AssetLayout, report: ExportReport, settings: ExportSettings) -> list[str]:
    L = ["## Dynamics", "", "One rule sets every joint's dynamics from what it moves (written in both files; the "
         "URDF has no armature):", "", *rule_lines(settings.dynamics), "",
         "| joint | m (kg) | I (kg·m² / kg) | G (N·m / N) | damping | frictionloss | armature | effort | velocity |",
         "|---|---|---|---|---|---|---|---|---|"]
    for ja in layout.joints:
        r = report.joints[ja.name]
        L.append(f"| `{ja.name}` | {r.moving_mass:.4g} | {r.moving_inertia:.4g} | {r.gravity_load:.4g} | "
                 f"{ja.damping:.4g} | {ja.frictionloss:.4g} | {ja.armature:.4g} | {ja.effort:.4g} | {ja.velocity:.4g} |")
    return L + ["", "Contact friction: 1.0 sliding (MJCF collision geoms, URDF `<contact><lateral_friction>`).", ""]


def _handles(report: ExportReport) -> list[str]:
    if not report.handles:
        return ["## Handles", "", "No grasp is known for any part.", ""]
    L = ["## Handles", "", "One grasp per movable part: MJCF site / URDF fixed link `<part>_handle` on the part's "
         "body, frame x = the direction the fingers close along, y = along the handle, z = the approach "
         "direction (into the outer face); the MJCF site is a box of half-sizes (width, length, standoff) / 2. "
         "Positions in the asset frame at q = 0.", "",
         "| site | part | position | approach | width (m) | length (m) | standoff (m) | found as |",
         "|---|---|---|---|---|---|---|---|"]
    for name, h in report.handles.items():
        L.append(f"| `{name}` | {h.part} | {_fmt(h.position)} | {_fmt(h.approach)} | {h.width:.4f} | {h.length:.4f} | "
                 f"{h.standoff:.4f} | {h.source} |")
    return L + [""]


def _derivation(report: ExportReport) -> list[str]:
    L = ["## Derivation", "", "| part | visual faces (in → out) | texture | collision | hulls | mass | mass from |",
         "|---|---|---|---|---|---|---|"]
    for name, p in report.parts.items():
        L.append(f"| {name} | {p.input_faces} → {p.visual_faces} | {'yes' if p.textured else 'no'} | "
                 f"{p.collision} | {p.hulls} | {p.mass:.4g} | {p.mass_source} |")
    return L + ["", "Degradations: " + ("none" if not report.degraded else ""), *[f"- {d}" for d in report.degraded]]


def _frames(report: ExportReport, settings: ExportSettings) -> list[str]:
    T = np.asarray(report.world_from_capture)
    return ["", "## Frames", "", "Body/link frames sit at each joint's origin (pivot) with world orientation; meshes "
            "are stored in their body frame; joint axes are given in the joint frame.",
            "Asset world from capture frame (" + ("recentred: base bottom centre at the origin" if settings.recenter
                                                  else "identity: the capture's world frame is kept") + "):", "",
            "```", *[" ".join(f"{v + 0.0: .6f}" for v in np.round(row, 9)) for row in T], "```", "",
            "## Naming", "", "Parts are named by role and place (`base`, `door_left`, `door_top_right`, `flap`, "
            "`door_bottom`, `lid`, `drawer_1` top to bottom, `slider_1`; `--set export.names=old:new,...` renames "
            "them); joints `<link>_joint`; body / link = part name; visual geoms `{part}_visual[_k]`; collision "
            "geoms `{part}_collision_{k}`; grasp sites `{part}_handle`; export_report.json `geom_part` maps every "
            "geom to its part.", ""]


def _fmt(v) -> str:
    return "(" + ", ".join(f"{round(float(x), 6) + 0.0:.4f}" for x in v) + ")"
