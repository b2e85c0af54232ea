"""Coarse-init settings (preset table ``[init]``, one sub-table per group: ``[init.grid]``, ``[init.search]``,
...); see gear.init.coarse, gear.init.scoring and gear.init.selection. Lengths are relative to the voxel
or the object."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class GridSettings:
    """The voxel grid both states share and its static / dynamic voxel sets (``[init.grid]``)."""

    voxel_frac: float = 0.01
    """Voxel edge as a fraction of the object's bounding diagonal (the seed's 0.1 / 0.01 of its unit
    scale are ~4% / ~0.4% of a diagonal). 1% keeps slim drawer fronts (~8% of the diagonal) dynamic
    after the 1-voxel dilation; flush parts are split by motion, not by a finer grid."""
    bounds_trim: float = 0.002
    """Share of the points ignored on each side, per axis, when the object's bounds are measured
    (``gear.maths.robust_bounds``): stray depth points must not set the voxel size."""
    pad_frac: float = 0.35
    """Grid padding on every side, fraction of the diagonal (room for FFT translations)."""
    dilation: int = 1
    """Morphological dilation of the static set V0 ∩ V1, in voxels (seed: 1)."""
    min_cluster_frac: float = 0.002
    """Components smaller than this fraction of the canonical occupied voxels are ignored."""


@dataclass(frozen=True)
class FreeSpaceSettings:
    """The other state's free space, seen through by its cameras (``[init.free_space]``)."""

    margin: float = 1.5
    """Free space: a voxel centre must lie this many voxels in front of the measured depth."""
    erosion: int = 1
    """Free space is eroded by this many voxels (a voxel next to occupied / occluded space may hold a
    surface the other state's cameras never saw, e.g. a nearly closed lid's underside)."""
    min_views: int = 2
    """Free space needs this many views seeing through the voxel centre."""


@dataclass(frozen=True)
class SearchSettings:
    """The exhaustive rotation × translation search and the hypotheses it proposes (``[init.search]``)."""

    factor: int = 2
    """The FFT rotation × translation search runs on voxels this many times larger."""
    rotation_step_deg: float = 10.0
    """Angle step of the rotation search about each candidate axis."""
    weight_blur: float = 0.5
    """Gaussian blur (coarse voxels) of the FFT overlap weights."""
    peaks_per_rotation: int = 2
    """Translation peaks kept per rotation in the FFT search."""
    candidates_per_cluster: int = 5
    """Distinct rotation hypotheses per component refined by ICP and scored."""
    translation_peaks: int = 4
    """Distinct pure-translation hypotheses per component (rotation = identity)."""
    edge_turns: int = 2
    """Turns about a line through the part's own outline (the hinge of a door is at its edge), from an
    exact-score scan of every searched rotation about pivots at the outline's extreme points and out past
    them to ``hinge_max_dist`` plus the static band near a hinge (gear.init.hypotheses.edge_turns), added to
    the candidates of every cluster (the best this many; 0 = none). The FFT's translation peaks per rotation
    can all land a door flat on a neighbouring front along the same plane, with the hinge far from the door."""
    edge_pivots: int = 8
    """Directions (evenly spaced in the plane across the axis) whose extreme outline point is a pivot."""
    edge_min_cover: float = 0.1
    """An edge turn is proposed only when at least this share of the part lands on the other state's
    dynamic surface: a part that left the cameras' sight lands nowhere seen under any motion, and a turn
    through unobserved space would then compete with its slide on neutral costs alone."""
    edge_sample: int = 300
    """The edge scan scores about this many of the part's voxels (every k-th); its best turns are then
    polished on all of them."""
    axis_slides: int = 2
    """Pure translations along the object's own axes, from an exhaustive 1-D scan of the exact score, added
    to the candidates of every cluster (the best this many over all axes; 0 = none)."""
    axis_snap_deg: float = 15.0
    """Hypotheses whose joint axis is this close to a world / body axis are also tried snapped to it."""
    slides_on_axes: bool = True
    """Slides whose direction is farther than ``axis_snap_deg`` from every world / body axis are dropped,
    and each hypothesis's chosen slide is laid onto its nearest axis (length re-fitted within a voxel):
    furniture slides along its body's axes, and a diagonal slide is a drawer landed on the identical
    front one row up or across."""
    hinge_max_dist: int = 3
    """A revolute hypothesis's axis must pass within this many voxels of an observed point."""
    hinge_at_body: bool = True
    """... and, where it runs alongside the part, within that distance of the static body (voxels occupied
    in both states): a hinge joins the part to the body (see gear.init.hypotheses.hinge_ok)."""
    hinge_on_part: bool = True
    """... and within that distance, plus the band near a hinge that stays static, of the part's own points:
    a hinge is at the part's edge (see gear.init.hypotheses.hinge_on_part)."""
    planar_aspect: float = 3.0
    """PCA aspect ratio above which a component is planar (seed: 3)."""


@dataclass(frozen=True)
class IcpSettings:
    """The ICP polish of every hypothesis (``[init.icp]``)."""

    enabled: bool = True
    """Refine every hypothesis with point-to-plane ICP (open3d)."""
    max_jump: float = 3.0
    """ICP results moving the part by more than this many voxels (mean) from the search are dropped."""
    points: int = 1500
    """Source points per cluster used by ICP (random subset, seeded)."""


@dataclass(frozen=True)
class SupportSettings:
    """When a moved voxel counts as landing on the other state's observed surface (``[init.support]``)."""

    dist: float = 0.9
    """A moved voxel is supported within this many voxels of an other-state point."""
    normal_cos: float = 0.5
    """|n·n'| needed for support (unoriented normals)."""
    color_tol: float | None = None
    """Max RGB distance for support when both states have colours (None: not tested). Off by default:
    rendered / captured colours carry shading, so a face that turns towards or away from the light
    (a flipped lid, a folded-down oven door) changes its RGB far beyond any useful tolerance."""
    color_angle_deg: float | None = 6.0
    """Max angle between the RGB vectors for support (None: not tested). Shading scales a colour, so
    its direction survives a change of orientation; parts have distinct hues, so this keeps identical
    drawers from being matched to each other's slots."""


@dataclass(frozen=True)
class CostSettings:
    """Per-voxel costs of a moved voxel by where it lands, and the coverage reward (``[init.costs]``)."""

    supported: float = 0.0
    """Cost of a moved voxel landing on observed surface."""
    neutral: float = 0.3
    """Cost of a moved voxel landing in occluded / unobserved space."""
    clash: float | None = None
    """Cost of a moved voxel landing on the other state's observed surface of another colour (the
    camera saw something else there). None: as neutral. Off: at 1.0 the boundary voxels of correctly
    moved parts, next to differently coloured surfaces, tipped box_flip and table_drawers."""
    static: float | None = 0.3
    """Cost of a moved voxel landing on the other state's static surface (a voxel observed in both
    states, which the static body already explains: a part there would coincide with the body, e.g.
    a drawer slid onto the flat front of the carcass). None: as supported."""
    violating: float = 1.5
    """Cost of a moved voxel landing in free space."""
    coverage_bonus: float = 1.5
    """Reward per other-state dynamic voxel newly covered by a part."""


@dataclass(frozen=True)
class AcceptSettings:
    """When a hypothesis becomes a movable part, and when two are one part (``[init.accept]``)."""

    min_gain: float = 0.5
    """A part must improve the voxels it takes over by this much on average."""
    min_moved_frac: float = 0.3
    """... and this fraction of them must violate free space when left static."""
    min_part_frac: float = 0.02
    """... and cover at least this fraction of all canonical dynamic voxels (x relax)."""
    min_coverage_frac: float = 0.02
    """... and newly cover other-state dynamic voxels numbering at least this fraction of the voxels
    it takes over: a part seen in one state is seen (somewhere) in the other; a motion that only hides
    voxels in occluded space or on static surface explains nothing (slim drawers: ~0.05, spurious
    splits: < 0.01)."""
    min_part_voxels: int = 8
    """... and at least this many voxels."""
    unseen_moved_frac: float | None = 0.9
    """When no motion passes at all (with either state canonical), the coverage test is waived for
    clusters at least this fraction of whose voxels the other state sees through: the part left its
    place for somewhere that state cannot see (a sliding panel run behind its neighbour), so no
    landing of it can newly cover anything. None: off (the build stops with 'no part moves')."""
    slide_tie: float = 0.1
    """When the best candidate is a slide, the shortest slide of the same cluster, at most half as long,
    that takes over mostly the same voxels with a gain within this fraction of the best's is chosen
    instead (0 = off): two identical fronts side by side both explain a pulled drawer, by its own pull or
    by a long slide onto the neighbour's front (gear.init.selection._shortest_tied_slide)."""
    merge_motion: float = 0.5
    """Two hypotheses are one part when their motions differ by under this many voxels (the same motion
    found twice); farther apart they are two parts, e.g. adjacent drawers pulled a voxel or two apart: the
    EM, at the surfels' resolution, merges touching parts that still move alike (gear.em.merge) ..."""
    merge_gap: float = 3.0
    """... and their voxels are within this many voxels of each other."""


@dataclass(frozen=True)
class SplitSettings:
    """Further motions inside an already explained component (flush parts; ``[init.split]``)."""

    min_gain: float = 0.5
    """A further motion inside an already explained component must gain this much per voxel (a second
    door on the same hinge line lands many voxels in space the first door's motion left occluded, so
    its gain per voxel is modest: fridge 0.97; spurious splits are rejected by
    ``accept.min_coverage_frac``)."""
    min_frac: float = 0.1
    """A further motion inside an already explained component must take over this fraction of it."""
    clearance: float = 3.0
    """Split searches use residual voxels this many voxels away from the voxels an accepted motion
    supports (when enough remain): the hidden far face of a moved slab (a door's inner face) stays
    with its part instead of seeding a duplicate motion."""
    colocate_frac: float = 0.5
    """A split is the same body seen twice, and is rejected, when at least this share of the voxels it
    takes over were not contradicted by the part it splits from and land within 1.5 voxels of where
    that part lands voxels only it supports (two bodies cannot be in one place; noisy box_flip: the
    lid's inner face, hidden under the half turn, slid onto the closed top, where the half turn puts
    the outer face). Voxels the part's motion contradicts need another motion: a real split. 0 = off."""
    rounds: int = 2
    """Rounds of re-searching motions on the unexplained residual of explained components."""


@dataclass(frozen=True)
class SweepSettings:
    """The sweep check: a hypothesis's joint path must not pass through the static body (``[init.sweep]``)."""

    enabled: bool = False
    """Points that pass through the static body along a hypothesis's own joint path count as violating
    (off: on oven / box_flip it did not remove the flipped-slab reading, and drawer runners trip it)."""
    clearance: float = 0.35
    """... 'through' = within this many voxels of a static point mid-path."""
    until: float = 0.85
    """... along this fraction of the path (the end rests against the body)."""
    max_steps: int = 48
    """... path samples (at most; ~half a voxel of motion per step)."""


@dataclass(frozen=True)
class PanelSettings:
    """In-plane sliding panels (gear.init.panels; ``[init.panels]``): a motion that carries a planar strip
    across coplanar static surface (a slide by the panel's width, or a half-turn mirroring the strip) is
    re-read as the whole panel sliding by the strip's width."""

    enabled: bool = True
    """Try the panel reading on every selected part."""
    in_plane_deg: float = 10.0
    """The motion is in the part's plane when it carries the part's centroid within this angle of it."""
    slab: float = 0.5
    """Static voxels are coplanar with the part within this many voxels of its plane (a second panel
    on another track lies a panel thickness plus a gap behind it)."""
    fill_frac: float = 0.7
    """The jump goes through the surface when at least this share of the voxel cells between the strip
    and its landing place, under the strip's footprint, hold coplanar static surface."""


@dataclass(frozen=True)
class ParallelSettings:
    """Parallel slides (gear.init.parallel; ``[init.parallel]``): an explained component re-read as several
    bodies sliding along one of the object's axes by their own lengths (pulled drawers that touch)."""

    enabled: bool = True
    """Try the reading on every explained component."""
    min_gain: float = 0.5
    """A further slide length is added only when the columns it takes save this much cost per voxel (as
    ``split.min_gain``: a length that merely shuffles neutral landings is no body)."""
    margin: float = 0.02
    """The reading replaces the selection's parts of the component when its total cost is lower by this
    fraction of the selection's gain there (and it has more parts)."""
    reach: float = 1.0
    """Slide lengths are scanned from one voxel up to this fraction of the object's diagonal."""
    max_lengths: int = 8
    """A reading that needs this many distinct slide lengths is refused (a turning panel cut into strips
    slid by graded lengths fits better with every strip added, and reaches any cap)."""
    turn_bodies: bool = True
    """Search each body of a reading again with rotations, and turn it when its own turn saves ``min_gain``
    per voxel over its slide and the component's other motions (a door in one component with a pulled
    drawer; gear.init.parallel.turn_bodies)."""
    min_separation: int = 2
    """Two lengths closer than this many voxels are one (a body whose landing is aliased onto two voxel
    layers); bodies pulled by nearly the same amount stay one part here (the EM's split can part them)."""
    refine_iters: int = 5
    """Alternations of column assignment and per-group best length after each added length."""


@dataclass(frozen=True)
class InitSettings:
    """Coarse-init settings (preset table ``[init]``). Lengths are relative to the voxel or object."""

    points: str = "depth"
    """What the pipeline (gear.reconstruct) feeds coarse_init: 'depth' = each state's back-projected train
    depth, fused (the measurement; labels go to the canonical surfels by nearest point), or 'surfels' =
    the fitted surfel centres. On surfels, fridge came out with 3 parts and storage_multi's top drawer
    was lost; on depth all 10 procedural objects are right at full resolution."""
    depth_voxel_frac: float = 0.004
    """... with points = 'depth': fusion voxel, fraction of the bounding diagonal."""
    prismatic_below_deg: float = 10.0
    """Rotation angles below this make the initial guess prismatic (seed's ε)."""
    grid: GridSettings = field(default_factory=GridSettings)
    """Voxel grid and static / dynamic sets."""
    free_space: FreeSpaceSettings = field(default_factory=FreeSpaceSettings)
    """The other state's free space."""
    search: SearchSettings = field(default_factory=SearchSettings)
    """Exhaustive motion search and hypothesis generation."""
    icp: IcpSettings = field(default_factory=IcpSettings)
    """ICP polish of the hypotheses."""
    support: SupportSettings = field(default_factory=SupportSettings)
    """When a moved voxel is supported by the other state's surface."""
    costs: CostSettings = field(default_factory=CostSettings)
    """Per-voxel costs and the coverage reward."""
    accept: AcceptSettings = field(default_factory=AcceptSettings)
    """Part acceptance and merging."""
    split: SplitSettings = field(default_factory=SplitSettings)
    """Splitting explained components into further parts."""
    sweep: SweepSettings = field(default_factory=SweepSettings)
    """The (off by default) sweep check along each joint path."""
    panels: PanelSettings = field(default_factory=PanelSettings)
    """The panel reading of in-plane motions."""
    parallel: ParallelSettings = field(default_factory=ParallelSettings)
    """Explained components re-read as parallel slides."""
