"""The Jacobians of the group product, inverse, action and minus (docs/theory.md eqs. 35-38), for every group, in
the right-perturbation convention, against autograd (torch.func.jacrev) through ``plus``: for f(X) a group
element, J = d/dδ minus(f(plus(X, δ)), f(X)) at δ = 0; for f(X) a vector, J = d/dδ f(plus(X, δ)) at δ = 0."""

import pytest
import torch
from torch.func import jacrev, vmap

from helpers import GROUP_IDS, GROUPS, name, point_dim

pytestmark = pytest.mark.both_backends

BATCH = 4
TOL = 1e-11


def _sample(g, seed, batch=(BATCH,)):
    gen = torch.Generator().manual_seed(seed)
    return g.exp(torch.randn(*batch, g.DOF, generator=gen, dtype=torch.float64))


def _points(g, seed, batch=(BATCH,)):
    gen = torch.Generator().manual_seed(seed)
    n = point_dim(g)
    return torch.randn(*batch, n, generator=gen, dtype=torch.float64)


def _right_jacobian_of(g, f, X):
    """d/dδ minus(f(plus(X, δ)), f(X)) at δ = 0, per batch element (f maps a group element to one)."""
    zero = torch.zeros(g.DOF, dtype=X.dtype)
    return vmap(lambda x: jacrev(lambda d: g.minus(f(g.plus(x, d)), f(x)))(zero))(X)


def _vector_jacobian_of(g, f, X):
    """d/dδ f(plus(X, δ)) at δ = 0, per batch element (f maps a group element to a vector)."""
    zero = torch.zeros(g.DOF, dtype=X.dtype)
    return vmap(lambda x: jacrev(lambda d: f(g.plus(x, d)))(zero))(X)


@pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)
def test_compose_jacobians_are_the_derivatives_of_the_product(g):
    X, Y = _sample(g, 1), _sample(g, 2)
    J_XY_X, J_XY_Y = g.compose_jacobians(X, Y)
    assert J_XY_X.shape == J_XY_Y.shape == (BATCH, g.DOF, g.DOF)
    ref_X = vmap(lambda x, y: _right_jacobian_of(g, lambda a: g.compose(a, y), x[None])[0])(X, Y)
    ref_Y = vmap(lambda x, y: _right_jacobian_of(g, lambda b: g.compose(x, b), y[None])[0])(X, Y)
    torch.testing.assert_close(J_XY_X, ref_X, atol=TOL, rtol=0)
    torch.testing.assert_close(J_XY_Y, ref_Y, atol=TOL, rtol=0)


@pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)
def test_inverse_jacobian_is_the_derivative_of_the_inverse(g):
    X = _sample(g, 3)
    torch.testing.assert_close(g.inverse_jacobian(X), _right_jacobian_of(g, g.inverse, X), atol=TOL, rtol=0)
    torch.testing.assert_close(g.inverse_jacobian(X), -g.adjoint(X), atol=0, rtol=0)


@pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)
def test_act_jacobians_are_the_derivatives_of_the_action(g):
    X, p = _sample(g, 4), _points(g, 5)
    J_Xp_X, J_Xp_p = g.act_jacobians(X, p)
    ref_X = vmap(lambda x, q: _vector_jacobian_of(g, lambda a: g.act(a, q), x[None])[0])(X, p)
    ref_p = vmap(lambda x, q: jacrev(lambda u: g.act(x, u))(q))(X, p)
    assert J_Xp_X.shape == (BATCH, p.shape[-1], g.DOF) and J_Xp_p.shape == (BATCH, p.shape[-1], p.shape[-1])
    torch.testing.assert_close(J_Xp_X, ref_X, atol=TOL, rtol=0)
    torch.testing.assert_close(J_Xp_p, ref_p, atol=TOL, rtol=0)


@pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)
def test_minus_jacobians_are_the_derivatives_of_minus(g):
    X, Y = _sample(g, 6), _sample(g, 7)
    J_d_Y, J_d_X = g.minus_jacobians(Y, X)
    zero = torch.zeros(g.DOF, dtype=X.dtype)
    ref_Y = vmap(lambda y, x: jacrev(lambda d: g.minus(g.plus(y, d), x))(zero))(Y, X)
    ref_X = vmap(lambda y, x: jacrev(lambda d: g.minus(y, g.plus(x, d)))(zero))(Y, X)
    torch.testing.assert_close(J_d_Y, ref_Y, atol=TOL, rtol=0)
    torch.testing.assert_close(J_d_X, ref_X, atol=TOL, rtol=0)


@pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)
def test_chain_rule_of_the_group_jacobians_gives_the_jacobian_of_a_relative_pose_residual(g):
    # r = minus(X_i⁻¹·X_j, Z), the residual of a pose-graph edge, as examples/pose_graph.py assembles it
    X_i, X_j, Z = _sample(g, 8), _sample(g, 9), _sample(g, 10)
    X_i_inv = g.inverse(X_i)
    X_ij = g.compose(X_i_inv, X_j)
    J_r_Xij, _ = g.minus_jacobians(X_ij, Z)
    J_Xij_Xiinv, J_Xij_Xj = g.compose_jacobians(X_i_inv, X_j)
    J_r_Xi = J_r_Xij @ J_Xij_Xiinv @ g.inverse_jacobian(X_i)
    zero = torch.zeros(g.DOF, dtype=Z.dtype)
    ref = vmap(lambda a, b, z: jacrev(lambda d: g.minus(g.compose(g.inverse(g.plus(a, d)), b), z))(zero))(X_i, X_j, Z)
    torch.testing.assert_close(J_r_Xi, ref, atol=TOL, rtol=0)
    ref_j = vmap(lambda a, b, z: jacrev(lambda d: g.minus(g.compose(g.inverse(a), g.plus(b, d)), z))(zero))(X_i, X_j, Z)
    torch.testing.assert_close(J_r_Xij @ J_Xij_Xj, ref_j, atol=TOL, rtol=0)


@pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)
def test_group_jacobians_broadcast_batch_dims_and_keep_the_dtype(g):
    X, Y = _sample(g, 11, (2, 1)).float(), _sample(g, 12, (3,)).float()
    for J in g.compose_jacobians(X, Y) + g.minus_jacobians(Y, X):
        assert J.shape == (2, 3, g.DOF, g.DOF) and J.dtype == torch.float32
    p = _points(g, 13, (3,)).float()
    J_X, J_p = g.act_jacobians(X, p)
    assert J_X.shape == (2, 3, p.shape[-1], g.DOF) and J_p.shape == (2, 3, p.shape[-1], p.shape[-1])
    with pytest.raises(ValueError, match=f"{name(g)}.compose_jacobians"):
        g.compose_jacobians(X, _sample(g, 14, (3, 2)).float())
    with pytest.raises(TypeError, match=f"{name(g)}.act_jacobians"):
        g.act_jacobians(X, p.double())
