"""Settings of the articulation environment and of the scripted handle opener (SI units)."""
from __future__ import annotations

from dataclasses import dataclass, field

from twin.envs.gripper import GripperSettings


@dataclass(frozen=True)
class EnvSettings:
    """How ``ArticulateEnv`` steps, acts, spawns, rewards and renders."""

    frame_skip: int = 10
    """Physics steps per environment step (the assets' timestep is 2 ms, so 10 -> a 50 Hz controller)."""
    max_dpos: float = 0.02
    """Largest move of the hand's target per step along each axis (m): action[0:3] = 1 moves it this far."""
    max_dyaw: float = 0.1
    """Largest turn of the hand's target about the world z axis per step (rad): action[3] = 1."""
    max_lead: float = 0.05
    """How far the hand's target may run ahead of the hand (m): bounds the force the weld can exert."""
    workspace_margin: float = 0.6
    """The hand's target stays within the object's bounding box grown by this much (m)."""
    spawn_distance: float = 0.12
    """The hand appears this far in front of the chosen handle, against its approach direction (m)."""
    spawn_jitter: float = 0.02
    """Uniform random offset of the spawn point along each axis (m), drawn from the reset seed."""
    grasp_depth: float = 0.6
    """The grasp point (reward, scripted opener) lies this fraction of the handle's standoff past the handle
    site, into the handle: between the handle's outer surface (the site) and the part's face."""
    grasp_lock: bool = True
    """Weld the hand to a movable part while both pads touch it and the grip is closed (twin.envs.grasp)."""
    success_tol: float = 0.05
    """Success: the joint is within this fraction of its range of the target."""
    reach_weight: float = 0.5
    """Reward weight of 1 - tanh(10 * distance of the TCP to the grasp point)."""
    progress_weight: float = 1.0
    """Reward weight of 1 - |q - target| / range."""
    success_bonus: float = 10.0
    """Reward added on the step that succeeds."""
    render_size: tuple[int, int] = (240, 320)
    """Height and width of rendered frames (pixels)."""
    render_effects: bool = False
    """Shadows, reflections and the skybox in rendered frames: off by default, since they make a frame about
    5x slower on software OpenGL (headless EGL without a GPU falls back to llvmpipe)."""
    gripper: GripperSettings = field(default_factory=GripperSettings)
    """The gripper's size and strength."""


@dataclass(frozen=True)
class OpenerSettings:
    """The scripted "open joint j by its handle" policy: approach, insert, close, pull along the handle's path."""

    pregrasp: float = 0.08
    """Stand-off in front of the handle before inserting (m)."""
    approach_speed: float = 0.5
    """Speed of the hand's target while approaching and inserting (m/s)."""
    finger_margin: float = 0.015
    """While approaching, each finger stands this far beyond half the handle's width (m)."""
    settle_tol: float = 0.006
    """Distance of the TCP to a waypoint that counts as reached (m)."""
    close_time: float = 0.3
    """Time the fingers get to close before pulling (s)."""
    regrasps: int = 2
    """Times the hand opens and inserts again when the closed fingers hold nothing of the part (a handle hull
    off the site, a handle that is only a bump): each try goes ``regrasp_depth`` deeper, toward the face."""
    regrasp_depth: float = 0.01
    """How much deeper each new try inserts (m)."""
    hinge_speed: float = 0.6
    """Largest opening speed of a hinge (rad/s)."""
    slide_speed: float = 0.25
    """Largest opening speed of a slide (m/s)."""
    max_lead: float = 0.03
    """The reference may run at most this far (m, along the handle's path) ahead of the grasp point: the weld's
    pull grows while the joint lags, up to what the grasp holds."""
    phase_timeout: float = 2.0
    """A waypoint not reached in this time is skipped (s), so the policy never stalls."""
