"""What `gear-twin build` leaves beside the asset: report.html (+ report_files/), settings.json,
settings.toml (the effective settings as a preset, to repeat a run), build.json (status, timings,
degradations) and FAILED when the check failed.

report.html shows the input views (RGB | depth), the part-segmentation renders per state (from
result/renders/), the joint axes projected into an input view of each state with that view's camera,
the sim-vs-observed images of the check, the joint table, per-stage timings and every degradation.
Images are files under report_files/ (or the result/ and check/ folders) linked relatively, so the
folder can be moved or zipped as a whole.
"""
from __future__ import annotations

import glob
import html
import json
import math
import os

import numpy as np
from PIL import Image, ImageDraw

from sim_checks import html_section
from twin.report import ExportReport

FILES = "report_files"
PALETTE = ((150, 150, 150), (230, 64, 51), (51, 140, 230), (64, 191, 77), (242, 179, 38), (166, 89, 217),
           (38, 204, 204), (230, 115, 179))
"""Part colours (0 = static), the same order as the segmentation renders."""


# ----------------------------------------------------------------------------- settings files
def _toml_value(v) -> str:
    if v is None:
        return '"none"'  # TOML has no null; gear_twin.config coerces "none" back to None for optional fields
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, float) or math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return json.dumps(str(v))


def settings_toml(sections: dict[str, dict], header: str = "") -> str:
    """A preset file (gear_twin.config format) holding every field of every section; a nested settings
    section becomes a sub-table (``[export.coacd]``)."""
    lines = [f"# {line}" for line in header.splitlines()]

    def table(name: str, fields: dict) -> None:
        lines.extend(["", f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in fields.items() if not isinstance(v, dict)])
        for k, v in fields.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for name, fields in sections.items():
        table(name, fields)
    return "\n".join(lines) + "\n"


def write_settings(out_dir: str, eff) -> None:
    """settings.json (flags + every section) and settings.toml (replayable with --preset)."""
    sections = eff.sections()
    write_json(os.path.join(out_dir, "settings.json"), {"run": eff.run, "settings": sections})
    head = ("Effective settings of a `gear-twin build` run. Repeat it with\n"
            f"  gear-twin build OBJ_DIR -o OUT/asset.urdf --preset settings.toml"
            + (f" --seed {eff.run['seed']}" if eff.run.get("seed") is not None else "")
            + (f" --num-parts {eff.run['num_parts']}" if eff.run.get("num_parts") is not None else ""))
    with open(os.path.join(out_dir, "settings.toml"), "w") as f:
        f.write(settings_toml(sections, head))


# ----------------------------------------------------------------------------- images
def _save(img: np.ndarray, path: str) -> None:
    Image.fromarray(np.clip(np.asarray(img) * 255.0, 0, 255).round().astype(np.uint8)).save(path)


def _on_white(views, i: int) -> np.ndarray:
    a = views.alpha[i][..., None]  # [H, W, 1]
    return views.rgb[i] * a + (1.0 - a)  # [H, W, 3]


def _depth_grey(d: np.ndarray) -> np.ndarray:
    """[H, W] depth -> [H, W, 3] grey (near bright, no measurement white)."""
    valid = d > 0
    out = np.ones(d.shape + (3,))
    if valid.any():
        lo, hi = np.percentile(d[valid], 1), np.percentile(d[valid], 99)
        g = 0.85 - 0.75 * np.clip((d - lo) / max(hi - lo, 1e-12), 0, 1)
        out[valid] = g[valid][:, None]
    return out


def input_images(scene, n: int, files_dir: str) -> list[tuple[str, str]]:
    """report_files/input_{state}_{k}.png (RGB on white | depth) for n evenly spaced train views."""
    out = []
    for st in scene.states:
        v = st.train
        for k, i in enumerate(np.unique(np.linspace(0, len(v) - 1, min(n, len(v))).round().astype(int))):
            path = os.path.join(files_dir, f"input_{st.name}_{k}.png")
            _save(np.concatenate([_on_white(v, i), _depth_grey(v.depth[i])], axis=1), path)
            out.append((f"{st.name}: train view {v.names[i] if v.names else i}", os.path.join(FILES, os.path.basename(path))))
    return out


def project(cam, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[N, 3] world points -> ([N, 2] pixel coordinates, [N] z-depth) with an OpenCV camera."""
    X = pts @ cam.w2c[:3, :3].T + cam.w2c[:3, 3]  # [N, 3] camera frame
    z = X[:, 2]
    zs = np.where(np.abs(z) < 1e-12, 1e-12, z)
    return np.stack([cam.fx * X[:, 0] / zs + cam.cx, cam.fy * X[:, 1] / zs + cam.cy], axis=1), z


def clip_segment(cam, a: np.ndarray, b: np.ndarray, near: float):
    """The part of the 3D segment a-b in front of the camera (z >= near) in pixels, or None."""
    za, zb = (float(z) for z in project(cam, np.stack([a, b]))[1])
    if za < near and zb < near:
        return None
    if za < near or zb < near:  # move the hidden end onto the near plane
        t = (near - za) / (zb - za)
        p = a + t * (b - a)
        a, b = (p, b) if za < near else (a, p)
    uv, _ = project(cam, np.stack([a, b]))
    return uv


def joint_segments(result, diag: float, state_is_canonical: bool) -> list[tuple[int, str, np.ndarray, np.ndarray]]:
    """(part, type, start, end) world segments to draw per joint: a revolute axis line through the pivot
    (±0.5 diagonal); a prismatic arrow from the part centre along the motion (observed amount)."""
    segs = []
    for j in result.joints:
        o, d = np.asarray(j.origin, float), np.asarray(j.axis, float)
        d = d / max(np.linalg.norm(d), 1e-12)
        if j.type == "revolute":
            segs.append((j.part, j.type, o - 0.5 * diag * d, o + 0.5 * diag * d))
        else:
            amt = [v for s, v in j.state_values.items() if s != result.canonical_state]
            amt = float(amt[0]) if amt else 0.0
            length = amt if abs(amt) > 0.05 * diag else math.copysign(0.3 * diag, amt or 1.0)
            start = o if state_is_canonical else o + amt * d  # the part centre in this state
            segs.append((j.part, j.type, start, start + (length if state_is_canonical else -length) * d))
    return segs


def best_view(views, result) -> int:
    """The view seeing every joint axis most side-on (largest min |sin(view dir, axis)|); first on ties."""
    axes = [np.asarray(j.axis, float) / max(np.linalg.norm(j.axis), 1e-12) for j in result.joints]
    if not axes or not len(views):
        return 0
    score = [min(float(np.linalg.norm(np.cross(c.c2w[:3, 2], a))) for a in axes) for c in views.cameras]
    return int(np.argmax(score))


def axis_image(views, i: int, result, diag: float, canonical: bool, path: str, min_px: int = 384) -> None:
    """Input view i with the joint axes drawn over it (projected with the view's own camera)."""
    cam = views.cameras[i]
    base = Image.fromarray((np.clip(_on_white(views, i), 0, 1) * 255).astype(np.uint8))
    f = max(1, int(math.ceil(min_px / max(cam.width, cam.height))))
    img = base.resize((cam.width * f, cam.height * f), Image.BILINEAR)
    draw = ImageDraw.Draw(img)
    w = max(2, f)
    for part, kind, a, b in joint_segments(result, diag, canonical):
        uv = clip_segment(cam, a, b, near=1e-3 * diag)
        if uv is None:
            continue
        uv = uv * f
        col = PALETTE[part % len(PALETTE)]
        draw.line([tuple(uv[0]), tuple(uv[1])], fill=col, width=w)
        if kind == "revolute":
            mid = 0.5 * (uv[0] + uv[1])
            draw.ellipse([mid[0] - 2 * w, mid[1] - 2 * w, mid[0] + 2 * w, mid[1] + 2 * w], outline=col, width=w)
        else:  # arrow head at the end
            d = uv[1] - uv[0]
            n = np.linalg.norm(d)
            if n > 1e-6:
                d, p = d / n, np.array([-d[1], d[0]]) / n
                head = [tuple(uv[1]), tuple(uv[1] - 4 * w * d + 2 * w * p), tuple(uv[1] - 4 * w * d - 2 * w * p)]
                draw.polygon(head, fill=col)
    img.save(path)


def axis_images(scene, result, diag: float, files_dir: str) -> list[tuple[str, str]]:
    """report_files/axes_{state}.png for each state."""
    out = []
    for st in scene.states:
        i = best_view(st.train, result)
        path = os.path.join(files_dir, f"axes_{st.name}.png")
        axis_image(st.train, i, result, diag, st.name == result.canonical_state, path)
        out.append((f"{st.name}: joint axes over train view {st.train.names[i] if st.train.names else i}",
                    os.path.join(FILES, os.path.basename(path))))
    return out


# ----------------------------------------------------------------------------- html
def _figs(items: list[tuple[str, str]], width: str = "32%") -> str:
    esc = html.escape
    return "".join(f'<figure style="display:inline-block;width:{width};margin:4px;vertical-align:top">'
                   f'<img src="{esc(src)}" style="width:100%"><figcaption>{esc(cap)}</figcaption></figure>'
                   for cap, src in items)


def _table(header: list[str], rows: list[list]) -> str:
    esc = html.escape
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table border="1" cellspacing="0" cellpadding="4"><tr>{head}</tr>{body}</table>'


def _vec(v) -> str:
    return "(" + ", ".join(f"{float(x):+.4f}" for x in v) + ")"


def joint_rows(asset_report: ExportReport) -> list[list]:
    rows = []
    for name, j in asset_report.joints.items():
        rev = j.type == "revolute"
        val = lambda x: f"{math.degrees(x):.3f}°" if rev else f"{x:.5f}"  # noqa: E731
        vals = ", ".join(f"{s} {val(v)}" for s, v in j.state_values.items())
        rows.append([name, j.type, f"{j.parent} → {j.child}", _vec(j.axis), _vec(j.origin), vals,
                     f"[{val(j.limits[0])}, {val(j.limits[1])}]"])
    return rows


def timing_rows(outcome, result, check) -> list[list]:
    rows = [[k, f"{v:.2f}"] for k, v in outcome.timings.items()]
    rows += [[f"reconstruct/{k}", f"{v:.2f}"] for k, v in (result.timings or {}).items()]
    rows += [[f"check/{k}", f"{float(v):.2f}"] for k, v in (check.timings or {}).items()]
    return rows


def write_html(out_dir: str, scene, result, asset_report: ExportReport, check, outcome, pre: dict, sections: dict) -> str:
    esc = html.escape
    files = os.path.join(out_dir, FILES)
    os.makedirs(files, exist_ok=True)
    diag = check.diagonal if check.diagonal == check.diagonal and check.diagonal > 0 else pre.get("tol", 0.02) / 0.02
    inputs = input_images(scene, sections["build"]["report_views"], files)
    axes = axis_images(scene, result, float(diag), files)
    segs = [(os.path.splitext(os.path.basename(p))[0] + " (observed | parts)", os.path.relpath(p, out_dir))
            for p in sorted(glob.glob(os.path.join(out_dir, "result", "renders", "*.png")))]
    ok = outcome.passed
    status = (f'<h2 style="color:{"#080" if ok else "#c00"}">{"PASS" if ok else "FAILED"}</h2>'
              + ("" if ok else "<p>The asset was written but failed these checks:</p><ul>"
                 + "".join(f"<li>{esc(f)}</li>" for f in outcome.failures) + "</ul>"))
    degraded = "".join(f"<li>{esc(d)}</li>" for d in outcome.degraded) or "<li>nothing</li>"
    notes = "".join(f"<li>{esc(m)}</li>" for m in check.messages)
    body = [
        f"<h1>gear-twin build: {esc(os.path.basename(scene.root.rstrip(os.sep)))}</h1>", status,
        f"<p>capture <code>{esc(scene.root)}</code>; canonical state <b>{esc(result.canonical_state)}</b>; "
        f"regions: {esc(result.region_source)}; motion pre-check: {esc(json.dumps(pre.get('moved_frac')))}</p>",
        '<p>Files: <a href="asset.urdf">asset.urdf</a> · <a href="asset.xml">asset.xml</a> · '
        '<a href="scene.xml">scene.xml</a> · <a href="README.md">README.md</a> · <a href="result/result.json">'
        'result/result.json</a> · <a href="check/report.json">check/report.json</a> · '
        '<a href="settings.toml">settings.toml</a></p>',
        "<h2>Joints</h2>", _table(["joint", "type", "parent → child", "axis", "origin", "observed", "limits"],
                                  joint_rows(asset_report)),
        "<h2>Joint axes over the object</h2>", _figs(axes, "45%"),
        "<h2>Input views (RGB | depth)</h2>", _figs(inputs),
        "<h2>Part segmentation per state</h2>", _figs(segs, "45%") or "<p>(no renders)</p>",
        html_section(check, os.path.dirname(check.out_dir) if check.out_dir else out_dir),  # final paths
        "<h2>What degraded</h2>", f"<ul>{degraded}</ul>",
        f"<h3>Check notes</h3><ul>{notes}</ul>" if notes else "",
        "<h2>Timings (s)</h2>", _table(["stage", "seconds"], timing_rows(outcome, result, check)),
        "<h2>Settings</h2><details><summary>effective settings (settings.toml)</summary><pre>"
        + esc(settings_toml(sections)) + "</pre></details>",
    ]
    path = os.path.join(out_dir, "report.html")
    with open(path, "w") as f:
        f.write('<!doctype html><html><head><meta charset="utf-8"><title>gear-twin build report</title>'
                '<style>body{font-family:sans-serif;max-width:1200px;margin:auto}td,th{font-size:13px}</style>'
                "</head><body>" + "\n".join(body) + "</body></html>")
    return path


def write_outputs(out_dir: str, scene, result, asset_report: ExportReport, check, eff, outcome, pre: dict) -> str:
    """Every file of the build besides the asset, result and check (see module doc)."""
    write_settings(out_dir, eff)
    status = {"status": "passed" if outcome.passed else "failed", "failures": outcome.failures,
              "degraded": outcome.degraded, "timings": outcome.timings, "precheck": pre,
              "attempts": outcome.attempts, "retry": outcome.retry_note,
              "joints": [{"part": j.part, "type": j.type, "axis": j.axis, "origin": j.origin,
                          "state_values": j.state_values} for j in result.joints]}
    write_json(os.path.join(out_dir, "build.json"), status)
    if not outcome.passed:
        with open(os.path.join(out_dir, "FAILED"), "w") as f:
            f.write("This asset failed its simulation check (see report.html / check/report.json):\n"
                    + "".join(f"- {x}\n" for x in outcome.failures))
    return write_html(out_dir, scene, result, asset_report, check, outcome, pre, eff.sections())


def write_json(path: str, data) -> None:
    """json.dump with numpy scalars/arrays converted."""
    def conv(x):
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, (np.floating, np.integer)):
            return x.item()
        return str(x)

    with open(path, "w") as f:
        json.dump(data, f, indent=2, default=conv)
