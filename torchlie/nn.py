"""Layers and losses for neural networks on rotations and rigid motions.

Layers map an unconstrained network output to a group element, batched over any leading dims:

| module | input | output | map |
|---|---|---|---|
| ``SO2Exp``, ``SO3Exp``, ``SE2Exp``, ``SE3Exp`` | ``(..., dof)`` tangent | group matrix | the group's ``exp`` |
| ``SO3FromQuaternion(order="wxyz")`` | ``(..., 4)`` wxyz (or ``order="xyzw"``), any norm | ``(..., 3, 3)`` | ``so3.from_quaternion`` |
| ``SO3FromSixD`` | ``(..., 6)`` = two 3-vectors [a1, a2] | ``(..., 3, 3)`` | Gram–Schmidt, columns b1, b2, b1 × b2 (Zhou et al., CVPR 2019) |
| ``SO3FromMatrix`` | ``(..., 3, 3)`` or ``(..., 9)`` (row-major) | ``(..., 3, 3)`` | nearest rotation (special orthogonal Procrustes, ``so3.project``), finite gradients where singular values coincide |

Losses take predictions and targets with broadcasting batch dims and a ``reduction`` of ``"mean"``
(default), ``"sum"`` or ``"none"``:

* :func:`geodesic_loss` — the rotation angle of R_predᵀ·R_true in radians, from the accurate SO(3) log; its
  gradient is finite everywhere: exact at every angle below π, one-sided at π (where the angle has a kink;
  the side follows the log's choice of axis sign), and zero at zero error (the subgradient there), where
  arccos-based losses give NaN or infinite gradients.
* :func:`chordal_loss` — ‖R_pred − R_true‖²_F.
* :func:`se3_loss` — ‖w ⊙ se3.log(T_pred⁻¹·T_true)‖², with per-component weights ``(6,)`` for [ρ, φ].
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from . import _common as _c
from . import se2, se3, so2, so3
from ._common import Tensor

__all__ = [
    "SO2Exp", "SO3Exp", "SE2Exp", "SE3Exp", "SO3FromQuaternion", "SO3FromSixD", "SO3FromMatrix",
    "geodesic_loss", "chordal_loss", "se3_loss", "sixd_to_matrix", "rotation_angle",
]


class _ExpLayer(nn.Module):
    group = None

    def forward(self, xi: Tensor) -> Tensor:
        return self.group.exp(xi)


class SO2Exp(_ExpLayer):
    """``(..., 1) -> (..., 2, 2)``: so2.exp as a layer."""

    group = so2


class SO3Exp(_ExpLayer):
    """``(..., 3) -> (..., 3, 3)``: so3.exp (rotation vector → matrix) as a layer."""

    group = so3


class SE2Exp(_ExpLayer):
    """``(..., 3) -> (..., 3, 3)``: se2.exp ([ρx, ρy, θ] → homogeneous matrix) as a layer."""

    group = se2


class SE3Exp(_ExpLayer):
    """``(..., 6) -> (..., 4, 4)``: se3.exp ([ρ, φ] → homogeneous matrix) as a layer."""

    group = se3


class SO3FromQuaternion(nn.Module):
    """``(..., 4) -> (..., 3, 3)``: normalise a quaternion in ``order`` (``"wxyz"``, the default, or ``"xyzw"``)
    and convert it (``so3.from_quaternion``)."""

    def __init__(self, order: str = "wxyz"):
        super().__init__()
        from ._quaternion import check_order

        check_order("nn.SO3FromQuaternion", order)
        self.order = order

    def forward(self, q: Tensor) -> Tensor:
        return so3.from_quaternion(q, order=self.order)

    def extra_repr(self) -> str:
        return f"order={self.order!r}"


def _normalize(v: Tensor, eps: float) -> Tensor:
    return v / torch.linalg.vector_norm(v, dim=-1, keepdim=True).clamp_min(eps)


def sixd_to_matrix(x: Tensor, eps: Optional[float] = None) -> Tensor:
    """``(..., 6) -> (..., 3, 3)``: Gram–Schmidt of [a1, a2]; the columns are b1, b2, b1 × b2.

    ``eps`` (default: the dtype's tiny) guards the normalisations against exactly parallel or zero inputs.
    """
    _c.check_shape("nn.sixd_to_matrix", x, (6,), "x")
    eps = torch.finfo(x.dtype).tiny if eps is None else eps
    a1, a2 = x[..., :3], x[..., 3:]
    b1 = _normalize(a1, eps)
    b2 = _normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, eps)
    b3 = torch.linalg.cross(b1, b2)
    return torch.stack([b1, b2, b3], -1)


class SO3FromSixD(nn.Module):
    """``(..., 6) -> (..., 3, 3)``: the continuous 6D representation (Zhou et al., CVPR 2019)."""

    def forward(self, x: Tensor) -> Tensor:
        return sixd_to_matrix(x)


class SO3FromMatrix(nn.Module):
    """``(..., 3, 3)`` or ``(..., 9)`` -> ``(..., 3, 3)``: the nearest rotation (SVD with determinant fix).

    The backward is the closed-form derivative of the polar factor (a 3×3 solve with eigenvalues
    σ_i + σ_j), so it stays finite when singular values coincide, unlike SVD's backward.
    """

    def forward(self, M: Tensor) -> Tensor:
        if M.dim() >= 1 and M.shape[-1] == 9:
            M = M.unflatten(-1, (3, 3))
        return so3.project(M)


def _reduce(x: Tensor, reduction: str, fn: str) -> Tensor:
    if reduction == "mean":
        return x.mean()
    if reduction == "sum":
        return x.sum()
    if reduction == "none":
        return x
    raise ValueError(f"torchlie.nn.{fn}: reduction must be 'mean', 'sum' or 'none', got {reduction!r}")


def rotation_angle(R: Tensor) -> Tensor:
    """``(..., 3, 3) -> (...)``: the rotation angle |log R| ∈ [0, π], with gradient 0 at the identity."""
    _c.check_shape("nn.rotation_angle", R, (3, 3), "R")
    w = so3.log(R)
    s = (w * w).sum(-1)
    pos = s != 0  # s ≥ 0; NaN takes the sqrt branch and stays NaN
    # safe where: sqrt's derivative is infinite at 0, so the discarded branch must not see s = 0
    return torch.where(pos, torch.sqrt(torch.where(pos, s, torch.ones_like(s))), torch.zeros_like(s))


def geodesic_loss(R_pred: Tensor, R_true: Tensor, reduction: str = "mean") -> Tensor:
    """Angle of R_predᵀ·R_true in radians; ``(..., 3, 3), (..., 3, 3) ->`` scalar or ``(...)``."""
    _c.check_shape("nn.geodesic_loss", R_pred, (3, 3), "R_pred")
    _c.check_shape("nn.geodesic_loss", R_true, (3, 3), "R_true")
    _c.check_pair("nn.geodesic_loss", R_pred, R_true, 2, 2)
    return _reduce(rotation_angle(so3.compose(so3.inverse(R_pred), R_true)), reduction, "geodesic_loss")


def chordal_loss(R_pred: Tensor, R_true: Tensor, reduction: str = "mean") -> Tensor:
    """‖R_pred − R_true‖²_F; ``(..., 3, 3), (..., 3, 3) ->`` scalar or ``(...)``."""
    _c.check_shape("nn.chordal_loss", R_pred, (3, 3), "R_pred")
    _c.check_shape("nn.chordal_loss", R_true, (3, 3), "R_true")
    _c.check_pair("nn.chordal_loss", R_pred, R_true, 2, 2)
    return _reduce((R_pred - R_true).pow(2).sum((-1, -2)), reduction, "chordal_loss")


def se3_loss(T_pred: Tensor, T_true: Tensor, weights: Optional[Tensor] = None, reduction: str = "mean") -> Tensor:
    """‖w ⊙ se3.log(T_pred⁻¹·T_true)‖²; ``(..., 4, 4), (..., 4, 4) ->`` scalar or ``(...)``.

    ``weights``: ``(6,)`` (or broadcasting with ``(..., 6)``) for the [ρ, φ] components; default ones.
    """
    _c.check_shape("nn.se3_loss", T_pred, (4, 4), "T_pred")
    _c.check_shape("nn.se3_loss", T_true, (4, 4), "T_true")
    _c.check_pair("nn.se3_loss", T_pred, T_true, 2, 2)
    xi = se3.minus(T_true, T_pred)
    if weights is not None:
        xi = xi * torch.as_tensor(weights, dtype=xi.dtype, device=xi.device)
    return _reduce(xi.pow(2).sum(-1), reduction, "se3_loss")
