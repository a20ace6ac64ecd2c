"""Group axioms, round trips and Jacobian identities, written once for every group (float64)."""

import pytest
import torch

import torchlie as tl
from helpers import (ad_matrix, block_scale, each_group, group_params, has_scale, is_homogeneous, jac_right_reference,
                     point_dim, sample_tangent)

pytestmark = pytest.mark.both_backends

TOL = 1e-10


def eye(g, shape):
    return g.identity(*shape, dtype=torch.float64)


def ok(a, b, tol=TOL):
    assert a.shape == b.shape
    assert torch.allclose(a, b, atol=tol, rtol=0), (a - b).abs().max()


@group_params()
def test_exp_log_round_trips(g, shape, kind):
    xi = sample_tangent(g, shape, kind)
    X = g.exp(xi)
    assert X.shape == (*shape, *g.MATRIX_SHAPE)
    assert g.check(X).all()
    ok(g.exp(g.log(X)), X)
    # "near_pi" samples have θ < π strictly (π − θ ≤ 1e-6), where the principal logarithm is unique
    ok(g.log(X), xi)


@group_params()
def test_group_axioms(g, shape, kind):
    X = g.exp(sample_tangent(g, shape, kind, seed=1))
    Y = g.exp(sample_tangent(g, shape, kind, seed=2))
    Z = g.exp(sample_tangent(g, shape, kind, seed=3))
    ok(g.compose(g.compose(X, Y), Z), g.compose(X, g.compose(Y, Z)))
    ok(g.compose(X, g.inverse(X)), eye(g, shape))
    ok(g.compose(g.inverse(X), X), eye(g, shape))
    ok(g.compose(eye(g, shape), X), X)
    ok(g.inverse(X), torch.linalg.inv(X))
    assert g.check(g.compose(X, Y)).all()


@group_params()
def test_adjoint_identity(g, shape, kind):
    X = g.exp(sample_tangent(g, shape, kind, seed=4))
    xi = sample_tangent(g, shape, "random", seed=5)
    lhs = g.compose(g.compose(X, g.exp(xi)), g.inverse(X))
    rhs = g.exp((g.adjoint(X) @ xi[..., None])[..., 0])
    ok(lhs, rhs)
    # Ad(X)·hat(ξ)·X⁻¹ form of the same identity, and Ad of a product
    ok(g.hat((g.adjoint(X) @ xi[..., None])[..., 0]), X @ g.hat(xi) @ g.inverse(X))
    Y = g.exp(sample_tangent(g, shape, kind, seed=6))
    ok(g.adjoint(g.compose(X, Y)), g.adjoint(X) @ g.adjoint(Y))


@group_params()
def test_jacobian_identities(g, shape, kind):
    xi = sample_tangent(g, shape, kind, seed=7)
    n = g.DOF
    I = torch.eye(n, dtype=torch.float64).expand(*shape, n, n)
    Jr, Jl = g.jac_right(xi), g.jac_left(xi)
    ok(Jl, g.adjoint(g.exp(xi)) @ Jr)
    ok(Jl, g.jac_right(-xi))
    ok(Jr @ g.jac_right_inv(xi), I)
    ok(g.jac_right_inv(xi) @ Jr, I)
    ok(Jl @ g.jac_left_inv(xi), I, 1e-9)
    ok(g.jac_left_inv(xi), g.jac_right_inv(-xi))
    # Jl = Jr + ad(ξ)·Jr... in integral form: Jr = ∫₀¹ exp(−s·ad ξ) ds, checked against expm
    ok(Jr, jac_right_reference(g, xi), 1e-9)


@group_params()
def test_jac_right_defines_the_right_perturbation(g, shape, kind):
    xi = sample_tangent(g, shape, kind, seed=8)
    delta = 1e-6 * sample_tangent(g, shape, "random", seed=9)
    X = g.exp(xi)
    lhs = g.minus(g.exp(xi + delta), X)
    rhs = (g.jac_right(xi) @ delta[..., None])[..., 0]
    ok(lhs, rhs, 1e-10)


@group_params()
def test_plus_minus_interpolate(g, shape, kind):
    X = g.exp(sample_tangent(g, shape, kind, seed=10))
    d = sample_tangent(g, shape, "random", seed=11)
    Y = g.plus(X, d)
    ok(g.plus(X, g.minus(Y, X)), Y)
    ok(g.interpolate(X, Y, 0.0), X)
    ok(g.interpolate(X, Y, 1.0), Y)
    mid = g.interpolate(X, Y, 0.5)
    ok(g.minus(mid, X), g.minus(Y, mid), 1e-9)
    t = torch.linspace(0, 1, 4, dtype=torch.float64).reshape(4, *([1] * len(shape)))
    path = g.interpolate(X, Y, t)
    assert path.shape == (4, *shape, *g.MATRIX_SHAPE)
    ok(path[-1], Y.expand_as(path[-1]))


@group_params(kinds=["random"])
def test_act_matches_matrix_product(g, shape, kind):
    X = g.exp(sample_tangent(g, shape, kind, seed=12))
    k = point_dim(g)
    p = torch.randn(*shape, k, dtype=torch.float64)
    if is_homogeneous(g):
        ph = torch.cat([p, torch.ones_like(p[..., :1])], -1)
        ok(g.act(X, p), (X @ ph[..., None])[..., :k, 0])
    else:
        ok(g.act(X, p), (X @ p[..., None])[..., 0])


@each_group()
def test_hat_vee(g):
    xi = torch.randn(7, g.DOF, dtype=torch.float64)
    M = g.hat(xi)
    if has_scale(g):  # σ = trace/3 of the block σ·I + φ^: (σ + σ + σ)/3 rounds to within an ulp of σ
        ok(g.vee(M)[..., :-1], xi[..., :-1], 0)
        assert ((g.vee(M) - xi)[..., -1].abs() <= torch.finfo(xi.dtype).eps * xi[..., -1].abs()).all()
    else:
        ok(g.vee(M), xi, 0)
    ok(torch.linalg.matrix_exp(M), g.exp(xi))


@each_group()
def test_broadcasting(g):
    X = g.rand(4, 1, dtype=torch.float64)
    Y = g.rand(3, dtype=torch.float64)
    assert g.compose(X, Y).shape == (4, 3, *g.MATRIX_SHAPE)
    k = point_dim(g)
    assert g.act(X, torch.randn(3, k, dtype=torch.float64)).shape == (4, 3, k)
    assert g.act(g.identity(dtype=torch.float64), torch.randn(6, 2, k, dtype=torch.float64)).shape == (6, 2, k)


@each_group()
def test_zero_size_and_unbatched(g):
    xi = torch.zeros(0, 3, g.DOF, dtype=torch.float64)
    assert g.exp(xi).shape == (0, 3, *g.MATRIX_SHAPE)
    assert g.log(g.exp(xi)).shape == (0, 3, g.DOF)
    assert g.jac_right(xi).shape == (0, 3, g.DOF, g.DOF)
    x = torch.randn(g.DOF, dtype=torch.float64)
    assert g.exp(x).shape == g.MATRIX_SHAPE
    assert g.identity().shape == g.MATRIX_SHAPE
    assert g.identity(2, 3).shape == g.identity((2, 3)).shape == (2, 3, *g.MATRIX_SHAPE)


@each_group()
def test_rand_and_identity(g):
    gen = torch.Generator().manual_seed(0)
    X = g.rand(1000, generator=gen, dtype=torch.float64)
    assert g.check(X).all()
    gen2 = torch.Generator().manual_seed(0)
    assert torch.equal(X, g.rand(1000, generator=gen2, dtype=torch.float64))
    assert g.identity(dtype=torch.float32).dtype == torch.float32
    assert torch.equal(g.log(g.identity(dtype=torch.float64)), torch.zeros(g.DOF, dtype=torch.float64))


def test_so3_rand_is_haar():
    import torchlie as tl

    gen = torch.Generator().manual_seed(0)
    R = tl.so3.rand(20000, generator=gen, dtype=torch.float64)
    # Haar: the angle has density (1 − cos θ)/π, mean π/2 + 2/π; E[R] = 0
    theta = tl.so3.log(R).norm(dim=-1)
    assert abs(theta.mean().item() - (torch.pi / 2 + 2 / torch.pi)) < 0.02
    assert R.mean(0).abs().max() < 0.02


@each_group()
def test_project(g):
    X = g.rand(50, dtype=torch.float64)
    ok(g.project(X), X)
    noisy = X + 1e-3 * torch.randn_like(X)
    P = g.project(noisy)
    assert g.check(P).all()
    # nearest: no other element among small perturbations of P is closer
    for _ in range(5):
        Q = g.plus(P, 1e-3 * torch.randn(50, g.DOF, dtype=torch.float64))
        d_p = (P - noisy)[..., : point_dim(g), :].pow(2).sum((-1, -2))
        d_q = (Q - noisy)[..., : point_dim(g), :].pow(2).sum((-1, -2))
        assert (d_p <= d_q + 1e-15).all()


@each_group()
def test_project_fixes_reflections(g):
    X = g.rand(10, dtype=torch.float64)
    k = point_dim(g)
    F = X.clone()
    scale = torch.tensor([-0.5, 2.0, 3.0][:k], dtype=torch.float64)
    F[..., :k, :k] = F[..., :k, :k] * scale  # det < 0: the SVD's U·Vᵀ is a reflection
    P = g.project(F)
    assert g.check(P).all()
    # a pure reflection in 2-D has no unique nearest rotation: a finite rotation comes back
    if k == 2:
        refl = torch.tensor([[1.0, 0.0], [0.0, -1.0]], dtype=torch.float64)
        assert tl.so2.check(tl.so2.project(refl))


@each_group()
def test_check(g):
    X = g.rand(4, dtype=torch.float64)
    assert g.check(X).all()
    Y = X.clone()
    # check's tolerance is on R = block/s (scale-free): an entry off by 1e-3 of the scale (s = 1 but for Sim(3))
    s = block_scale(g, X) if has_scale(g) else torch.ones(4, dtype=torch.float64)
    Y[0, 0, 0] += 1e-3 * s[0]
    Y[1, 0, 1] += 1e-3 * s[1]
    assert g.check(Y).tolist() == [False, False, True, True]
    assert g.check(Y, atol=1e-2).all()
    if is_homogeneous(g):
        Z = X.clone()
        Z[2, -1, 0] = 0.5
        assert not g.check(Z)[2]
