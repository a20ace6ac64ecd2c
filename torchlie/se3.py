"""SE(3): rigid motions of 3-space.

Tangent ``xi``: shape ``(..., 6)`` = [ρ, φ], translation part first (as Sophus, Pinocchio, jaxlie).
Group element ``T``: shape ``(..., 4, 4)`` homogeneous [[R, t], [0, 1]] (pytorch-kinematics'
``Transform3d.get_matrix()`` layout), acting on points p as R·p + t.
Right Jacobian: exp(ξ + δ) ≈ exp(ξ)·exp(Jr(ξ)·δ); Jl(ξ) = Jr(−ξ) = Ad(T)·Jr(ξ).

Built on SO(3)'s pieces: exp(ξ) = [[exp(φ), Jl(φ)·ρ], [0, 1]] (the seed's B(X) is Jl(φ)) and
log(T) = [Jl(φ)⁻¹·t, log(R)] (the seed's B⁻¹(X) is Jl(φ)⁻¹). ``exp``, ``log`` and the Q block of the
Jacobians are ``torch.autograd.Function``s with closed-form derivatives; the Jacobians are block
assemblies of SO(3)'s Jacobian Functions and Q; everything else is a plain torch composition.

With the C++ backend (the default where it built; ``torchlie.get_backend()``), ``exp`` and ``log`` run
as the C++ ops ``torch.ops.torchlie.se3_exp`` / ``se3_log``, with the same values and derivatives.
"""

from __future__ import annotations

from typing import Optional

import torch

from . import _common as _c
from . import so3
from ._common import Tensor, coefs, mv, skew3, wedge3

__all__ = [
    "exp", "log", "hat", "vee", "compose", "inverse", "act", "adjoint",
    "jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "plus", "minus", "interpolate",
    "identity", "rand", "project", "check",
]

DOF = 6
MATRIX_SHAPE = (4, 4)


def _split(xi: Tensor):
    return xi[..., :3], xi[..., 3:]


def _rt(T: Tensor):
    return T[..., :3, :3], T[..., :3, 3]


def _exp_impl(xi: Tensor) -> Tensor:
    rho, phi = _split(xi)
    # t = Jl(φ)·ρ = ρ + B·φ×ρ + C·φ×(φ×ρ), the seed's B(X)·ρ
    s = (phi * phi).sum(-1, keepdim=True)
    B, C = coefs(s, "BC")
    phi_x_rho = torch.linalg.cross(phi, rho)
    t = rho + B * phi_x_rho + C * torch.linalg.cross(phi, phi_x_rho)
    return _c.homogeneous(so3._exp_impl(phi), t)


def _log_impl(T: Tensor) -> Tensor:
    R, t = _rt(T)
    phi = so3._log_impl(R)
    # ρ = Jl(φ)⁻¹·t = t − ½φ×t + D·φ×(φ×t), the seed's B⁻¹(X)·t (finite at θ = π)
    s = (phi * phi).sum(-1, keepdim=True)
    (D,) = coefs(s, "D")
    phi_x_t = torch.linalg.cross(phi, t)
    rho = t - 0.5 * phi_x_t + D * torch.linalg.cross(phi, phi_x_t)
    return torch.cat([rho, phi], -1)


# Q(ρ, φ), the upper-right block of Jl(ξ) (Barfoot & Furgale 2014, eq. 102), as a sum of
# coefficient × product of hats: "r" = ρ^, "p" = φ^.
_Q_TERMS = (
    (None, 0.5, "r"),
    ("C", 1.0, "pr"), ("C", 1.0, "rp"), ("C", 1.0, "prp"),
    ("E", 1.0, "ppr"), ("E", 1.0, "rpp"), ("E", -3.0, "prp"),
    ("F", 1.0, "prpp"), ("F", 1.0, "pprp"),
)


@_c.constant_result
def _q_terms():
    # a constant for torch.compile (module-level floats would become symbolic inputs with dynamic=True)
    return _Q_TERMS


def _prod(mats):
    out = mats[0]
    for m in mats[1:]:
        out = out @ m
    return out


def _q_parts(rho: Tensor, phi: Tensor):
    s = (phi * phi).sum(-1)
    C, E, F, dC, dE, dF = coefs(s, "CEFcef")
    val = {"C": C, "E": E, "F": F}
    der = {"C": dC, "E": dE, "F": dF}
    hats = {"r": skew3(rho), "p": skew3(phi)}
    return val, der, hats


def _q_forward(rho: Tensor, phi: Tensor) -> Tensor:
    val, _, hats = _q_parts(rho, phi)
    out = 0
    for key, scale, seq in _q_terms():
        c = scale if key is None else scale * val[key][..., None, None]
        out = out + c * _prod([hats[ch] for ch in seq])
    return out


def _q_setup(ctx, inputs, output):
    ctx.save_for_backward(*inputs)
    ctx.save_for_forward(*inputs)


def _q_backward(ctx, G):
    # Product rule, in closed form: for P = F1…Fm, ⟨G, ∂P⟩ over factor j is wedge3(L_jᵀ·G·R_jᵀ)·d(var_j)
    # with L_j = F1…F(j−1), R_j = F(j+1)…Fm; the coefficients add 2φ·c'(s)·⟨G, P⟩.
    rho, phi = ctx.saved_tensors
    val, der, hats = _q_parts(rho, phi)
    eye = torch.eye(3, dtype=rho.dtype, device=rho.device)
    grads = {"r": torch.zeros_like(rho), "p": torch.zeros_like(phi)}
    radial = torch.zeros_like(phi[..., 0])
    for key, scale, seq in _q_terms():
        mats = [hats[ch] for ch in seq]
        c = scale if key is None else scale * val[key][..., None]
        for j, ch in enumerate(seq):
            L = _prod(mats[:j]) if j > 0 else eye
            Rm = _prod(mats[j + 1:]) if j + 1 < len(seq) else eye
            grads[ch] = grads[ch] + c * wedge3(L.mT @ G @ Rm.mT)
        if key is not None:
            radial = radial + scale * der[key] * (G * _prod(mats)).sum((-1, -2))
    return grads["r"], grads["p"] + 2.0 * radial[..., None] * phi


def _q_jvp(ctx, drho, dphi):
    rho, phi = ctx.saved_tensors
    val, der, hats = _q_parts(rho, phi)
    dhats = {"r": skew3(drho), "p": skew3(dphi)}
    ds = 2.0 * (phi * dphi).sum(-1)
    out = 0
    for key, scale, seq in _q_terms():
        mats = [hats[ch] for ch in seq]
        c = scale if key is None else scale * val[key][..., None, None]
        dP = sum(_prod(mats[:j] + [dhats[ch]] + mats[j + 1:]) for j, ch in enumerate(seq))
        out = out + c * dP
        if key is not None:
            out = out + (scale * der[key] * ds)[..., None, None] * _prod(mats)
    return out


_q_fn = _c.make_function("SE3Q", _q_forward, _q_setup, _q_backward, _q_jvp)


def _jac_left_impl(xi: Tensor) -> Tensor:
    rho, phi = _split(xi)
    J = so3._jac_fn(-phi, "r")  # Jl(φ) = Jr(−φ)
    return _c.block_upper(J, _q_fn(rho, phi), J)


def _jac_left_inv_impl(xi: Tensor) -> Tensor:
    rho, phi = _split(xi)
    Ji = so3._jac_fn(-phi, "ri")
    return _c.block_upper(Ji, -Ji @ _q_fn(rho, phi) @ Ji, Ji)


def _dual(M: Tensor) -> Tensor:
    return torch.cat([M[..., :3, 3], wedge3(M[..., :3, :3])], -1)


def _hat(xi: Tensor) -> Tensor:
    rho, phi = _split(xi)
    top = torch.cat([skew3(phi), rho[..., :, None]], -1)
    return torch.cat([top, top[..., :1, :] * 0.0], -2)  # NaN where the first row is


def _log_tangent(T: Tensor, dT: Tensor) -> Tensor:
    R = T[..., :3, :3]
    Rt = R.mT
    return torch.cat([mv(Rt, dT[..., :3, 3]), 0.5 * wedge3(Rt @ dT[..., :3, :3])], -1)


def _log_cotangent(T: Tensor, u: Tensor) -> Tensor:
    R = T[..., :3, :3]
    u_rho, u_phi = _split(u)
    top = torch.cat([R @ skew3(0.5 * u_phi), mv(R, u_rho)[..., :, None]], -1)
    return torch.cat([top, torch.zeros_like(top[..., :1, :])], -2)


_exp_fn, _log_fn = _c.exp_log_functions(
    "SE3", _exp_impl, _log_impl, _hat, _dual, _log_tangent, _log_cotangent,
    lambda x: _jac_left_impl(-x), lambda x: _jac_left_inv_impl(-x), read=_c.rigid_top,
)


# ------------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------------
def _prep_tangent(fn: str, xi: Tensor) -> Tensor:
    _c.check_shape("se3." + fn, xi, (6,), "xi")
    return _c.upcast(xi)


def _prep_matrix(fn: str, T: Tensor, arg: str = "T") -> Tensor:
    return _c.prep_matrix("se3." + fn, T, (4, 4), arg, check, "an SE(3) matrix")


def _prep_jac(fn: str, xi: Tensor) -> Tensor:
    return _c.poison(_prep_tangent(fn, xi), 1)


def hat(xi: Tensor) -> Tensor:
    """``(..., 6) -> (..., 4, 4)``: [[φ^, ρ], [0, 0]]."""
    _c.check_shape("se3.hat", xi, (6,), "xi")
    return _hat(_c.poison(xi, 1))


def vee(M: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 6)``: inverse of :func:`hat` ([ρ, φ]; φ from the skew part of the block)."""
    _c.check_shape("se3.vee", M, (4, 4), "M")
    top = _c.poison_rigid(M)
    return torch.cat([top[..., :3, 3], 0.5 * wedge3(top[..., :3, :3])], -1)


def exp(xi: Tensor) -> Tensor:
    """``(..., 6) -> (..., 4, 4)``: exponential map [[exp(φ), Jl(φ)ρ], [0, 1]]; any |φ|, exact at 0.

    Backward: ξ̄ = Jr(ξ)ᵀ·[M₀₃, vee(M_rr − M_rrᵀ)] with M = Tᵀ·T̄ (closed form).
    """
    x = _prep_tangent("exp", xi)
    ops = _c.cpp_ops(x)
    if ops is not None:
        return _c.cast(ops["se3_exp"](x), xi.dtype)
    return _exp_fn(x).to(xi.dtype)


def log(T: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 6)``: principal logarithm [Jl(φ)⁻¹t, log(R)], |φ| ≤ π, accurate at π.

    The gradient returned (for T on the group, that of log(project(T))) is zero on the bottom row and lies in the
    tangent space of SE(3) at T; on the group, d log(T·exp(δ))/dδ = Jr(ξ)⁻¹ exactly.
    """
    X = _prep_matrix("log", T)
    ops = _c.cpp_ops(X)
    if ops is not None:
        return _c.cast(ops["se3_log"](X), T.dtype)
    return _log_fn(X).to(T.dtype)


def jac_right(xi: Tensor) -> Tensor:
    """``(..., 6) -> (..., 6, 6)``: Jr(ξ) = [[Jr(φ), Q(−ρ, −φ)], [0, Jr(φ)]]."""
    x = _prep_jac("jac_right", xi)
    return _jac_left_impl(-x).to(xi.dtype)


def jac_left(xi: Tensor) -> Tensor:
    """``(..., 6) -> (..., 6, 6)``: Jl(ξ) = [[Jl(φ), Q(ρ, φ)], [0, Jl(φ)]]."""
    x = _prep_jac("jac_left", xi)
    return _jac_left_impl(x).to(xi.dtype)


def jac_right_inv(xi: Tensor) -> Tensor:
    """``(..., 6) -> (..., 6, 6)``: Jr(ξ)⁻¹ in closed form (block inverse; no matrix inversion)."""
    x = _prep_jac("jac_right_inv", xi)
    return _jac_left_inv_impl(-x).to(xi.dtype)


def jac_left_inv(xi: Tensor) -> Tensor:
    """``(..., 6) -> (..., 6, 6)``: Jl(ξ)⁻¹ = [[Jl⁻¹, −Jl⁻¹·Q·Jl⁻¹], [0, Jl⁻¹]]."""
    x = _prep_jac("jac_left_inv", xi)
    return _jac_left_inv_impl(x).to(xi.dtype)


def compose(T1: Tensor, T2: Tensor) -> Tensor:
    """``(..., 4, 4), (..., 4, 4) -> (..., 4, 4)``: T1·T2, batch dims broadcast."""
    A = _prep_matrix("compose", T1, "T1")
    B = _prep_matrix("compose", T2, "T2")
    _c.check_pair("se3.compose", T1, T2, 2, 2)
    return _c.mark_output(_c.rigid_compose(A, B), 2).to(T1.dtype)


def inverse(T: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 4, 4)``: [[Rᵀ, −Rᵀt], [0, 1]]."""
    A = _prep_matrix("inverse", T)
    return _c.mark_output(_c.rigid_inverse(A), 2).to(T.dtype)


def act(T: Tensor, p: Tensor) -> Tensor:
    """``(..., 4, 4), (..., 3) -> (..., 3)``: R·p + t, batch dims broadcast."""
    A = _prep_matrix("act", T)
    _c.check_shape("se3.act", p, (3,), "p")
    _c.check_pair("se3.act", T, p, 2, 1)
    return _c.mark_output(_c.rigid_act(A, _c.upcast(p)), 1).to(p.dtype)


def adjoint(T: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 6, 6)``: Ad(T) = [[R, t^R], [0, R]] in the [ρ, φ] order."""
    R, t = _rt(_c.poison_rigid(_prep_matrix("adjoint", T)))  # README "Non-finite input"
    return _c.block_upper(R, skew3(t) @ R, R).to(T.dtype)


def plus(T: Tensor, delta: Tensor) -> Tensor:
    """``(..., 4, 4), (..., 6) -> (..., 4, 4)``: T·exp(δ)."""
    A = _prep_matrix("plus", T, "T")
    d = _prep_tangent("plus", delta)
    _c.check_pair("se3.plus", T, delta, 2, 1)
    return _c.cast(compose(A, exp(d)), T.dtype)  # float16/bfloat16: rounded once, at the end


def minus(T2: Tensor, T1: Tensor) -> Tensor:
    """``(..., 4, 4), (..., 4, 4) -> (..., 6)``: log(T1⁻¹·T2), so plus(T1, minus(T2, T1)) = T2."""
    A2 = _prep_matrix("minus", T2, "T2")
    A1 = _prep_matrix("minus", T1, "T1")
    _c.check_pair("se3.minus", T2, T1, 2, 2)
    return _c.cast(log(compose(inverse(A1), A2)), T2.dtype)


def interpolate(T1: Tensor, T2: Tensor, t) -> Tensor:
    """Geodesic T1·exp(t·log(T1⁻¹T2)); ``t`` is a float or a tensor broadcasting with the batch."""
    A1 = _prep_matrix("interpolate", T1, "T1")
    A2 = _prep_matrix("interpolate", T2, "T2")
    _c.check_pair("se3.interpolate", T1, T2, 2, 2)
    return _c.cast(_c.geodesic("se3.interpolate", plus, minus, A1, A2, t), T1.dtype)


def identity(*batch, dtype: Optional[torch.dtype] = None, device=None) -> Tensor:
    """``identity(*batch) -> (*batch, 4, 4)``."""
    return _c.identity_matrix("se3.identity", 4, batch, dtype, device)


def rand(*batch, generator: Optional[torch.Generator] = None, dtype=None, device=None) -> Tensor:
    """``rand(*batch) -> (*batch, 4, 4)``: Haar-uniform rotation, standard-normal translation."""
    shape = _c.batch_args(batch)
    dtype = _c.float_dtype("se3.rand", dtype)
    R = so3.rand(*shape, generator=generator, dtype=dtype, device=device)
    t = torch.randn(*shape, 3, dtype=dtype, device=device, **_c.rng(generator))
    return _c.homogeneous(R, t)


def project(M: Tensor) -> Tensor:
    """``(..., 4, 4) -> (..., 4, 4)``: nearest rotation block (see so3.project), translation kept,
    bottom row set to [0, 0, 0, 1]."""
    _c.check_shape("se3.project", M, (4, 4), "M")
    top = _c.poison_rigid(M)
    return _c.homogeneous(so3.project(top[..., :3, :3]), top[..., :3, 3])


def check(T: Tensor, atol: Optional[float] = None) -> Tensor:
    """``(..., 4, 4) -> (...)`` bool: rotation block in SO(3) and bottom row [0, 0, 0, 1] within ``atol``."""
    _c.check_shape("se3.check", T, (4, 4), "T")
    X = _c.upcast(T)
    tol = _c.default_check_atol(T.dtype, atol)
    return _c.rigid_check(X, tol)
