"""gradcheck (with forward AD) and gradgradcheck of every Function, at random and edge points."""

import math

import pytest
import torch
from torch.autograd import gradcheck, gradgradcheck

import torchlie as tl
from helpers import each_group, has_scale, is_homogeneous, name, point_dim, sample_tangent, tangent_with_angle

pytestmark = pytest.mark.both_backends

EDGE_ANGLES = [0.0, 1e-8, 1e-4, 0.5, 1.0 - 1e-9, 1.0 + 1e-9, 2.5, math.pi - 1e-6]
JACS = ("jac_right", "jac_left", "jac_right_inv", "jac_left_inv")


def edge_tangents(g):
    gen = torch.Generator().manual_seed(0)
    return torch.cat([tangent_with_angle(g, (1,), a, gen) for a in EDGE_ANGLES]).requires_grad_()


def check(fn, x, fast=False):
    assert gradcheck(fn, (x,), check_forward_ad=True, check_backward_ad=True, atol=1e-7, rtol=1e-6, fast_mode=fast)
    assert gradgradcheck(fn, (x,), atol=1e-6, rtol=1e-5, fast_mode=True)


@pytest.mark.parametrize("fn", ["exp"] + list(JACS))
@each_group()
def test_functions_of_tangents(g, fn):
    f = getattr(g, fn)
    # the time budget: the full Jacobian of a 7 × 7 Jacobian (Sim(3)) takes ~7 s a function in slow mode, so there
    # fast mode (random projections v·J·u, forward and backward; tests/test_sim3.py checks its maths the same way)
    fast = fn in JACS and g.DOF > 6
    check(f, sample_tangent(g, (3,), "random", seed=1).requires_grad_(), fast)
    check(f, edge_tangents(g), fast)


@each_group()
def test_log_along_paths_on_the_group(g):
    # ξ ↦ log(X0·exp(ξ)) for X0 random, near the identity and near π (but inside the principal domain)
    for kind in ("random", "near_identity"):
        X0 = g.exp(sample_tangent(g, (3,), kind, seed=2))
        z = (0.1 * sample_tangent(g, (3,), "random", seed=3)).requires_grad_()
        check(lambda z: g.log(g.compose(X0, g.exp(z))), z)
    X0 = g.exp(tangent_with_angle(g, (3,), math.pi - 0.2, torch.Generator().manual_seed(4)))
    z = (1e-3 * sample_tangent(g, (3,), "random", seed=5)).requires_grad_()
    check(lambda z: g.log(g.compose(X0, g.exp(z))), z)
    # exactly at the identity
    z0 = torch.zeros(2, g.DOF, dtype=torch.float64, requires_grad=True)
    check(lambda z: g.log(g.exp(z)), z0)


@each_group()
def test_log_gradient_is_tangent_and_matches_jr_inverse(g):
    xi = sample_tangent(g, (4,), "random", seed=6)
    X = g.exp(xi).requires_grad_()
    u = torch.randn(4, g.DOF, dtype=torch.float64)
    (G,) = torch.autograd.grad((g.log(X) * u).sum(), X)
    # G = X⁻ᵀ-free form: the pairing with X·hat(δ) is u·Jr⁻¹δ
    for k in range(g.DOF):
        e = torch.zeros(g.DOF, dtype=torch.float64)
        e[k] = 1.0
        lhs = (G * (X.detach() @ g.hat(e))).sum((-1, -2))
        rhs = (u * (g.jac_right_inv(xi) @ e)).sum(-1)
        assert torch.allclose(lhs, rhs, atol=1e-12)
    if is_homogeneous(g):  # nothing flows into the constant bottom row
        assert torch.equal(G[..., -1, :], torch.zeros_like(G[..., -1, :]))


@each_group()
def test_plain_compositions(g):
    X = g.exp(sample_tangent(g, (2,), "random", seed=7)).requires_grad_()
    Y = g.exp(sample_tangent(g, (2,), "random", seed=8)).requires_grad_()
    for f in (g.inverse, g.adjoint):
        assert gradcheck(f, (X,), check_forward_ad=True)
    assert gradcheck(g.compose, (X, Y), check_forward_ad=True)
    k = point_dim(g)
    p = torch.randn(2, k, dtype=torch.float64, requires_grad=True)
    assert gradcheck(g.act, (X, p), check_forward_ad=True)
    d = sample_tangent(g, (2,), "random", seed=9).requires_grad_()
    check(lambda d: g.plus(X.detach(), d), d)
    t = torch.tensor([0.3, 0.7], dtype=torch.float64, requires_grad=True)
    assert gradcheck(lambda t: g.interpolate(X.detach(), Y.detach(), t), (t,), check_forward_ad=True)


@each_group()
def test_project_gradient(g):
    X = g.exp(sample_tangent(g, (3,), "random", seed=10))
    M = (X + 0.05 * torch.randn_like(X)).requires_grad_()
    check(g.project, M)
    # at a rotation itself (repeated singular values, where SVD's backward divides by zero); and at a Sim(3) element,
    # whose scale tr(RᵀB)/3 is read off that projection (SE(3)'s block is SO(3)'s case)
    if name(g) == "so3" or has_scale(g):
        Xr = X.clone().requires_grad_()
        check(g.project, Xr)


# regression: the derivative solved its 3×3 system with torch.linalg.solve, which raised for the whole batch
# where the system is singular (the nearest rotation is not unique, e.g. rank 1) instead of NaN there only
def test_so3_project_gradient_regression_singular_system_raised_for_the_whole_batch():
    M = torch.randn(4, 3, 3, dtype=torch.float64)
    M[2] = torch.diag(torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))  # rank 1
    x = M.clone().requires_grad_()
    (g,) = torch.autograd.grad(tl.so3.project(x).pow(2).sum() + tl.so3.project(x)[..., 0, 1].sum(), x)
    assert torch.isnan(g[2]).all() and torch.isfinite(g[[0, 1, 3]]).all()


def test_quaternion_gradients_finite_and_correct_at_180_degrees():
    gen = torch.Generator().manual_seed(0)
    angles = torch.tensor([0.0, 1.0, math.pi - 1e-6, math.pi], dtype=torch.float64)
    w = tangent_with_angle(tl.so3, (4,), angles, gen)
    w = torch.cat([w, math.pi * torch.eye(3, dtype=torch.float64)])
    R = tl.so3.exp(w).requires_grad_()
    q = tl.so3.to_quaternion(R)
    (G,) = torch.autograd.grad(q.pow(3).sum(), R)
    assert torch.isfinite(G).all()
    # along paths on the group (the matrix entries are not independent there)
    z = (1e-3 * torch.randn(7, 3, dtype=torch.float64)).requires_grad_()
    R0 = R.detach()
    # stay away from w = 0, where the sign normalisation w ≥ 0 makes q jump
    keep = tl.so3.to_quaternion(R0)[:, 0] > 1e-2
    check(lambda z: tl.so3.to_quaternion(tl.so3.compose(R0[keep], tl.so3.exp(z[keep]))), z)
    qq = torch.randn(5, 4, dtype=torch.float64, requires_grad=True)
    check(tl.so3.from_quaternion, qq)


# regression: from_quaternion normalised q by its norm, 0/0 for a zero quaternion (a network output, say):
# NaN values and gradients instead of the identity
def test_from_quaternion_regression_zero_quaternion_divided_zero_by_zero():
    q = torch.zeros(2, 4, dtype=torch.float64, requires_grad=True)
    R = tl.so3.from_quaternion(q)
    assert torch.equal(R.detach(), torch.eye(3, dtype=torch.float64).expand(2, 3, 3))
    (g,) = torch.autograd.grad(R.sum(), q)
    assert torch.isfinite(g).all()
