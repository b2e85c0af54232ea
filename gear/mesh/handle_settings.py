"""Settings of the closed-state decision and the handle detection (gear.mesh.handles; table
[mesh.handles] of the presets). Every threshold is a fraction of the part's size."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HandleSettings:
    """Closed-state decision and handle detection on the part meshes (table [mesh.handles])."""

    enabled: bool = True
    """Find the closed state and a handle of every movable part (false: result.json has neither)."""
    closed_near_frac: float = 0.02
    """A vertex counts as near the static body within this fraction of the object's size (also the
    margin around the static mesh's bounding box) when deciding the closed state."""
    closed_tie: float = 0.05
    """Shares of near vertices closer than this are a tie, decided by the median distance instead."""
    face_angle_deg: float = 25.0
    """Faces within this angle of the outward direction make up the outer face (and refine it); a side
    face counts when its normal is within 0.4 of this angle of the side's direction."""
    face_bin_frac: float = 0.004
    """Height-histogram bin of the outer-face search, fraction of the part size."""
    face_peak_share: float = 0.25
    """The outer face is the highest histogram peak holding at least this share of the largest one."""
    high_frac: float = 0.012
    """A protrusion vertex stands off the outer face by more than this fraction of the part size."""
    link_frac: float = 0.06
    """Protrusion vertices closer than this fraction of the part size belong to one protrusion."""
    max_frac: float = 0.15
    """Vertices standing off more than this fraction of the part size are not a handle (other geometry)."""
    top_frac: float = 0.7
    """The handle itself is the protrusion's part standing off more than this fraction of its height (the
    fusion smears a bar towards the face, most on the side the cameras hardly see)."""
    min_area_frac: float = 0.02
    """A handle's area must reach the square of this fraction of the part size (noise is smaller)."""
    panel_frac: float = 0.08
    """A sliding part thinner than this fraction of its middle extent, sliding within 20° of its plane, is a
    panel (a sliding door): its handle is searched on its broad faces only. A drawer's box is several times
    thicker (a 4 cm tray 40 cm deep is 0.1), and a drawer seen only by its front slides along the front's
    normal."""
    edge_inset_frac: float = 0.02
    """A 'far_edge' grasp is set in from the part's free edge by this fraction of the part size."""
    free_share: float = 0.01
    """A side of the part is free (may carry the handle) when less than this share of the static body's
    vertices lies in front of it, within its outline."""
    pinch_radius_frac: float = 0.05
    """A 'far_edge' grasp's width is the part's thickness within this fraction of the part size of it."""
    surfel_evidence: bool = True
    """The part's surfels (each weighing its disc area × opacity) count beside the mesh vertices when
    looking for a protrusion: a thin bar that the reconstruction renders half-transparent fuses away (the
    fused surface keeps what the views agree on), but its surfels stay in front of the face."""
