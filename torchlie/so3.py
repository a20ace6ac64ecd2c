"""SO(3): rotations of 3-space.

Tangent ``omega``: shape ``(..., 3)``, the rotation vector (axis times angle θ = |ω|).
Group element ``R``: shape ``(..., 3, 3)``, a rotation matrix acting on column vectors.
Right Jacobian: exp(ω + δ) ≈ exp(ω)·exp(Jr(ω)·δ); Jl(ω) = Jr(−ω) = R·Jr(ω).
Quaternions are ``(..., 4)`` in wxyz order with w ≥ 0.

``exp``, ``log``, ``jac_right`` and ``jac_right_inv`` (and so ``jac_left``, ``jac_left_inv``) are
``torch.autograd.Function``s with closed-form backward and forward-mode derivatives. ``project`` is a
Function with the closed-form derivative of the polar factor. The other functions are plain torch
compositions, exact and cheap to differentiate as they stand.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.so3_exp`` / ``so3_log``, with the same values and derivatives.
"""

from __future__ import annotations

import torch

from . import _common as _c
from . import _group
from ._common import Coefficients, Tensor, mv, skew3, skew3_dual
from ._elementwise import ElementOp

__all__ = list(_group.FUNCTIONS) + [
    "to_quaternion", "from_quaternion", "quaternion_multiply", "quaternion_conjugate", "quaternion_slerp",
    "from_euler", "to_euler", "mean",
]


# ------------------------------------------------------------------------------------------------
# Forward formulas (shared with SE(3))
# ------------------------------------------------------------------------------------------------
# ω^ flattened row by row is ω·_HAT[:3] (docs/theory.md §0, "hat and vee"), and the identity is _HAT[3]
_HAT = ((0, 0, 0, 0, 0, -1, 0, 1, 0), (0, 0, 1, 0, 0, 0, -1, 0, 0), (0, -1, 0, 1, 0, 0, 0, 0, 0),
        (1, 0, 0, 0, 1, 0, 0, 0, 1))


def _rodrigues(omega: Tensor, s: Tensor, k: Coefficients) -> Tensor:
    """R = cos θ·I + A·ω^ + B·ωωᵀ (docs/theory.md eq. 8) from ω, s = θ² and its coefficients (SE(3) and Sim(3)
    pass theirs, so the trigonometry is computed once). cos θ is computed as 1 − B·θ², exact at θ = 0.

    Assembled in two passes over the output: [A·ω, cos θ] times the constant (4, 9) map to the entries of
    A·ω^ + cos θ·I (one matrix product), then B·ωωᵀ added in place. Each (..., 3, 3) temporary would cost a
    pass over fresh memory (at 10⁶ elements, most of the time of a term-by-term assembly)."""
    A, B = k.A[..., None], k.B[..., None]
    cos = 1.0 - B * s[..., None]
    layout = torch.tensor(_HAT, dtype=omega.dtype, device=omega.device)
    R = (torch.cat([A * omega, cos], -1) @ layout).unflatten(-1, (3, 3))
    return R.add_((B * omega)[..., :, None] * omega[..., None, :])  # add_ has a vmap rule, addcmul_ not


def _exp_impl(omega: Tensor) -> Tensor:
    """Rodrigues (docs/theory.md eq. 8) with unnormalised ω, A = sin θ/θ, B = (1 − cos θ)/θ²."""
    s = _c.sum_squares(omega)
    return _rodrigues(omega, s, Coefficients(s))


def _pick(x: Tensor, k: Tensor, dim: int) -> Tensor:
    """Entry ``k`` of ``x`` along ``dim`` (removed), ``k`` an integer tensor broadcasting with the rest.

    A ``torch.where`` chain rather than a gather: ``take_along_dim`` guards on the batch size under
    ``torch.compile(dynamic=True)`` and ``torch.export`` (one graph per size). The values and gradients are
    those of the gather, and an unpicked entry, even NaN, never reaches the result or its gradient.
    """
    items = x.unbind(dim)
    out = items[-1]
    for i in range(len(items) - 2, -1, -1):
        out = torch.where(k == i, items[i], out)
    return out


def _log_impl(R: Tensor) -> Tensor:
    """Principal logarithm, |ω| ≤ π, accurate at every angle including θ = π; an element with a non-finite entry
    is all NaN (the group's non-finite rule, applied here: ``log_marks``).

    θ = atan2(|v|, tr R − 1) with v = vee(R − Rᵀ) = 2 sin θ·n (docs/theory.md eq. 9, both arguments doubled;
    atan2 rather than arccos, which loses half the digits near 0 and π). Away from π, ω = v·θ/(2 sin θ)
    (eq. 10), the ratio of the two numbers θ was computed from (to a few ulp at every θ > 0), ½ where |v|
    underflows to 0. Near π (cos θ < pi_cos), where eq. 10 divides by sin θ → 0, the axis comes from the
    symmetric part, S = (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·nnᵀ (eq. 11): its column k of the first largest
    diagonal entry is (1 − cos θ)·n_k·n, and the sign is the one that makes n·v ≥ 0 (at θ = π exactly either
    sign is a valid logarithm; n·v = 0 picks +). log(I) is the zero matrix.

    Written for large batches: every step is one pass over ``(...,)`` tensors (the nine entries are read as
    strided views; no ``(..., 3, 3)`` temporary), and the branches are blends ``lerp(a, b, w)`` with w ∈ {0, 1},
    which select exactly (``torch.where`` takes several times longer here). The marker reads all nine entries
    through v and tr R − 1: one of them non-finite makes the element NaN (as do entries beyond about a ninth of
    the dtype's largest value, whose sum overflows; such a matrix is far from the group).
    """
    dtype = R.dtype
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R.flatten(-2).unbind(-1)
    v0, v1, v2 = r21 - r12, r02 - r20, r10 - r01
    c2 = (r00 + r11).add_(r22).sub_(1.0)  # 2 cos θ
    ss = (v0 * v0).add_(v1 * v1).add_(v2 * v2)
    zero = (ss == 0).to(dtype)
    t = (ss + zero).sqrt()  # 2 sin θ, and 1 where it is 0 (no 1/0 there, in the value or the gradient)
    theta = torch.atan2(t - zero, c2)
    marker = (v0 + v1).add_(v2).add_(c2).mul_(0).add_(1.0)  # 1; NaN where an entry is not finite
    ratio = torch.add(theta, zero, alpha=0.5) / t * marker  # θ/(2 sin θ); ½ where 2 sin θ is 0
    near_pi = (c2 < 2.0 * _c.threshold(dtype, "pi_cos")).to(dtype)
    # near π: S's diagonal d and off-diagonal entries p, and column k of the first largest d_k
    d0, d1, d2 = (torch.sub(r, c2, alpha=0.5) for r in (r00, r11, r22))
    p01, p02, p12 = torch.lerp(r01, r10, 0.5), torch.lerp(r02, r20, 0.5), torch.lerp(r12, r21, 0.5)
    k0 = ((d0 >= d1) & (d0 >= d2)).to(dtype)
    k1 = (d1 >= d2).to(dtype)
    col0 = torch.lerp(torch.lerp(p02, p01, k1), d0, k0)
    col1 = torch.lerp(torch.lerp(p12, d1, k1), p01, k0)
    col2 = torch.lerp(torch.lerp(d2, p12, k1), p02, k0)
    # |col| ≥ (1 − cos θ)/√3 near π; elsewhere the + 1 keeps the unselected branch finite (col = 0 at R = I)
    norm = (col0 * col0).add_(col1 * col1).add_(col2 * col2).add_(1.0 - near_pi).sqrt()
    negative = ((col0 * v0).add_(col1 * v1).add_(col2 * v2) < 0).to(dtype)
    scale = theta / norm * (1.0 - 2.0 * negative) * marker  # ±θ/|col|, the sign making n·v ≥ 0
    return torch.stack([torch.lerp(v * ratio, col * scale, near_pi)
                        for v, col in ((v0, col0), (v1, col1), (v2, col2))], -1)


# The right Jacobian and its inverse share the form J = I + a(s)·ω^ + b(s)·ω^², s = |ω|²:
#   Jr:   a = −B, b = C     (docs/theory.md eq. 12)
#   Jr⁻¹: a = ½,  b = D     (eq. 13; finite for θ < 2π and so at θ = π)
# Each is a Function with a closed-form backward and jvp; its form_coefficients give a, b, da/ds, db/ds.
def _jr_form(s: Tensor):
    k = Coefficients(s)
    return -k.B, k.C, -k.dB, k.dC


def _jr_inv_form(s: Tensor):
    k = Coefficients(s)
    return torch.full_like(s, 0.5), k.D, torch.zeros_like(s), k.dD


def _jacobian_function(name: str, form_coefficients):
    def forward(omega: Tensor) -> Tensor:
        a, b, _, _ = form_coefficients(_c.sum_squares(omega))
        H = skew3(omega)
        eye = torch.eye(3, dtype=omega.dtype, device=omega.device)
        return eye + a[..., None, None] * H + b[..., None, None] * (H @ H)

    def backward(ctx, G):
        # J = I + a·H + b·H², H = ω^, s = |ω|²:  ∂J/∂ω_k = 2ω_k(a'H + b'H²) + a·E_k + b·(E_k H + H E_k)
        # with E_k = hat(e_k); ⟨G, E_k⟩ = skew3_dual(G)_k and ⟨G, E_k H + H E_k⟩ = −skew3_dual(GH + HG)_k.
        (omega,) = ctx.saved_tensors
        a, b, da, db = form_coefficients(_c.sum_squares(omega))
        H = skew3(omega)
        H2 = H @ H
        radial = 2.0 * (da * (G * H).sum((-1, -2)) + db * (G * H2).sum((-1, -2)))
        return radial[..., None] * omega + a[..., None] * skew3_dual(G) - b[..., None] * skew3_dual(G @ H + H @ G)

    def jvp(ctx, domega):
        (omega,) = ctx.saved_tensors
        a, b, da, db = form_coefficients(_c.sum_squares(omega))
        H, dH = skew3(omega), skew3(domega)
        ds = 2.0 * _c.sum_last(omega * domega)
        return (
            (ds * da)[..., None, None] * H
            + (ds * db)[..., None, None] * (H @ H)
            + a[..., None, None] * dH
            + b[..., None, None] * (dH @ H + H @ dH)
        )

    return _c.make_function(name, forward, _c.save_input, backward, jvp)


_jac_right_fn = _jacobian_function("SO3JacRight", _jr_form)
_jac_right_inv_fn = _jacobian_function("SO3JacRightInv", _jr_inv_form)


def _form_mv(a, b: Tensor, omega: Tensor, v: Tensor) -> Tensor:
    """(I + a·ω^ + b·ω^²)·v = v + a·ω×v + b·ω×(ω×v) without forming the matrix, a and b numbers or shaped (..., 1):
    every SO(3) Jacobian and its transpose (ω^ᵀ = −ω^: the same form with −a), as csrc/lie.h's jac_apply."""
    w_x_v = torch.linalg.cross(omega, v, dim=-1)
    return v + a * w_x_v + b * torch.linalg.cross(omega, w_x_v, dim=-1)


def _jac_right_transpose_mv(omega: Tensor, v: Tensor) -> Tensor:
    """Jr(ω)ᵀ·v = v + B·ω×v + C·ω×(ω×v) (docs/theory.md eq. 12), without forming Jr."""
    k = Coefficients(_c.sum_squares(omega, keepdim=True))
    return _form_mv(k.B, k.C, omega, v)


def _jac_right_inv_transpose_mv(omega: Tensor, v: Tensor) -> Tensor:
    """Jr(ω)⁻ᵀ·v = v − ½·ω×v + D·ω×(ω×v) (docs/theory.md eq. 13), without forming Jr⁻¹."""
    return _form_mv(-0.5, Coefficients(_c.sum_squares(omega, keepdim=True)).D, omega, v)


def _log_tangent(R: Tensor, dR: Tensor) -> Tensor:
    return 0.5 * skew3_dual(R.mT @ dR)


def _log_cotangent(R: Tensor, u: Tensor) -> Tensor:
    """R·hat(u/2), row by row: row i of R·û is r_iᵀ·û = (r_i × u)ᵀ (one pass, no (..., 3, 3) temporary)."""
    return torch.linalg.cross(R, (0.5 * u)[..., None, :].expand_as(R), dim=-1)


def _project_forward(M: Tensor) -> Tensor:
    # SVD raises on non-finite input: such batch elements get the identity here and NaN below
    finite = torch.isfinite(M).all(-1).all(-1)[..., None, None]
    U, _, Vh = torch.linalg.svd(torch.where(finite, M, torch.eye(3, dtype=M.dtype, device=M.device)))
    d = torch.linalg.det(U @ Vh)
    ones = torch.ones_like(d)
    R = (U * torch.stack([ones] * (M.shape[-1] - 1) + [d], -1)[..., None, :]) @ Vh
    return torch.where(finite, R, torch.full_like(R, float("nan")))


def _project_system(M: Tensor, R: Tensor) -> Tensor:
    # R = polar factor of M (det-fixed), S = RᵀM symmetric. Differentiating RᵀM = S gives
    # Ω·S + S·Ω = RᵀdM − dMᵀR for dR = R·Ω, Ω = hat(ω) skew, and for symmetric S
    # S·hat(ω) + hat(ω)·S = hat((tr S·I − S)·ω). So ω solves a 3×3 system whose eigenvalues are the
    # pairwise sums of S's eigenvalues: σ_i + σ_j (det M > 0; with the determinant fix, σ_i − σ_3 for the
    # pairs with the smallest). They vanish only where the nearest rotation is not unique (rank ≤ 1, or
    # det M < 0 with σ_2 = σ_3); there the derivative is NaN. No division by σ_i − σ_j, where SVD's
    # backward fails at repeated singular values.
    S = R.mT @ M
    S = 0.5 * (S + S.mT)
    eye = torch.eye(3, dtype=M.dtype, device=M.device)
    return S.diagonal(dim1=-2, dim2=-1).sum(-1)[..., None, None] * eye - S


def _solve_or_nan(A: Tensor, b: Tensor) -> Tensor:
    x, info = torch.linalg.solve_ex(A, b)
    return torch.where((info == 0)[..., None], x, torch.full_like(x, float("nan")))


def _project_backward(ctx, G):
    M, R = ctx.saved_tensors
    # ⟨G, R·hat(A⁻¹·vee(K))⟩ = ⟨R·hat(y), dM⟩ with y = A⁻¹·skew3_dual(RᵀG) (A symmetric)
    return R @ skew3(_solve_or_nan(_project_system(M, R), skew3_dual(R.mT @ G)))


def _project_jvp(ctx, dM):
    M, R = ctx.saved_tensors
    return R @ skew3(_solve_or_nan(_project_system(M, R), skew3_dual(R.mT @ dM)))


_project_fn = _c.make_function("SO3Project", _project_forward, _c.save_io, _project_backward, _project_jvp)
# the C++ op (csrc/rotation.h) finds the polar factor as Horn's quaternion, the eigenvector of the largest
# eigenvalue of a 4×4 symmetric matrix (docs/theory.md eq. 49), and has the same backward
_project_op = ElementOp("so3_project", ("M",), ((3, 3),), (3, 3), _project_fn)


def _rand(shape, dtype, device, generator) -> Tensor:
    q = torch.randn(*shape, 4, dtype=dtype, device=device, **_c.rng(generator))
    return from_quaternion(q)


def _act_jacobian(R: Tensor, p: Tensor) -> Tensor:
    """d/dδ R·exp(δ)·p at δ = 0 = −R·p^ (docs/theory.md eq. 37)."""
    return -R @ skew3(p)


_G = _group.rotation_group(
    "so3", dof=3, n=3, tangent="omega", element="R", what="a rotation matrix", cpp=True, cpp_tangent_maps=True,
    exp=_exp_impl, log=_log_impl, log_marks=True, hat=skew3, dual=skew3_dual,
    vee=lambda M: 0.5 * skew3_dual(M), log_tangent=_log_tangent, log_cotangent=_log_cotangent,
    jac_right=_jac_right_fn, jac_right_inv=_jac_right_inv_fn, adjoint=lambda R: R, act_jacobian=_act_jacobian,
    jac_right_transpose_mv=_jac_right_transpose_mv, jac_right_inv_transpose_mv=_jac_right_inv_transpose_mv,
    project=_project_op, rand=_rand,
    docs=dict(
        exp="""``(..., 3) -> (..., 3, 3)``: exponential map (Rodrigues, docs/theory.md eq. 8); any |ω|, exact at 0.

        Backward: ω̄ = Jr(ω)ᵀ·vee(M − Mᵀ), M = Rᵀ·R̄ (closed form).
        """,
        log="""``(..., 3, 3) -> (..., 3)``: principal logarithm, |ω| ≤ π, accurate up to and at θ = π.

        The gradient returned lies in the tangent space R·so(3) (for R on the group: that of log(project(R)));
        on the group it is exact: d log(R·exp(δ))/dδ = Jr(ω)⁻¹.
        """,
        hat="``(..., 3) -> (..., 3, 3)``: the skew-symmetric matrix ω^ with ω^·p = ω × p.",
        vee="``(..., 3, 3) -> (..., 3)``: inverse of :func:`hat`, applied to the skew part ½(M − Mᵀ).",
        jac_right="``(..., 3) -> (..., 3, 3)``: right Jacobian Jr(ω) = I − B·ω^ + C·ω^², exp(ω+δ) ≈ exp(ω)exp(Jr·δ).",
        jac_left="``(..., 3) -> (..., 3, 3)``: left Jacobian Jl(ω) = Jr(−ω), exp(ω+δ) ≈ exp(Jl·δ)exp(ω).",
        jac_right_inv="``(..., 3) -> (..., 3, 3)``: Jr(ω)⁻¹ = I + ½ω^ + D·ω^² in closed form (finite for |ω| < 2π).",
        jac_left_inv="``(..., 3) -> (..., 3, 3)``: Jl(ω)⁻¹ = Jr(−ω)⁻¹ in closed form (finite for |ω| < 2π).",
        adjoint="``(..., 3, 3) -> (..., 3, 3)``: Ad(R) = R, so R·exp(ω)·Rᵀ = exp(R·ω).",
        rand="``rand(*batch) -> (*batch, 3, 3)``: Haar-uniform rotations (normalised Gaussian quaternions).",
        project="""``(..., 3, 3) -> (..., 3, 3)``: nearest rotation in the Frobenius norm (SVD with determinant fix).

        A Function whose derivative is the closed-form derivative of the polar factor (docs/theory.md eq. 39),
        finite also where singular values repeat (e.g. at rotations themselves); NaN only where the nearest
        rotation is not unique (rank ≤ 1, or det M < 0 with σ₂ = σ₃). Non-finite input gives NaN for that batch
        element.
        """,
        check="``(..., 3, 3) -> (...)`` bool: RᵀR = I and det R = 1 within ``atol`` (default per dtype).",
    ),
)
(exp, log, hat, vee, compose, inverse, act, adjoint, jac_right, jac_left, jac_right_inv, jac_left_inv, plus, minus,
 interpolate, identity, rand, project, check, compose_jacobians, inverse_jacobian, act_jacobians,
 minus_jacobians) = _G.functions()
DOF, MATRIX_SHAPE = _G.dof, (_G.n, _G.n)  # the tangent size and the matrix shape


def _to_quaternion_forward(R: Tensor) -> Tensor:
    """The wxyz quaternion of a rotation, w ≥ 0: the reference of the C++ op ``so3_to_quaternion``
    (csrc/group_ops.h). Of the four expressions 4w², 4x², 4y², 4z² the largest (≥ 1 on the group) is the pivot."""
    r = _c.poison(R, 2).flatten(-2)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r.unbind(-1)
    t = torch.stack([1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22], -1)
    cands = torch.stack(
        [
            torch.stack([t[..., 0], r21 - r12, r02 - r20, r10 - r01], -1),
            torch.stack([r21 - r12, t[..., 1], r01 + r10, r02 + r20], -1),
            torch.stack([r02 - r20, r01 + r10, t[..., 2], r12 + r21], -1),
            torch.stack([r10 - r01, r02 + r20, r12 + r21, t[..., 3]], -1),
        ],
        -2,
    )  # (..., 4 candidates, 4 components)
    k = t.argmax(-1)
    q = _pick(cands, k[..., None], -2)
    tk = _pick(t, k, -1)[..., None].clamp_min(0.25)  # the pivot is ≥ 1 on the group
    q = q * (0.5 / torch.sqrt(tk))
    return torch.where(q[..., :1] < 0, -q, q)


_to_quaternion_op = ElementOp("so3_to_quaternion", ("R",), ((3, 3),), (4,), _to_quaternion_forward, jets=True)


def to_quaternion(R: Tensor, order: str = "wxyz") -> Tensor:
    """``(..., 3, 3) -> (..., 4)`` with w ≥ 0 (Shepperd's method, branch-free; docs/theory.md eq. 40), in
    ``order``: ``"wxyz"`` (default) or ``"xyzw"`` (scipy's ``Rotation.as_quat``, ROS, PyPose).

    Of the four expressions 4w², 4x², 4y², 4z² the largest (≥ 1) is used as the pivot, so the square
    root and the division stay away from zero and gradients are finite at every angle, 180° included.
    """
    if order == "wxyz":  # the direct path (torchlie/_group.py)
        out = _group.try_direct("so3_to_quaternion", ((3, 3),), R)
        if out is not None:
            return out
    from ._quaternion import check_order, from_wxyz

    check_order("so3.to_quaternion", order)
    q = _to_quaternion_op(_G._prep("so3.to_quaternion", R, "R"))
    return _c.cast(from_wxyz(q, order), R.dtype)


def _from_quaternion_forward(q: Tensor) -> Tensor:
    """The rotation of a wxyz quaternion, normalised first (0 ↦ identity): the reference of the C++ op
    ``so3_from_quaternion`` (csrc/rotation.h)."""
    x = _c.poison(q, 1)
    # a zero quaternion (a network output, say) maps to the identity instead of 0/0
    x = x / torch.linalg.vector_norm(x, dim=-1, keepdim=True).clamp_min(torch.finfo(x.dtype).tiny)
    w, a, b, c = x.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b),
            2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a),
            2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b),
        ],
        -1,
    ).unflatten(-1, (3, 3))


_from_quaternion_op = ElementOp("so3_from_quaternion", ("q",), ((4,),), (3, 3), _from_quaternion_forward, jets=True)


def from_quaternion(q: Tensor, order: str = "wxyz") -> Tensor:
    """``(..., 4) -> (..., 3, 3)``: rotation of the quaternion (docs/theory.md eq. 40a), normalised first
    (0 ↦ identity), in ``order``: ``"wxyz"`` (default) or ``"xyzw"`` (scipy's ``Rotation.from_quat``, ROS, PyPose).
    """
    if order == "wxyz":
        out = _group.try_direct("so3_from_quaternion", ((4,),), q)
        if out is not None:
            return out
    from ._quaternion import check_order, to_wxyz

    check_order("so3.from_quaternion", order)
    _c.check_shape("so3.from_quaternion", q, (4,), "q")
    return _c.cast(_from_quaternion_op(to_wxyz(_c.upcast(q), order)), q.dtype)


# formats and statistics of rotations, in their own modules
from ._euler import from_euler, to_euler  # noqa: E402
from ._mean import so3_mean as mean  # noqa: E402
from ._quaternion import quaternion_conjugate, quaternion_multiply, quaternion_slerp  # noqa: E402
