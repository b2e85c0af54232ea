"""Articulation metrics as the seed (GEAR) and ArtGS define them (see DESIGN.md "Metrics").

- Axis Ang: min(theta, 180 - theta) between axis directions, degrees.
- Axis Pos (revolute only): distance between the two axis lines x 10.
- Geo Dist: revolute arccos((tr(R_a R_b^T) - 1) / 2) in degrees between the predicted and the GT
  start -> end rotations; prismatic |t_a - t_b| between the start -> end translations.
- Predicted and GT joints are matched over assignments with equal type minimising the summed error
  (axis_ang + axis_pos + geo_dist, as ArtGS); an exact linear assignment, identical to trying every
  permutation. GT joints left without a same-type prediction are failures, not crashes.
- CD: symmetric chamfer of squared L2 distances (mean each way, summed) x 1000 between 10k surface
  samples of each mesh; CD-s static part, CD-m mean over movable parts, CD-w whole object; both
  states; averaged over 3 seeds. Each seed draws the predicted then the GT samples from one
  generator (independent draws, as ArtGS), so CD of a mesh with itself is small but not 0.
- Handle error (when gt/handles.json exists): for each GT movable part paired with a predicted part
  (the CD pairing), the distance from the predicted handle's position (result.json ``handles``, the
  canonical state's frame) to the nearest true handle of that part in the same state: to its centre
  line (a bar's axis segment, ``length`` long; 'handle_error') and to its centre ('handle_centre_error').
Ground truth is read through ``gear.io.gt``; only metrics, eval and tests may read it.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from gear.io.gt import GTHandle, load_gt
from gear.io.result import load_result, part_mesh_path
from gear.maths import geodesic, line_angle, rotation_matrix, unit

log = logging.getLogger(__name__)

CD_SCALE = 1000.0
"""Chamfer distances are reported x 1000 (ArtGS / GEAR tables)."""
N_SAMPLES = 10_000
"""Surface samples per mesh."""
SEEDS = (0, 1, 2)
"""Sampling seeds averaged over."""
_UNMATCHED = 1e9  # assignment cost of a forbidden (type-mismatched) pair


@dataclass(frozen=True)
class JointMotion:
    """A joint and its start -> end motion, common to predictions and ground truth."""

    type: str
    """'revolute' or 'prismatic'."""
    axis: np.ndarray
    """[3] axis direction (normalised on use)."""
    origin: np.ndarray
    """[3] a point on the axis."""
    motion: float
    """Signed value change start -> end: radians (revolute) or scene units (prismatic)."""


def _unit(v) -> np.ndarray:
    return unit(np.asarray(v, dtype=np.float64).reshape(3))


def axis_angle_deg(d_a, d_b) -> float:
    """Angle between two axis directions ignoring sign: min(theta, 180 - theta) in degrees."""
    return float(np.degrees(line_angle(d_a, d_b)))


def line_distance(o_a, d_a, o_b, d_b) -> float:
    """Distance between the lines (o_a, d_a) and (o_b, d_b)."""
    o_a, o_b = np.asarray(o_a, np.float64), np.asarray(o_b, np.float64)
    d_a, d_b = _unit(d_a), _unit(d_b)
    n = np.cross(d_a, d_b)
    nn = float(np.linalg.norm(n))
    if nn < 1e-6:  # parallel: distance of o_b from line a
        return float(np.linalg.norm(np.cross(o_b - o_a, d_a)))
    return float(abs(np.dot(n, o_a - o_b)) / nn)


def axis_pos(o_a, d_a, o_b, d_b) -> float:
    """Axis Pos = line distance x 10 (revolute joints only)."""
    return 10.0 * line_distance(o_a, d_a, o_b, d_b)


def geodesic_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Geodesic angle in degrees between two rotations: arccos((tr(R_a R_b^T) - 1) / 2)."""
    return float(np.degrees(geodesic(R_a, R_b)))


def joint_errors(pred: JointMotion, gt: JointMotion) -> dict:
    """{'axis_ang', 'axis_pos' (None for prismatic), 'geo_dist'} for two joints of the same type."""
    if pred.type != gt.type:
        raise ValueError(f"joint types differ ({pred.type} vs {gt.type}); errors are only defined for equal types")
    ang = axis_angle_deg(pred.axis, gt.axis)
    if gt.type == "revolute":
        pos = axis_pos(pred.origin, pred.axis, gt.origin, gt.axis)
        geo = geodesic_deg(rotation_matrix(pred.axis, pred.motion), rotation_matrix(gt.axis, gt.motion))
        return {"axis_ang": ang, "axis_pos": pos, "geo_dist": geo}
    geo = float(np.linalg.norm(pred.motion * _unit(pred.axis) - gt.motion * _unit(gt.axis)))
    return {"axis_ang": ang, "axis_pos": None, "geo_dist": geo}


def _cost(e: dict) -> float:
    return e["axis_ang"] + (e["axis_pos"] or 0.0) + e["geo_dist"]


def match_joints(preds: list[JointMotion], gts: list[JointMotion]) -> list[dict]:
    """One record per GT joint: {'gt', 'pred' (index or None), 'status', errors...}.

    ``status``: 'matched', 'type_mismatch' (only predictions of another type were left) or 'missing'
    (no valid prediction left; predictions of type 'invalid' never match). Maximises the number of
    same-type matches, then minimises the summed error — the optimum over all permutations.
    """
    cost = np.full((len(gts), len(preds)), _UNMATCHED)
    errs: dict[tuple[int, int], dict] = {}
    for i, g in enumerate(gts):
        for j, p in enumerate(preds):
            if p.type == g.type:
                errs[i, j] = joint_errors(p, g)
                cost[i, j] = min(_cost(errs[i, j]), _UNMATCHED / 10)
    pairs = {}
    if cost.size:
        rows, cols = linear_sum_assignment(cost)
        pairs = {int(i): int(j) for i, j in zip(rows, cols) if (i, j) in errs}
    left = [j for j in range(len(preds)) if j not in pairs.values() and preds[j].type in ("revolute", "prismatic")]
    out = []
    for i, g in enumerate(gts):
        rec = {"gt": i, "type": g.type, "pred": pairs.get(i), "axis_ang": None, "axis_pos": None, "geo_dist": None}
        if i in pairs:
            rec.update(status="matched", **errs[i, pairs[i]])
        else:
            rec["status"] = "type_mismatch" if left else "missing"
        out.append(rec)
    return out


def sample_surface(mesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """[n, 3] points uniformly on the surface (area-weighted); vertices for point clouds."""
    v = np.asarray(mesh.vertices, dtype=np.float64)  # [V, 3]
    f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), int)), dtype=np.int64)  # [F, 3]
    if len(v) == 0:
        raise ValueError("empty mesh")
    if len(f) == 0:
        return v[rng.integers(0, len(v), n)]
    tri = v[f]  # [F, 3, 3]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)  # [F]
    if not area.sum() > 0:
        return v[rng.integers(0, len(v), n)]
    face = rng.choice(len(f), size=n, p=area / area.sum())  # [n]
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    w = np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)  # [n, 3] barycentric
    return np.einsum("nk,nkd->nd", w, tri[face])


def chamfer_points(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric chamfer of squared L2: mean_a min_b |a-b|^2 + mean_b min_a |a-b|^2 (no scaling)."""
    d_ab, _ = cKDTree(b).query(a, k=1)  # [Na]
    d_ba, _ = cKDTree(a).query(b, k=1)  # [Nb]
    return float(np.mean(d_ab**2) + np.mean(d_ba**2))


def mesh_chamfer(pred, gt, n_samples: int = N_SAMPLES, seeds=SEEDS) -> float:
    """CD x 1000 between two meshes, averaged over ``seeds``."""
    vals = []
    for s in seeds:
        rng = np.random.default_rng(s)
        pa = sample_surface(pred, n_samples, rng)
        pb = sample_surface(gt, n_samples, rng)
        vals.append(CD_SCALE * chamfer_points(pa, pb))
    return float(np.mean(vals))


def mean_or_none(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None



def _pred_motions(result) -> tuple[list[JointMotion], list[str]]:
    """JointMotion per predicted joint (start -> end = value difference) and problems found."""
    out, problems = [], []
    for j in result.joints:
        sv = j.state_values
        if "start" not in sv or "end" not in sv:
            problems.append(f"predicted joint of part {j.part} lacks a 'start' or 'end' state value")
            motion = 0.0
        else:
            motion = float(sv["end"]) - float(sv["start"])
        axis, origin = np.asarray(j.axis, np.float64), np.asarray(j.origin, np.float64)
        jtype = j.type
        if not (np.all(np.isfinite(axis)) and np.linalg.norm(axis) > 1e-12 and np.all(np.isfinite(origin))
                and np.isfinite(motion)) or jtype not in ("revolute", "prismatic"):
            problems.append(f"predicted joint of part {j.part} is invalid (type {j.type!r}, axis {axis.tolist()}, "
                            f"origin {origin.tolist()}, motion {motion}); it matches nothing")
            jtype = "invalid"
        out.append(JointMotion(jtype, axis, origin, motion))
    return out, problems


def _load_mesh(path: str | None):
    """trimesh mesh, or None when the file is missing, unreadable or empty."""
    if path is None:
        return None
    try:
        m = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - any reader failure is reported as a missing mesh
        log.warning("cannot read mesh %s (%s)", path, e)
        return None
    return m if len(m.vertices) else None


def _load_meshes(result, result_dir: str, gt) -> tuple[dict, dict]:
    """Predicted meshes {(part index, state)} (plus 'whole' = concatenation of the parts) and GT
    meshes {(0..K or 'whole', state)}; absent meshes are None."""
    pred, ref = {}, {}
    for state in ("start", "end"):
        for pos, part in enumerate(result.parts):
            pred[part.index, state] = _load_mesh(part_mesh_path(result_dir, result, pos, state))
        parts = [pred[p.index, state] for p in result.parts if pred[p.index, state] is not None]
        pred["whole", state] = trimesh.util.concatenate(parts) if parts else None
        for k in list(range(gt.num_movable + 1)) + ["whole"]:
            ref[k, state] = _load_mesh(gt.mesh_path(state, k))
    return pred, ref


def _pair_cd(a: dict, b: dict, n_samples: int, seeds) -> dict:
    """{'start', 'end', 'mean'} CD x 1000 between state -> mesh dicts; None where a mesh is absent."""
    out = {s: (None if a.get(s) is None or b.get(s) is None else mesh_chamfer(a[s], b[s], n_samples, seeds))
           for s in ("start", "end")}
    out["mean"] = None if None in out.values() else 0.5 * (out["start"] + out["end"])
    return out


def _by_state(meshes: dict, key) -> dict:
    return {s: meshes.get((key, s)) for s in ("start", "end")}


def _pair_parts(result, matches: list[dict], pred: dict, ref: dict) -> list[tuple[int, int | None, str]]:
    """(GT movable part 1..K, predicted part or None, how) for CD-m: through the joint matching first;
    predicted parts left over go to GT parts left over by the smallest (quick, 2k-sample) CD."""
    pairs = [(m["gt"] + 1, result.joints[m["pred"]].part, "joint") for m in matches if m["pred"] is not None]
    used = {p for _, p, _ in pairs}
    free_pred = [j.part for j in result.joints if j.part not in used]
    free_gt = [m["gt"] + 1 for m in matches if m["pred"] is None]
    if free_pred and free_gt:
        cost = np.full((len(free_gt), len(free_pred)), _UNMATCHED)
        for a, g in enumerate(free_gt):
            for b, p in enumerate(free_pred):
                cd = _pair_cd(_by_state(pred, p), _by_state(ref, g), 2000, SEEDS[:1])["mean"]
                cost[a, b] = _UNMATCHED if cd is None else cd
        rows, cols = linear_sum_assignment(cost)
        pairs += [(free_gt[a], free_pred[b], "geometry") for a, b in zip(rows, cols) if cost[a, b] < _UNMATCHED]
    paired = {g for g, _, _ in pairs}
    pairs += [(g, None, "none") for g in free_gt if g not in paired]
    return sorted(pairs, key=lambda t: t[0])


def point_segment_distance(p, a, b) -> float:
    """Distance from point ``p`` [3] to the segment from ``a`` to ``b`` ([3] each)."""
    p, a, b = (np.asarray(x, np.float64) for x in (p, a, b))
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-24), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def handle_errors(result, gt_handles: tuple[GTHandle, ...], pairs: list[tuple[int, int | None, str]]) -> list[dict]:
    """One record per GT movable part that has a true handle: {'gt_part', 'pred_part', 'kind', 'source',
    'error', 'centre_error'} (errors None when the part is unpaired or has no predicted handle)."""
    state = result.canonical_state
    pred = {h.part: h for h in result.handles}
    out = []
    for g, p, _ in pairs:
        true = [h for h in gt_handles if h.gt_part == g and state in h.states]
        if not true:
            continue
        rec = {"gt_part": g, "pred_part": p, "kind": None, "source": None, "error": None, "centre_error": None}
        h = pred.get(p) if p is not None else None
        if h is not None:
            errs = [(point_segment_distance(h.position, *t.states[state].segment()),
                     float(np.linalg.norm(np.subtract(h.position, t.states[state].position))), t.kind) for t in true]
            err, centre, kind = min(errs)
            rec.update(kind=kind, source=h.source, error=err, centre_error=centre)
        out.append(rec)
    return out


def evaluate(result_dir: str, obj_dir: str, *, n_samples: int = N_SAMPLES, seeds=SEEDS) -> dict:
    """All metrics of a reconstruction (RESULT_DIR, see gear.io.result) against ``obj_dir/gt``.

    Returns a json-ready dict: per-joint records and their means ('axis_ang', 'axis_pos' over revolute,
    'geo_dist' over all matched as ArtGS, plus 'geo_dist_rot_deg' / 'geo_dist_trans' split by type),
    'cd_s' / 'cd_m' / 'cd_w' as {'start', 'end', 'mean'}, per-part CDs and a list of 'failures'.
    """
    result, gt = load_result(result_dir), load_gt(obj_dir)
    preds, failures = _pred_motions(result)
    matches = match_joints(preds, [JointMotion(j.type, np.asarray(j.axis), np.asarray(j.origin), j.motion)
                                   for j in gt.joints])
    for m in matches:
        m["pred_part"] = None if m["pred"] is None else result.joints[m["pred"]].part
        if m["status"] != "matched":
            failures.append(f"GT joint {m['gt']} ({m['type']}): {m['status'].replace('_', ' ')}")
    pred, ref = _load_meshes(result, result_dir, gt)
    failures += [f"GT mesh missing: {p}" for p in gt.missing]
    cd_parts, pairs = [], _pair_parts(result, matches, pred, ref)
    for g, p, how in pairs:
        cd = _pair_cd(_by_state(pred, p), _by_state(ref, g), n_samples, seeds) if p is not None else \
            {"start": None, "end": None, "mean": None}
        cd_parts.append({"gt_part": g, "pred_part": p, "pairing": how, **cd})
        if cd["mean"] is None:
            failures.append(f"CD of GT part {g}: " + ("no predicted part" if p is None else "mesh missing"))
    cd_s = _pair_cd(_by_state(pred, 0), _by_state(ref, 0), n_samples, seeds)
    cd_w = _pair_cd(_by_state(pred, "whole"), _by_state(ref, "whole"), n_samples, seeds)
    failures += [f"{name}: mesh missing" for name, cd in (("CD-s", cd_s), ("CD-w", cd_w)) if cd["mean"] is None]
    handles = handle_errors(result, gt.handles, pairs)
    failures += [f"handle of GT part {h['gt_part']}: " + ("no predicted part" if h["pred_part"] is None else
                 "no predicted handle") for h in handles if h["error"] is None]
    ok = [m for m in matches if m["status"] == "matched"]
    return {
        "result_dir": result_dir, "obj_dir": obj_dir,
        "num_joints_gt": gt.num_movable, "num_joints_pred": len(result.joints), "num_failed": len(failures),
        "joints": matches,
        "axis_ang": mean_or_none(m["axis_ang"] for m in ok),
        "axis_pos": mean_or_none(m["axis_pos"] for m in ok if m["type"] == "revolute"),
        "geo_dist": mean_or_none(m["geo_dist"] for m in ok),
        "geo_dist_rot_deg": mean_or_none(m["geo_dist"] for m in ok if m["type"] == "revolute"),
        "geo_dist_trans": mean_or_none(m["geo_dist"] for m in ok if m["type"] == "prismatic"),
        "cd_s": cd_s,
        "cd_m": {k: mean_or_none(c[k] for c in cd_parts) if all(c[k] is not None for c in cd_parts) else None
                 for k in ("start", "end", "mean")},
        "cd_w": cd_w, "cd_parts": cd_parts,
        "handles": handles, "handle_error": mean_or_none(h["error"] for h in handles),
        "handle_error_max": max((h["error"] for h in handles if h["error"] is not None), default=None),
        "handle_centre_error": mean_or_none(h["centre_error"] for h in handles),
        "failures": failures,
        "settings": {"n_samples": n_samples, "seeds": list(seeds), "cd_scale": CD_SCALE},
    }
