"""CheckReport: every check's measured value, threshold and verdict; json, a rich table and an html section.

A report is a flat, ordered list of ``Check`` rows (one per measured quantity) plus the loader/simulator
messages and the images written. ``passed`` is true only when every row passed. Rows are grouped by
``group``: 'load', 'kinematics', 'agreement', 'observed', 'physics', 'interaction'.
"""
from __future__ import annotations

import html
import json
import math
import os
from dataclasses import asdict, dataclass, field

from rich.table import Table

GROUPS = ("load", "kinematics", "agreement", "observed", "physics", "interaction")
"""Display order of the check groups."""


@dataclass(frozen=True)
class Check:
    """One measured quantity against its threshold."""

    group: str
    """One of ``GROUPS``."""
    name: str
    """Short identifier, e.g. 'mujoco-mjcf/door/qpos' or 'iou/end'."""
    passed: bool
    """Verdict."""
    value: float | None = None
    """Measured value (None for yes/no checks such as loading)."""
    threshold: float | None = None
    """The bound it is held to (None for yes/no checks)."""
    op: str = ""
    """How value relates to threshold when it passes: '<=' or '>='."""
    unit: str = ""
    """Unit of value and threshold ('deg', 'rel', 'IoU', ...); 'rel' = fraction of the bounding diagonal."""
    detail: str = ""
    """Human-readable explanation; for failures, the reason (loader text, which joint, which view)."""


def bound(group: str, name: str, value: float, threshold: float, op: str = "<=", unit: str = "",
          detail: str = "") -> Check:
    """A numeric check: passes when ``value op threshold`` (NaN never passes)."""
    v = float(value)
    ok = math.isfinite(v) and (v <= threshold if op == "<=" else v >= threshold)
    return Check(group, name, bool(ok), v, float(threshold), op, unit, detail)


def flag(group: str, name: str, ok: bool, detail: str = "") -> Check:
    """A yes/no check."""
    return Check(group, name, bool(ok), None, None, "", "", detail)


@dataclass(frozen=True)
class CheckReport:
    """Outcome of ``sim_checks.validate``."""

    asset: str
    """Path of the URDF (or asset folder) checked."""
    observed: str
    """Capture folder compared against ('' when none)."""
    reference: str
    """Where the expected part motion came from: 'result:<dir>' or 'mjcf-keyframes'."""
    diagonal: float
    """Bounding diagonal of the asset at q = 0 (scene units); the scale of every 'rel' threshold."""
    checks: tuple[Check, ...]
    """Every check, in the order run."""
    messages: tuple[str, ...] = ()
    """Loader / simulator text (warnings, errors) and notes on skipped checks."""
    images: tuple[str, ...] = ()
    """Side-by-side PNGs written (observed | simulated | error), relative to ``out_dir``."""
    out_dir: str = ""
    """Folder report.json and the images were written to ('' when not saved)."""
    settings: dict = field(default_factory=dict)
    """The effective CheckSettings (nested dict, one sub-dict per stage group)."""
    timings: dict = field(default_factory=dict)
    """Stage -> seconds."""
    per_view: dict = field(default_factory=dict)
    """State -> list of per-view numbers (view name, iou, depth_mae, part_depth_mae...)."""

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def failures(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if not c.passed)

    def group(self, name: str) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if c.group == name)

    def get(self, name: str) -> Check:
        """The check named ``name`` (KeyError when absent)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check {name!r}; have {[c.name for c in self.checks]}")

    def to_json(self) -> dict:
        d = asdict(self)
        d["passed"] = self.passed
        d["failures"] = [f"{c.group}:{c.name}: {c.detail}" for c in self.failures]
        return _finite(d)

    def summary(self) -> str:
        """One line per failure (or 'all N checks passed')."""
        if self.passed:
            return f"all {len(self.checks)} checks passed"
        return "\n".join(f"FAIL {c.group}:{c.name}: {_fmt_value(c)} {c.detail}".rstrip() for c in self.failures)


def save_report(report: CheckReport, out_dir: str) -> str:
    """Write ``out_dir/report.json``; returns its path."""
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "report.json")
    with open(path, "w") as f:
        json.dump(report.to_json(), f, indent=2)
    return path


def load_report(path: str) -> dict:
    """Read a report.json back (a plain dict)."""
    with open(path) as f:
        return json.load(f)


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def _fmt_num(v: float | None) -> str:
    if v is None:
        return ""
    if v == 0 or 1e-3 <= abs(v) < 1e4:
        return f"{v:.4g}"
    return f"{v:.3e}"


def _fmt_value(c: Check) -> str:
    if c.value is None:
        return "ok" if c.passed else "failed"
    return f"{_fmt_num(c.value)} {c.op} {_fmt_num(c.threshold)} {c.unit}".strip()


def rich_table(report: CheckReport, *, failures_only: bool = False, max_rows: int = 400) -> Table:
    """A ``rich.table.Table`` of the checks (pass/fail, value, threshold, detail)."""
    t = Table(title=f"gear-twin check: {'PASS' if report.passed else 'FAIL'}  ({report.asset})",
              show_lines=False)
    for col in ("group", "check", "result", "value", "bound", "detail"):
        t.add_column(col, overflow="fold")
    rows = [c for g in GROUPS for c in report.group(g) if not (failures_only and c.passed)]
    for c in rows[:max_rows]:
        verdict = "[green]pass[/green]" if c.passed else "[bold red]FAIL[/bold red]"
        bnd = f"{c.op} {_fmt_num(c.threshold)} {c.unit}".strip() if c.threshold is not None else ""
        t.add_row(c.group, c.name, verdict, _fmt_num(c.value), bnd, c.detail)
    if len(rows) > max_rows:
        t.add_row("…", f"{len(rows) - max_rows} more rows in report.json", "", "", "", "")
    return t


def html_section(report: CheckReport, rel_to: str | None = None, *, max_images: int = 8) -> str:
    """An embeddable ``<section>`` (no <html>/<head>) with the verdict, the check table and the
    side-by-side images. Image paths are made relative to ``rel_to`` (the folder of the page that embeds
    it; default: the report's own folder)."""
    esc = html.escape
    ok = report.passed
    head = (f'<section class="gear-check"><h2>Simulation check: '
            f'<span style="color:{"#080" if ok else "#c00"}">{"PASS" if ok else "FAIL"}</span></h2>'
            f'<p>asset <code>{esc(report.asset)}</code>; observed <code>{esc(report.observed or "-")}</code>; '
            f'reference motion: {esc(report.reference)}; bounding diagonal {report.diagonal:.4g}</p>')
    rows = []
    for g in GROUPS:
        for c in report.group(g):
            colour = "#080" if c.passed else "#c00"
            bnd = f"{c.op} {_fmt_num(c.threshold)} {c.unit}" if c.threshold is not None else ""
            rows.append(f'<tr><td>{esc(g)}</td><td>{esc(c.name)}</td><td style="color:{colour}">'
                        f'{"pass" if c.passed else "FAIL"}</td><td>{esc(_fmt_num(c.value))}</td>'
                        f'<td>{esc(bnd)}</td><td>{esc(c.detail)}</td></tr>')
    table = ('<table border="1" cellspacing="0" cellpadding="3"><tr><th>group</th><th>check</th><th>result</th>'
             '<th>value</th><th>bound</th><th>detail</th></tr>' + "".join(rows) + "</table>")
    msgs = "".join(f"<li><pre>{esc(m)}</pre></li>" for m in report.messages)
    msgs = f"<h3>Messages</h3><ul>{msgs}</ul>" if msgs else ""
    imgs = []
    for rel in report.images[:max_images]:
        path = os.path.join(report.out_dir, rel)
        src = os.path.relpath(path, rel_to) if rel_to else rel
        imgs.append(f'<figure><img src="{esc(src)}" style="max-width:100%"><figcaption>{esc(rel)} '
                    f'(observed | simulated | error)</figcaption></figure>')
    return head + table + msgs + "".join(imgs) + "</section>"
