"""SO(2): rotations of the plane.

Tangent ``theta``: shape ``(..., 1)``, the angle. Group element ``R``: shape ``(..., 2, 2)``,
[[cos θ, −sin θ], [sin θ, cos θ]]. SO(2) is abelian, so Jr = Jl = 1 and Ad = 1.

``exp`` and ``log`` are ``torch.autograd.Function``s with closed-form derivatives; the rest are plain
torch compositions, exact as they stand.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.so2_exp`` / ``so2_log``, with the same values and derivatives.
"""

from __future__ import annotations

import math

import torch

from . import _common as _c
from . import _group
from ._common import Tensor, skew2_dual

__all__ = list(_group.FUNCTIONS)


def _rot(c: Tensor, s: Tensor) -> Tensor:
    return torch.stack([c, -s, s, c], -1).unflatten(-1, (2, 2))


def _exp_impl(theta: Tensor) -> Tensor:
    """[[cos θ, −sin θ], [sin θ, cos θ]] (docs/theory.md eq. 6)."""
    th = theta[..., 0]
    return _rot(torch.cos(th), torch.sin(th))


def _log_impl(R: Tensor) -> Tensor:
    """θ = atan2(R10 − R01, R00 + R11) ∈ [−π, π]: both entries of each pair are used (docs/theory.md eq. 7)."""
    return torch.atan2(R[..., 1, 0] - R[..., 0, 1], R[..., 0, 0] + R[..., 1, 1]).unsqueeze(-1)


def _skew2(theta: Tensor) -> Tensor:
    th = theta[..., 0]
    o = th * 0  # NaN where θ is (README "Non-finite input")
    return torch.stack([o, -th, th, o], -1).unflatten(-1, (2, 2))


def _ones_jac(theta: Tensor) -> Tensor:
    # constant 1, but still a function of θ for autograd (zero derivative, never disconnected)
    return (theta * 0 + 1.0).unsqueeze(-1)


def _log_tangent(R: Tensor, dR: Tensor) -> Tensor:
    return 0.5 * skew2_dual(R.mT @ dR)


def _rotate_quarter(R: Tensor, h: Tensor) -> Tensor:
    """R·[[0, −h], [h, 0]] = h·[[R01, −R00], [R11, −R10]], entry by entry, ``h`` shaped (...)."""
    r00, r01, r10, r11 = R.flatten(-2).unbind(-1)
    return torch.stack([h * r01, -h * r00, h * r11, -h * r10], -1).unflatten(-1, (2, 2))


def _log_cotangent(R: Tensor, u: Tensor) -> Tensor:
    return _rotate_quarter(R, 0.5 * u[..., 0])


def _identity_transpose_mv(theta: Tensor, v: Tensor) -> Tensor:  # Jr = Jr⁻¹ = 1
    return v


def _dual_of_transpose_product(R: Tensor, G: Tensor) -> Tensor:
    """skew2_dual(Rᵀ·G) = c·(G10 − G01) − s·(G00 + G11) for R = [[c, −s], [s, c]], entry by entry."""
    g00, g01, g10, g11 = G.flatten(-2).unbind(-1)
    return (R[..., 0, 0] * (g10 - g01) - R[..., 1, 0] * (g00 + g11)).unsqueeze(-1)


def _rand(shape, dtype, device, generator) -> Tensor:
    u = torch.rand(*shape, 1, dtype=dtype, device=device, **_c.rng(generator))
    return _exp_impl((2.0 * _c.upcast(u) - 1.0) * math.pi).to(dtype)


def _project(M: Tensor) -> Tensor:
    # In 2-D the SVD-with-determinant-fix solution has the closed form θ = atan2(M10 − M01, M00 + M11)
    X = _c.poison(M, 2)
    a = X[..., 0, 0] + X[..., 1, 1]
    b = X[..., 1, 0] - X[..., 0, 1]
    r2 = a * a + b * b
    degenerate = r2 == 0  # a pure reflection: every rotation is equally near; return the identity
    a = torch.where(degenerate, torch.ones_like(a), a)  # safe where: no 0/0 in value or gradient
    r = torch.sqrt(torch.where(degenerate, torch.ones_like(r2), r2))
    return _rot(a / r, b / r)


def _act_jacobian(R: Tensor, p: Tensor) -> Tensor:
    """d/dθ R·exp(θ)·p at θ = 0 = R·[[0, −1], [1, 0]]·p (docs/theory.md eq. 37), ``(..., 2, 1)``."""
    return _c.mv(R, torch.stack([-p[..., 1], p[..., 0]], -1)).unsqueeze(-1)


_G = _group.rotation_group(
    "so2", dof=1, n=2, tangent="theta", element="R", what="a rotation matrix", cpp=True, cpp_tangent_maps=True,
    exp=_exp_impl, log=_log_impl, hat=_skew2, dual=skew2_dual, vee=lambda M: 0.5 * skew2_dual(M),
    log_tangent=_log_tangent, log_cotangent=_log_cotangent, jac_right=_ones_jac, jac_right_inv=_ones_jac,
    jac_right_transpose_mv=_identity_transpose_mv, jac_right_inv_transpose_mv=_identity_transpose_mv,
    dual_of_transpose_product=_dual_of_transpose_product,
    adjoint=lambda R: _c.nonfinite(R, 2)[..., :1, :1] + 1.0, act_jacobian=_act_jacobian, project=_project,
    rand=_rand,
    docs=dict(
        exp="``(..., 1) -> (..., 2, 2)``: rotation by θ. Backward: θ̄ = (RᵀR̄)₁₀ − (RᵀR̄)₀₁.",
        log="""``(..., 2, 2) -> (..., 1)``: principal angle in [−π, π].

        The gradient returned is tangent to SO(2) at R; for R on the group it equals that of log(project(R)).
        """,
        hat="``(..., 1) -> (..., 2, 2)``: [[0, −θ], [θ, 0]].",
        vee="``(..., 2, 2) -> (..., 1)``: inverse of :func:`hat`, applied to the skew part.",
        jac_right="``(..., 1) -> (..., 1, 1)``: ones (SO(2) is abelian).",
        jac_left="``(..., 1) -> (..., 1, 1)``: ones.",
        jac_right_inv="``(..., 1) -> (..., 1, 1)``: ones.",
        jac_left_inv="``(..., 1) -> (..., 1, 1)``: ones.",
        adjoint="``(..., 2, 2) -> (..., 1, 1)``: ones.",
        rand="``rand(*batch) -> (*batch, 2, 2)``: uniform angle in [−π, π).",
        project="""``(..., 2, 2) -> (..., 2, 2)``: nearest rotation in the Frobenius norm.

        In 2-D the SVD-with-determinant-fix solution has the closed form θ = atan2(M10 − M01, M00 + M11),
        which is what is computed. Where M00 + M11 = M10 − M01 = 0 (a pure reflection, times a scale) the
        nearest rotation is not unique and the identity is returned.
        """,
        check="``(..., 2, 2) -> (...)`` bool: RᵀR = I and det R = 1 within ``atol`` (default per dtype).",
    ),
)
(exp, log, hat, vee, compose, inverse, act, adjoint, jac_right, jac_left, jac_right_inv, jac_left_inv, plus, minus,
 interpolate, identity, rand, project, check, compose_jacobians, inverse_jacobian, act_jacobians,
 minus_jacobians) = _G.functions()
DOF, MATRIX_SHAPE = _G.dof, (_G.n, _G.n)  # the tangent size and the matrix shape
