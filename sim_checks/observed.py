"""Observation stage of ``validate``: render the MJCF at each observed state from the capture's own cameras
(``sim_checks.render``, the code that synthesizes scenes) and compare with the captured foreground and
depth, per view and per state; write side-by-side PNGs (observed | simulated | error map).

Rows per state:
- 'iou': mean silhouette IoU over views;
- 'region': a quantile over views of the largest connected region where render and capture disagree, as a
  share of the foreground (a part the asset lacks, left shut while the capture shows it open, is one such
  region);
- 'depth': mean over views of the mean |depth error| where both see the object, / diagonal;
- 'depth-parts': the worst part's depth error over the pixels the simulated part covers, median over the
  views that see it, / diagonal. A misplaced door shows here even when the static body dominates the image.
  The median, because a view that sees a few pixels of a part through a gap or along its edge can put its
  mean for that view at a tenth of the diagonal on a part that every other view finds in place.
Part pixels come from the simulated render only; the capture's ground truth is never read.
"""
from __future__ import annotations

import logging
import os

import cv2
import numpy as np
from PIL import Image

from gear.io.loader import load_scene
from gear.io.types import Camera
from sim_checks.asset import AssetFiles
from sim_checks.compare import (depth_edges, depth_mae, disagreement_region, error_map, side_by_side,
                                silhouette_iou)
from sim_checks.kinematics import Setup
from sim_checks.render import RenderJob, render_jobs
from sim_checks.report import Check, bound, flag
from sim_checks.settings import CheckSettings, ObservedSettings

log = logging.getLogger(__name__)
MIN_PART_PIXELS = 20
"""A part's depth error counts in a view only when it covers at least this many measured pixels."""


def select_views(scene, state: int, which: str, max_views: int):
    """(cameras, rgb [N, H, W, 3], alpha [N, H, W], depth [N, H, W], names) of the chosen split(s)."""
    st = scene.state(state)
    splits = {"train": [st.train], "test": [st.test], "all": [st.train, st.test]}
    if which not in splits:
        raise ValueError(f"CheckSettings.observed.views must be 'train', 'test' or 'all', not {which!r}")
    parts = [v for v in splits[which] if len(v)]
    cams = [c for v in parts for c in v.cameras]
    names = [f"{'test' if v is st.test else 'train'}_{n or i}" for v in parts
             for i, n in enumerate(v.names or [""] * len(v))]
    rgb = np.concatenate([v.rgb for v in parts]) if parts else np.zeros((0, 1, 1, 3))
    alpha = np.concatenate([v.alpha for v in parts]) if parts else np.zeros((0, 1, 1))
    depth = np.concatenate([v.depth for v in parts]) if parts else np.zeros((0, 1, 1))
    idx = np.arange(len(cams))
    if max_views and len(cams) > max_views:
        idx = np.unique(np.linspace(0, len(cams) - 1, max_views).round().astype(int))
    return [cams[i] for i in idx], rgb[idx], alpha[idx], depth[idx], [names[i] for i in idx]


def resize_obs(rgb, alpha, depth, w: int, h: int):
    """Area-average an observation to (h, w); depth averages only measured pixels (0 stays 'none')."""
    if rgb.shape[:2] == (h, w):
        return rgb, alpha, depth
    valid = (depth > 0).astype(np.float32)
    r = cv2.resize(rgb.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    a = cv2.resize(alpha.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    vs = cv2.resize(valid, (w, h), interpolation=cv2.INTER_AREA)
    ds = cv2.resize((depth * valid).astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    d = np.where(vs > 0.5, ds / np.maximum(vs, 1e-6), 0.0).astype(np.float32)
    return r, a, d


def in_asset_frame(cam: Camera, W: np.ndarray, scale: float) -> Camera:
    """The capture camera moved into the asset frame (c2w' = W c2w) and resized by ``scale``."""
    c = cam.scaled(scale) if scale != 1.0 else cam
    return Camera(c.width, c.height, c.fx, c.fy, c.cx, c.cy, W @ c.c2w)


def compare_view(obs, sim, parts: tuple[str, ...], focal: float, edge_px: int = 0, edge_slope: float = np.inf,
                 region_tol: float = np.inf, region_open_px: int = 1) -> dict:
    """Per-view numbers: iou, depth MAE (scene units, off depth edges), per-part depth MAE and pixel counts,
    and the largest disagreeing region's share (``disagreement_region`` at depth tolerance ``region_tol``,
    scene units)."""
    rgb, alpha, depth = obs
    iou = silhouette_iou(alpha, sim.alpha)
    region = disagreement_region(alpha, depth, sim.alpha, sim.depth, region_tol, region_open_px)
    skip = depth_edges(sim.depth, sim.alpha, edge_px, edge_slope, focal)
    mae, n = depth_mae(depth, sim.depth, sim.alpha, skip=skip)
    per_part = {}
    for k, name in enumerate(parts):
        m = (sim.part_ids == k) & (depth > 0) & ~skip
        if m.sum() >= MIN_PART_PIXELS:
            per_part[name] = float(np.abs(sim.depth[m] - depth[m]).mean())
    return {"iou": iou, "depth_mae": mae, "depth_pixels": n, "part_depth_mae": per_part, "region": region}


def _state_rows(state: str, views: list[dict], names: list[str], diag: float, settings: ObservedSettings) -> list[Check]:
    ious = np.array([v["iou"] for v in views])
    maes = np.array([v["depth_mae"] for v in views], float)
    w = int(np.argmin(ious))
    rows = [bound("observed", f"{state}/iou", float(ious.mean()), settings.iou_min, ">=", "IoU",
                  f"{len(views)} views; worst {names[w]}: {ious[w]:.4f}")]
    regions = np.array([v["region"] for v in views], float)
    wr = int(np.argmax(regions))
    rows.append(bound("observed", f"{state}/region", float(np.quantile(regions, settings.region_quantile)),
                      settings.region_max, unit="share",
                      detail=f"largest disagreeing region, {settings.region_quantile:g} quantile over {len(views)} "
                             f"views; worst {names[wr]}: {regions[wr]:.4f}"))
    ok = np.isfinite(maes)
    if not ok.any() and not any(v["depth_pixels"] for v in views) and not any(v["part_depth_mae"] for v in views):
        log.warning("%s: the capture has no depth where the asset renders; depth not compared", state)
        return rows + [flag("observed", f"{state}/depth", True, "the capture has no depth measurements: not compared")]
    mean_mae = float(maes[ok].mean()) if ok.any() else float("nan")
    wd = int(np.nanargmax(np.where(ok, maes, -1)))
    rows.append(bound("observed", f"{state}/depth", mean_mae / diag, settings.depth_tol, unit="rel",
                      detail=f"{mean_mae:.4g} scene units; worst {names[wd]}: {maes[wd]:.4g}; "
                             f"{int((~ok).sum())} views without overlap"))
    part_vals: dict[str, list] = {}
    for v in views:
        for p, e in v["part_depth_mae"].items():
            part_vals.setdefault(p, []).append(e)
    if part_vals:
        meds = {p: float(np.median(e)) for p, e in part_vals.items()}
        worst = max(meds, key=meds.get)
        rows.append(bound("observed", f"{state}/depth-parts", meds[worst] / diag, settings.part_depth_tol, unit="rel",
                          detail=f"worst part {worst}: median {meds[worst]:.4g} scene units over "
                                 f"{len(part_vals[worst])} views (largest {max(part_vals[worst]):.4g})"))
    return rows


def run(files: AssetFiles, obj_dir: str, setup: Setup | None, settings: CheckSettings, checks: list[Check],
        messages: list[str], out_dir: str | None) -> tuple[dict, list[str]]:
    """Observed rows for both states; returns (per-view numbers, written image paths relative to out_dir)."""
    o = settings.observed
    if setup is None or not setup.parts:
        checks.append(flag("observed", "render", False, "the MJCF did not load: nothing to render"))
        return {}, []
    try:
        scene = load_scene(obj_dir, load_test=o.views != "train")
    except Exception as e:  # SceneError lists every problem of the capture
        checks.append(flag("observed", "capture", False, f"cannot load the capture {obj_dir}: {e}"))
        return {}, []
    picked = {}
    for s, st in enumerate(scene.states):
        if st.name not in setup.q:
            checks.append(flag("observed", f"{st.name}/render", False, f"the asset carries no joint values for {st.name!r}"))
            continue
        cams, rgb, alpha, depth, names = select_views(scene, s, o.views, o.max_views)
        if not cams:
            checks.append(flag("observed", f"{st.name}/views", False, f"the capture has no {o.views} views"))
            continue
        cams = [in_asset_frame(c, files.world_from_capture, o.render_scale) for c in cams]
        picked[st.name] = (cams, rgb, alpha, depth, names)
    sims = render_states(files.mjcf, picked, setup, checks)
    per_view, images = {}, []
    for state, sim in sims.items():
        rows, per_view[state], imgs = compare_state(state, picked[state], sim, setup, o, out_dir)
        checks.extend(rows)
        images += imgs
    return per_view, images


def render_states(mjcf: str, picked: dict, setup: Setup, checks: list[Check]) -> dict:
    """State -> rendered views, all states in one batch (one compiled model and GL context)."""
    if not picked:
        return {}
    try:
        out = render_jobs(mjcf, [RenderJob(v[0], setup.q[s]) for s, v in picked.items()], part_names=list(setup.parts))
    except Exception as e:
        checks.extend(flag("observed", f"{s}/render", False, f"rendering the asset failed: {e}") for s in picked)
        return {}
    return dict(zip(picked, out))


def compare_state(state: str, picked, sims, setup: Setup, settings: ObservedSettings, out_dir: str | None):
    """Rows, per-view numbers and images of one state."""
    cams, rgb, alpha, depth, names = picked
    views, obs_all = [], []
    for i, (cam, sim) in enumerate(zip(cams, sims)):
        obs = resize_obs(rgb[i], alpha[i], depth[i], cam.width, cam.height)
        obs_all.append(obs)
        views.append({"view": names[i], **compare_view(obs, sim, setup.parts, 0.5 * (cam.fx + cam.fy),
                                                       settings.depth_edge_px, settings.depth_edge_slope,
                                                       settings.region_depth_tol * setup.diagonal,
                                                       settings.region_open_px)})
    rows = _state_rows(state, views, names, max(setup.diagonal, 1e-12), settings)
    imgs = write_images(out_dir, state, views, obs_all, sims, setup.diagonal, settings.images_per_state)
    return rows, views, imgs


def write_images(out_dir, state: str, views, obs_all, sims, diag: float, count: int) -> list[str]:
    """Side-by-side PNGs of the ``count`` lowest-IoU views; paths relative to ``out_dir``."""
    if not out_dir or count <= 0:
        return []
    os.makedirs(os.path.join(out_dir, "check_images"), exist_ok=True)
    order = np.argsort([v["iou"] for v in views], kind="stable")[:count]
    out = []
    for i in order:
        (rgb, alpha, depth), sim = obs_all[i], sims[i]
        err = error_map(alpha, sim.alpha, depth, sim.depth, 0.05 * diag)
        rel = os.path.join("check_images", f"{state}_{views[i]['view']}.png")
        Image.fromarray(side_by_side(rgb, alpha, sim.rgb, sim.alpha, err)).save(os.path.join(out_dir, rel))
        out.append(rel)
    return out
