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

from typing import Optional

import torch

from . import _common as _c
from ._common import Tensor, coefs, mv, skew3, wedge3

__all__ = [
    "exp", "log", "hat", "vee", "compose", "inverse", "act", "adjoint",
    "jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "plus", "minus", "interpolate",
    "identity", "rand", "project", "check", "to_quaternion", "from_quaternion",
]

DOF = 3
MATRIX_SHAPE = (3, 3)


# ------------------------------------------------------------------------------------------------
# Forward formulas (shared with SE(3))
# ------------------------------------------------------------------------------------------------
def _exp_impl(omega: Tensor) -> Tensor:
    """Rodrigues (seed eq. 4) with unnormalised ω: R = cos θ·I + A·ω^ + B·ωωᵀ, A = sinθ/θ, B = (1−cosθ)/θ².

    (I + A·ω^ + B·ω^² with ω^² = ωωᵀ − θ²I.) cos θ is computed as 1 − B·θ² so that R is exact at θ = 0.
    """
    s = (omega * omega).sum(-1)
    A, B = coefs(s, "AB")
    cos = (1.0 - B * s)[..., None, None]
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device)
    return cos * eye + A[..., None, None] * skew3(omega) + B[..., None, None] * (omega[..., :, None] * omega[..., None, :])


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
    """Principal logarithm, |ω| ≤ π, accurate at every angle including θ = π.

    θ = atan2(|v|/2, (tr R − 1)/2) with v = vee(R − Rᵀ) = 2 sin θ·n (seed eqs. 5-6; atan2 rather than the
    seed's arccos, which loses half the digits near 0 and π). Away from π, ω = v·θ/(2 sin θ) (seed eq. 7).
    Near π, where eq. 7 divides by sin θ → 0 (the case the seed leaves open), the axis comes from the
    symmetric part, (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·nnᵀ: its largest column gives ±n, and the sign is
    the one that makes n·v ≥ 0. At θ = π exactly either sign is a valid logarithm; n·v = 0 picks +.
    Errata of the seed: log(I) is the zero matrix (eq. 8 says I).
    """
    v = wedge3(R)
    cos = 0.5 * (R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0)
    sin = 0.5 * torch.linalg.vector_norm(v, dim=-1)
    theta = torch.atan2(sin, cos)
    # generic branch: ω = v / (2A(θ²)), A = sin θ/θ ≥ 2/(3π) on the branch's domain θ ≤ 2π/3
    near_pi = cos < _c.threshold(R.dtype, "pi_cos")
    theta_g = torch.where(near_pi, torch.zeros_like(theta), theta)  # safe where: keep A away from 0
    (A,) = coefs(theta_g * theta_g, "A")
    omega_generic = v / (2.0 * A[..., None])
    # near-π branch: column k of S − cos·I with the largest diagonal entry is (1 − cos)·n_k·n
    S = 0.5 * (R + R.mT) - cos[..., None, None] * torch.eye(3, dtype=R.dtype, device=R.device)
    k = S.diagonal(dim1=-2, dim2=-1).argmax(-1)
    col = _pick(S, k[..., None], -1)
    norm = torch.linalg.vector_norm(col, dim=-1, keepdim=True)
    norm = torch.where(near_pi[..., None], norm, torch.ones_like(norm))  # safe where
    n = col / norm
    sign = torch.where((n * v).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(R.dtype)
    omega_pi = (sign * theta[..., None]) * n
    return torch.where(near_pi[..., None], omega_pi, omega_generic)


def _jac_coefs(s: Tensor, kind: str):
    """J = I + a(s)·ω^ + b(s)·ω^² and da/ds, db/ds for kind "r" (Jr) or "ri" (Jr⁻¹).

    Jr = I − B·ω^ + C·ω^² (the transpose of the seed's B(X)); Jr⁻¹ = I + ½ω^ + D·ω^² (the transpose of
    the seed's B⁻¹(X)), finite for θ < 2π and so at θ = π.
    """
    if kind == "r":
        B, C, dB, dC = coefs(s, "BCbc")
        return -B, C, -dB, dC
    D, dD = coefs(s, "Dd")
    half = torch.full_like(s, 0.5)
    return half, D, torch.zeros_like(s), dD


def _jac_forward(omega: Tensor, kind: str) -> Tensor:
    s = (omega * omega).sum(-1)
    a, b, _, _ = _jac_coefs(s, kind)
    H = skew3(omega)
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device)
    return eye + a[..., None, None] * H + b[..., None, None] * (H @ H)


def _jac_backward(ctx, G):
    # J = I + a·H + b·H², H = ω^, s = |ω|²:  ∂J/∂ω_k = 2ω_k(a'H + b'H²) + a·E_k + b·(E_k H + H E_k)
    # with E_k = hat(e_k); ⟨G, E_k⟩ = wedge3(G)_k and ⟨G, E_k H + H E_k⟩ = −wedge3(GH + HG)_k.
    (omega,) = ctx.saved_tensors
    s = (omega * omega).sum(-1)
    a, b, da, db = _jac_coefs(s, ctx.kind)
    H = skew3(omega)
    H2 = H @ H
    radial = 2.0 * (da * (G * H).sum((-1, -2)) + db * (G * H2).sum((-1, -2)))
    grad = radial[..., None] * omega + a[..., None] * wedge3(G) - b[..., None] * wedge3(G @ H + H @ G)
    return grad, None


def _jac_jvp(ctx, domega, _):
    (omega,) = ctx.saved_tensors
    s = (omega * omega).sum(-1)
    a, b, da, db = _jac_coefs(s, ctx.kind)
    H, dH = skew3(omega), skew3(domega)
    ds = 2.0 * (omega * domega).sum(-1)
    return (
        (ds * da)[..., None, None] * H
        + (ds * db)[..., None, None] * (H @ H)
        + a[..., None, None] * dH
        + b[..., None, None] * (dH @ H + H @ dH)
    )


_jac_fn = _c.make_function("SO3Jacobian", _jac_forward, _c.save_input_and_kind, _jac_backward, _jac_jvp)


def _dual(M: Tensor) -> Tensor:
    return wedge3(M)


def _log_tangent(R: Tensor, dR: Tensor) -> Tensor:
    return 0.5 * wedge3(R.mT @ dR)


def _log_cotangent(R: Tensor, u: Tensor) -> Tensor:
    return R @ skew3(0.5 * u)


# ------------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------------
def _prep_tangent(fn: str, omega: Tensor) -> Tensor:
    _c.check_shape("so3." + fn, omega, (3,), "omega")
    return _c.upcast(omega)


def _prep_jac(fn: str, omega: Tensor) -> Tensor:
    return _c.poison(_prep_tangent(fn, omega), 1)


def _prep_matrix(fn: str, R: Tensor, arg: str = "R") -> Tensor:
    return _c.prep_matrix("so3." + fn, R, (3, 3), arg, check, "a rotation matrix")


def hat(omega: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: the skew-symmetric matrix ω^ with ω^·p = ω × p."""
    _c.check_shape("so3.hat", omega, (3,), "omega")
    return skew3(_c.poison(omega, 1))


def vee(M: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3)``: inverse of :func:`hat`, applied to the skew part ½(M − Mᵀ)."""
    _c.check_shape("so3.vee", M, (3, 3), "M")
    return 0.5 * wedge3(_c.poison(M, 2))


def jac_right(omega: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: right Jacobian Jr(ω) = I − B·ω^ + C·ω^², exp(ω+δ) ≈ exp(ω)exp(Jr·δ)."""
    x = _prep_jac("jac_right", omega)
    return _jac_fn(x, "r").to(omega.dtype)


def jac_left(omega: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: left Jacobian Jl(ω) = Jr(−ω), exp(ω+δ) ≈ exp(Jl·δ)exp(ω)."""
    x = _prep_jac("jac_left", omega)
    return _jac_fn(-x, "r").to(omega.dtype)


def jac_right_inv(omega: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: Jr(ω)⁻¹ = I + ½ω^ + D·ω^² in closed form (finite for |ω| < 2π)."""
    x = _prep_jac("jac_right_inv", omega)
    return _jac_fn(x, "ri").to(omega.dtype)


def jac_left_inv(omega: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: Jl(ω)⁻¹ = Jr(−ω)⁻¹ in closed form (finite for |ω| < 2π)."""
    x = _prep_jac("jac_left_inv", omega)
    return _jac_fn(-x, "ri").to(omega.dtype)


_exp_fn, _log_fn = _c.exp_log_functions(
    "SO3", _exp_impl, _log_impl, skew3, _dual, _log_tangent, _log_cotangent,
    lambda w: _jac_fn(w, "r"), lambda w: _jac_fn(w, "ri"),
)


def exp(omega: Tensor) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: exponential map (Rodrigues, seed eq. 4); any |ω|, exact at 0.

    Backward: ω̄ = Jr(ω)ᵀ·vee(M − Mᵀ), M = Rᵀ·R̄ (closed form).
    """
    x = _prep_tangent("exp", omega)
    ops = _c.cpp_ops(x)
    if ops is not None:
        return _c.cast(ops["so3_exp"](x), omega.dtype)
    return _exp_fn(x).to(omega.dtype)


def log(R: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3)``: principal logarithm, |ω| ≤ π, accurate up to and at θ = π.

    The gradient returned lies in the tangent space R·so(3) (for R on the group: that of log(project(R)));
    on the group it is exact: d log(R·exp(δ))/dδ = Jr(ω)⁻¹.
    """
    X = _prep_matrix("log", R)
    ops = _c.cpp_ops(X)
    if ops is not None:
        return _c.cast(ops["so3_log"](X), R.dtype)
    return _log_fn(X).to(R.dtype)


def compose(R1: Tensor, R2: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3, 3) -> (..., 3, 3)``: R1·R2, batch dims broadcast."""
    A = _prep_matrix("compose", R1, "R1")
    B = _prep_matrix("compose", R2, "R2")
    _c.check_pair("so3.compose", R1, R2, 2, 2)
    return _c.mark_output(A @ B, 2).to(R1.dtype)


def inverse(R: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3, 3)``: Rᵀ."""
    A = _prep_matrix("inverse", R)
    return _c.mark_output(A.mT.contiguous(), 2).to(R.dtype)


def act(R: Tensor, p: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3) -> (..., 3)``: R·p, batch dims broadcast."""
    A = _prep_matrix("act", R)
    _c.check_shape("so3.act", p, (3,), "p")
    _c.check_pair("so3.act", R, p, 2, 1)
    return _c.mark_output(mv(A, _c.upcast(p)), 1).to(p.dtype)


def adjoint(R: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3, 3)``: Ad(R) = R, so R·exp(ω)·Rᵀ = exp(R·ω)."""
    _prep_matrix("adjoint", R)
    return _c.poison(R, 2)


def plus(R: Tensor, delta: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3) -> (..., 3, 3)``: R·exp(δ)."""
    A = _prep_matrix("plus", R, "R")
    d = _prep_tangent("plus", delta)
    _c.check_pair("so3.plus", R, delta, 2, 1)
    return _c.cast(compose(A, exp(d)), R.dtype)  # float16/bfloat16: rounded once, at the end


def minus(R2: Tensor, R1: Tensor) -> Tensor:
    """``(..., 3, 3), (..., 3, 3) -> (..., 3)``: log(R1ᵀ·R2), so plus(R1, minus(R2, R1)) = R2."""
    A2 = _prep_matrix("minus", R2, "R2")
    A1 = _prep_matrix("minus", R1, "R1")
    _c.check_pair("so3.minus", R2, R1, 2, 2)
    return _c.cast(log(compose(inverse(A1), A2)), R2.dtype)


def interpolate(R1: Tensor, R2: Tensor, t) -> Tensor:
    """Geodesic R1·exp(t·log(R1ᵀR2)); ``t`` is a float or a tensor broadcasting with the batch."""
    A1 = _prep_matrix("interpolate", R1, "R1")
    A2 = _prep_matrix("interpolate", R2, "R2")
    _c.check_pair("so3.interpolate", R1, R2, 2, 2)
    return _c.cast(_c.geodesic("so3.interpolate", plus, minus, A1, A2, t), R1.dtype)


def identity(*batch, dtype: Optional[torch.dtype] = None, device=None) -> Tensor:
    """``identity(*batch) -> (*batch, 3, 3)``."""
    return _c.identity_matrix("so3.identity", 3, batch, dtype, device)


def rand(*batch, generator: Optional[torch.Generator] = None, dtype=None, device=None) -> Tensor:
    """``rand(*batch) -> (*batch, 3, 3)``: Haar-uniform rotations (normalised Gaussian quaternions)."""
    shape = _c.batch_args(batch)
    q = torch.randn(*shape, 4, dtype=_c.float_dtype("so3.rand", dtype), device=device, **_c.rng(generator))
    return from_quaternion(q)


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
    # ⟨G, R·hat(A⁻¹·vee(K))⟩ = ⟨R·hat(y), dM⟩ with y = A⁻¹·wedge3(RᵀG) (A symmetric)
    return R @ skew3(_solve_or_nan(_project_system(M, R), wedge3(R.mT @ G)))


def _project_jvp(ctx, dM):
    M, R = ctx.saved_tensors
    return R @ skew3(_solve_or_nan(_project_system(M, R), wedge3(R.mT @ dM)))


_project_fn = _c.make_function("SO3Project", _project_forward, _c.save_io, _project_backward, _project_jvp)


def project(M: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 3, 3)``: nearest rotation in the Frobenius norm (SVD with determinant fix).

    A Function whose derivative is the closed-form derivative of the polar factor, finite also where
    singular values repeat (e.g. at rotations themselves); NaN only where the nearest rotation is not
    unique (rank ≤ 1, or det M < 0 with σ₂ = σ₃). Non-finite input gives NaN for that batch element.
    """
    _c.check_shape("so3.project", M, (3, 3), "M")
    return _project_fn(_c.upcast(M)).to(M.dtype)


def check(R: Tensor, atol: Optional[float] = None) -> Tensor:
    """``(..., 3, 3) -> (...)`` bool: RᵀR = I and det R = 1 within ``atol`` (default per dtype)."""
    _c.check_shape("so3.check", R, (3, 3), "R")
    X = _c.upcast(R)
    tol = _c.default_check_atol(R.dtype, atol)
    return _c.rotation_check(X, tol)


def to_quaternion(R: Tensor) -> Tensor:
    """``(..., 3, 3) -> (..., 4)`` wxyz with w ≥ 0 (Shepperd's method, branch-free).

    Of the four expressions 4w², 4x², 4y², 4z² the largest (≥ 1) is used as the pivot, so the square
    root and the division stay away from zero and gradients are finite at every angle, 180° included.
    """
    X = _c.poison(_prep_matrix("to_quaternion", R), 2)
    r = X.flatten(-2)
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
    q = torch.where(q[..., :1] < 0, -q, q)
    return q.to(R.dtype)


def from_quaternion(q: Tensor) -> Tensor:
    """``(..., 4) -> (..., 3, 3)``: rotation of the quaternion wxyz, normalised first (0 ↦ identity)."""
    _c.check_shape("so3.from_quaternion", q, (4,), "q")
    x = _c.poison(_c.upcast(q), 1)
    # a zero quaternion (a network output, say) maps to the identity instead of 0/0
    x = x / torch.linalg.vector_norm(x, dim=-1, keepdim=True).clamp_min(torch.finfo(x.dtype).tiny)
    w, a, b, c = x.unbind(-1)
    R = torch.stack(
        [
            1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b),
            2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a),
            2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b),
        ],
        -1,
    ).unflatten(-1, (3, 3))
    return R.to(q.dtype)

