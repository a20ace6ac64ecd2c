"""Layers and losses for neural networks on rotations and rigid motions.

Layers map an unconstrained network output to a group element, batched over any leading dims:

| module | input | output | map |
|---|---|---|---|
| ``SO2Exp``, ``SO3Exp``, ``SE2Exp``, ``SE3Exp`` | ``(..., dof)`` tangent | group matrix | the group's ``exp`` |
| ``SO3FromQuaternion(order="wxyz")`` | ``(..., 4)`` wxyz (or ``order="xyzw"``), any norm | ``(..., 3, 3)`` | ``so3.from_quaternion`` |
| ``SO3FromSixD`` | ``(..., 6)`` = two 3-vectors [a1, a2] | ``(..., 3, 3)`` | Gram–Schmidt, columns b1, b2, b1 × b2 (Zhou et al., CVPR 2019) |
| ``SO3FromMatrix`` | ``(..., 3, 3)`` or ``(..., 9)`` (row-major) | ``(..., 3, 3)`` | nearest rotation (special orthogonal Procrustes, ``so3.project``), finite gradients where singular values coincide |
| ``SO3FromSymmetricMatrix`` | ``(..., 10)``, the upper triangle of a symmetric 4 × 4 A, row by row | ``(..., 3, 3)`` | the quaternion of A's smallest eigenvalue (Peretroukhin et al., RSS 2020), closed-form derivative, finite where eigenvalues repeat |

Losses take predictions and targets with broadcasting batch dims and a ``reduction`` of ``"mean"``
(default), ``"sum"`` or ``"none"``:

* :func:`geodesic_loss` — the rotation angle of R_predᵀ·R_true in radians, atan2 of the product's trace and
  skew part without forming it (docs/theory.md eqs. 50–51); its gradient is finite everywhere: exact at every
  angle below π, one-sided at π (where the angle has a kink; the side follows the log's choice of axis sign),
  and zero at zero error (the subgradient there), where arccos-based losses give NaN or infinite gradients.
* :func:`chordal_loss` — ‖R_pred − R_true‖²_F.

The rotation angle, both rotation losses, the 6D map, ``SO3FromSymmetricMatrix`` (and ``so3.project`` and
``so3.from_quaternion`` beneath ``SO3FromMatrix`` and ``SO3FromQuaternion``) have C++ kernels with closed-form
backward passes (csrc/rotation.h); the losses' mean or sum is taken inside their op (one graph node). A batch
element with a NaN or ±Inf entry gives NaN (value and gradients), other elements are unaffected.
* :func:`se3_loss` — ‖w ⊙ se3.log(T_pred⁻¹·T_true)‖², with per-component weights ``(6,)`` for [ρ, φ].
"""

from __future__ import annotations

from typing import Optional, Tuple

import torch
from torch import nn

from . import _common as _c
from . import se2, se3, so2, so3
from ._group import try_direct
from ._common import Tensor, skew3, skew3_dual
from ._elementwise import ElementOp

__all__ = [
    "SO2Exp", "SO3Exp", "SE2Exp", "SE3Exp", "SO3FromQuaternion", "SO3FromSixD", "SO3FromMatrix",
    "SO3FromSymmetricMatrix", "geodesic_loss", "chordal_loss", "se3_loss", "sixd_to_matrix", "rotation_angle",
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


def _sixd(x: Tensor, eps: float) -> Tensor:
    a1, a2 = x[..., :3], x[..., 3:]
    b1 = _normalize(a1, eps)
    b2 = _normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, eps)
    b3 = torch.linalg.cross(b1, b2)
    return torch.stack([b1, b2, b3], -1)


def _sixd_forward(x: Tensor) -> Tensor:
    """Gram–Schmidt with ε the dtype's tiny: the reference of the C++ op ``so3_from_sixd`` (csrc/rotation.h)."""
    x = _c.poison(x, 1)
    return _sixd(x, torch.finfo(x.dtype).tiny)


_sixd_op = ElementOp("so3_from_sixd", ("x",), ((6,),), (3, 3), _sixd_forward, jets=True)


def sixd_to_matrix(x: Tensor, eps: Optional[float] = None) -> Tensor:
    """``(..., 6) -> (..., 3, 3)``: Gram–Schmidt of [a1, a2]; the columns are b1, b2, b1 × b2.

    ``eps`` (default: the dtype's tiny) guards the normalisations against exactly parallel or zero inputs.
    A batch element with a non-finite entry gives NaN.
    """
    if eps is None:
        out = try_direct("so3_from_sixd", ((6,),), x)
        if out is not None:
            return out
    _c.check_shape("nn.sixd_to_matrix", x, (6,), "x")
    if eps is None:
        return _c.cast(_sixd_op(_c.upcast(x)), x.dtype)
    return _sixd(_c.poison(x, 1), eps)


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


# SO3FromSymmetricMatrix: the unit eigenvector of a symmetric 4 × 4 matrix's smallest eigenvalue, as a Function
# whose derivative is the closed form of first-order perturbation theory, dq = −(A − λ₁I)⁺·dA·q.
def _eigh_finite(A: Tensor):
    # eigh raises on non-finite input: such batch elements get the identity here and NaN in the output
    finite = torch.isfinite(A).all(-1).all(-1)
    eye = torch.eye(A.shape[-1], dtype=A.dtype, device=A.device)
    lam, V = torch.linalg.eigh(torch.where(finite[..., None, None], A, eye))
    return lam, V, finite


def _min_eigvec_forward(A: Tensor) -> Tensor:
    _, V, finite = _eigh_finite(A)
    q = V[..., :, 0]
    return torch.where(finite[..., None], q, torch.full_like(q, float("nan")))


def _min_eigvec_pinv(A: Tensor) -> Tensor:
    """(A − λ₁I)⁺ = Σ_{k>1} v_k·v_kᵀ/(λ_k − λ₁), each gap clamped below at √ε·max(1, max|λ|) (ε the dtype's
    machine epsilon): below that gap the computed eigenvector itself is only √ε-accurate, and the clamp bounds
    the derivative (1/gap) where λ₁ = λ₂, at which the true one is infinite. Repeated λ₂ = λ₃ (= λ₄) need no
    clamp: the sum is the same for every eigenbasis of the repeated eigenvalue, where eigh's backward divides
    by λ₂ − λ₃ = 0."""
    lam, V, _ = _eigh_finite(A)
    scale = lam.abs().amax(-1, keepdim=True).clamp_min(1.0)
    gap = (lam[..., 1:] - lam[..., :1]).clamp_min(torch.finfo(A.dtype).eps ** 0.5 * scale)
    W = V[..., :, 1:]
    return (W / gap[..., None, :]) @ W.mT


def _min_eigvec_setup(ctx, inputs, output):
    ctx.save_for_backward(inputs[0], output)
    ctx.save_for_forward(inputs[0], output)


def _min_eigvec_backward(ctx, gq):
    # ⟨q̄, dq⟩ = −⟨(A − λ₁I)⁺·q̄·qᵀ, dA⟩ for the symmetric dA: the gradient is the symmetric part
    A, q = ctx.saved_tensors
    G = -(_c.mv(_min_eigvec_pinv(A), gq)[..., :, None] * q[..., None, :])
    return 0.5 * (G + G.mT)


def _min_eigvec_jvp(ctx, dA):
    A, q = ctx.saved_tensors
    return -_c.mv(_min_eigvec_pinv(A), _c.mv(0.5 * (dA + dA.mT), q))


_min_eigvec = _c.make_function("SO3MinEigenvector", _min_eigvec_forward, _min_eigvec_setup, _min_eigvec_backward,
                               _min_eigvec_jvp)
# SO3FromSymmetricMatrix's entry order: the upper triangle of A, row by row
_SYMMETRIC_ENTRIES = ((0, 1, 2, 3), (1, 4, 5, 6), (2, 5, 7, 8), (3, 6, 8, 9))


class SO3FromSymmetricMatrix(nn.Module):
    """``(..., 10) -> (..., 3, 3)``: the rotation of the unit quaternion that minimises qᵀ·A·q (Peretroukhin et
    al., "A smooth representation of belief over SO(3) for deep rotation learning with uncertainty", RSS 2020).

    The 10 entries fill the symmetric 4 × 4 A by its upper triangle row by row: [A00, A01, A02, A03, A11, A12,
    A13, A22, A23, A33]. q (wxyz) is the eigenvector of A's smallest eigenvalue λ₁; q and −q give one rotation,
    so the output does not depend on eigh's sign. The derivative is the closed form dq = −(A − λ₁I)⁺·dA·q (a
    Function; backward and forward mode), with (A − λ₁I)⁺ = Σ_{k>1} v_k·v_kᵀ/(λ_k − λ₁): finite where λ₂, λ₃,
    λ₄ repeat (at which torch.linalg.eigh's backward is NaN), and each gap λ_k − λ₁ clamped below at
    √ε·max(1, max|λ|) (ε the machine epsilon of the dtype computed in: float32 for float16/bfloat16), so it
    stays finite, and bounded, also where λ₁ = λ₂ and the eigenvector is not unique. A batch element with a
    non-finite entry gives NaN.
    """

    def forward(self, x: Tensor) -> Tensor:
        out = try_direct("so3_from_symmetric", ((10,),), x)
        if out is not None:
            return out
        _c.check_shape("nn.SO3FromSymmetricMatrix", x, (10,), "x")
        return _c.cast(_symmetric_op(_c.upcast(x)), x.dtype)


def _symmetric_forward(x: Tensor) -> Tensor:
    """The reference of the C++ op ``so3_from_symmetric`` (csrc/rotation.h: Jacobi's eigenvectors instead of
    ``torch.linalg.eigh``'s, the same closed-form derivative)."""
    a = x.unbind(-1)
    A = torch.stack([torch.stack([a[k] for k in row], -1) for row in _SYMMETRIC_ENTRIES], -2)
    return so3._from_quaternion_forward(_min_eigvec(A))


_symmetric_op = ElementOp("so3_from_symmetric", ("x",), ((10,),), (3, 3), _symmetric_forward)


def _check_reduction(fn: str, reduction: str) -> None:
    if reduction not in ("mean", "sum", "none"):
        raise ValueError(f"torchlie.{fn}: reduction must be 'mean', 'sum' or 'none', got {reduction!r}")


def _reduce(x: Tensor, reduction: str, fn: str) -> Tensor:
    _check_reduction(fn, reduction)
    if reduction == "none":
        return x
    return x.mean() if reduction == "mean" else x.sum()


# The rotation angle as a Function: θ = atan2(|v|/2, (tr R − 1)/2), v = skew3_dual(R) (docs/theory.md eqs. 9, 50),
# with the log's derivative (eq. 51): dθ = ½·n·skew3_dual(Rᵀ·dR), n = log(R)/θ the unit axis (from the symmetric
# part near π, eq. 11), n = 0 at θ = 0 (the subgradient; the angle is a cone there)
def _angle_value(R: Tensor) -> Tensor:
    v = skew3_dual(R)
    cos = 0.5 * (R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0)
    return torch.atan2(0.5 * torch.linalg.vector_norm(v, dim=-1), cos)


def _unit_axis(R: Tensor) -> Tensor:
    w = so3._G._log(R)
    s = (w * w).sum(-1, keepdim=True)
    zero = s == 0
    return torch.where(zero, torch.zeros_like(w), w / torch.sqrt(torch.where(zero, torch.ones_like(s), s)))


def _angle_backward(ctx, g: Tensor) -> Tensor:
    (R,) = ctx.saved_tensors
    return R @ skew3((0.5 * g)[..., None] * _unit_axis(R))


def _angle_jvp(ctx, dR: Tensor) -> Tensor:
    (R,) = ctx.saved_tensors
    return 0.5 * (_unit_axis(R) * skew3_dual(R.mT @ dR)).sum(-1)


_angle_fn = _c.make_function("SO3Angle", _angle_value, _c.save_input, _angle_backward, _angle_jvp)


def _angle_forward(R: Tensor) -> Tensor:
    """The reference of the C++ op ``so3_angle`` (csrc/rotation.h)."""
    return _angle_fn(_c.poison(R, 2))


def _relative_angle_forward(R1: Tensor, R2: Tensor) -> Tensor:
    """θ(R1ᵀ·R2): the reference of the C++ op ``so3_relative_angle``."""
    return _angle_fn(_c.poison(R1, 2).mT @ _c.poison(R2, 2))


def _chordal_forward(R1: Tensor, R2: Tensor) -> Tensor:
    """‖R1 − R2‖²_F: the reference of the C++ op ``so3_chordal``."""
    return (_c.poison(R1, 2) - _c.poison(R2, 2)).pow(2).sum((-1, -2))


_angle_op = ElementOp("so3_angle", ("R",), ((3, 3),), (), _angle_forward)
_relative_angle_op = ElementOp("so3_relative_angle", ("R1", "R2"), ((3, 3), (3, 3)), (), _relative_angle_forward,
                               loss=True)
_chordal_op = ElementOp("so3_chordal", ("R1", "R2"), ((3, 3), (3, 3)), (), _chordal_forward, loss=True, jets=True)


def _loss(fn: str, op: ElementOp, reduce_op: str, X: Tensor, Y: Tensor, names: Tuple[str, str],
          reduction: str) -> Tensor:
    """A loss of two rotations: checked, broadcast to one batch shape, computed in float32 or float64, reduced.
    Float32 and float64 inputs of one shape go straight to the op ``reduce_op`` (op's ``<name>_reduce``, spelled
    out by the caller: under torch.compile reading ``op.name`` would be two more guards; the direct path,
    torchlie/_group.py), which checks them itself."""
    if reduction in ("mean", "sum"):
        out = try_direct(reduce_op, ((3, 3), (3, 3)), X, Y, reduction == "mean")
        if out is not None:
            return out
    so3._G._check(fn, X, names[0])  # under set_checks(True), membership too
    so3._G._check(fn, Y, names[1])
    if X.shape != Y.shape or X.dtype != Y.dtype or X.device != Y.device:
        _c.check_pair(fn, X, Y, 2, 2)
        X, Y = torch.broadcast_tensors(X, Y)
    dtype = X.dtype
    X, Y = _c.upcast(X), _c.upcast(Y)
    _check_reduction(fn, reduction)
    if reduction == "none":
        return _c.cast(op(X, Y), dtype)
    return _c.cast(op.reduced(X, Y, reduction == "mean"), dtype)


def rotation_angle(R: Tensor) -> Tensor:
    """``(..., 3, 3) -> (...)``: the rotation angle |log R| ∈ [0, π], atan2(|v|/2, (tr R − 1)/2) with v =
    skew3_dual(R) (docs/theory.md eq. 9), and the log's derivative: ½·n·skew3_dual(Rᵀ·dR) with n the unit axis
    (from the symmetric part near π, eq. 11; at π exactly, the log's choice of sign), 0 at the identity (the
    subgradient). A batch element with a non-finite entry gives NaN. With the C++ backend, where R requires grad
    (eagerly and under torch.compile), the forward computes each angle's gradient in the same pass as the angles
    (the op ``so3_angle_value_and_grad``) and keeps it for the backward, which only scales it by the incoming
    gradient: the forward costs more, the forward and backward together less."""
    out = try_direct("so3_angle", ((3, 3),), R)
    if out is not None:
        return out
    return _c.cast(_angle_op(so3._G._prep("nn.rotation_angle", R, "R")), R.dtype)


def geodesic_loss(R_pred: Tensor, R_true: Tensor, reduction: str = "mean") -> Tensor:
    """Angle of R_predᵀ·R_true in radians (:func:`rotation_angle` of the product, docs/theory.md eqs. 50–51);
    exact at every angle, gradient 0 at zero error and one-sided at π; ``(..., 3, 3), (..., 3, 3) ->`` scalar or
    ``(...)``. With the C++ backend, a mean or sum whose inputs require grad computes their gradients in the
    same pass as the loss (the backward then only scales them): the forward costs more, the forward and backward
    together less."""
    return _loss("nn.geodesic_loss", _relative_angle_op, "so3_relative_angle_reduce", R_pred, R_true,
                 ("R_pred", "R_true"), reduction)


def chordal_loss(R_pred: Tensor, R_true: Tensor, reduction: str = "mean") -> Tensor:
    """‖R_pred − R_true‖²_F; ``(..., 3, 3), (..., 3, 3) ->`` scalar or ``(...)``. A mean or sum whose inputs
    require grad computes their gradients in the forward pass, as :func:`geodesic_loss` does."""
    return _loss("nn.chordal_loss", _chordal_op, "so3_chordal_reduce", R_pred, R_true, ("R_pred", "R_true"),
                 reduction)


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
    return _reduce(xi.pow(2).sum(-1), reduction, "nn.se3_loss")
