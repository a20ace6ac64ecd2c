"""SO(2): rotations of the plane.

Tangent ``theta``: shape ``(..., 1)``, the angle. Group element ``R``: shape ``(..., 2, 2)``,
[[cos θ, −sin θ], [sin θ, cos θ]]. SO(2) is abelian, so Jr = Jl = 1 and Ad = 1.

``exp`` and ``log`` are ``torch.autograd.Function``s with closed-form derivatives; the rest are plain
torch compositions, exact as they stand.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.so2_exp`` / ``so2_log``, with the same values and derivatives.
"""

from __future__ import annotations

from typing import Optional

import math

import torch

from . import _common as _c
from ._common import Tensor, mv, wedge2

__all__ = [
    "exp", "log", "hat", "vee", "compose", "inverse", "act", "adjoint",
    "jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "plus", "minus", "interpolate",
    "identity", "rand", "project", "check",
]

DOF = 1
MATRIX_SHAPE = (2, 2)


def _rot(c: Tensor, s: Tensor) -> Tensor:
    return torch.stack([c, -s, s, c], -1).unflatten(-1, (2, 2))


def _exp_impl(theta: Tensor) -> Tensor:
    th = theta[..., 0]
    return _rot(torch.cos(th), torch.sin(th))


def _log_impl(R: Tensor) -> Tensor:
    """θ = atan2(R10 − R01, R00 + R11) ∈ [−π, π]: both entries of each pair are used."""
    return torch.atan2(R[..., 1, 0] - R[..., 0, 1], R[..., 0, 0] + R[..., 1, 1]).unsqueeze(-1)


def _skew2(theta: Tensor) -> Tensor:
    th = theta[..., 0]
    o = th * 0.0  # NaN where θ is (README "Non-finite input")
    return torch.stack([o, -th, th, o], -1).unflatten(-1, (2, 2))


def _ones_jac(theta: Tensor) -> Tensor:
    # constant 1, but still a function of θ for autograd (zero derivative, never disconnected)
    return (theta * 0.0 + 1.0).unsqueeze(-1)


def _log_tangent(R: Tensor, dR: Tensor) -> Tensor:
    return 0.5 * wedge2(R.mT @ dR)


def _log_cotangent(R: Tensor, u: Tensor) -> Tensor:
    return R @ _skew2(0.5 * u)


_exp_fn, _log_fn = _c.exp_log_functions(
    "SO2", _exp_impl, _log_impl, _skew2, wedge2, _log_tangent, _log_cotangent, _ones_jac, _ones_jac
)


def _prep_tangent(fn: str, theta: Tensor) -> Tensor:
    _c.check_shape("so2." + fn, theta, (1,), "theta")
    return _c.upcast(theta)


def _prep_matrix(fn: str, R: Tensor, arg: str = "R") -> Tensor:
    return _c.prep_matrix("so2." + fn, R, (2, 2), arg, check, "a rotation matrix")


def hat(theta: Tensor) -> Tensor:
    """``(..., 1) -> (..., 2, 2)``: [[0, −θ], [θ, 0]]."""
    _c.check_shape("so2.hat", theta, (1,), "theta")
    return _skew2(_c.poison(theta, 1))


def vee(M: Tensor) -> Tensor:
    """``(..., 2, 2) -> (..., 1)``: inverse of :func:`hat`, applied to the skew part."""
    _c.check_shape("so2.vee", M, (2, 2), "M")
    return 0.5 * wedge2(_c.poison(M, 2))


def exp(theta: Tensor) -> Tensor:
    """``(..., 1) -> (..., 2, 2)``: rotation by θ. Backward: θ̄ = (RᵀR̄)₁₀ − (RᵀR̄)₀₁."""
    x = _prep_tangent("exp", theta)
    ops = _c.cpp_ops(x)
    if ops is not None:
        return _c.cast(ops["so2_exp"](x), theta.dtype)
    return _exp_fn(x).to(theta.dtype)


def log(R: Tensor) -> Tensor:
    """``(..., 2, 2) -> (..., 1)``: principal angle in [−π, π].

    The gradient returned is tangent to SO(2) at R; for R on the group it equals that of log(project(R)).
    """
    X = _prep_matrix("log", R)
    ops = _c.cpp_ops(X)
    if ops is not None:
        return _c.cast(ops["so2_log"](X), R.dtype)
    return _log_fn(X).to(R.dtype)


def jac_right(theta: Tensor) -> Tensor:
    """``(..., 1) -> (..., 1, 1)``: ones (SO(2) is abelian)."""
    return _ones_jac(_c.poison(_prep_tangent("jac_right", theta), 1)).to(theta.dtype)


def jac_left(theta: Tensor) -> Tensor:
    """``(..., 1) -> (..., 1, 1)``: ones."""
    return _ones_jac(_c.poison(_prep_tangent("jac_left", theta), 1)).to(theta.dtype)


def jac_right_inv(theta: Tensor) -> Tensor:
    """``(..., 1) -> (..., 1, 1)``: ones."""
    return _ones_jac(_c.poison(_prep_tangent("jac_right_inv", theta), 1)).to(theta.dtype)


def jac_left_inv(theta: Tensor) -> Tensor:
    """``(..., 1) -> (..., 1, 1)``: ones."""
    return _ones_jac(_c.poison(_prep_tangent("jac_left_inv", theta), 1)).to(theta.dtype)


def compose(R1: Tensor, R2: Tensor) -> Tensor:
    """``(..., 2, 2), (..., 2, 2) -> (..., 2, 2)``: R1·R2, batch dims broadcast."""
    A = _prep_matrix("compose", R1, "R1")
    B = _prep_matrix("compose", R2, "R2")
    _c.check_pair("so2.compose", R1, R2, 2, 2)
    return _c.mark_output(A @ B, 2).to(R1.dtype)


def inverse(R: Tensor) -> Tensor:
    """``(..., 2, 2) -> (..., 2, 2)``: Rᵀ."""
    A = _prep_matrix("inverse", R)
    return _c.mark_output(A.mT.contiguous(), 2).to(R.dtype)


def act(R: Tensor, p: Tensor) -> Tensor:
    """``(..., 2, 2), (..., 2) -> (..., 2)``: R·p, batch dims broadcast."""
    A = _prep_matrix("act", R)
    _c.check_shape("so2.act", p, (2,), "p")
    _c.check_pair("so2.act", R, p, 2, 1)
    return _c.mark_output(mv(A, _c.upcast(p)), 1).to(p.dtype)


def adjoint(R: Tensor) -> Tensor:
    """``(..., 2, 2) -> (..., 1, 1)``: ones."""
    _prep_matrix("adjoint", R)
    return _c.nonfinite(_c.poison(R, 2), 2)[..., :1, :1] + 1.0


def plus(R: Tensor, delta: Tensor) -> Tensor:
    """``(..., 2, 2), (..., 1) -> (..., 2, 2)``: R·exp(δ)."""
    A = _prep_matrix("plus", R, "R")
    d = _prep_tangent("plus", delta)
    _c.check_pair("so2.plus", R, delta, 2, 1)
    return _c.cast(compose(A, exp(d)), R.dtype)  # float16/bfloat16: rounded once, at the end


def minus(R2: Tensor, R1: Tensor) -> Tensor:
    """``(..., 2, 2), (..., 2, 2) -> (..., 1)``: log(R1ᵀ·R2)."""
    A2 = _prep_matrix("minus", R2, "R2")
    A1 = _prep_matrix("minus", R1, "R1")
    _c.check_pair("so2.minus", R2, R1, 2, 2)
    return _c.cast(log(compose(inverse(A1), A2)), R2.dtype)


def interpolate(R1: Tensor, R2: Tensor, t) -> Tensor:
    """Geodesic R1·exp(t·log(R1ᵀR2)); ``t`` is a float or a tensor broadcasting with the batch."""
    A1 = _prep_matrix("interpolate", R1, "R1")
    A2 = _prep_matrix("interpolate", R2, "R2")
    _c.check_pair("so2.interpolate", R1, R2, 2, 2)
    return _c.cast(_c.geodesic("so2.interpolate", plus, minus, A1, A2, t), R1.dtype)


def identity(*batch, dtype: Optional[torch.dtype] = None, device=None) -> Tensor:
    """``identity(*batch) -> (*batch, 2, 2)``."""
    return _c.identity_matrix("so2.identity", 2, batch, dtype, device)


def rand(*batch, generator: Optional[torch.Generator] = None, dtype=None, device=None) -> Tensor:
    """``rand(*batch) -> (*batch, 2, 2)``: uniform angle in [−π, π)."""
    shape = _c.batch_args(batch)
    dtype = _c.float_dtype("so2.rand", dtype)
    u = torch.rand(*shape, 1, dtype=dtype, device=device, **_c.rng(generator))
    return _exp_impl((2.0 * _c.upcast(u) - 1.0) * math.pi).to(dtype)


def project(M: Tensor) -> Tensor:
    """``(..., 2, 2) -> (..., 2, 2)``: nearest rotation in the Frobenius norm.

    In 2-D the SVD-with-determinant-fix solution has the closed form θ = atan2(M10 − M01, M00 + M11),
    which is what is computed. Where M00 + M11 = M10 − M01 = 0 (a pure reflection, times a scale) the
    nearest rotation is not unique and the identity is returned.
    """
    _c.check_shape("so2.project", M, (2, 2), "M")
    X = _c.poison(_c.upcast(M), 2)
    a = X[..., 0, 0] + X[..., 1, 1]
    b = X[..., 1, 0] - X[..., 0, 1]
    r2 = a * a + b * b
    degenerate = r2 == 0  # a pure reflection: every rotation is equally near; return the identity
    a = torch.where(degenerate, torch.ones_like(a), a)  # safe where: no 0/0 in value or gradient
    r = torch.sqrt(torch.where(degenerate, torch.ones_like(r2), r2))
    return _rot(a / r, b / r).to(M.dtype)


def check(R: Tensor, atol: Optional[float] = None) -> Tensor:
    """``(..., 2, 2) -> (...)`` bool: RᵀR = I and det R = 1 within ``atol`` (default per dtype)."""
    _c.check_shape("so2.check", R, (2, 2), "R")
    X = _c.upcast(R)
    tol = _c.default_check_atol(R.dtype, atol)
    return _c.rotation_check(X, tol)
