"""EMSettings: every knob of the EM refinement (presets in configs/*.toml, table [em]).

The schedule is EMSettings' own fields; every other concern is one nested frozen dataclass, set in a
preset as a sub-table (``[em.icp]``) or on the command line as a dotted path (``--set em.icp.iters=20``):
learning rates, surfel appearance, region aggregation, KNN smoothness, ICP, the geometric E-step warm
start, connectivity, and the model-selection passes after the EM (prune, axis snap, merge, free-space
relabel; gear.em.selection).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class LearningRates:
    """Adam learning rates of the E- and M-steps."""

    mask: float = 0.05
    """Adam learning rate of the per-surfel mask logits."""
    rotation: float = 2e-4
    """Adam learning rate of the real (rotation) part of each part's dual quaternion."""
    translation: float = 2e-4
    """Adam learning rate of the dual (translation) part, relative to the object's bounding diagonal."""


@dataclass(frozen=True)
class AppearanceSettings:
    """Training of the canonical surfels' colours and opacities during EM."""

    train: bool = False
    """Also refine surfel colours/opacities during EM (the seed keeps training the Gaussians)."""
    opacity_reset_every: int = 3000
    """Opacity reset interval while ``train`` (0 = never); parts with fewer surfels than
    ``opacity_reset_min_surfels`` are skipped."""
    opacity_reset_min_surfels: int = 2000
    """Parts with fewer surfels keep their opacity at a reset (the seed: 2000)."""


@dataclass(frozen=True)
class RegionSettings:
    """Region proposals and the seed's region aggregation (gear.em.regions)."""

    weight: float = 0.1
    """λ_SAM: weight of CE(M, F), the region-aggregation loss (the seed: 0.1)."""
    prismatic_vote_boost: float = 4.0
    """γ: region votes for prismatic parts are multiplied by this (the seed: 4)."""
    sam_checkpoint: str = ""
    """Path to a SAM checkpoint: enables SAM automatic regions when the ``sam`` extra is installed."""
    use_scene: bool = True
    """Use region maps shipped with the capture when present."""


@dataclass(frozen=True)
class KnnSettings:
    """The KNN mask-consistency loss of the E-step."""

    weight: float = 0.1
    """λ_KNN: weight of the KNN mask-consistency loss (the seed: 0.1)."""
    neighbors: int = 3
    """Neighbours per surfel in the KNN loss (the seed: 3)."""


@dataclass(frozen=True)
class ICPSettings:
    """Point-to-plane ICP against the back-projected depth (a CPU shortcut of the M-step, and the fits of
    the selection passes)."""

    warm_start: bool = True
    """Warm-start every M-step by point-to-plane ICP of each part's surfels against the other state's
    back-projected depth (a CPU shortcut; the render-loss M-step still runs after it)."""
    from_depth: bool = True
    """ICP source = the canonical state's observed depth points, labelled by their nearest surfel
    (else the surfel centres)."""
    max_points: int = 40000
    """At most this many ICP source points (evenly strided)."""
    radii: tuple[float, ...] = (0.08, 0.04, 0.02, 0.01, 0.005, 0.003)
    """ICP correspondence radii, relative to the object's bounding diagonal, coarse to fine."""
    degenerate: float = 0.0
    """ICP directions whose information (Hessian eigenvalue) is below this fraction of the strongest keep
    their current value (full rigid ICP)."""
    degenerate_prismatic: float = 0.02
    """The same for translation-only ICP of prismatic parts: a flush drawer front barely constrains
    sliding in its own plane, so those directions stay at the coarse init's motion."""
    iters: int = 15
    """ICP iterations per radius."""
    free_space_guard: float = 0.05
    """The warm start keeps a part's start motion when ICP's puts more than this share of the part's points
    into space the other state's cameras see through (``free_space.views`` / ``free_space.margin``) than
    the start did: ICP matches only what lands on observed surface, so a surface the other state hides
    (a drawer's inside) can pull the part onto the wrong one (0 = never refuse)."""
    cloud_voxel: float = 0.002
    """Voxel of the fused depth cloud, relative to the bounding diagonal."""


@dataclass(frozen=True)
class GeometricSettings:
    """The geometric warm start of every E-step (gear.em.estep.geometric_relabel)."""

    enabled: bool = True
    """Warm-start every E-step's logits with the geometric evidence (each surfel's distance to the other
    state's depth under each part's motion); the render-loss E-step still runs after it."""
    margin: float = 0.004
    """A surfel is re-labelled only when one part explains it better by this much (relative to the
    bounding diagonal) and lies within ``radius`` of the observed depth."""
    radius: float = 0.01
    """Distance (relative to the bounding diagonal) within which a moved surfel counts as observed."""


@dataclass(frozen=True)
class ConnectivitySettings:
    """One rigid part is one connected body (gear.em.estep.connected_cleanup; also the touch test of
    gear.em.merge)."""

    enabled: bool = True
    """After each E-step keep each movable part's largest connected piece of surfels (a rigid part is
    one body); stray pieces go to the part their neighbours belong to."""
    radius: float = 3.0
    """Neighbour radius of that connectivity, in multiples of the median surfel spacing."""


@dataclass(frozen=True)
class AxisSnapSettings:
    """Joint axes aligned with the static body's frame where the data agree (gear.em.snap)."""

    angle_deg: float = 15.0
    """After selection, a joint axis within this angle of the static body's frame (its plane normals and
    edges) is re-fitted with the axis fixed to that direction and kept if the data agree (0 = off; see
    gear.em.snap). Wide on purpose: a direction the depth does not constrain (a flush drawer's sideways
    slide, kept at the coarse init's guess) takes the frame; one it does constrain must fit as well."""
    rmse_tol: float = 0.25
    """... the aligned joint's point-to-plane RMS over the points both fits match may be worse by this
    fraction (a free fit also fits the noise: on washer the true, aligned axis has a 5% higher RMS; an
    axis 0.5° off the frame raises it several-fold) ..."""
    min_common: float = 0.5
    """... when those common points are at least this share of the free fit's matched points (else the
    aligned joint must match at least as many points, with an RMS within the same tolerance) ..."""
    loss_tol: float = 0.05
    """... and its held-out render loss by this fraction. The held-out loss also carries the surfaces one
    state never saw (box_flip's lid top is seen only when closed): there the aligned joint fits the depth
    10x better (RMS) and is 0.03° from the truth instead of 0.15°, yet renders 2.8% worse."""


@dataclass(frozen=True)
class PivotSettings:
    """Revolute pivots fitted again against both states' depth, on the final parts (gear.em.pivot)."""

    enabled: bool = True
    """Last of the selection passes, once the relabels have settled which points are each part's: every
    revolute joint's angle and pivot (its axis fixed) are fitted again on the canonical points moved onto
    the other state's depth and the other state's points where the part lands moved back onto the canonical
    depth. The forward fits alone leave a door's pivot weakly held along its own plane."""
    loss_tol: float = 0.0
    """... and the new joint is kept when its held-out render loss is worse by at most this fraction. The
    refit moves a pivot by millimetres and the held-out loss by about 1% or less either way; with a 1%
    tolerance, refits that moved right pivots away were kept, so the views must not be worse."""


@dataclass(frozen=True)
class MergeSettings:
    """Two movable parts that touch and move alike are one part (gear.em.merge)."""

    tol: float = 0.01
    """After every M-step, two movable parts whose motions differ by less than this (RMS over their
    surfels, relative to the bounding diagonal) and whose surfels touch are merged into one: two states
    cannot tell them apart (0 = never merge)."""
    rmse_tol: float = 0.25
    """... or when the bigger part's motion puts the smaller one's observed depth on the other state's
    depth with an RMS at most this fraction worse than its own motion does ..."""
    min_common: float = 0.5
    """... over common matched points that are at least this share of its own motion's matches (a
    symmetric piece spun by ICP to another motion that fits as well)."""
    min_inliers: float = 0.1
    """The depth test speaks only when the smaller part's own motion puts at least this share of its
    observed depth on the other state's depth: a motion a little off the truth (a drawer pulled 1 cm short)
    matches only a few stray points, and any other motion matches those as well."""


@dataclass(frozen=True)
class FreeSpaceSettings:
    """The free-space relabel of the selected iterate (gear.em.relabel)."""

    enabled: bool = True
    """On the selected iterate, a surfel that its part's motion puts in space the other state's cameras
    see through moves to the nearest part whose motion does not (gear.em.relabel; motions unchanged)."""
    views: int = 2
    """... seen through by at least this many views of the other state ..."""
    margin: float = 0.01
    """... by a depth margin of this fraction of the bounding diagonal."""


@dataclass(frozen=True)
class UnseenSettings:
    """The unseen-surfel relabel of the selected iterate (gear.em.relabel.unseen_relabel)."""

    enabled: bool = True
    """On the selected iterate, with two or more hinged parts: a hinged part's surfel that one hinged
    part's motion decisively puts on the other state's observed surface (facing the same way, nearer
    than under any other hinged part's motion by a margin: the larger of ``geometric.margin`` x the
    object's scale and half the other state's cloud spacing) takes that part; one that none does
    (hidden under every motion, such as a closed door's inside face, or on the strip along a hinge line
    that two doors share, where their motions barely differ) is re-read from the shown surfels around it
    along the surfel graph (the harmonic fixed point of the KNN prior, which the E-step's few iterations
    reach only near the evidence). Hinged parts only: a door's hidden inside face lies a panel's
    thickness from its seen front, but a drawer's hidden box reaches its depth behind its front, often
    nearer another drawer's front, so its neighbours' labels would be wrong there. Static labels are
    never touched or given."""


@dataclass(frozen=True)
class SplitSettings:
    """One movable part that holds two bodies moved by different amounts along one joint is split
    (gear.em.split)."""

    enabled: bool = True
    """On the selected iterate, every movable part is tested for two bodies that moved along its joint
    by different amounts (drawers pulled nearly alike, doors on one hinge line opened nearly alike)."""
    radius: float = 0.02
    """Correspondence radius of the test's fits, relative to the bounding diagonal (never below 3x the
    other state's point spacing)."""
    neighbors: int = 8
    """Neighbours per depth point in the graph that smooths the residuals and grows the pieces."""
    seed_sigma: float = 1.0
    """A piece is seeded where the step along the joint that best fits a point's neighbourhood changes its
    residuals (RMS) by more than this many times the residuals' spread about those local fits (robust, per
    part): one piece where the step is negative, one where it is positive. The same margin decides the
    scan's votes and the rounds' reassignments."""
    rounds: int = 2
    """After the first fit, this many rounds of: every depth point of the part to the piece whose motion
    fits it better by more than ``seed_sigma`` x the residual spread (grown along the graph where neither
    does), then each piece's amount refit."""
    scan: float = 0.1
    """Where no two opposite offsets seed pieces (the part's motion fits one body), steps along the joint
    are scanned up to this fraction of the bounding diagonal of displacement at the part's farthest point,
    for another body that fits at another step ..."""
    scan_steps: int = 30
    """... in this many steps each way."""
    min_seed: float = 0.03
    """Each seed region must hold at least this share of the part's depth points."""
    min_share: float = 0.1
    """Each piece must hold at least this share of the part's depth points."""
    improve: float = 0.3
    """The pieces' motions must lower the part's mean absolute residual by at least this fraction."""
    separation: float = 3.0
    """... and move the part's points apart by at least this many times the pieces' typical residual (RMS
    distance between the two motions' images of the part's points, against the median absolute residual
    of the points the pieces' motions match)."""
    max_new: int = 6
    """At most this many parts are added by splits."""


@dataclass(frozen=True)
class SpinSettings:
    """A panel that turned about its own face normal is read as a slide where a slide fits as well
    (gear.em.spin): a rectangle turned half round about the normal through the middle of its path lands
    exactly where the same rectangle slid along that path, so two states cannot tell a sliding panel from
    that turn, and the slide is the motion furniture makes."""

    enabled: bool = True
    """On the selected iterate, every revolute part that spun in its own plane is tested as a slide."""
    min_angle_deg: float = 60.0
    """Only turns of at least this angle (a panel maps onto itself under a half turn, a square one under a
    quarter turn too)."""
    normal_deg: float = 20.0
    """The turn's axis lies within this angle of the part's thinnest direction (its face normal)."""
    flatness: float = 0.5
    """The part is a panel: the spread of its depth points along their thinnest direction is under this
    share of the spread along the middle one."""
    tolerance: float = 0.05
    """The slide is kept when its point-to-point cost (mean distance of the part's depth points to the other
    state's, truncated at ``radius``) is at most the turn's times 1 + this, and its held-out render loss at
    most the turn's times 1 + this / 5."""
    radius: float = 0.02
    """Truncation / correspondence radius of that cost, relative to the bounding diagonal (never below 3x
    the other state's point spacing)."""


@dataclass(frozen=True)
class AbsorbSettings:
    """A movable part that a touching part, or the static body, explains as well in the other state's views
    is not a part of its own (gear.em.absorb): a surface one state hides can follow any motion that lands
    it on some observed surface or out of sight."""

    enabled: bool = True
    """After the split, every movable part is tested against its touching neighbours, smallest first."""
    tolerance: float = 0.2
    """A part joins its best neighbour when that model's error on the pixels where the two renders differ
    is at most 1 + this times the current model's (a real part moved the wrong way costs several times more
    there: its observed surface is left bare, or it lands in seen free space)."""
    views: int = 16
    """Train views of the other state used besides the held-out ones (evenly spaced; 0 = held-out only): a
    few held-out views at the EM resolution leave a small part a handful of differing pixels."""
    pixel_depth: float = 0.01
    """Two renders differ at a pixel when their depths differ by this fraction of the bounding diagonal; it
    is also the depth error that counts as a full miss."""
    pixel_rgb: float = 0.1
    """... or their mean colours differ by this much (0-1) ..."""
    pixel_alpha: float = 0.3
    """... or their opacities by this much."""


@dataclass(frozen=True)
class PruneSettings:
    """Movable parts that nothing supports are dropped after selection (their surfels become static)."""

    min_support: float = 0.002
    """A movable part of the selected iterate whose motion puts fewer than this share of all canonical
    depth points on the other state's observed surface is dropped (its surfels become static): a
    78-surfel sliver of table_drawers matched 0.03% of them, its smallest real drawer 1.2%."""
    min_surfels: int = 30
    """A movable part left with fewer canonical surfels is dropped (recorded as a degradation)."""


@dataclass(frozen=True)
class EMSettings:
    """Settings of the E/M alternation, region aggregation, joint classification and the CPU shortcuts.
    Defaults are the seed's values (paper preset); configs/fast.toml scales the iteration counts."""

    iterations: int = 30000
    """Total EM iterations (the seed: 30k after 30k per-state iterations)."""
    alternate_every: int = 500
    """E-step and M-step each run this many iterations before switching (the seed: 500)."""
    classify_at: int = 10000
    """Iteration at which joint types are decided (the seed: 10k of 30k)."""
    schedule: Literal["em", "joint", "staged"] = "em"
    """'em' alternates; 'joint' optimizes masks and motions together (soft blending); 'staged' runs all
    E-step iterations, then all M-step iterations (the seed's two ablations)."""
    first_step: Literal["E", "M"] = "E"
    """Which step the 'em' alternation starts with ('M' lets the first E-step see ICP-refined motions)."""
    prismatic_threshold_deg: float = 10.0
    """Rotation below this angle at ``classify_at`` -> prismatic (rotation fixed to identity)."""
    resolution_scale: float = 1.0
    """Images are rendered at this fraction of the capture resolution (final stage of coarse-to-fine)."""
    coarse_to_fine: tuple[float, ...] = ()
    """Earlier resolution fractions, used for equal shares of the iterations before ``resolution_scale``."""
    logit_init: float = 4.0
    """Magnitude of the initial logit of a surfel's labelled part."""
    select_after_estep: bool = True
    """Also evaluate the held-out loss (a selection checkpoint) after every E-step, not only M-steps."""
    test_views: int = 0
    """Held-out views per state used for model selection (0 = all)."""
    seed: int = 0
    """Random seed (view order, initialisation)."""
    lr: LearningRates = field(default_factory=LearningRates)
    """Adam learning rates (``[em.lr]``)."""
    appearance: AppearanceSettings = field(default_factory=AppearanceSettings)
    """Surfel colour / opacity training and the opacity reset (``[em.appearance]``)."""
    regions: RegionSettings = field(default_factory=RegionSettings)
    """Region proposals and the region-aggregation loss (``[em.regions]``)."""
    knn: KnnSettings = field(default_factory=KnnSettings)
    """The KNN mask-consistency loss (``[em.knn]``)."""
    icp: ICPSettings = field(default_factory=ICPSettings)
    """ICP against the back-projected depth (``[em.icp]``)."""
    geometric: GeometricSettings = field(default_factory=GeometricSettings)
    """The E-step's geometric warm start (``[em.geometric]``)."""
    connectivity: ConnectivitySettings = field(default_factory=ConnectivitySettings)
    """One part = one connected body (``[em.connectivity]``)."""
    axis_snap: AxisSnapSettings = field(default_factory=AxisSnapSettings)
    """Selection pass: joint axes aligned with the static frame (``[em.axis_snap]``)."""
    merge: MergeSettings = field(default_factory=MergeSettings)
    """Parts that touch and move alike are merged, during the EM and after the axis snap (``[em.merge]``)."""
    pivot: PivotSettings = field(default_factory=PivotSettings)
    """Selection pass: revolute pivots fitted again against both states' depth (``[em.pivot]``)."""
    free_space: FreeSpaceSettings = field(default_factory=FreeSpaceSettings)
    """Selection pass: the free-space relabel (``[em.free_space]``)."""
    unseen: UnseenSettings = field(default_factory=UnseenSettings)
    """Selection pass: labels of surfels no motion shows, re-read from the shown ones around them (``[em.unseen]``)."""
    spin: SpinSettings = field(default_factory=SpinSettings)
    """Selection pass: a panel that turned in its own plane is read as a slide where a slide fits as well
    (``[em.spin]``)."""
    split: SplitSettings = field(default_factory=SplitSettings)
    """Selection pass: a part holding two bodies moved by different amounts along its joint is split
    (``[em.split]``)."""
    absorb: AbsorbSettings = field(default_factory=AbsorbSettings)
    """Selection pass: a movable part that a touching part or the static body explains as well is absorbed
    (``[em.absorb]``)."""
    prune: PruneSettings = field(default_factory=PruneSettings)
    """Selection passes: unsupported and too small movable parts are dropped (``[em.prune]``)."""
