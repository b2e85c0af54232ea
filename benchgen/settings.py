"""Settings of benchmark-capture generation (light: dataclasses only, so the CLI can read their defaults
without importing the renderer)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class NoiseSettings:
    """Per-effect noise levels (all 0 / 1 = clean). ``NOISE_PRESETS`` holds 'none' and 'realistic'."""

    depth_sigma: float = 0.0
    """Depth noise std at the reference distance, as a fraction of the object diagonal; grows ∝ z²."""
    edge_dropout: float = 0.0
    """Probability of dropping (zeroing) a depth pixel on a depth edge or next to the background."""
    edge_jump: float = 0.03
    """A neighbour whose depth differs by more than this fraction of the pixel's depth makes an edge."""
    dropout: float = 0.0
    """Fraction of foreground depth pixels dropped at random (specular / IR absorption holes)."""
    mask_jitter_px: int = 0
    """Per view, the mask is eroded, kept or dilated by up to this many pixels (chosen at random)."""
    rgb_sigma: float = 0.0
    """Gaussian RGB noise std (image values in [0, 1])."""
    pose_rot_deg: float = 0.0
    """Std of the written camera rotation error, degrees (random axis)."""
    pose_trans: float = 0.0
    """Std of the written camera position error per axis, fraction of the object diagonal."""
    light_gain_end: float = 1.0
    """Light intensity multiplier in state 'end' relative to 'start'."""
    light_azimuth_end_deg: float = 0.0
    """Rotation of the directional lights about z in state 'end', degrees."""

    @property
    def is_clean(self) -> bool:
        return self == NoiseSettings()


NOISE_PRESETS: dict[str, NoiseSettings] = {
    "none": NoiseSettings(),
    "realistic": NoiseSettings(depth_sigma=0.002, edge_dropout=0.6, dropout=0.003, mask_jitter_px=1, rgb_sigma=0.01,
                               pose_rot_deg=0.25, pose_trans=0.002, light_gain_end=0.8, light_azimuth_end_deg=35.0),
}


def noise_preset(name_or_settings: str | NoiseSettings, **overrides) -> NoiseSettings:
    """'none' / 'realistic' (or a NoiseSettings) with fields replaced by ``overrides``."""
    if isinstance(name_or_settings, NoiseSettings):
        base = name_or_settings
    elif name_or_settings in NOISE_PRESETS:
        base = NOISE_PRESETS[name_or_settings]
    else:
        raise ValueError(f"unknown noise preset {name_or_settings!r}; expected one of {sorted(NOISE_PRESETS)}")
    return dataclasses.replace(base, **overrides) if overrides else base


@dataclass(frozen=True)
class SynthSettings:
    """How a synthetic capture is rendered and written."""

    views: int = 48
    """Train views per state."""
    test_views: int = 8
    """Held-out test views per state."""
    res: int = 256
    """Image width = height in pixels."""
    seed: int = 0
    """Seeds the object (when built by name), the cameras, the region id shuffles and the noise."""
    regions: bool = False
    """Also write per-view region maps (mask/NNNN.npy), over-segmenting parts like SAM."""
    noise: str | NoiseSettings = "none"
    """'none', 'realistic' or a NoiseSettings."""
    scale: float = 1.0
    """Object scale when built by name (largest dimension ~ scale scene units)."""
    material: str = "textured"
    """Object material when built by name: 'textured' | 'plain' | 'dark'."""
    fov_deg: float = 45.0
    """Vertical (= horizontal) field of view of every camera, degrees."""
    margin: float = 1.02
    """Camera distance = margin · bounding-sphere radius / sin(fov / 2) (>= 1: never clipped)."""
    elevation_deg: tuple[float, float] = (-15.0, 70.0)
    """Camera elevation band above the object centre's horizontal plane, degrees."""
    region_min_frac: float = 0.001
    """Regions smaller than this fraction of the image are absorbed by a neighbour of the same part."""
    specular: float | None = 0.0
    """Material specular override for the renders (0 = Lambertian; None keeps the asset's)."""
    overwrite: bool = False
    """Replace an existing scene in out_dir."""
