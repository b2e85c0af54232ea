"""Unit quaternions and unit dual quaternions for rigid part motions (torch, any dtype/device).

Conventions: a quaternion is ``[..., 4]`` = (w, x, y, z); a dual quaternion is ``[..., 8]`` =
(real quaternion q_r, dual quaternion q_d) with q_d = 0.5 * (0, t) ⊗ q_r, so the rigid motion is
x -> R(q_r) x + t. Blending follows dual-quaternion linear blending (Kavan et al.): a weighted sum of
hemisphere-aligned dual quaternions, then normalized. All functions are pure and differentiable.
"""
from __future__ import annotations

import torch

from gear.render.surfels import quat_multiply, quat_normalize
from gear.render.surfels import quat_to_rotmat as quat_to_matrix  # [..., 4] -> [..., 3, 3]
from gear.render.surfels import rotmat_to_quat as matrix_to_quat  # [..., 3, 3] -> [..., 4], w >= 0

_EPS = 1e-12


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate (inverse of a unit quaternion). [..., 4] -> [..., 4]."""
    return q * q.new_tensor([1.0, -1.0, -1.0, -1.0])


def dq_from_qt(q: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Dual quaternion of rotation q [..., 4] then translation t [..., 3] -> [..., 8]."""
    q = quat_normalize(q)
    tq = torch.cat([torch.zeros_like(t[..., :1]), t], dim=-1)
    return torch.cat([q, 0.5 * quat_multiply(tq, q)], dim=-1)


def dq_normalize(dq: torch.Tensor) -> torch.Tensor:
    """Project onto unit dual quaternions: |q_r| = 1 and q_r · q_d = 0. [..., 8] -> [..., 8]."""
    r, d = dq[..., :4], dq[..., 4:]
    n = r.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    r, d = r / n, d / n
    d = d - (r * d).sum(-1, keepdim=True) * r
    return torch.cat([r, d], dim=-1)


def dq_to_qt(dq: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit rotation [..., 4] and translation [..., 3] of a dual quaternion [..., 8] (normalized first)."""
    dq = dq_normalize(dq)
    r, d = dq[..., :4], dq[..., 4:]
    t = 2.0 * quat_multiply(d, quat_conj(r))[..., 1:]
    return r, t


def dq_identity(shape=(), dtype=torch.float32, device=None) -> torch.Tensor:
    """Identity dual quaternion(s). -> [*shape, 8]."""
    out = torch.zeros(tuple(shape) + (8,), dtype=dtype, device=device)
    out[..., 0] = 1.0
    return out


def dq_from_matrix(T: torch.Tensor) -> torch.Tensor:
    """[..., 4, 4] rigid transform -> [..., 8] unit dual quaternion."""
    return dq_from_qt(matrix_to_quat(T[..., :3, :3]), T[..., :3, 3])


def dq_to_matrix(dq: torch.Tensor) -> torch.Tensor:
    """[..., 8] dual quaternion -> [..., 4, 4] rigid transform."""
    q, t = dq_to_qt(dq)
    R = quat_to_matrix(q)  # [..., 3, 3]
    top = torch.cat([R, t[..., None]], dim=-1)  # [..., 3, 4]
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def dq_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Composition a ∘ b (apply b, then a). [..., 8] x [..., 8] -> [..., 8]."""
    ar, ad, br, bd = a[..., :4], a[..., 4:], b[..., :4], b[..., 4:]
    return torch.cat([quat_multiply(ar, br), quat_multiply(ar, bd) + quat_multiply(ad, br)], dim=-1)


def dq_blend(weights: torch.Tensor, dqs: torch.Tensor) -> torch.Tensor:
    """Dual-quaternion linear blending. weights [N, K] (rows sum to 1, e.g. a softmax), dqs [K, 8]
    -> [N, 8] unit dual quaternions. Each part's quaternion is flipped onto the hemisphere of the
    surfel's dominant part so that q and -q (the same motion) do not cancel."""
    dqs = dq_normalize(dqs)
    pivot = dqs[weights.argmax(dim=-1), :4]  # [N, 4]
    sign = torch.sign((pivot[:, None, :] * dqs[None, :, :4]).sum(-1))  # [N, K]
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    blended = torch.einsum("nk,nk,kc->nc", weights, sign, dqs)  # [N, 8]
    return dq_normalize(blended)


def dq_apply_points(dq: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Move points [N, 3] by per-point (or broadcast) dual quaternions [N|1, 8] -> [N, 3]."""
    q, t = dq_to_qt(dq)
    R = quat_to_matrix(q)  # [N|1, 3, 3]
    return torch.einsum("nij,nj->ni", R.expand(points.shape[0], 3, 3), points) + t


def quat_angle(q: torch.Tensor) -> torch.Tensor:
    """Rotation angle in radians, in [0, pi], of quaternion(s) [..., 4] -> [...]."""
    q = quat_normalize(q)
    v = q[..., 1:].norm(dim=-1)
    return 2.0 * torch.atan2(v, q[..., 0].abs())
