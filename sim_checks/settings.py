"""``CheckSettings``: thresholds and run parameters of ``sim_checks.validate`` (preset table ``[check]``,
one sub-table per stage: ``[check.kinematics]``, ``[check.observed]``, ``[check.physics]``,
``[check.interaction]``). Lengths are fractions of the asset's bounding diagonal at q = 0 ('rel').
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class KinematicsSettings:
    """The kinematics / agreement stage: link motions vs the reference, servo drive from 'start' to 'end'."""

    rot_tol_deg: float = 0.1
    """Largest link rotation error (degrees) vs the reference motion, and between simulators."""
    trans_tol: float = 1e-3
    """Largest link-centre translation error vs the reference motion and between simulators (rel). The
    reference is the result's joint motion (reconstruction projects each part's motion onto its 1-DoF
    joint and records the residual screw in the result's evidence), so this measures the export alone."""
    ramp_s: float = 1.0
    """Seconds over which servo targets move from the 'start' to the 'end' value."""
    settle_s: float = 1.0
    """Seconds the servos then hold the 'end' value before poses are read."""
    servo_hz: float = 25.0
    """MuJoCo servo natural frequency (Hz); gains kp = M ω², kv = 2 M ω from each joint's inertia."""


@dataclass(frozen=True)
class ObservedSettings:
    """The observed stage: the asset rendered from the capture's cameras vs the captured views."""

    iou_min: float = 0.95
    """Smallest mean silhouette IoU (simulated vs observed foreground) per state."""
    depth_tol: float = 0.01
    """Largest mean |simulated - observed depth| per state, over pixels both see (rel)."""
    part_depth_tol: float = 0.02
    """Largest per-part depth error (rel): per view, the mean |simulated - observed depth| over the pixels the
    simulated part covers; per state, the median of that over the views that see the part, for its worst
    part. The same 2% of the diagonal at which ``region_depth_tol`` calls a pixel wrong: a part in the wrong
    place is off by several times that (BENCHMARKS.md has the values right and wrong builds gave)."""
    depth_edge_px: int = 1
    """Depth errors skip pixels within this many pixels of a simulated depth discontinuity or of the
    simulated silhouette's border, where a sub-pixel camera error makes the difference meaningless (0 = none)."""
    depth_edge_slope: float = 4.0
    """A depth discontinuity is a depth range inside that window above this many times the window's width at
    that depth (surfaces steeper than atan(4) = 76 deg to the image plane count as edges)."""
    region_max: float = 0.03
    """Largest disagreeing region allowed per state: in each view, the largest connected region where the
    render and the capture disagree (silhouette, or depth beyond ``region_depth_tol``), as a share of both
    foregrounds' union; the state's value is the ``region_quantile`` of that share over its views. A part
    the asset lacks (left shut with the body while the capture shows it open) or a part in the wrong place
    is one such region, however small its share of the whole view's mean depth error."""
    region_depth_tol: float = 0.02
    """A pixel both see disagrees when the depths differ by more than this (rel)."""
    region_open_px: int = 1
    """Radius (pixels) of the opening that removes thin seams from the disagreement mask before regions are
    counted (silhouette borders and depth edges never line up to the pixel)."""
    region_quantile: float = 0.75
    """Quantile over views of the per-view largest region: a part is seen from some views only, and one odd
    view alone does not fail a state."""
    views: str = "all"
    """Observed views to compare: 'train', 'test' or 'all'."""
    max_views: int = 0
    """Use at most this many views per state, evenly spaced (0 = all)."""
    render_scale: float = 1.0
    """Resolution factor for the comparison (observations are resized by area averaging)."""
    images_per_state: int = 3
    """Side-by-side PNGs written per state (the views with the lowest IoU)."""


@dataclass(frozen=True)
class PhysicsSettings:
    """The physics sanity stage: free and random-target runs in both simulators, penetration at rest."""

    sim_seconds: float = 10.0
    """Length of each physics sanity run (free, then random targets), simulated seconds."""
    target_period_s: float = 1.0
    """Random-target runs pick a new target every this many seconds (ramped over half of it)."""
    random_servo_hz: float = 2.0
    """Servo natural frequency (Hz) for the random-target run (a gentle, robot-like servo)."""
    max_speed_rad: float = 50.0
    """Largest revolute joint speed (rad/s) before a run counts as an explosion."""
    max_speed_rel: float = 20.0
    """Largest prismatic joint speed (diagonals/s) before a run counts as an explosion."""
    limit_tol: float = 0.02
    """Allowed excursion beyond a joint limit during physics runs, as a fraction of the joint's range."""
    penetration_tol: float = 0.01
    """Deepest allowed penetration between non-adjacent links at the observed states (rel)."""


@dataclass(frozen=True)
class GeometrySettings:
    """The interaction-geometry stage (sim_checks.interaction_geometry): collision geometry against the
    visual surface along rays, and the density implied by each body's mass and collision solid."""

    offset_median: float = 0.003
    """Largest median |first collision hit - first visual hit| along the rays (rel)."""
    offset_p95: float = 0.008
    """Largest 95th percentile of the same offsets (rel)."""
    one_sided_max: float = 0.05
    """Largest share of rays that hit only one of visual / collision (a silhouette grown or shrunk)."""
    directions: int = 96
    """Exterior ray directions, spread evenly over the sphere."""
    grid: int = 24
    """Each exterior direction casts a grid × grid bundle of parallel rays over the bounding sphere."""
    from_below: bool = False
    """Also cast exterior rays that start below the floor the asset stands on (its lowest point): they
    hit the underside, which a capture rarely sees and the scene's floor hides."""
    interior_points: int = 6
    """Ray origins inside the object's cavities (free points enclosed by the visual surface; 0 = none)."""
    interior_rays: int = 256
    """Rays cast from each interior point, spread over the sphere."""
    density_min: float = 50.0
    """Smallest plausible density (kg / m^3) of a body's collision solid (light foam / balsa is ~100)."""
    density_max: float = 3000.0
    """Largest plausible density (kg / m^3; aluminium is 2700; a solid-steel twin is implausible)."""
    volume_samples: int = 200000
    """Monte-Carlo points per body measuring its collision solid's volume."""


@dataclass(frozen=True)
class InteractionSettings:
    """The interaction-dynamics stage (sim_checks.interaction_dynamics): a fingertip reaching each handle site,
    the same push in MuJoCo and PyBullet, the object left alone at its keyframes."""

    finger_radius: float = 0.005
    """Radius of the free spherical fingertip moved onto each handle site (rel)."""
    approach_from: float = 0.1
    """The fingertip starts this far in front of the handle, along the site's approach axis (rel)."""
    push_s: float = 1.0
    """Longest push: each movable joint, from closed, gets the same generalized force in both simulators until
    MuJoCo's travel reaches ``push_travel`` of the observed opening, or for this long."""
    push_travel: float = 0.25
    """The push ends where MuJoCo has moved the joint this share of its observed opening; the damping term of
    the force is damping × this travel per ``push_s``."""
    push_excess: float = 0.5
    """The push exceeds the joint's static resistance (friction + the larger gravity load of closed and open)
    by this share of it. A push that only just balances the resistance leaves a net force of a percent or
    so of it, and the travel then turns on how each simulator models static friction, not on the asset."""
    push_tol: float = 0.25
    """Largest |PyBullet travel − MuJoCo travel| / MuJoCo travel after the push."""
    rest_s: float = 5.0
    """Seconds the object is left alone (gravity on) at the ``closed`` and ``open`` keyframes."""
    rest_drift_rad: float = 0.01
    """Largest drift of a hinge at rest (rad)."""
    rest_drift_rel: float = 0.002
    """Largest drift of a slide at rest (rel)."""


@dataclass(frozen=True)
class CheckSettings:
    """Thresholds and run parameters of ``validate`` (preset table ``[check]``): one group per stage, plus
    the simulator settings every stage shares."""

    kinematics: KinematicsSettings = field(default_factory=KinematicsSettings)
    """Kinematics / agreement tolerances and the servo drive."""
    observed: ObservedSettings = field(default_factory=ObservedSettings)
    """Which views are compared, at what resolution, against which thresholds."""
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    """Physics sanity runs and their bounds."""
    geometry: GeometrySettings = field(default_factory=GeometrySettings)
    """Collision-to-visual offset and mass-plausibility bounds."""
    interaction: InteractionSettings = field(default_factory=InteractionSettings)
    """Handle reach, MuJoCo / PyBullet push agreement and rest stability."""
    gravity_feedforward: bool = True
    """Add the gravity/Coriolis bias to the MuJoCo servo set-point (without it a servo sags by bias / kp);
    both the kinematics drive and the random-target run."""
    pybullet_force_scale: float = 1.0
    """PyBullet POSITION_CONTROL force = this × the URDF effort limit (kinematics drive and random targets)."""
    pybullet_timestep: float = 1.0 / 240.0
    """PyBullet time step (s); MuJoCo uses the asset's own."""
    seed: int = 0
    """Seed of the random joint targets."""
