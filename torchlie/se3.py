"""SE(3): rigid motions of 3-space.

Tangent ``xi``: shape ``(..., 6)`` = [ρ, φ], translation part first (as Sophus, Pinocchio, jaxlie).
Group element ``T``: shape ``(..., 4, 4)`` homogeneous [[R, t], [0, 1]] (pytorch-kinematics'
``Transform3d.get_matrix()`` layout), acting on points p as R·p + t.
Right Jacobian: exp(ξ + δ) ≈ exp(ξ)·exp(Jr(ξ)·δ); Jl(ξ) = Jr(−ξ) = Ad(T)·Jr(ξ).

Built on SO(3)'s pieces: exp(ξ) = [[exp(φ), Jl(φ)·ρ], [0, 1]] (docs/theory.md eq. 19) and
log(T) = [Jl(φ)⁻¹·t, log(R)] (eq. 20), with SO(3)'s coefficients computed once for both blocks. ``exp`` and
``log`` are ``torch.autograd.Function``s with closed-form derivatives; the Jacobians are block assemblies of
SO(3)'s Jacobian Functions and the Q block (eq. 22, a plain torch composition); everything else is a plain
torch composition.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.se3_exp`` / ``se3_log``, with the same values and derivatives.
"""

from __future__ import annotations

import torch

from . import _common as _c
from . import _group, so3
from ._common import Coefficients, Tensor, mv, skew3, skew3_dual

__all__ = list(_group.FUNCTIONS) + ["to_pose7", "from_pose7", "mean"]


def _split(xi: Tensor):
    return xi[..., :3], xi[..., 3:]


def _rt(T: Tensor):
    return T[..., :3, :3], T[..., :3, 3]


# [A·φ, cos θ, t, z, 1 + z] times _EXP_LAYOUT are the entries, row by row, of [[A·φ^ + cos θ·I, t], [z, 1 + z]],
# z = 0·cos θ (0, or NaN where ξ is not finite: the bottom row follows the rule for non-finite input)
_EXP_LAYOUT = tuple(
    tuple(cells.get((i, j), 0) for i in range(4) for j in range(4))
    for cells in (
        {(2, 1): 1, (1, 2): -1}, {(0, 2): 1, (2, 0): -1}, {(1, 0): 1, (0, 1): -1},  # the hat of A·φ (docs/theory.md §0)
        {(0, 0): 1, (1, 1): 1, (2, 2): 1}, {(0, 3): 1}, {(1, 3): 1}, {(2, 3): 1},
        {(3, 0): 1, (3, 1): 1, (3, 2): 1}, {(3, 3): 1},
    )
)


def _exp_impl(xi: Tensor) -> Tensor:
    """exp(ξ) = [[exp(φ), Jl(φ)·ρ], [0, 1]] (docs/theory.md eq. 19), assembled like so3's Rodrigues: one matrix
    product of the entries' factors with a constant layout, then B·φφᵀ added in place to the rotation block."""
    rho, phi = _split(xi)
    s = _c.sum_squares(phi)
    k = Coefficients(s)  # one set of coefficients (and trigonometry) for both blocks
    A, B, C = k.A[..., None], k.B[..., None], k.C[..., None]
    cos = 1.0 - B * s[..., None]
    t = so3._form_mv(B, C, phi, rho)  # Jl(φ)·ρ = ρ + B·φ×ρ + C·φ×(φ×ρ) (docs/theory.md eqs. 12, 19)
    z = cos * 0
    layout = torch.tensor(_EXP_LAYOUT, dtype=xi.dtype, device=xi.device)
    T = (torch.cat([A * phi, cos, t, z, z + 1.0], -1) @ layout).unflatten(-1, (4, 4))
    T[..., :3, :3].add_((B * phi)[..., :, None] * phi[..., None, :])
    return T


def _log_impl(T: Tensor) -> Tensor:
    R, t = _rt(T)
    phi = so3._log_impl(R)
    # ρ = Jl(φ)⁻¹·t = t − ½φ×t + D·φ×(φ×t) (docs/theory.md eqs. 13, 20; finite at θ = π)
    rho = so3._form_mv(-0.5, Coefficients(_c.sum_squares(phi, keepdim=True)).D, phi, t)
    return torch.cat([rho, phi], -1)


def _q_block(rho: Tensor, phi: Tensor) -> Tensor:
    """Q(ρ, φ), the upper-right block of Jl(ξ) (docs/theory.md eq. 22; Barfoot & Furgale 2014, eq. 102):
    ½ρ^ + C·(φ^ρ^ + ρ^φ^ + φ^ρ^φ^) + E·(φ^φ^ρ^ + ρ^φ^φ^ − 3φ^ρ^φ^) + F·(φ^ρ^φ^φ^ + φ^φ^ρ^φ^).
    A plain torch composition: autograd differentiates it (the coefficients are NaN-safe in every
    derivative)."""
    k = Coefficients(_c.sum_squares(phi)[..., None, None])
    P, Rh = skew3(phi), skew3(rho)
    PR, RP = P @ Rh, Rh @ P
    PRP = PR @ P
    return 0.5 * Rh + k.C * (PR + RP + PRP) + k.E * (P @ PR + RP @ P - 3.0 * PRP) + k.F * (PRP @ P + P @ PRP)


def _jac_right(xi: Tensor) -> Tensor:
    """Jr(ξ) = Jl(−ξ) = [[Jr(φ), Q(−ρ, −φ)], [0, Jr(φ)]] (docs/theory.md eqs. 2, 21)."""
    rho, phi = _split(xi)
    J = so3._jac_right_fn(phi)
    return _c.block_upper(J, _q_block(-rho, -phi), J)


def _jac_right_inv(xi: Tensor) -> Tensor:
    """Jr(ξ)⁻¹ = [[Jr⁻¹, −Jr⁻¹·Q(−ρ, −φ)·Jr⁻¹], [0, Jr⁻¹]] (docs/theory.md eq. 23, at −ξ)."""
    rho, phi = _split(xi)
    Ji = so3._jac_right_inv_fn(phi)
    return _c.block_upper(Ji, -Ji @ _q_block(-rho, -phi) @ Ji, Ji)


def _q_mv(rho: Tensor, phi: Tensor, k: Coefficients, u: Tensor) -> Tensor:
    """Q(ρ, φ)·u (eq. 22) as cross products, without forming Q; ``k`` the coefficients of |φ|², shaped (..., 1)."""
    def x(a, b):
        return torch.linalg.cross(a, b, dim=-1)

    r_u, p_u = x(rho, u), x(phi, u)
    pr, rp = x(phi, r_u), x(rho, p_u)  # φ^ρ^u, ρ^φ^u
    prp, rpp = x(phi, rp), x(rho, x(phi, p_u))
    return (0.5 * r_u + k.C * (pr + rp + prp) + k.E * (x(phi, pr) + rpp - 3.0 * prp)
            + k.F * (x(phi, rpp) + x(phi, prp)))


def _jac_right_transpose_mv(xi: Tensor, v: Tensor) -> Tensor:
    """Jr(ξ)ᵀ·v = [Jr(φ)ᵀ·v_ρ, Q(ρ, φ)·v_ρ + Jr(φ)ᵀ·v_φ], since Q(−ρ, −φ)ᵀ = Q(ρ, φ) (each term of eq. 22 is a
    product of skew matrices: transposed, it is reversed and signed by its length), without forming Jr."""
    rho, phi = _split(xi)
    v_rho, v_phi = _split(v)
    k = Coefficients(_c.sum_squares(phi, keepdim=True))
    return torch.cat([so3._form_mv(k.B, k.C, phi, v_rho),
                      _q_mv(rho, phi, k, v_rho) + so3._form_mv(k.B, k.C, phi, v_phi)], -1)


def _jac_right_inv_transpose_mv(xi: Tensor, v: Tensor) -> Tensor:
    """Jr(ξ)⁻ᵀ·v = [w, Jr(φ)⁻ᵀ·(v_φ − Q(ρ, φ)·w)] with w = Jr(φ)⁻ᵀ·v_ρ (the transpose of eq. 23 at −ξ)."""
    rho, phi = _split(xi)
    v_rho, v_phi = _split(v)
    k = Coefficients(_c.sum_squares(phi, keepdim=True))
    w = so3._form_mv(-0.5, k.D, phi, v_rho)
    return torch.cat([w, so3._form_mv(-0.5, k.D, phi, v_phi - _q_mv(rho, phi, k, w))], -1)


def _dual(M: Tensor) -> Tensor:
    return torch.cat([M[..., :3, 3], skew3_dual(M[..., :3, :3])], -1)


def _hat(xi: Tensor) -> Tensor:
    rho, phi = _split(xi)
    top = torch.cat([skew3(phi), rho[..., :, None]], -1)
    return torch.cat([top, top[..., :1, :] * 0], -2)  # NaN where the first row is


def _log_tangent(T: Tensor, dT: Tensor) -> Tensor:
    R = T[..., :3, :3]
    Rt = R.mT
    return torch.cat([mv(Rt, dT[..., :3, 3]), 0.5 * skew3_dual(Rt @ dT[..., :3, :3])], -1)


def _log_cotangent(T: Tensor, u: Tensor) -> Tensor:
    """[[R·hat(u_φ/2), R·u_ρ], [0, 0]]."""
    R = T[..., :3, :3]
    u_rho, u_phi = _split(u)
    top = torch.cat([so3._log_cotangent(R, u_phi), mv(R, u_rho)[..., :, None]], -1)
    return torch.nn.functional.pad(top, (0, 0, 0, 1))  # the zero row: one op (a concatenation with zeros is two)


def _vee(top: Tensor) -> Tensor:
    return torch.cat([top[..., :3, 3], 0.5 * skew3_dual(top[..., :3, :3])], -1)


def _adjoint(top: Tensor) -> Tensor:
    """Ad(T) = [[R, t^R], [0, R]] in the [ρ, φ] order (docs/theory.md eq. 24)."""
    R, t = _rt(top)
    return _c.block_upper(R, skew3(t) @ R, R)


def _act_jacobian(T: Tensor, p: Tensor) -> Tensor:
    """d/dδ T·exp(δ)·p at δ = 0 = R·[I, −p^] (docs/theory.md eq. 37), ``(..., 3, 6)``."""
    R = T[..., :3, :3]
    return torch.cat([R, so3._act_jacobian(R, p)], -1)


_G = _group.rigid_group(
    "se3", so3._G, dof=6, tangent="xi", element="T", what="an SE(3) matrix", cpp=True, cpp_tangent_maps=True,
    exp=_exp_impl, log=_log_impl, hat=_hat, dual=_dual, vee=_vee, log_tangent=_log_tangent,
    log_cotangent=_log_cotangent, jac_right=_jac_right, jac_right_inv=_jac_right_inv, adjoint=_adjoint,
    jac_right_transpose_mv=_jac_right_transpose_mv, jac_right_inv_transpose_mv=_jac_right_inv_transpose_mv,
    act_jacobian=_act_jacobian,
    docs=dict(
        exp="""``(..., 6) -> (..., 4, 4)``: exponential map [[exp(φ), Jl(φ)ρ], [0, 1]]; any |φ|, exact at 0.

        Backward: ξ̄ = Jr(ξ)ᵀ·[M₀₃, vee(M_rr − M_rrᵀ)] with M = Tᵀ·T̄ (closed form).
        """,
        log="""``(..., 4, 4) -> (..., 6)``: principal logarithm [Jl(φ)⁻¹t, log(R)], |φ| ≤ π, accurate at π.

        The gradient returned (for T on the group, that of log(project(T))) is zero on the bottom row and lies in
        the tangent space of SE(3) at T; on the group, d log(T·exp(δ))/dδ = Jr(ξ)⁻¹ exactly.
        """,
        hat="``(..., 6) -> (..., 4, 4)``: [[φ^, ρ], [0, 0]].",
        vee="``(..., 4, 4) -> (..., 6)``: inverse of :func:`hat` ([ρ, φ]; φ from the skew part of the block).",
        jac_right="``(..., 6) -> (..., 6, 6)``: Jr(ξ) = [[Jr(φ), Q(−ρ, −φ)], [0, Jr(φ)]].",
        jac_left="``(..., 6) -> (..., 6, 6)``: Jl(ξ) = [[Jl(φ), Q(ρ, φ)], [0, Jl(φ)]].",
        jac_right_inv="``(..., 6) -> (..., 6, 6)``: Jr(ξ)⁻¹ in closed form (block inverse; no matrix inversion).",
        jac_left_inv="``(..., 6) -> (..., 6, 6)``: Jl(ξ)⁻¹ = [[Jl⁻¹, −Jl⁻¹·Q·Jl⁻¹], [0, Jl⁻¹]].",
        inverse="``(..., 4, 4) -> (..., 4, 4)``: [[Rᵀ, −Rᵀt], [0, 1]].",
        act="``(..., 4, 4), (..., 3) -> (..., 3)``: R·p + t, batch dims broadcast.",
        adjoint="``(..., 4, 4) -> (..., 6, 6)``: Ad(T) = [[R, t^R], [0, R]] in the [ρ, φ] order.",
        rand="``rand(*batch) -> (*batch, 4, 4)``: Haar-uniform rotation, standard-normal translation.",
        project="""``(..., 4, 4) -> (..., 4, 4)``: nearest rotation block (see so3.project), translation kept,
        bottom row set to [0, 0, 0, 1].""",
        check="``(..., 4, 4) -> (...)`` bool: rotation block in SO(3) and bottom row [0, 0, 0, 1] within ``atol``.",
    ),
)
(exp, log, hat, vee, compose, inverse, act, adjoint, jac_right, jac_left, jac_right_inv, jac_left_inv, plus, minus,
 interpolate, identity, rand, project, check, compose_jacobians, inverse_jacobian, act_jacobians,
 minus_jacobians) = _G.functions()
DOF, MATRIX_SHAPE = _G.dof, (_G.n, _G.n)  # the tangent size and the matrix shape


def to_pose7(T: Tensor, order: str = "wxyz") -> Tensor:
    """``(..., 4, 4) -> (..., 7)``: the compact pose [t, q] (translation, then the unit quaternion of the rotation,
    w ≥ 0, in ``order``: ``"wxyz"`` (default) or ``"xyzw"``, which gives PyPose's and ROS's [tx, ty, tz, qx, qy,
    qz, qw]). The quaternion is ``so3.to_quaternion`` of the rotation block."""
    from ._quaternion import check_order

    check_order("se3.to_pose7", order)
    X = _c.poison_rigid(_G._prep("se3.to_pose7", T, "T"))  # (..., 3, 4): the rule reads the top rows
    q = so3.to_quaternion(X[..., :3], order=order)
    return _c.cast(torch.cat([X[..., 3], q], -1), T.dtype)


def from_pose7(x: Tensor, order: str = "wxyz") -> Tensor:
    """``(..., 7) -> (..., 4, 4)``: the matrix [[R(q), t], [0, 1]] of a compact pose [t, q] (``so3.from_quaternion``:
    the quaternion, in ``order`` ``"wxyz"`` (default) or ``"xyzw"``, is normalised first; 0 ↦ identity)."""
    from ._quaternion import check_order

    check_order("se3.from_pose7", order)
    _c.check_shape("se3.from_pose7", x, (7,), "x")
    u = _c.poison(_c.upcast(x), 1)
    return _c.cast(_c.homogeneous(so3.from_quaternion(u[..., 3:], order=order), u[..., :3]), x.dtype)


from ._mean import se3_mean as mean  # noqa: E402
