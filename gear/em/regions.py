"""Region proposals S^u per view and the seed's region aggregation (sim(u, k) = Σ S^u ⊙ M^k).

Sources, in order of preference (the one that ran is recorded as ``source``):
- 'scene':   region maps shipped with the capture (GEAR's SAM maps, ``Views.regions``);
- 'sam':     Segment Anything in automatic mode (extra ``sam`` + a checkpoint path);
- 'builtin': Felzenszwalb superpixels on RGB (scikit-image), split at depth discontinuities.
Region maps are int32 [N, H, W] with -1 for pixels that belong to no region (background, edges).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from skimage.measure import label
from skimage.segmentation import felzenszwalb

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RegionProposals:
    """Region maps of one split of one state."""

    maps: np.ndarray
    """[N, H, W] int32 region ids, -1 = none (background / depth edge). Ids are unique per view."""
    source: str
    """'scene', 'sam' or 'builtin'."""
    notes: tuple[str, ...] = ()
    """Degradations (e.g. SAM requested but unavailable)."""


def depth_edges(depth: np.ndarray, rel_jump: float) -> np.ndarray:
    """[H, W] bool: pixels where depth jumps by more than ``rel_jump`` × depth to a 4-neighbour
    (relative, so it is independent of the scene's scale)."""
    d = depth.astype(np.float64)
    edge = np.zeros(d.shape, dtype=bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(d, axis=axis))
        ref = np.maximum(np.minimum(np.delete(d, -1, axis=axis), np.delete(d, 0, axis=axis)), 1e-9)
        jump = diff > rel_jump * ref
        if axis == 0:
            edge[:-1] |= jump
            edge[1:] |= jump
        else:
            edge[:, :-1] |= jump
            edge[:, 1:] |= jump
    return edge


def builtin_regions(rgb: np.ndarray, depth: np.ndarray, alpha: np.ndarray, *, scale: float = 100.0,
                    sigma: float = 0.5, min_size_frac: float = 5e-4, depth_rel_jump: float = 0.03) -> np.ndarray:
    """Felzenszwalb superpixels on RGB [H, W, 3], cut at depth discontinuities of ``depth`` [H, W],
    restricted to the foreground ``alpha`` [H, W] > 0.5 -> [H, W] int32 (-1 outside regions)."""
    h, w = depth.shape
    fg = alpha > 0.5
    seg = felzenszwalb(rgb.astype(np.float64), scale=scale, sigma=sigma, min_size=max(4, int(min_size_frac * h * w)))
    keep = fg & ~depth_edges(depth, depth_rel_jump) & (depth > 0)
    lab = label(np.where(keep, seg + 1, 0), background=0, connectivity=1)  # split superpixels at edges
    return (lab - 1).astype(np.int32)


def sam_regions(rgb: np.ndarray, alpha: np.ndarray, checkpoint: str, model_type: str = "vit_h",
                device: str = "cpu") -> np.ndarray:
    """SAM automatic-mode masks of one RGB view painted into one id map (smaller masks on top)."""
    try:
        from segment_anything import SamAutomaticMaskGenerator, sam_model_registry  # optional: the `sam` extra
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("SAM regions need the `sam` extra: pip install 'gear-twin[sam]'") from e
    gen = _sam_generator(checkpoint, model_type, device, sam_model_registry, SamAutomaticMaskGenerator)
    masks = gen.generate((np.clip(rgb, 0, 1) * 255).astype(np.uint8))
    out = np.full(alpha.shape, -1, dtype=np.int32)
    for i, m in enumerate(sorted(masks, key=lambda m: -m["area"])):
        out[m["segmentation"]] = i
    out[alpha <= 0.5] = -1
    return out


_SAM_CACHE: dict = {}


def _sam_generator(checkpoint, model_type, device, registry, generator_cls):
    key = (checkpoint, model_type, device)
    if key not in _SAM_CACHE:
        model = registry[model_type](checkpoint=checkpoint).to(device)
        _SAM_CACHE[key] = generator_cls(model)
    return _SAM_CACHE[key]


def propose_regions(rgb: np.ndarray, depth: np.ndarray, alpha: np.ndarray, scene_regions: np.ndarray | None,
                    *, sam_checkpoint: str | None = None, use_scene: bool = True, **builtin_kw) -> RegionProposals:
    """Region maps for N views: rgb [N, H, W, 3], depth [N, H, W], alpha [N, H, W], optional scene maps
    [N, H, W]. Picks scene -> SAM -> built-in and records which one ran."""
    notes: list[str] = []
    if scene_regions is not None and use_scene:
        maps = np.where(alpha > 0.5, scene_regions.astype(np.int64), -1).astype(np.int32)
        return RegionProposals(maps, "scene")
    if sam_checkpoint:
        try:
            maps = np.stack([sam_regions(rgb[i], alpha[i], sam_checkpoint) for i in range(len(rgb))])
            return RegionProposals(maps, "sam")
        except (ImportError, OSError, RuntimeError) as e:
            msg = f"SAM region proposals unavailable ({e}); using built-in Felzenszwalb+depth regions"
            log.warning(msg)
            notes.append(msg)
    maps = np.stack([builtin_regions(rgb[i], depth[i], alpha[i], **builtin_kw) for i in range(len(rgb))])
    return RegionProposals(maps, "builtin", tuple(notes))


@dataclass(frozen=True)
class CompactRegions:
    """One view's region map prepared for fast aggregation."""

    pixel_index: torch.Tensor
    """[P] long: flat pixel indices that lie in some region."""
    region_of_pixel: torch.Tensor
    """[P] long: compact region id (0..U-1) of each of those pixels."""
    num_regions: int
    """U."""


def compact_regions(region_map: np.ndarray) -> CompactRegions:
    """[H, W] int region map (-1 = none) -> compact ids for ``aggregate_regions``."""
    flat = region_map.reshape(-1)
    pix = np.nonzero(flat >= 0)[0]
    uniq, inv = np.unique(flat[pix], return_inverse=True)
    return CompactRegions(torch.from_numpy(pix).long(), torch.from_numpy(inv.reshape(-1)).long(), int(len(uniq)))


def aggregate_regions(regions: CompactRegions, part_masks: torch.Tensor, boost: torch.Tensor) -> torch.Tensor:
    """The seed's aggregation. part_masks [K+1, H, W] rendered soft masks M^k, boost [K+1] vote weights
    (γ for prismatic parts, 1 otherwise) -> F as a label map [H, W] long (-1 = no target):
    sim(u, k) = Σ_x S^u(x) M^k(x) · boost_k; each region goes to argmax_k; F^k = union of its regions."""
    k1, h, w = part_masks.shape
    m = part_masks.detach().reshape(k1, -1)[:, regions.pixel_index].T  # [P, K+1]
    sim = torch.zeros(regions.num_regions, k1, dtype=m.dtype).index_add_(0, regions.region_of_pixel, m)
    winner = (sim * boost.to(m.dtype)[None]).argmax(dim=1)  # [U]
    out = torch.full((h * w,), -1, dtype=torch.long)
    out[regions.pixel_index] = winner[regions.region_of_pixel]
    return out.reshape(h, w)


def mask_cross_entropy(part_masks: torch.Tensor, target: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """CE(M, F): part_masks [K+1, H, W] composited soft masks (sum over k = alpha), target [H, W] long
    (-1 ignored). Masks are normalized by their sum per pixel before the log."""
    valid = target >= 0
    if not bool(valid.any()):
        return part_masks.sum() * 0.0
    m = part_masks.reshape(part_masks.shape[0], -1)[:, valid.reshape(-1)]  # [K+1, P]
    t = target.reshape(-1)[valid.reshape(-1)]  # [P]
    p = m / m.sum(0, keepdim=True).clamp_min(eps)
    return -torch.log(p.gather(0, t[None]).clamp_min(eps)).mean()
