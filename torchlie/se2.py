"""SE(2): rigid motions of the plane.

Tangent ``xi``: shape ``(..., 3)`` = [ρx, ρy, θ], translation part first.
Group element ``T``: shape ``(..., 3, 3)`` homogeneous [[R, t], [0, 1]], acting on points as R·p + t.
Right Jacobian: exp(ξ + δ) ≈ exp(ξ)·exp(Jr(ξ)·δ); Jl(ξ) = Jr(−ξ).

Built on SO(2): exp(ξ) = [[exp(θ), V(θ)·ρ], [0, 1]] with V = [[A, −θB], [θB, A]] (A = sin θ/θ,
B = (1 − cos θ)/θ²) and log(T) = [V⁻¹·t, log(R)] with V⁻¹ = [[1 − θ²D, θ/2], [−θ/2, 1 − θ²D]]
(no division by B). ``exp``, ``log`` and the Jacobians are ``torch.autograd.Function``s with
closed-form derivatives; everything else is a plain torch composition.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.se2_exp`` / ``se2_log``, with the same values and derivatives.
"""

from __future__ import annotations

from typing import Optional

import torch

from . import _common as _c
from . import so2
from ._common import Tensor, coefs, mv, wedge2

__all__ = [
    "exp", "log", "hat", "vee", "compose", "inverse", "act", "adjoint",
    "jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "plus", "minus", "interpolate",
    "identity", "rand", "project", "check",
]

DOF = 3
MATRIX_SHAPE = (3, 3)


def _rt(T: Tensor):
    return T[..., :2, :2], T[..., :2, 2]


def _exp_impl(xi: Tensor) -> Tensor:
    rho, theta = xi[..., :2], xi[..., 2:]
    A, B = coefs(theta * theta, "AB")
    tB = theta * B
    x, y = rho.unbind(-1)
    t = torch.stack([A[..., 0] * x - tB[..., 0] * y, tB[..., 0] * x + A[..., 0] * y], -1)
    return _c.homogeneous(so2._exp_impl(theta), t)


def _log_impl(T: Tensor) -> Tensor:
    R, t = _rt(T)
    theta = so2._log_impl(R)
    (D,) = coefs(theta * theta, "D")
    P = (1.0 - theta * theta * D)[..., 0]
    h = 0.5 * theta[..., 0]
    x, y = t.unbind(-1)
    rho = torch.stack([P * x + h * y, -h * x + P * y], -1)
    return torch.cat([rho, theta], -1)


# Jacobians. Jr and Jr⁻¹ share the form
#     [[p, q, ρx·u + ρy·v], [−q, p, −ρx·v + ρy·u], [0, 0, 1]]
# with p, q, u, v functions of θ (Solà, Deray & Atchuthan 2018, eq. 163 for Jr; Jr⁻¹ by block inversion):
#     Jr:   p = A, q = θB, u = θC, v = −B
#     Jr⁻¹: p = P = 1 − θ²D, q = −θ/2, u = θ(B/2 − P·C), v = P·B + θ²C/2
# _pquv returns them and their θ-derivatives (d/dθ c(θ²) = 2θ·c'), written out by the product rule.
def _pquv(theta: Tensor, kind: str):
    s = theta * theta
    if kind == "r":
        A, B, C, dA, dB, dC = coefs(s, "ABCabc")
        p, dp = A, 2.0 * theta * dA
        q, dq = theta * B, B + 2.0 * s * dB
        u, du = theta * C, C + 2.0 * s * dC
        v, dv = -B, -2.0 * theta * dB
        return (p, q, u, v), (dp, dq, du, dv)
    B, C, D, dB, dC, dD = coefs(s, "BCDbcd")
    P, dP = 1.0 - s * D, -2.0 * theta * (D + s * dD)
    q, dq = -0.5 * theta, torch.full_like(theta, -0.5)
    w = 0.5 * B - P * C  # u = θ·w
    dw = theta * dB - dP * C - 2.0 * theta * P * dC
    u, du = theta * w, w + theta * dw
    v = P * B + 0.5 * s * C
    dv = dP * B + 2.0 * theta * P * dB + theta * C + s * theta * dC
    return (P, q, u, v), (dP, dq, du, dv)


def _assemble(rho: Tensor, pquv) -> Tensor:
    p, q, u, v = pquv
    x, y = rho.unbind(-1)
    o = p * 0.0  # NaN where p is (README "Non-finite input")
    rows = [p, q, x * u + y * v, -q, p, -x * v + y * u, o, o, o + 1.0]
    return torch.stack(rows, -1).unflatten(-1, (3, 3))


def _jac_forward(xi: Tensor, kind: str) -> Tensor:
    vals, _ = _pquv(xi[..., 2], kind)
    return _assemble(xi[..., :2], vals)


def _jac_backward(ctx, G):
    (xi,) = ctx.saved_tensors
    x, y, theta = xi.unbind(-1)
    (p, q, u, v), (dp, dq, du, dv) = _pquv(theta, ctx.kind)
    g02, g12 = G[..., 0, 2], G[..., 1, 2]
    gx = g02 * u - g12 * v
    gy = g02 * v + g12 * u
    gt = (
        dp * (G[..., 0, 0] + G[..., 1, 1])
        + dq * (G[..., 0, 1] - G[..., 1, 0])
        + du * (g02 * x + g12 * y)
        + dv * (g02 * y - g12 * x)
    )
    return torch.stack([gx, gy, gt], -1), None


def _jac_jvp(ctx, dxi, _):
    (xi,) = ctx.saved_tensors
    x, y, theta = xi.unbind(-1)
    dx, dy, dth = dxi.unbind(-1)
    (p, q, u, v), (dp, dq, du, dv) = _pquv(theta, ctx.kind)
    o = torch.zeros_like(p)
    c0 = dx * u + x * du * dth + dy * v + y * dv * dth
    c1 = -dx * v - x * dv * dth + dy * u + y * du * dth
    rows = [dp * dth, dq * dth, c0, -dq * dth, dp * dth, c1, o, o, o]
    return torch.stack(rows, -1).unflatten(-1, (3, 3))


_jac_fn = _c.make_function("SE2Jacobian", _jac_forward, _c.save_input_and_kind, _jac_backward, _jac_jvp)


def _hat(xi: Tensor) -> Tensor:
    x, y, th = xi.unbind(-1)
    o = th * 0.0  # NaN where θ is (README "Non-finite input")
    return torch.stack([o, -th, x, th, o, y, o, o, o], -1).unflatten(-1, (3, 3))


def _dual(M: Tensor) -> Tensor:
    return torch.cat([M[..., :2, 2], wedge2(M[..., :2, :2])], -1)


def _log_tangent(T: Tensor, dT: Tensor) -> Tensor:
    Rt = T[..., :2, :2].mT
    return torch.cat([mv(Rt, dT[..., :2, 2]), 0.5 * wedge2(Rt @ dT[..., :2, :2])], -1)


def _log_cotangent(T: Tensor, u: Tensor) -> Tensor:
    R = T[..., :2, :2]
    top = torch.cat([R @ so2._skew2(0.5 * u[..., 2:]), mv(R, u[..., :2])[..., :, None]], -1)
    return torch.cat([top, torch.zeros_like(top[..., :1, :])], -2)


_exp_fn, _log_fn = _c.exp_log_functions(
    "SE2", _exp_impl, _log_impl, _hat, _dual, _log_tangent, _log_cotangent,
    lambda x: _jac_fn(x, "r"), lambda x: _jac_fn(x, "ri"), read=_c.rigid_top,
)


# ------------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------------
def _prep_tangent(fn: str, xi: Tensor) -> Tensor:
    _c.check_shape("se2." + fn, xi, (3,), "xi")
    return _c.upcast(xi)


def _prep_matrix(fn: str, T: Tensor, arg: str = "T") -> Tensor:
    return _c.prep_matrix("se2." + fn, T, (3, 3), arg, check, "an SE(2) matrix")


def _prep_jac(fn: str, xi: Tensor) -> Tensor:
    return _c.poison(_prep_tangent(fn, xi), 1)


def hat(xi: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: [[0, −θ, ρx], [θ, 0, ρy], [0, 0, 0]]."""
    _c.check_shape("se2.hat", xi, (3,), "xi")
    return _hat(_c.poison(xi, 1))


def vee(M: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3)``: inverse of :func:`hat` (θ from the skew part of the block)."""
    _c.check_shape("se2.vee", M, (3, 3), "M")
    top = _c.poison_rigid(M)
    return torch.cat([top[..., :2, 2], 0.5 * wedge2(top[..., :2, :2])], -1)


def exp(xi: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: exponential map; any θ, exact at 0.

    Backward: ξ̄ = Jr(ξ)ᵀ·[M₀₂, M₁₂, M₁₀ − M₀₁] with M = Tᵀ·T̄ (closed form).
    """
    x = _prep_tangent("exp", xi)
    ops = _c.cpp_ops(x)
    if ops is not None:
        return _c.cast(ops["se2_exp"](x), xi.dtype)
    return _exp_fn(x).to(xi.dtype)


def log(T: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3)``: principal logarithm, θ ∈ [−π, π].

    The gradient returned is X·hat*(Jr⁻ᵀ·ḡ), tangent to SE(2) at T and zero on the bottom row; for T on the
    group it equals the gradient of log(project(T)).
    """
    X = _prep_matrix("log", T)
    ops = _c.cpp_ops(X)
    if ops is not None:
        return _c.cast(ops["se2_log"](X), T.dtype)
    return _log_fn(X).to(T.dtype)


def jac_right(xi: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: right Jacobian (Solà et al. 2018, eq. 163)."""
    x = _prep_jac("jac_right", xi)
    return _jac_fn(x, "r").to(xi.dtype)


def jac_left(xi: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: Jl(ξ) = Jr(−ξ)."""
    x = _prep_jac("jac_left", xi)
    return _jac_fn(-x, "r").to(xi.dtype)


def jac_right_inv(xi: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: Jr(ξ)⁻¹ in closed form (finite for |θ| < 2π)."""
    x = _prep_jac("jac_right_inv", xi)
    return _jac_fn(x, "ri").to(xi.dtype)


def jac_left_inv(xi: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: Jl(ξ)⁻¹ = Jr(−ξ)⁻¹."""
    x = _prep_jac("jac_left_inv", xi)
    return _jac_fn(-x, "ri").to(xi.dtype)


def compose(T1: Tensor, T2: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3, 3) -> (..., 3, 3)``: T1·T2, batch dims broadcast."""
    A = _prep_matrix("compose", T1, "T1")
    B = _prep_matrix("compose", T2, "T2")
    _c.check_pair("se2.compose", T1, T2, 2, 2)
    return _c.mark_output(_c.rigid_compose(A, B), 2).to(T1.dtype)


def inverse(T: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3, 3)``: [[Rᵀ, −Rᵀt], [0, 1]]."""
    A = _prep_matrix("inverse", T)
    return _c.mark_output(_c.rigid_inverse(A), 2).to(T.dtype)


def act(T: Tensor, p: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 2) -> (..., 2)``: R·p + t, batch dims broadcast."""
    A = _prep_matrix("act", T)
    _c.check_shape("se2.act", p, (2,), "p")
    _c.check_pair("se2.act", T, p, 2, 1)
    return _c.mark_output(_c.rigid_act(A, _c.upcast(p)), 1).to(p.dtype)


def adjoint(T: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3, 3)``: Ad(T) = [[R, (ty, −tx)ᵀ], [0, 1]] in the [ρx, ρy, θ] order."""
    R, t = _rt(_c.poison_rigid(_prep_matrix("adjoint", T)))  # README "Non-finite input"
    col = torch.stack([t[..., 1], -t[..., 0]], -1)
    return _c.homogeneous(R, col).to(T.dtype)


def plus(T: Tensor, delta: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3) -> (..., 3, 3)``: T·exp(δ)."""
    A = _prep_matrix("plus", T, "T")
    d = _prep_tangent("plus", delta)
    _c.check_pair("se2.plus", T, delta, 2, 1)
    return _c.cast(compose(A, exp(d)), T.dtype)  # float16/bfloat16: rounded once, at the end


def minus(T2: Tensor, T1: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3, 3) -> (..., 3)``: log(T1⁻¹·T2)."""
    A2 = _prep_matrix("minus", T2, "T2")
    A1 = _prep_matrix("minus", T1, "T1")
    _c.check_pair("se2.minus", T2, T1, 2, 2)
    return _c.cast(log(compose(inverse(A1), A2)), T2.dtype)


def interpolate(T1: Tensor, T2: Tensor, t) -> Tensor:
    """Geodesic T1·exp(t·log(T1⁻¹T2)); ``t`` is a float or a tensor broadcasting with the batch."""
    A1 = _prep_matrix("interpolate", T1, "T1")
    A2 = _prep_matrix("interpolate", T2, "T2")
    _c.check_pair("se2.interpolate", T1, T2, 2, 2)
    return _c.cast(_c.geodesic("se2.interpolate", plus, minus, A1, A2, t), T1.dtype)


def identity(*batch, dtype: Optional[torch.dtype] = None, device=None) -> Tensor:
    """``identity(*batch) -> (*batch, 3, 3)``."""
    return _c.identity_matrix("se2.identity", 3, batch, dtype, device)


def rand(*batch, generator: Optional[torch.Generator] = None, dtype=None, device=None) -> Tensor:
    """``rand(*batch) -> (*batch, 3, 3)``: uniform rotation angle, standard-normal translation."""
    shape = _c.batch_args(batch)
    dtype = _c.float_dtype("se2.rand", dtype)
    R = so2.rand(*shape, generator=generator, dtype=dtype, device=device)
    t = torch.randn(*shape, 2, dtype=dtype, device=device, **_c.rng(generator))
    return _c.homogeneous(R, t)


def project(M: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3, 3)``: nearest rotation block (so2.project), translation kept."""
    _c.check_shape("se2.project", M, (3, 3), "M")
    top = _c.poison_rigid(M)
    return _c.homogeneous(so2.project(top[..., :2, :2]), top[..., :2, 2])


def check(T: Tensor, atol: Optional[float] = None) -> Tensor:
    """``(..., 3, 3) -> (...)`` bool: rotation block in SO(2) and bottom row [0, 0, 1] within ``atol``."""
    _c.check_shape("se2.check", T, (3, 3), "T")
    X = _c.upcast(T)
    tol = _c.default_check_atol(T.dtype, atol)
    return _c.rigid_check(X, tol)
