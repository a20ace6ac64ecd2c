"""The accuracy sweep behind the project's accuracy targets (README, "Numerics"), shared by
tests/test_numerics.py and benchmarks/accuracy.py.

θ ∈ THETAS × random axes (and axis-aligned ones), for every group. ``errors_float64`` compares each
function with an independent reference; ``errors_float32`` compares float32 with float64 evaluated on
the same (float32-representable) inputs. Errors are max |a − b| / max(1, |b|).
"""

import math

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from helpers import GROUPS, THETAS, jac_right_reference, name, rot_dim, split

N_AXES = 6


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
    """(N, DOF) float64 tangents: every θ of the sweep along every axis (translations standard normal)."""
    gen = torch.Generator().manual_seed(seed)
    axes = _axes(g, gen)
    phi = torch.cat([axes * t for t in THETAS])
    if name(g) in ("so2", "so3"):
        return phi
    rho = torch.randn(phi.shape[0], g.DOF - rot_dim(g), generator=gen, dtype=torch.float64)
    return torch.cat([rho, phi], -1)


def rel(a, b):
    return ((a - b).abs() / b.abs().clamp_min(1.0)).max().item()


def _sign_free(g, ours, ref):
    """At |θ| = π the log is defined up to the sign of the rotation part: compare with the nearer one."""
    _, phi = split(g, ours)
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
    # log against scipy (SO(3) rotation part) or the input itself (principal domain), sign-free at π
    w = g.log(X)
    if name(g) in ("so3", "se3"):
        _, phi = split(g, w)
        ref_phi = torch.from_numpy(Rotation.from_matrix(X[..., :3, :3].numpy()).as_rotvec())
        ref_phi = torch.where(((phi + ref_phi).abs().amax(-1, keepdim=True) < 1e-6) &
                              ((phi.norm(dim=-1, keepdim=True) - math.pi).abs() < 1e-6), -ref_phi, ref_phi)
        err["log (rotation vs scipy)"] = rel(phi, ref_phi)
    # at θ = π exactly the log is ±: there it must have |φ| = π and give X back (the next line)
    exact_pi = (split(g, xi)[1].norm(dim=-1) - math.pi).abs() < 1e-12
    err["log"] = rel(w[~exact_pi], xi[~exact_pi])
    err["log: norm of rotation part at π"] = rel(split(g, w[exact_pi])[1].norm(dim=-1), torch.full_like(w[exact_pi, 0], math.pi))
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
    inside = split(g, xi)[1].norm(dim=-1) < math.pi - 1e-3  # the log jumps at π: compare inside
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
    xi32 = sweep_tangents(g).float()
    xi64 = xi32.double()
    err = {}
    X32, X64 = g.exp(xi32), g.exp(xi64)
    err["exp"] = rel(X32.double(), X64)
    # log on the same float32 matrix
    Xin = X32
    w32, w64 = g.log(Xin), g.log(Xin.double())
    err["log"] = rel(_sign_free(g, w32.double(), w64), w64)
    for f in ("jac_right", "jac_left", "jac_right_inv", "jac_left_inv"):
        err[f] = rel(getattr(g, f)(xi32).double(), getattr(g, f)(xi64))
    cot = _cot(X64.shape)
    err["exp grad"] = rel(_vjp(g.exp, xi32, cot.float()).double(), _vjp(g.exp, xi64, cot))
    cotw = _cot(w64.shape)
    inside = split(g, w64)[1].norm(dim=-1) < math.pi - 1e-3
    err["log grad"] = rel(
        _vjp(g.log, Xin[inside], cotw[inside].float()).double(), _vjp(g.log, Xin[inside].double(), cotw[inside])
    )
    for f in ("jac_right", "jac_right_inv"):
        c = _cot((xi64.shape[0], g.DOF, g.DOF))
        fn = getattr(g, f)
        err[f + " grad"] = rel(_vjp(fn, xi32, c.float()).double(), _vjp(fn, xi64, c))
    return err


def table():
    rows = []
    for g in GROUPS:
        e64, e32 = errors_float64(g), errors_float32(g)
        for k in sorted(set(e64) | set(e32)):
            rows.append((name(g), k, e64.get(k), e32.get(k)))
    return rows
