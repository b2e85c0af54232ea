"""Everything the EM loop reads, prepared once from a scene: region proposals, the other state's depth
cloud, and per-resolution ViewSets (cached)."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

from gear.em.data import ViewSet, make_viewset
from gear.em.icp import DepthCloud, depth_cloud
from gear.em.regions import propose_regions
from gear.em.settings import EMSettings

log = logging.getLogger(__name__)


@dataclass
class EMPrep:
    """Prepared inputs of one EM run (canonical = ``canonical``, other = 1 - canonical)."""

    canonical: int
    """Scene state index of the canonical state."""
    scale: float
    """Object bounding diagonal (scene units)."""
    region_maps: tuple
    """(canonical, other) [N, H, W] int32 region maps of the train views, or (None, None)."""
    region_source: str
    """'scene', 'sam', 'builtin' or 'none'."""
    cloud_other: DepthCloud | None
    """Fused depth of the other state's train views."""
    cloud_canonical: DepthCloud | None
    """Fused depth of the canonical state's train views (orients surfel normals)."""
    test: tuple[ViewSet, ViewSet]
    """Held-out views (canonical, other) at the final EM resolution."""
    notes: list = field(default_factory=list)
    """Degradations."""
    _cache: dict = field(default_factory=dict, repr=False)
    scene: object = field(default=None, repr=False)

    def train_at(self, factor: float) -> tuple[ViewSet, ViewSet]:
        """(canonical, other) train ViewSets at a resolution factor (cached)."""
        key = round(float(factor), 6)
        if key not in self._cache:
            sts = (self.scene.states[self.canonical], self.scene.states[1 - self.canonical])
            self._cache[key] = tuple(make_viewset(st.train, factor, rm) for st, rm in zip(sts, self.region_maps))
        return self._cache[key]


def scene_regions(scene, canonical: int, s: EMSettings) -> tuple[tuple, str, list]:
    """Region maps for the canonical and the other state's train views; records the source."""
    maps, sources, notes = [], [], []
    if s.regions.weight <= 0:
        return (None, None), "none", notes
    for st in (scene.states[canonical], scene.states[1 - canonical]):
        v = st.train
        rp = propose_regions(v.rgb, v.depth, v.alpha, v.regions, sam_checkpoint=s.regions.sam_checkpoint or None,
                             use_scene=s.regions.use_scene)
        maps.append(rp.maps)
        sources.append(rp.source)
        notes.extend(rp.notes)
    source = sources[0] if sources[0] == sources[1] else "+".join(sources)
    if source == "builtin":
        notes.append("region proposals: built-in Felzenszwalb + depth edges (no scene region maps, no SAM)")
    return tuple(maps), source, notes


def prepare_em(scene, canonical: int, scale: float, s: EMSettings) -> EMPrep:
    """Regions, depth cloud and held-out views for an EM run on ``scene``."""
    notes: list[str] = []
    maps, source, rnotes = scene_regions(scene, canonical, s)
    notes += rnotes
    other = scene.states[1 - canonical]
    cloud = cloud_c = None
    if s.icp.warm_start or s.geometric.enabled:
        cloud = depth_cloud(other.train.cameras, other.train.depth, other.train.alpha, s.icp.cloud_voxel * scale)
        can = scene.states[canonical].train
        cloud_c = depth_cloud(can.cameras, can.depth, can.alpha, s.icp.cloud_voxel * scale)
    test = []
    for st in (scene.states[canonical], other):
        views = st.test if len(st.test) else st.train
        if not len(st.test):
            notes.append(f"state {st.name!r} has no test views: model selection on its train views")
        test.append(make_viewset(views, s.resolution_scale, None, s.test_views))
    return EMPrep(canonical, scale, maps, source, cloud, cloud_c, tuple(test), notes, scene=scene)
