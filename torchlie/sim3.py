"""Sim(3): similarity transforms of 3-space (rotation, translation and uniform scale).

Tangent ``xi``: shape ``(..., 7)`` = [ρ, φ, σ]: translation (3), rotation vector (3, θ = |φ|), log-scale (1).
Group element ``X``: shape ``(..., 4, 4)`` = [[e^σ·R, t], [0, 1]], acting on points p as e^σ·R·p + t.
hat(ξ) = [[φ^ + σ·I, ρ], [0, 0]] (docs/theory.md eq. 25), so in the same order
ad(ξ) = [[φ^ + σI, ρ^, −ρ], [0, φ^, 0], [0, 0, 0]].
Right Jacobian: exp(ξ + δ) ≈ exp(ξ)·exp(Jr(ξ)·δ); Jl(ξ) = Jr(−ξ) = Ad(exp ξ)·Jr(ξ).

Only the maths lives here, as private functions on validated float32/float64 tensors; the public functions
come from the group base (``_group.rigid_group``), as for SE(3). The functions of a group element read its top
three rows (``_common.rigid_top``), and accept them alone, ``(..., 3, 4)``; the last row [0, 0, 0, 1] is read by
``check`` only. compose and act are the homogeneous ones (``_common.rigid_compose``, ``rigid_act``), which do not
assume an orthogonal block; inverse, check, project and rand are Sim(3)'s own. ``exp`` and ``log`` are
``torch.autograd.Function``s with closed-form derivatives (``_common.exp_log_functions`` over Jr and Jr⁻¹ in
closed form), and with the C++ backend the ops ``torch.ops.torchlie.sim3_exp`` / ``sim3_log`` (csrc/sim3.h).

The scale of a block M is s = ‖M‖_F/√3 wherever one is read off (log, inverse, adjoint, log_tangent, check): it
is exact on the group (‖s·R‖_F = √3·s for every rotation R), positive and smooth for every M ≠ 0, and its
derivative there is tr(RᵀdM)/3, the σ part of the tangent projection. (det(M)^(1/3), the alternative, is as
exact on the group but ≤ 0 away from it, and cubes the scale, so it overflows sooner.)
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Dict, Tuple

import torch

from . import _common as _c
from . import _group, so3
from ._common import Coefficients, Tensor, mv, skew3, skew3_dual

__all__ = list(_group.FUNCTIONS)


def _split(xi: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
    """(..., 7) -> ρ (..., 3), φ (..., 3), σ (...)."""
    return xi[..., :3], xi[..., 3:6], xi[..., 6]


def _scale2(M: Tensor) -> Tensor:
    """(..., 3, 3) -> (...): s² = ‖M‖²_F / 3, the squared scale of a block s·R."""
    return (M * M).sum((-1, -2)) / 3.0


def _mark(J: Tensor, marker: Tensor) -> Tensor:
    """J·(1 + marker), marker = _common.nonfinite of the input (0, or NaN): every entry of a batch element NaN,
    the constant ones included, where its input is not finite (README "Non-finite input")."""
    return J * (1.0 + marker)


# --------------------------------------------------------------------------------------------------
# W = ∫₀¹ e^{σu}·exp(u·φ^) du = a·I + b·φ^ + c·φ^² (docs/theory.md eq. 25), the translation part of exp.
#
# W = g(φ^ + σI) for g(z) = (e^z − 1)/z = Σ z^k/(k+1)!, and φ^ has the eigenvalues 0, ±iθ, so
#     a = g(σ),   b = Im g(σ + iθ)/θ,   c = (g(σ) − Re g(σ + iθ))/θ².
# Closed forms, with A = sin θ/θ, B = (1 − cos θ)/θ² (_common.Coefficients), E = e^σ, ζ = σ² + θ²:
#     a = expm1(σ)/σ,   b = (σ·E·A − expm1(σ) + E·B·θ²)/ζ,   c = (σ·E·B + a − E·A)/ζ.
# Their numerators cancel to O(ζ) as ζ → 0 (to ζ/2 and ζ/6), so for ζ < 1 the double series in σ and θ²,
#     b = Σ (−1)ⁿ θ²ⁿ σᵐ / ((2n+1)!·m!·(m+2n+2)),   c = Σ (−1)ⁿ θ²ⁿ σᵐ / ((2n+2)!·m!·(m+2n+3)),
# is used instead (the Taylor series of g(σ + iθ) in iθ, with g⁽ᵏ⁾(σ) = ∫₀¹ uᵏ e^{σu} du = Σ σᵐ/(m!·(m+k+1))),
# and a = Σ σᵐ/(m+1)! for σ² < 1. On their side of the switch the closed forms lose a few eps/ζ at most (and
# their derivatives a few eps/ζ²), so with the switch at 1 both branches are accurate to rounding.
#
# The Jacobians need the partial derivatives too: a' = da/dσ, b_s = ∂b/∂θ², c_s, b_σ = ∂b/∂σ, c_σ:
#     a' = (E − a)/σ,                     b_s = (E·(σ·A' + B + θ²·B') − b)/ζ,    c_s = (E·(σ·B' − A') − c)/ζ,
#     b_σ = (E·((1 + σ)·A − cos θ) − 2σ·b)/ζ,   c_σ = (E·((1 + σ)·B − A) + a' − 2σ·c)/ζ,
# with A' = dA/dθ², B' = dB/dθ², and their series are the term-by-term derivatives of the ones above.
# --------------------------------------------------------------------------------------------------
# The switch and the truncation are _common.THRESHOLDS' sim3_small and sim3_weight: the series are used below
# ζ = σ² + θ² = sim3_small (for a and a': σ²) and keep the terms θ²ⁿσᵐ with 2n + m ≤ sim3_weight; the terms left
# out sum to at most 6e-20 (float64) and 8e-11 (float32) where each series is used, for all eight functions.
_W_KEYS = ("a", "b", "c", "da", "b_s", "c_s", "b_sigma", "c_sigma")


def _w_term(key: str, n: int, m: int) -> Fraction:
    """The exact coefficient of θ²ⁿσᵐ in the series of ``key`` (one of _W_KEYS)."""
    if key == "a":
        return Fraction(1, math.factorial(m + 1)) if n == 0 else Fraction(0)
    if key == "b":
        return Fraction((-1) ** n, math.factorial(2 * n + 1) * math.factorial(m) * (m + 2 * n + 2))
    if key == "c":
        return Fraction((-1) ** n, math.factorial(2 * n + 2) * math.factorial(m) * (m + 2 * n + 3))
    base, wrt = {"da": ("a", "sigma"), "b_s": ("b", "s"), "c_s": ("c", "s"),
                 "b_sigma": ("b", "sigma"), "c_sigma": ("c", "sigma")}[key]
    if wrt == "s":
        return (n + 1) * _w_term(base, n + 1, m)
    return (m + 1) * _w_term(base, n, m + 1)


_W_SERIES: Dict[int, Tuple[Tuple[Tuple[float, ...], ...], ...]] = {
    weight: tuple(
        tuple(
            tuple(float(_w_term(key, n, m)) if 2 * n + m <= weight else 0.0 for m in range(weight + 1))
            for n in range(weight // 2 + 1)
        )
        for key in _W_KEYS
    )
    for weight in sorted({int(t["sim3_weight"]) for t in _c.THRESHOLDS.values() if "sim3_weight" in t})
}


def _threshold(dtype: torch.dtype, key: str) -> float:
    return _c.threshold(dtype, "sim3_" + key)


@_c.constant_result
def _w_series(weight: int, count: int):
    """The coefficient tables ``(count, weight//2 + 1, weight + 1)`` of the first ``count`` of _W_KEYS."""
    return _W_SERIES[weight][:count]


def _powers(x: Tensor, k: int) -> Tensor:
    """(...) -> (..., k + 1): 1, x, …, x^k (products, exact derivatives at 0)."""
    out = [torch.ones_like(x), x]
    for _ in range(k - 1):
        out.append(out[-1] * x)
    return torch.stack(out[: k + 1], -1)


def _w_coefs(sigma: Tensor, s: Tensor, k: Coefficients, derivatives: bool = False) -> Tuple[Tensor, ...]:
    """The coefficients of W (docs/theory.md eq. 25) at σ and s = θ² (same shapes), ``k = Coefficients(s)``.

    Returns (a, b, c), and with ``derivatives`` also (a', b_s, c_s, b_σ, c_σ), each shaped like σ; NaN-safe in
    value and in every derivative (both branches of every torch.where are finite).
    """
    dtype = sigma.dtype
    small = _threshold(dtype, "small")
    weight = int(_threshold(dtype, "weight"))
    count = 8 if derivatives else 3
    sigma2 = sigma * sigma
    zeta = sigma2 + s
    near = zeta < small  # b, c and their derivatives: the double series
    near_sigma = sigma2 < small  # a and a': the series in σ
    # "Safe where" (docs/theory.md eq. 5): each branch is finite at every input, so the one torch.where discards
    # carries no NaN/Inf into the gradient. The series are evaluated at 0 where unused (no overflow of high
    # powers), the closed forms divide by a constant there instead of by σ or ζ.
    table = torch.tensor(_w_series(weight, count), dtype=dtype, device=sigma.device)  # (f, n, m)
    s_powers = _powers(torch.where(near, s, torch.zeros_like(s)), weight // 2)  # (..., n)
    sigma_powers = _powers(torch.where(near_sigma, sigma, torch.zeros_like(sigma)), weight)  # (..., m)
    by_n = (sigma_powers @ table.flatten(0, 1).mT).unflatten(-1, (count, weight // 2 + 1))  # (..., f, n)
    series = (by_n * s_powers[..., None, :]).sum(-1).unbind(-1)
    sigma_c = torch.where(near_sigma, torch.full_like(sigma, 2.0 * small), sigma)
    zeta_c = torch.where(near, torch.full_like(zeta, 2.0 * small), zeta)
    A, B = k.A, k.B
    E = torch.exp(sigma)
    a = torch.where(near_sigma, series[0], torch.expm1(sigma_c) / sigma_c)
    b = torch.where(near, series[1], (sigma * E * A - torch.expm1(sigma) + E * B * s) / zeta_c)
    c = torch.where(near, series[2], (sigma * E * B + a - E * A) / zeta_c)
    if not derivatives:
        return a, b, c
    dA, dB = k.dA, k.dB
    da = torch.where(near_sigma, series[3], (torch.exp(sigma_c) - a) / sigma_c)
    b_s = torch.where(near, series[4], (E * (sigma * dA + B + s * dB) - b) / zeta_c)
    c_s = torch.where(near, series[5], (E * (sigma * dB - dA) - c) / zeta_c)
    cos = 1.0 - B * s
    b_sigma = torch.where(near, series[6], (E * ((1.0 + sigma) * A - cos) - 2.0 * sigma * b) / zeta_c)
    c_sigma = torch.where(near, series[7], (E * ((1.0 + sigma) * B - A) + da - 2.0 * sigma * c) / zeta_c)
    return a, b, c, da, b_s, c_s, b_sigma, c_sigma


def _w_inv_coefs(a: Tensor, b: Tensor, c: Tensor, s: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
    """W⁻¹ = α·I + β·φ^ + γ·φ^² (docs/theory.md eq. 26) from W's coefficients and s = θ².

    W and W⁻¹ are functions of φ^, whose eigenvalues are 0 and ±iθ: α = 1/a, and α + iβθ − γθ² = 1/(p + ibθ)
    with p = a − cθ² (W's eigenvalue a + ibθ − cθ² = g(σ + iθ)), so with Δ = p² + b²θ² = |g(σ + iθ)|²,
        α = 1/a,   β = −b/Δ,   γ = (b² − c·p)/(a·Δ)
    (γ = (α − p/Δ)/θ², with the θ² cancelled by hand: no division by θ). a > 0 for every σ, and Δ > 0 unless
    σ = 0 and θ ∈ 2πℤ∖{0}, outside the principal domain θ ≤ π of the log. σ = 0 gives SE(3)'s 1, −½, D.
    """
    p = a - c * s
    delta = p * p + b * b * s
    return 1.0 / a, -b / delta, (b * b - c * p) / (a * delta)


def _w_apply(a: Tensor, b: Tensor, c: Tensor, phi: Tensor, v: Tensor) -> Tensor:
    """(a·I + b·φ^ + c·φ^²)·v = a·v + b·φ×v + c·φ×(φ×v); a, b, c shaped (...), φ and v (..., 3)."""
    phi_x_v = torch.linalg.cross(phi, v)
    return a[..., None] * v + b[..., None] * phi_x_v + c[..., None] * torch.linalg.cross(phi, phi_x_v)


def _w_matrix(a: Tensor, b: Tensor, c: Tensor, H: Tensor) -> Tensor:
    """a·I + b·H + c·H², H = φ^ (..., 3, 3)."""
    eye = torch.eye(3, dtype=H.dtype, device=H.device)
    return a[..., None, None] * eye + b[..., None, None] * H + c[..., None, None] * (H @ H)


# --------------------------------------------------------------------------------------------------
# exp and log
# --------------------------------------------------------------------------------------------------
def _exp_impl(xi: Tensor) -> Tensor:
    """``(..., 7) -> (..., 4, 4)``: exp(ξ) = [[e^σ·R, W·ρ], [0, 1]] (docs/theory.md eq. 25).

    R = exp(φ^) (SO(3)'s Rodrigues, with the coefficients of θ² computed once for R and W); W as above, with
    its double series where σ and θ are both small. Any |φ|, any finite σ (up to the overflow of e^σ).
    """
    rho, phi, sigma = _split(xi)
    s = _c.sum_squares(phi)
    k = Coefficients(s)
    a, b, c = _w_coefs(sigma, s, k)
    M = torch.exp(sigma)[..., None, None] * so3._rodrigues(phi, s, k)
    return _c.homogeneous(M, _w_apply(a, b, c, phi, rho))


def _log_impl(X: Tensor) -> Tensor:
    """``(..., 4, 4)`` (or the top rows, ``(..., 3, 4)``) ``-> (..., 7)``: the principal logarithm, |φ| ≤ π
    (docs/theory.md eq. 26).

    σ = log s with s = ‖M‖_F/√3 the scale of the block M (exact on the group; defined for every M ≠ 0),
    φ = SO(3)'s log of R = M/s (accurate up to and at θ = π), ρ = W(φ, σ)⁻¹·t with W⁻¹ in closed form.
    """
    M, t = X[..., :3, :3], X[..., :3, 3]
    sigma = 0.5 * torch.log(_scale2(M))
    phi = so3._log_impl(M * torch.exp(-sigma)[..., None, None])
    s = _c.sum_squares(phi)
    a, b, c = _w_coefs(sigma, s, Coefficients(s))
    alpha, beta, gamma = _w_inv_coefs(a, b, c, s)
    return torch.cat([_w_apply(alpha, beta, gamma, phi, t), phi, sigma[..., None]], -1)


# --------------------------------------------------------------------------------------------------
# The algebra: hat, vee, dual, and the tangent projection the log's derivative reads
# --------------------------------------------------------------------------------------------------
def _hat(xi: Tensor) -> Tensor:
    """``(..., 7) -> (..., 4, 4)``: [[φ^ + σ·I, ρ], [0, 0]] (docs/theory.md eq. 25)."""
    rho, phi, sigma = _split(xi)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device)
    top = torch.cat([skew3(phi) + sigma[..., None, None] * eye, rho[..., :, None]], -1)
    return torch.cat([top, top[..., :1, :] * 0], -2)  # NaN where the first row is


def _vee(M: Tensor) -> Tensor:
    """``(..., 4, 4)`` (or ``(..., 3, 4)``) ``-> (..., 7)``: inverse of :func:`_hat` on the algebra, and the
    coordinates of the orthogonal (Frobenius) projection onto it elsewhere: [M₀:₃,₃, vee of the block's skew
    part, trace of the block / 3]."""
    block = M[..., :3, :3]
    trace = block.diagonal(dim1=-2, dim2=-1).sum(-1, keepdim=True)
    return torch.cat([M[..., :3, 3], 0.5 * skew3_dual(block), trace / 3.0], -1)


def _dual(M: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 7)``: the vector with ⟨M, hat(δ)⟩ = dual(M)·δ for every δ:
    [M₀:₃,₃, skew3_dual(block), trace of the block] (the σ entry is the trace: hat puts σ·I on the block)."""
    block = M[..., :3, :3]
    trace = block.diagonal(dim1=-2, dim2=-1).sum(-1, keepdim=True)
    return torch.cat([M[..., :3, 3], skew3_dual(block), trace], -1)


def _log_tangent(X: Tensor, dX: Tensor) -> Tensor:
    """``(..., 4, 4), (..., 4, 4) -> (..., 7)``: δ with X·hat(δ) the orthogonal (Frobenius) projection of dX onto
    the tangent space at X (the last row of dX, never read by the log, taken as 0).

    The basis X·hat(e_k) is orthogonal, with squared norms s²·(1, 1, 1, 2, 2, 2, 3), so δ is the projection of
    N = X⁻¹·dX onto the algebra, with X⁻¹ = Mᵀ/s² on the top rows: δ = [N₀:₃,₃, ½·skew3_dual(N_block),
    tr(N_block)/3]. Its adjoint is :func:`_log_cotangent`.
    """
    M = X[..., :3, :3]
    N = (M.mT / _scale2(M)[..., None, None]) @ dX[..., :3, :]
    return _vee(N)


def _log_cotangent(X: Tensor, u: Tensor) -> Tensor:
    """``(..., 4, 4), (..., 7) -> (..., 4, 4)``: the adjoint of :func:`_log_tangent`, ⟨_log_cotangent(X, u), dX⟩ =
    u·_log_tangent(X, dX) for every dX: (M/s²)·[[½·u_φ^ + (u_σ/3)·I, u_ρ]] on the top rows, 0 on the last."""
    M = X[..., :3, :3]
    u_rho, u_phi, u_sigma = _split(u)
    eye = torch.eye(3, dtype=u.dtype, device=u.device)
    C = torch.cat([skew3(0.5 * u_phi) + (u_sigma / 3.0)[..., None, None] * eye, u_rho[..., :, None]], -1)
    top = (M / _scale2(M)[..., None, None]) @ C
    return torch.cat([top, torch.zeros_like(top[..., :1, :])], -2)


# --------------------------------------------------------------------------------------------------
# The right Jacobian and its inverse (docs/theory.md eq. 27)
#
# From X⁻¹·dX = hat(Jr(ξ)·dξ) with X = [[e^σR, Wρ], [0, 1]]: the block of X⁻¹dX is RᵀdR + dσ·I, its last
# column e^{−σ}Rᵀ·d(Wρ), so
#     Jr(ξ) = [[e^{−σ}Rᵀ·W,  e^{−σ}Rᵀ·∂(Wρ)/∂φ,  e^{−σ}Rᵀ·(∂W/∂σ)·ρ],
#              [0,           Jr_SO3(φ),          0                 ],
#              [0,           0,                  1                 ]]
# (e^{−σ}Rᵀ·W = W(−φ, −σ)) with, for Wρ = aρ + b·φ×ρ + c·φ×(φ×ρ), b and c functions of σ and s = |φ|²,
#     ∂(Wρ)/∂φ = −b·ρ^ + c·((φ·ρ)I + φρᵀ − 2ρφᵀ) + 2·(b_s·φ×ρ + c_s·φ×(φ×ρ))·φᵀ
#     (∂W/∂σ)·ρ = a'·ρ + b_σ·φ×ρ + c_σ·φ×(φ×ρ).
# Its inverse is the block-triangular one, with W⁻¹ and Jr_SO3⁻¹ in closed form (no matrix inversion):
#     Jr(ξ)⁻¹ = [[e^σ·W⁻¹R,  −W⁻¹·∂(Wρ)/∂φ·Jr_SO3(φ)⁻¹,  −W⁻¹·(∂W/∂σ)·ρ], [0, Jr_SO3(φ)⁻¹, 0], [0, 0, 1]].
# --------------------------------------------------------------------------------------------------
def _jac_parts(xi: Tensor, inverse: bool):
    rho, phi, sigma = _split(xi)
    s = _c.sum_squares(phi)
    k = Coefficients(s)
    a, b, c, da, b_s, c_s, b_sigma, c_sigma = _w_coefs(sigma, s, k, derivatives=True)
    R = so3._rodrigues(phi, s, k)
    H = skew3(phi)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device)
    p_x_r = torch.linalg.cross(phi, rho)
    p_x_p_x_r = torch.linalg.cross(phi, p_x_r)
    outer = (phi[..., :, None] * rho[..., None, :]) - 2.0 * (rho[..., :, None] * phi[..., None, :])
    radial = 2.0 * (b_s[..., None] * p_x_r + c_s[..., None] * p_x_p_x_r)
    d_phi = (
        -b[..., None, None] * skew3(rho)
        + c[..., None, None] * ((phi * rho).sum(-1)[..., None, None] * eye + outer)
        + radial[..., :, None] * phi[..., None, :]
    )
    d_sigma = da[..., None] * rho + b_sigma[..., None] * p_x_r + c_sigma[..., None] * p_x_p_x_r
    if not inverse:
        W = _w_matrix(a, b, c, H)
        top = (torch.exp(-sigma)[..., None, None] * R.mT) @ torch.cat([W, d_phi, d_sigma[..., :, None]], -1)
        return top, so3._jac_right_fn(phi)
    J_inv = so3._jac_right_inv_fn(phi)
    W_inv = _w_matrix(*_w_inv_coefs(a, b, c, s), H)
    top = torch.cat(
        [torch.exp(sigma)[..., None, None] * (W_inv @ R), -(W_inv @ d_phi @ J_inv), -mv(W_inv, d_sigma)[..., :, None]],
        -1,
    )
    return top, J_inv


def _last_row(top: Tensor) -> Tensor:
    """[0, 0, 0, 0, 0, 0, 1], shaped (..., 1, 7) like a row of ``top``."""
    zeros = torch.zeros_like(top[..., :1, :6])
    return torch.cat([zeros, zeros[..., :1] + 1.0], -1)


def _assemble(top: Tensor, J_phi: Tensor, xi: Tensor) -> Tensor:
    """[[top (3 × 7)], [0, J_phi, 0], [0, 0, 1]] -> (..., 7, 7), NaN everywhere where ξ is not finite."""
    zeros = torch.zeros_like(J_phi)
    middle = torch.cat([zeros, J_phi, zeros[..., :1]], -1)
    return _mark(torch.cat([top, middle, _last_row(top)], -2), _c.nonfinite(xi, 1)[..., None])


def _jac_right(xi: Tensor) -> Tensor:
    """``(..., 7) -> (..., 7, 7)``: the right Jacobian Jr(ξ), exp(ξ + δ) ≈ exp(ξ)·exp(Jr(ξ)·δ), in closed form
    (docs/theory.md eq. 27). Jl(ξ) = Jr(−ξ)."""
    top, J_phi = _jac_parts(xi, inverse=False)
    return _assemble(top, J_phi, xi)


def _jac_right_inv(xi: Tensor) -> Tensor:
    """``(..., 7) -> (..., 7, 7)``: Jr(ξ)⁻¹ in closed form, the block-triangular inverse (docs/theory.md
    eq. 27); finite for |φ| < 2π, so on the whole principal domain of the log."""
    top, J_phi_inv = _jac_parts(xi, inverse=True)
    return _assemble(top, J_phi_inv, xi)


# --------------------------------------------------------------------------------------------------
# The other maths of an element
# --------------------------------------------------------------------------------------------------
def _inverse(X: Tensor) -> Tensor:
    """``(..., 4, 4)`` (or ``(..., 3, 4)``) ``-> (..., 4, 4)``: [[Rᵀ/s, −Rᵀt/s], [0, 1]], computed as
    M⁻¹ = Mᵀ/s² for the block M = s·R."""
    M, t = X[..., :3, :3], X[..., :3, 3]
    M_inv = M.mT / _scale2(M)[..., None, None]
    return _c.homogeneous(M_inv, -mv(M_inv, t))


def _adjoint(X: Tensor) -> Tensor:
    """``(..., 4, 4)`` (or ``(..., 3, 4)``) ``-> (..., 7, 7)``: Ad(X) with X·exp(ξ)·X⁻¹ = exp(Ad(X)·ξ)
    (docs/theory.md eq. 28), in the [ρ, φ, σ] order:
        Ad(X) = [[s·R, t^·R, −t], [0, R, 0], [0, 0, 1]]
    (X·hat(ξ)·X⁻¹ = [[(Rφ)^ + σI, s·Rρ − ((Rφ)^ + σI)·t], [0, 0]])."""
    M, t = X[..., :3, :3], X[..., :3, 3]
    R = M / torch.sqrt(_scale2(M))[..., None, None]
    zeros = torch.zeros_like(R)
    top = torch.cat([M, skew3(t) @ R, -t[..., :, None]], -1)
    middle = torch.cat([zeros, R, zeros[..., :1]], -1)
    return _mark(torch.cat([top, middle, _last_row(top)], -2), _c.nonfinite(X[..., :3, :], 2))


def _similarity_block_check(M: Tensor, tol: float) -> Tensor:
    """M = s·R with s > 0 and R ∈ SO(3) within ``tol`` (on R = M/s, s = ‖M‖_F/√3)."""
    scale = torch.sqrt(_scale2(M))
    ok = torch.isfinite(scale) & (scale > 0)
    return ok & _c.rotation_check(M / scale[..., None, None], tol)


def _check(X: Tensor, tol: float) -> Tensor:
    """``(..., 4, 4) -> (...)`` bool: the block is s·R with s > 0 and R in SO(3), the bottom row is [0, 0, 0, 1]
    and the translation is finite, all within ``tol`` (on R, scale-free)."""
    return _c.rigid_check(X, tol, _similarity_block_check)


def _project(M: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 4, 4)``: the nearest element in the Frobenius norm of the block, translation kept,
    bottom row set to [0, 0, 0, 1].

    min over s > 0, R ∈ SO(3) of ‖B − s·R‖² = ‖B‖² − 2s·tr(RᵀB) + 3s²: for every s the best R is the nearest
    rotation (``so3``'s projection, SVD with the determinant fix), and then s = tr(RᵀB)/3, the mean of the
    singular values of B with the last one signed by det B (positive unless B = 0).
    """
    top = _c.poison_rigid(M)
    B = top[..., :3, :3]
    R = so3._project_op(B)
    scale = (R * B).sum((-1, -2)) / 3.0
    return _c.homogeneous(scale[..., None, None] * R, top[..., :3, 3])


def _act_jacobian(X: Tensor, p: Tensor) -> Tensor:
    """``(..., 4, 4)`` (or ``(..., 3, 4)``), ``(..., 3) -> (..., 3, 7)``: d/dδ (X·exp(δ))·p at δ = 0, batch dims
    broadcast (docs/theory.md eq. 37): X·hat(δ)·[p; 1] = M·(ρ + φ×p + σp), so [M, −M·p^, M·p] with M = s·R."""
    M = X[..., :3, :3]
    M_px = M @ skew3(p)
    return torch.cat([M.expand(M_px.shape), -M_px, (M @ p[..., :, None]).expand(*M_px.shape[:-1], 1)], -1)


def _rand(shape, dtype, device, generator) -> Tensor:
    """Haar-uniform rotation, standard-normal translation and log-scale (drawn in that order)."""
    R = so3._rand(shape, dtype, device, generator)
    t = torch.randn(*shape, 3, dtype=dtype, device=device, **_c.rng(generator))
    sigma = torch.randn(*shape, 1, 1, dtype=dtype, device=device, **_c.rng(generator))
    return _c.homogeneous(torch.exp(sigma) * R, t)


_G = _group.rigid_group(
    "sim3", so3._G, dof=7, tangent="xi", element="X", what="a Sim(3) matrix", cpp=True, cpp_tangent_maps=True,
    cpp_inverse=True,
    exp=_exp_impl, log=_log_impl, hat=_hat, dual=_dual, vee=_vee, log_tangent=_log_tangent,
    log_cotangent=_log_cotangent, jac_right=_jac_right, jac_right_inv=_jac_right_inv, adjoint=_adjoint,
    act_jacobian=_act_jacobian, inverse=_inverse, check=_check, project=_project, rand=_rand,
    docs=dict(
        exp="""``(..., 7) -> (..., 4, 4)``: exponential map [[e^σ·exp(φ), W(φ, σ)·ρ], [0, 1]] (docs/theory.md eq. 25);
        any |φ| and σ, exact at 0.

        Backward: ξ̄ = Jr(ξ)ᵀ·dual(Xᵀ·X̄) (closed form, eq. 29).
        """,
        log="""``(..., 4, 4) -> (..., 7)``: principal logarithm [W⁻¹·t, log(R), log s] (docs/theory.md eq. 26),
        |φ| ≤ π, accurate at π; the scale is s = ‖block‖_F/√3.

        The gradient returned lies in the tangent space of Sim(3) at X and is zero on the bottom row; on the group,
        d log(X·exp(δ))/dδ = Jr(ξ)⁻¹ exactly.
        """,
        hat="``(..., 7) -> (..., 4, 4)``: [[φ^ + σ·I, ρ], [0, 0]].",
        vee="``(..., 4, 4) -> (..., 7)``: inverse of :func:`hat` ([ρ, φ, σ]; φ from the skew part of the block, σ "
            "from its trace/3).",
        jac_right="``(..., 7) -> (..., 7, 7)``: right Jacobian Jr(ξ) in closed form (docs/theory.md eq. 27).",
        jac_right_inv="``(..., 7) -> (..., 7, 7)``: Jr(ξ)⁻¹ in closed form (block-triangular; finite for |φ| < 2π).",
        inverse="``(..., 4, 4) -> (..., 4, 4)``: [[Rᵀ/s, −Rᵀt/s], [0, 1]].",
        act="``(..., 4, 4), (..., 3) -> (..., 3)``: s·R·p + t, batch dims broadcast.",
        adjoint="``(..., 4, 4) -> (..., 7, 7)``: Ad(X) = [[s·R, t^·R, −t], [0, R, 0], [0, 0, 1]] in the [ρ, φ, σ] "
                "order (docs/theory.md eq. 28).",
        rand="``rand(*batch) -> (*batch, 4, 4)``: Haar-uniform rotation, standard-normal translation and log-scale.",
        project="""``(..., 4, 4) -> (..., 4, 4)``: nearest s·R to the block in the Frobenius norm (R: so3.project,
        s = tr(RᵀB)/3), translation kept, bottom row set to [0, 0, 0, 1].""",
        check="``(..., 4, 4) -> (...)`` bool: block s·R with s > 0 and R in SO(3), bottom row [0, 0, 0, 1], within "
              "``atol`` (on R).",
    ),
)
(exp, log, hat, vee, compose, inverse, act, adjoint, jac_right, jac_left, jac_right_inv, jac_left_inv, plus, minus,
 interpolate, identity, rand, project, check, compose_jacobians, inverse_jacobian, act_jacobians,
 minus_jacobians) = _G.functions()
DOF, MATRIX_SHAPE = _G.dof, (_G.n, _G.n)  # the tangent size and the matrix shape
