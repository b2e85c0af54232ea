"""The tables of a benchmark suite run: per object, per family, and the summary the issue's targets are
stated in (success by number of moving parts, median axis error, build times, mesh error, how often the
check's verdict agreed with success)."""
from __future__ import annotations

import statistics

from gear_twin.bench.score import worst


def _median(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(statistics.median(v)) if v else None


def _rate(rows: list[dict]) -> str:
    return f"{sum(bool(r['success']) for r in rows)}/{len(rows)}" if rows else "-"


def _pct(rows: list[dict]) -> float | None:
    return 100.0 * sum(bool(r["success"]) for r in rows) / len(rows) if rows else None


def joint_worst(row: dict) -> dict:
    """Worst Axis Ang / Axis Pos / Geo Dist (revolute degrees, prismatic units) over the matched joints."""
    js = [j for j in (row.get("metrics") or {}).get("joints", []) if j["status"] == "matched"]
    return {"axis_ang": worst(j["axis_ang"] for j in js), "axis_pos": worst(j["axis_pos"] for j in js),
            "geo_rev": worst(j["geo_dist"] for j in js if j["type"] == "revolute"),
            "geo_pri": worst(j["geo_dist"] for j in js if j["type"] == "prismatic")}


def summary(rows: list[dict]) -> dict:
    """The numbers the suite is judged on."""
    scored = [r for r in rows if r.get("parts_true") is not None]
    single = [r for r in scored if r["parts_true"] == 1]
    multi = [r for r in scored if r["parts_true"] >= 2]
    many = [r for r in scored if r["parts_true"] >= 3]
    five = [r for r in scored if r["parts_true"] >= 5]
    fams = sorted({r["family"] for r in rows})
    wrong_count_passed = [r["name"] for r in scored if r["check"] == "PASS" and r["parts_found"] != r["parts_true"]]
    angs = [joint_worst(r)["axis_ang"] for r in scored]
    secs = lambda rs: [r.get("wall_s") for r in rs]  # noqa: E731
    return {
        "objects": len(rows), "scored": len(scored),
        "success": _pct(scored), "success_single": _pct(single), "success_multi": _pct(multi),
        "success_3plus": _pct(many), "n_single": len(single), "n_multi": len(multi), "n_3plus": len(many),
        "per_family": {f: _rate([r for r in scored if r["family"] == f]) for f in fams},
        "median_axis_ang": _median(angs),
        "median_cd_m": _median((r.get("metrics") or {}).get("cd_m", {}).get("mean") for r in scored),
        "median_build_s_single": _median(secs(single)), "median_build_s_5plus": _median(secs(five)),
        "max_build_s": worst(r.get("wall_s") for r in rows),
        "check_agreement": _share([r.get("agree") for r in scored]),
        "check_agreement_recon": _share([r.get("agree_recon") for r in scored]),
        "check_passed_wrong_count": wrong_count_passed,
    }


def _share(flags: list) -> float | None:
    """Percentage of True among the flags that are not None (None when there are none)."""
    known = [bool(f) for f in flags if f is not None]
    return 100.0 * sum(known) / len(known) if known else None


def _f(x, d: int = 3) -> str:
    return "—" if x is None else f"{x:.{d}f}"


def object_table(rows: list[dict]) -> list[str]:
    head = ("| object | family | parts found / true | types (found) | Axis Ang ° worst | Axis Pos worst | "
            "Geo rev ° / pri worst | CD-s | CD-m | CD-w | check | success | build s | peak MB |")
    out = [head, "|---|---|---|---|--:|--:|--:|--:|--:|--:|---|---|--:|--:|"]
    for r in rows:
        w, m = joint_worst(r), r.get("metrics") or {}
        cd = lambda k: _f((m.get(k) or {}).get("mean"), 2)  # noqa: E731
        types = ",".join(t[:3] for t in r.get("types_found", [])) or "—"
        out.append(f"| {r['name']} | {r['family']} | {r.get('parts_found', '—')} / {r.get('parts_true', '—')} | {types} | "
                   f"{_f(w['axis_ang'])} | {_f(w['axis_pos'])} | {_f(w['geo_rev'])} / {_f(w['geo_pri'], 4)} | "
                   f"{cd('cd_s')} | {cd('cd_m')} | {cd('cd_w')} | {r['check']} | {'yes' if r['success'] else 'no'} | "
                   f"{_f(r.get('wall_s'), 0)} | {_f(r.get('peak_mb'), 0)} |")
    return out


def suite_markdown(rows: list[dict], s: dict, options) -> str:
    """suite.md: the summary, per family, then per object."""
    source = "given capture folders" if options.objects else f"{options.split} split"
    L = [f"# gear-twin bench suite: {source}, {s['objects']} objects, noise {options.noise}, "
         f"preset {options.preset}", "",
         "| measure | value |", "|---|--:|",
         f"| success, all scored | {_f(s['success'], 1)} % of {s['scored']} |",
         f"| success, 1 moving part | {_f(s['success_single'], 1)} % of {s['n_single']} |",
         f"| success, 2+ moving parts | {_f(s['success_multi'], 1)} % of {s['n_multi']} |",
         f"| success, 3+ moving parts | {_f(s['success_3plus'], 1)} % of {s['n_3plus']} |",
         f"| median worst axis angle | {_f(s['median_axis_ang'])} ° |",
         f"| median CD-m (x1000) | {_f(s['median_cd_m'], 2)} |",
         f"| median build, 1 part / 5+ parts | {_f(s['median_build_s_single'], 0)} s / {_f(s['median_build_s_5plus'], 0)} s |",
         f"| longest build | {_f(s['max_build_s'], 0)} s |",
         f"| check verdict agrees with success | {_f(s['check_agreement'], 1)} % |",
         f"| ... its reconstruction rows alone (not 'interaction') | {_f(s.get('check_agreement_recon'), 1)} % |",
         f"| check passed a wrong part count | {', '.join(s['check_passed_wrong_count']) or 'never'} |", "",
         "| family | success |", "|---|--:|"]
    L += [f"| {f} | {v} |" for f, v in s["per_family"].items()]
    L += ["", *object_table(rows), ""]
    return "\n".join(L)
