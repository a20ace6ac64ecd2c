"""SE(2): rigid motions of the plane.

Tangent ``xi``: shape ``(..., 3)`` = [ρx, ρy, θ], translation part first.
Group element ``T``: shape ``(..., 3, 3)`` homogeneous [[R, t], [0, 1]], acting on points as R·p + t.
Right Jacobian: exp(ξ + δ) ≈ exp(ξ)·exp(Jr(ξ)·δ); Jl(ξ) = Jr(−ξ).

Built on SO(2): exp(ξ) = [[exp(θ), V(θ)·ρ], [0, 1]] with V = [[A, −θB], [θB, A]] (A = sin θ/θ,
B = (1 − cos θ)/θ²; docs/theory.md eq. 15) and log(T) = [V⁻¹·t, log(R)] with V⁻¹ = [[1 − θ²D, θ/2],
[−θ/2, 1 − θ²D]] (eq. 16; no division by B). ``exp``, ``log`` and the Jacobians are ``torch.autograd.Function``s with
closed-form derivatives; everything else is a plain torch composition.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.se2_exp`` / ``se2_log``, with the same values and derivatives.
"""

from __future__ import annotations

import torch

from . import _common as _c
from . import _group, so2
from ._common import Coefficients, Tensor, mv, skew2_dual

__all__ = list(_group.FUNCTIONS) + ["to_xytheta", "from_xytheta"]


def _rt(T: Tensor):
    return T[..., :2, :2], T[..., :2, 2]


def _exp_impl(xi: Tensor) -> Tensor:
    rho, theta = xi[..., :2], xi[..., 2:]
    k = Coefficients(theta * theta)
    A, B = k.A, k.B
    tB = theta * B
    x, y = rho.unbind(-1)
    t = torch.stack([A[..., 0] * x - tB[..., 0] * y, tB[..., 0] * x + A[..., 0] * y], -1)
    return _c.homogeneous(so2._exp_impl(theta), t)


def _log_impl(T: Tensor) -> Tensor:
    R, t = _rt(T)
    theta = so2._log_impl(R)
    D = Coefficients(theta * theta).D
    P = (1.0 - theta * theta * D)[..., 0]
    h = 0.5 * theta[..., 0]
    x, y = t.unbind(-1)
    rho = torch.stack([P * x + h * y, -h * x + P * y], -1)
    return torch.cat([rho, theta], -1)


# Jacobians. Jr and Jr⁻¹ share the form
#     [[p, q, ρx·u + ρy·v], [−q, p, −ρx·v + ρy·u], [0, 0, 1]]
# with p, q, u, v functions of θ (docs/theory.md eqs. 17-18; Solà, Deray & Atchuthan 2018, eq. 163 for Jr;
# Jr⁻¹ by block inversion):
#     Jr:   p = A, q = θB, u = θC, v = −B
#     Jr⁻¹: p = P = 1 − θ²D, q = −θ/2, u = θ(B/2 − P·C), v = P·B + θ²C/2
# Each form returns them and their θ-derivatives (d/dθ c(θ²) = 2θ·c'), written out by the product rule.
def _jr_form(theta: Tensor, derivatives: bool = True):
    s = theta * theta
    k = Coefficients(s)
    A, B, C = k.A, k.B, k.C
    values = (A, theta * B, theta * C, -B)
    if not derivatives:
        return values, None
    dA, dB, dC = k.dA, k.dB, k.dC
    return values, (2.0 * theta * dA, B + 2.0 * s * dB, C + 2.0 * s * dC, -2.0 * theta * dB)


def _jr_inv_form(theta: Tensor, derivatives: bool = True):
    s = theta * theta
    k = Coefficients(s)
    B, C, D = k.B, k.C, k.D
    P, q = 1.0 - s * D, -0.5 * theta
    w = 0.5 * B - P * C  # u = θ·w
    u, v = theta * w, P * B + 0.5 * s * C
    if not derivatives:
        return (P, q, u, v), None
    dB, dC, dD = k.dB, k.dC, k.dD
    dP, dq = -2.0 * theta * (D + s * dD), torch.full_like(theta, -0.5)
    dw = theta * dB - dP * C - 2.0 * theta * P * dC
    du = w + theta * dw
    dv = dP * B + 2.0 * theta * P * dB + theta * C + s * theta * dC
    return (P, q, u, v), (dP, dq, du, dv)


def _assemble(rho: Tensor, pquv) -> Tensor:
    p, q, u, v = pquv
    x, y = rho.unbind(-1)
    o = p * 0  # NaN where p is (README "Non-finite input")
    rows = [p, q, x * u + y * v, -q, p, -x * v + y * u, o, o, o + 1.0]
    return torch.stack(rows, -1).unflatten(-1, (3, 3))


def _form_transpose_mv(form, xi: Tensor, w: Tensor) -> Tensor:
    """Jᵀ·w for J of the form above: [p·w0 − q·w1, q·w0 + p·w1, (x·u + y·v)·w0 + (−x·v + y·u)·w1 + w2]."""
    x, y, theta = xi.unbind(-1)
    (p, q, u, v), _ = form(theta, derivatives=False)
    w0, w1, w2 = w.unbind(-1)
    return torch.stack([p * w0 - q * w1, q * w0 + p * w1, (x * u + y * v) * w0 + (y * u - x * v) * w1 + w2], -1)


def _jacobian_function(name: str, form):
    def forward(xi: Tensor) -> Tensor:
        values, _ = form(xi[..., 2])
        return _assemble(xi[..., :2], values)

    def backward(ctx, G):
        (xi,) = ctx.saved_tensors
        x, y, theta = xi.unbind(-1)
        (p, q, u, v), (dp, dq, du, dv) = form(theta)
        g02, g12 = G[..., 0, 2], G[..., 1, 2]
        gx = g02 * u - g12 * v
        gy = g02 * v + g12 * u
        gt = (
            dp * (G[..., 0, 0] + G[..., 1, 1])
            + dq * (G[..., 0, 1] - G[..., 1, 0])
            + du * (g02 * x + g12 * y)
            + dv * (g02 * y - g12 * x)
        )
        return torch.stack([gx, gy, gt], -1)

    def jvp(ctx, dxi):
        (xi,) = ctx.saved_tensors
        x, y, theta = xi.unbind(-1)
        dx, dy, dth = dxi.unbind(-1)
        (p, q, u, v), (dp, dq, du, dv) = form(theta)
        o = torch.zeros_like(p)
        c0 = dx * u + x * du * dth + dy * v + y * dv * dth
        c1 = -dx * v - x * dv * dth + dy * u + y * du * dth
        rows = [dp * dth, dq * dth, c0, -dq * dth, dp * dth, c1, o, o, o]
        return torch.stack(rows, -1).unflatten(-1, (3, 3))

    return _c.make_function(name, forward, _c.save_input, backward, jvp)


_jac_right_fn = _jacobian_function("SE2JacRight", _jr_form)
_jac_right_inv_fn = _jacobian_function("SE2JacRightInv", _jr_inv_form)


def _hat(xi: Tensor) -> Tensor:
    x, y, th = xi.unbind(-1)
    o = th * 0  # NaN where θ is (README "Non-finite input")
    return torch.stack([o, -th, x, th, o, y, o, o, o], -1).unflatten(-1, (3, 3))


def _dual(M: Tensor) -> Tensor:
    return torch.cat([M[..., :2, 2], skew2_dual(M[..., :2, :2])], -1)


def _dual_of_transpose_product(T: Tensor, G: Tensor) -> Tensor:
    """dual(Tᵀ·G) = [Rᵀ·g_t, skew2_dual(Rᵀ·G_R)] entry by entry (R = [[c, −s], [s, c]], g_t = G's last column),
    as csrc/lie.h's se2_exp_backward."""
    c, s = T[..., 0, 0], T[..., 1, 0]
    g00, g01, g02, g10, g11, g12 = G[..., :2, :].flatten(-2).unbind(-1)
    return torch.stack([c * g02 + s * g12, c * g12 - s * g02, c * (g10 - g01) - s * (g00 + g11)], -1)


def _log_tangent(T: Tensor, dT: Tensor) -> Tensor:
    Rt = T[..., :2, :2].mT
    return torch.cat([mv(Rt, dT[..., :2, 2]), 0.5 * skew2_dual(Rt @ dT[..., :2, :2])], -1)


def _log_cotangent(T: Tensor, u: Tensor) -> Tensor:
    """[[R·hat(u_θ/2), R·u_ρ], [0, 0]]."""
    R = T[..., :2, :2]
    top = torch.cat([so2._rotate_quarter(R, 0.5 * u[..., 2]), mv(R, u[..., :2])[..., :, None]], -1)
    return torch.nn.functional.pad(top, (0, 0, 0, 1))  # the zero row: one op (a concatenation with zeros is two)


def _vee(top: Tensor) -> Tensor:
    return torch.cat([top[..., :2, 2], 0.5 * skew2_dual(top[..., :2, :2])], -1)


def _adjoint(top: Tensor) -> Tensor:
    """Ad(T) = [[R, (ty, −tx)ᵀ], [0, 1]] in the [ρx, ρy, θ] order (docs/theory.md eq. 24)."""
    R, t = _rt(top)
    return _c.homogeneous(R, torch.stack([t[..., 1], -t[..., 0]], -1))


def _act_jacobian(T: Tensor, p: Tensor) -> Tensor:
    """d/dδ T·exp(δ)·p at δ = 0 = R·[I, [[0, −1], [1, 0]]·p] (docs/theory.md eq. 37), ``(..., 2, 3)``."""
    R = T[..., :2, :2]
    return torch.cat([R, so2._act_jacobian(R, p)], -1)


_G = _group.rigid_group(
    "se2", so2._G, dof=3, tangent="xi", element="T", what="an SE(2) matrix", cpp=True, cpp_tangent_maps=True,
    exp=_exp_impl, log=_log_impl, hat=_hat, dual=_dual, vee=_vee, log_tangent=_log_tangent,
    log_cotangent=_log_cotangent, jac_right=_jac_right_fn, jac_right_inv=_jac_right_inv_fn, adjoint=_adjoint,
    jac_right_transpose_mv=lambda xi, w: _form_transpose_mv(_jr_form, xi, w),
    jac_right_inv_transpose_mv=lambda xi, w: _form_transpose_mv(_jr_inv_form, xi, w),
    dual_of_transpose_product=_dual_of_transpose_product,
    act_jacobian=_act_jacobian,
    docs=dict(
        exp="""``(..., 3) -> (..., 3, 3)``: exponential map; any θ, exact at 0.

        Backward: ξ̄ = Jr(ξ)ᵀ·[M₀₂, M₁₂, M₁₀ − M₀₁] with M = Tᵀ·T̄ (closed form).
        """,
        log="""``(..., 3, 3) -> (..., 3)``: principal logarithm, θ ∈ [−π, π].

        The gradient returned is X·hat*(Jr⁻ᵀ·ḡ), tangent to SE(2) at T and zero on the bottom row; for T on the
        group it equals the gradient of log(project(T)).
        """,
        hat="``(..., 3) -> (..., 3, 3)``: [[0, −θ, ρx], [θ, 0, ρy], [0, 0, 0]].",
        vee="``(..., 3, 3) -> (..., 3)``: inverse of :func:`hat` (θ from the skew part of the block).",
        jac_right="``(..., 3) -> (..., 3, 3)``: right Jacobian (docs/theory.md eq. 17; Solà et al. 2018, eq. 163).",
        jac_right_inv="``(..., 3) -> (..., 3, 3)``: Jr(ξ)⁻¹ in closed form (finite for |θ| < 2π).",
        inverse="``(..., 3, 3) -> (..., 3, 3)``: [[Rᵀ, −Rᵀt], [0, 1]].",
        act="``(..., 3, 3), (..., 2) -> (..., 2)``: R·p + t, batch dims broadcast.",
        adjoint="``(..., 3, 3) -> (..., 3, 3)``: Ad(T) = [[R, (ty, −tx)ᵀ], [0, 1]] in the [ρx, ρy, θ] order.",
        rand="``rand(*batch) -> (*batch, 3, 3)``: uniform rotation angle, standard-normal translation.",
        project="``(..., 3, 3) -> (..., 3, 3)``: nearest rotation block (so2.project), translation kept.",
        check="``(..., 3, 3) -> (...)`` bool: rotation block in SO(2) and bottom row [0, 0, 1] within ``atol``.",
    ),
)
(exp, log, hat, vee, compose, inverse, act, adjoint, jac_right, jac_left, jac_right_inv, jac_left_inv, plus, minus,
 interpolate, identity, rand, project, check, compose_jacobians, inverse_jacobian, act_jacobians,
 minus_jacobians) = _G.functions()
DOF, MATRIX_SHAPE = _G.dof, (_G.n, _G.n)  # the tangent size and the matrix shape


def to_xytheta(T: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3)``: the planar pose [x, y, θ] — the translation, then the heading θ = ``so2.log``
    of the rotation block, in [−π, π] (not the tangent [ρx, ρy, θ] of ``log``: x, y are t itself)."""
    X = _c.poison_rigid(_G._prep("se2.to_xytheta", T, "T"))  # (..., 2, 3): the rule reads the top rows
    return _c.cast(torch.cat([X[..., 2], so2.log(X[..., :2])], -1), T.dtype)


def from_xytheta(x: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: the matrix [[exp(θ), [x, y]], [0, 1]] of a planar pose [x, y, θ] (any θ)."""
    _c.check_shape("se2.from_xytheta", x, (3,), "x")
    u = _c.poison(_c.upcast(x), 1)
    return _c.cast(_c.homogeneous(so2.exp(u[..., 2:]), u[..., :2]), x.dtype)
