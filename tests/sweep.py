"""The accuracy sweep behind the project's accuracy targets (README, "Numerics"), shared by
tests/test_numerics.py and benchmarks/accuracy.py.

θ ∈ THETAS × random axes (and axis-aligned ones), for every group; Sim(3)'s log-scale σ cycles through SIGMAS
(tests/test_sim3.py sweeps every θ with every σ of a longer list). ``errors_float64`` compares each
function with an independent reference; ``errors_float32`` compares float32 with float64 evaluated on
the same (float32-representable) inputs. Errors are max |a − b| / max(1, |b|) (Sim(3) in float32: per
element, ``rel_element``).
"""

import math

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from helpers import (GROUPS, THETAS, has_scale, is_homogeneous, jac_right_reference, name, point_dim, rot_dim,
                     rotation_part)

N_AXES = 6
# σ of the Sim(3) rows, one per row in turn: exact 0, both sides of tiny (the double series of W, with small θ),
# moderate, and e^σ ≈ 7.4 (an amplified scale)
SIGMAS = [0.0, 1e-8, -1e-4, 0.3, -1.0, 2.0]


def _axes(g, gen):
    k = rot_dim(g)
    if k == 1:
        return torch.tensor([[1.0], [-1.0]], dtype=torch.float64)
    fixed = torch.tensor(
        [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1], [1, 1, 0], [0, 1, -1]],
        dtype=torch.float64,
    )
    rnd = torch.randn(N_AXES, 3, generator=gen, dtype=torch.float64)
    a = torch.cat([fixed, rnd])
    return a / a.norm(dim=-1, keepdim=True)


def sweep_tangents(g, seed=0):
    """(N, DOF) float64 tangents: every θ of the sweep along every axis (translations standard normal, the
    log-scale, where there is one, cycling through SIGMAS)."""
    gen = torch.Generator().manual_seed(seed)
    axes = _axes(g, gen)
    phi = torch.cat([axes * t for t in THETAS])
    parts = [phi]
    if is_homogeneous(g):
        parts.insert(0, torch.randn(phi.shape[0], point_dim(g), generator=gen, dtype=torch.float64))
    if has_scale(g):
        sigma = torch.tensor(SIGMAS, dtype=torch.float64).repeat(phi.shape[0] // len(SIGMAS) + 1)
        parts.append(sigma[: phi.shape[0], None])
    return torch.cat(parts, -1)


def rel(a, b):
    return ((a - b).abs() / b.abs().clamp_min(1.0)).max().item()


def rel_element(a, b):
    """Per batch element: max |a − b| over its entries / max(1, max |b|) (tests/test_sim3.py's measure)."""
    d = (a - b).abs().flatten(1).amax(-1)
    return (d / b.abs().flatten(1).amax(-1).clamp_min(1.0)).max().item()


def _sign_free(g, ours, ref):
    """At |θ| = π the log is defined up to the sign of the rotation part: compare with the nearer one."""
    phi = rotation_part(g, ours)
    at_pi = (phi.norm(dim=-1, keepdim=True) - math.pi).abs() < 1e-6
    return torch.where(at_pi & ((ours - ref).abs().amax(-1, keepdim=True) > 1e-3), -ours, ours)


def _vjp(fn, x, cot):
    x = x.detach().requires_grad_()
    (gx,) = torch.autograd.grad((fn(x) * cot).sum(), x)
    return gx


def _cot(shape, dtype=torch.float64, seed=1):
    gen = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=gen, dtype=dtype)


def errors_float64(g):
    """Worst relative error of every function against an independent float64 reference."""
    xi = sweep_tangents(g)
    err = {}
    X = g.exp(xi)
    err["exp"] = rel(X, torch.linalg.matrix_exp(g.hat(xi)))
    # log against scipy (SO(3) rotation part, of the block divided by its scale det^(1/3) for Sim(3)) or the
    # input itself (principal domain), sign-free at π
    w = g.log(X)
    if rot_dim(g) == 3:
        phi = rotation_part(g, w)
        block = X[..., :3, :3].numpy()
        if has_scale(g):
            block = block / np.cbrt(np.linalg.det(block))[..., None, None]
        ref_phi = torch.from_numpy(Rotation.from_matrix(block).as_rotvec())
        ref_phi = torch.where(((phi + ref_phi).abs().amax(-1, keepdim=True) < 1e-6) &
                              ((phi.norm(dim=-1, keepdim=True) - math.pi).abs() < 1e-6), -ref_phi, ref_phi)
        err["log (rotation vs scipy)"] = rel(phi, ref_phi)
    # at θ = π exactly the log is ±: there it must have |φ| = π and give X back (the next line)
    exact_pi = (rotation_part(g, xi).norm(dim=-1) - math.pi).abs() < 1e-12
    err["log"] = rel(w[~exact_pi], xi[~exact_pi])
    err["log: norm of rotation part at π"] = rel(rotation_part(g, w[exact_pi]).norm(dim=-1),
                                                 torch.full_like(w[exact_pi, 0], math.pi))
    err["exp(log(X))"] = rel(g.exp(w), X)
    Jr_ref = jac_right_reference(g, xi)
    Jl_ref = jac_right_reference(g, -xi)
    err["jac_right"] = rel(g.jac_right(xi), Jr_ref)
    err["jac_left"] = rel(g.jac_left(xi), Jl_ref)
    err["jac_right_inv"] = rel(g.jac_right_inv(xi), torch.linalg.inv(Jr_ref))
    err["jac_left_inv"] = rel(g.jac_left_inv(xi), torch.linalg.inv(Jl_ref))
    # gradients: exp's against autograd through torch.linalg.matrix_exp; log's along the path
    # δ ↦ log(X·exp(δ)) at δ = 0, whose Jacobian is Jr(ξ)⁻¹ (reference: inverse of the expm block)
    cot = _cot(X.shape)
    err["exp grad"] = rel(_vjp(g.exp, xi, cot), _vjp(lambda z: torch.linalg.matrix_exp(g.hat(z)), xi, cot))
    inside = rotation_part(g, xi).norm(dim=-1) < math.pi - 1e-3  # the log jumps at π: compare inside
    Xi, xii = X[inside], xi[inside]
    d0 = torch.zeros_like(xii, requires_grad=True)
    out = g.log(g.compose(Xi, g.exp(d0)))
    J = torch.stack([torch.autograd.grad(out[:, k].sum(), d0, retain_graph=True)[0] for k in range(g.DOF)], -2)
    err["log grad"] = rel(J, torch.linalg.inv(jac_right_reference(g, xii)))
    # Jacobians' gradients against autograd through the expm reference
    c = _cot(Jr_ref.shape, seed=2)
    err["jac_right grad"] = rel(_vjp(g.jac_right, xi, c), _vjp(lambda z: jac_right_reference(g, z), xi, c))
    err["jac_right_inv grad"] = rel(
        _vjp(g.jac_right_inv, xi, c), _vjp(lambda z: torch.linalg.inv(jac_right_reference(g, z)), xi, c)
    )
    if name(g) == "so3":
        q = g.to_quaternion(X)
        ref = torch.from_numpy(Rotation.from_matrix(X.numpy()).as_quat())[..., [3, 0, 1, 2]]
        ref = torch.where(ref[..., :1] < 0, -ref, ref)
        at_pi = q[..., :1].abs() < 1e-7  # w = 0: q and −q are both valid with w ≥ 0
        ref = torch.where(at_pi & ((q + ref).abs().amax(-1, keepdim=True) < 1e-6), -ref, ref)
        err["to_quaternion"] = rel(q, ref)
        err["from_quaternion"] = rel(g.from_quaternion(q), X)
    return err


def errors_float32(g):
    """Worst error of float32 against float64 on the same inputs, values and gradients."""
    # Sim(3): the block is e^σ·R, and float32's rounding of every entry of an element (the small ones too) scales with
    # e^σ (≈ 7.4 at σ = 2): measured against each element's largest entry, as tests/test_sim3.py does
    measure = rel_element if has_scale(g) else rel
    xi32 = sweep_tangents(g).float()
    xi64 = xi32.double()
    err = {}
    X32, X64 = g.exp(xi32), g.exp(xi64)
    err["exp"] = measure(X32.double(), X64)
    # log on the same float32 matrix
    Xin = X32
    w32, w64 = g.log(Xin), g.log(Xin.double())
    err["log"] = measure(_sign_free(g, w32.double(), w64), w64)
    for f in ("jac_right", "jac_left", "jac_right_inv", "jac_left_inv"):
        err[f] = measure(getattr(g, f)(xi32).double(), getattr(g, f)(xi64))
    cot = _cot(X64.shape)
    err["exp grad"] = measure(_vjp(g.exp, xi32, cot.float()).double(), _vjp(g.exp, xi64, cot))
    cotw = _cot(w64.shape)
    inside = rotation_part(g, w64).norm(dim=-1) < math.pi - 1e-3
    err["log grad"] = measure(
        _vjp(g.log, Xin[inside], cotw[inside].float()).double(), _vjp(g.log, Xin[inside].double(), cotw[inside])
    )
    for f in ("jac_right", "jac_right_inv"):
        c = _cot((xi64.shape[0], g.DOF, g.DOF))
        fn = getattr(g, f)
        err[f + " grad"] = measure(_vjp(fn, xi32, c.float()).double(), _vjp(fn, xi64, c))
    return err


def table():
    rows = []
    for g in GROUPS:
        e64, e32 = errors_float64(g), errors_float32(g)
        for k in sorted(set(e64) | set(e32)):
            rows.append((name(g), k, e64.get(k), e32.get(k)))
    return rows
