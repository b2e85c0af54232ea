"""2D Gaussian surfels (2DGS primitives) and rigid motions of them.

A surfel is an oriented planar Gaussian disk: centre ``mean``, rotation ``quat`` (w, x, y, z; the
first two columns of its rotation matrix are the tangent axes t_u, t_v, the third is the normal),
two tangent standard deviations ``scales`` (linear scene units, *not* log), an ``opacity`` in [0, 1]
and an RGB ``color``. Quaternions need not be unit length: every consumer normalizes them, so an
optimizer may update them freely.

All functions are pure and differentiable (autograd flows through means, quats and the motion).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch


@dataclass(frozen=True)
class Surfels:
    """A set of N surfels; every field is a tensor on one device with one float dtype."""

    means: torch.Tensor
    """[N, 3] centres in world coordinates (scene units)."""
    quats: torch.Tensor
    """[N, 4] rotations as quaternions (w, x, y, z), any non-zero length (normalized on use)."""
    scales: torch.Tensor
    """[N, 2] tangent standard deviations along t_u, t_v in scene units (linear, > 0)."""
    opacities: torch.Tensor
    """[N] opacity in [0, 1] (apply a sigmoid to a logit before building Surfels when optimizing)."""
    colors: torch.Tensor
    """[N, 3] RGB in [0, 1] (not clamped here)."""

    def __post_init__(self):
        problems = []
        n = self.means.shape[0] if self.means.dim() == 2 else -1
        expect = {"means": (n, 3), "quats": (n, 4), "scales": (n, 2), "opacities": (n,), "colors": (n, 3)}
        for name, shape in expect.items():
            t = getattr(self, name)
            if not isinstance(t, torch.Tensor):
                problems.append(f"{name} is {type(t).__name__}, expected a torch.Tensor")
            elif tuple(t.shape) != shape:
                problems.append(f"{name} has shape {tuple(t.shape)}, expected {shape}")
        if problems:
            raise ValueError("invalid Surfels: " + "; ".join(problems))

    def __len__(self) -> int:
        return self.means.shape[0]

    @property
    def device(self) -> torch.device:
        return self.means.device

    @property
    def dtype(self) -> torch.dtype:
        return self.means.dtype

    def to(self, *args, **kwargs) -> "Surfels":
        """Same surfels moved/cast like ``Tensor.to``."""
        return Surfels(**{f.name: getattr(self, f.name).to(*args, **kwargs) for f in fields(self)})

    def index(self, idx) -> "Surfels":
        """A subset (bool mask or index tensor)."""
        return Surfels(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    def detach(self) -> "Surfels":
        return Surfels(**{f.name: getattr(self, f.name).detach() for f in fields(self)})

    @staticmethod
    def cat(items: "list[Surfels]") -> "Surfels":
        return Surfels(**{f.name: torch.cat([getattr(s, f.name) for s in items]) for f in fields(Surfels)})


def quat_normalize(q: torch.Tensor) -> torch.Tensor:
    """[..., 4] -> unit quaternions (w, x, y, z)."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a ⊗ b of [..., 4] (w, x, y, z) quaternions (broadcasting)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], dim=-1)


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """[..., 4] (w, x, y, z), any length -> [..., 3, 3] rotation matrices."""
    w, x, y, z = quat_normalize(q).unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def rotmat_to_quat(R: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] rotation matrices -> [..., 4] unit quaternions (w, x, y, z), w >= 0.

    Shepperd's method: each element uses the numerically best of four branches (differentiable
    within a branch)."""
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = torch.stack([
        torch.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
        torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                     m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                     1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1),
        torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                     m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1),
    ], dim=-2)  # [..., 4, 4]; row k has 4*q_k^2 in component k
    diag = torch.stack([1 + tr, 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                        1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1)
    best = diag.argmax(dim=-1)  # [...]
    q = torch.take_along_dim(cands, best[..., None, None].expand(best.shape + (1, 4)), dim=-2)[..., 0, :]
    q = quat_normalize(q)
    return torch.where(q[..., :1] < 0, -q, q)


def rigid_transform(surfels: Surfels, quat: torch.Tensor, translation: torch.Tensor) -> Surfels:
    """Move surfels by x -> R(quat) x + t.

    ``quat``: [4] or [N, 4] (w, x, y, z); ``translation``: [3] or [N, 3] (one motion for all, or one
    per surfel, e.g. blended dual quaternions). Gradients flow to the surfels and to the motion."""
    R = quat_to_rotmat(quat)  # [3, 3] or [N, 3, 3]
    means = (R @ surfels.means[..., None])[..., 0] + translation  # [N, 3]
    quats = quat_multiply(quat_normalize(quat), quat_normalize(surfels.quats))  # [N, 4]
    return replace(surfels, means=means, quats=quats)


def transform_by_matrix(surfels: Surfels, T: torch.Tensor) -> Surfels:
    """Move surfels by a [4, 4] or [N, 4, 4] rigid transform (rotation part must be orthonormal)."""
    return rigid_transform(surfels, rotmat_to_quat(T[..., :3, :3]), T[..., :3, 3])


def random_surfels(n: int, center, extent: float, *, scale: float | None = None, seed: int = 0,
                   dtype=torch.float32, device="cpu") -> Surfels:
    """N random surfels in a cube of half-size ``extent`` around ``center`` (tests, benchmarks, init).

    ``scale`` defaults to the spacing of N points in that cube; deterministic given ``seed``."""
    g = torch.Generator().manual_seed(seed)
    c = torch.as_tensor(center, dtype=torch.float64)
    means = c + (torch.rand(n, 3, generator=g, dtype=torch.float64) * 2 - 1) * extent
    quats = quat_normalize(torch.randn(n, 4, generator=g, dtype=torch.float64))
    s = scale if scale is not None else 2 * extent / max(n, 1) ** (1 / 3)
    scales = s * (0.5 + torch.rand(n, 2, generator=g, dtype=torch.float64))
    opac = 0.5 + 0.5 * torch.rand(n, generator=g, dtype=torch.float64)
    colors = torch.rand(n, 3, generator=g, dtype=torch.float64)
    return Surfels(means, quats, scales, opac, colors).to(dtype=dtype, device=device)
