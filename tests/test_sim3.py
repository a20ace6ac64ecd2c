"""The maths of Sim(3) (torchlie.sim3's private functions) against independent float64 references.

References: mpmath at 80 digits for the coefficients of W, ``torch.linalg.matrix_exp`` of the 4 × 4 hat for exp,
Gauss–Legendre quadrature of ∫₀¹ exp(−u·ad ξ) du (ad from commutators, not from the formula in sim3) for Jr,
torch.func.jacrev through exp and log for the defining property of Jr, numpy's SVD for the projection.
The sweep: every θ of helpers.THETAS along fixed and random axes, times the σ of SIGMAS; errors are
|a − b| / max(1, |b|) entrywise unless said otherwise.
"""

import math

import mpmath
import numpy as np
import pytest
import torch
from torch.autograd import gradcheck, gradgradcheck
from torch.func import jacrev, vmap

from torchlie import _common as _c
from torchlie import sim3
from torchlie._common import Coefficients
from helpers import THETAS, nearest_rotation_reference

F64 = torch.float64
SIGMAS = [0.0, 1e-12, -1e-12, 1e-8, -1e-8, 1e-4, -1e-4, 0.1, -0.1, 1.0, -1.0, 3.0, -3.0]
F64_TOL = 1e-13  # worst measured 2.4e-14 (exp), 1.5e-14 (jac_right); a wrong series term shows at ~1e-11
F32_TOL = 2e-6


def rel(a, b):
    return ((a - b).abs() / b.abs().clamp_min(1.0)).max().item()


def rel_elementwise_scale(a, b):
    """Per batch element: max |a − b| over its entries / max(1, max |b|)."""
    d = (a - b).abs().flatten(-2).amax(-1)
    return (d / b.abs().flatten(-2).amax(-1).clamp_min(1.0)).max().item()


def sweep(seed=0):
    """(N, 7) float64: θ ∈ THETAS along 6 fixed and 4 random axes, each with every σ of SIGMAS, ρ ~ N(0, 1)."""
    gen = torch.Generator().manual_seed(seed)
    fixed = torch.tensor([[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [1, 1, 0], [0, 1, -1]], dtype=F64)
    axes = torch.cat([fixed, torch.randn(4, 3, generator=gen, dtype=F64)])
    axes = axes / axes.norm(dim=-1, keepdim=True)
    phi = torch.cat([axes * t for t in THETAS])
    n = phi.shape[0]
    return torch.cat([
        torch.cat([torch.randn(n, 3, generator=gen, dtype=F64), phi, torch.full((n, 1), sg, dtype=F64)], -1)
        for sg in SIGMAS
    ])


def angle(xi):
    return xi[..., 3:6].norm(dim=-1)


def random_tangents(n, seed, theta_scale=3.0, sigma_scale=1.0):
    gen = torch.Generator().manual_seed(seed)
    xi = torch.randn(n, 7, generator=gen, dtype=F64)
    axis = xi[:, 3:6] / xi[:, 3:6].norm(dim=-1, keepdim=True)
    xi[:, 3:6] = axis * torch.rand(n, 1, generator=gen, dtype=F64) * theta_scale
    xi[:, 6] *= sigma_scale
    return xi


# (θ, σ) at the edges: exact zeros, tiny, both sides of the switches σ² + θ² = 1 and θ² = 1, near π
EDGES = [(0.0, 0.0), (1e-8, 0.0), (0.0, 1e-8), (1e-4, -1e-4), (0.6, 0.8 * (1 - 1e-9)), (0.6, 0.8 * (1 + 1e-9)),
         (1.0 + 1e-9, 0.0), (0.3, -1.0 + 1e-9), (0.3, -1.0 - 1e-9), (2.5, -3.0), (math.pi - 1e-6, 0.5)]


def edge_tangents(edges=EDGES, seed=1):
    gen = torch.Generator().manual_seed(seed)
    out = []
    for theta, sigma in edges:
        axis = torch.randn(3, generator=gen, dtype=F64)
        rho = torch.randn(3, generator=gen, dtype=F64)
        out.append(torch.cat([rho, axis / axis.norm() * theta, torch.tensor([sigma], dtype=F64)]))
    return torch.stack(out)


def vee_reference(M):
    """Coordinates of an algebra element [[φ^ + σI, ρ], [0, 0]], written out entry by entry."""
    B = M[..., :3, :3]
    phi = 0.5 * torch.stack([B[..., 2, 1] - B[..., 1, 2], B[..., 0, 2] - B[..., 2, 0], B[..., 1, 0] - B[..., 0, 1]], -1)
    sigma = (B[..., 0, 0] + B[..., 1, 1] + B[..., 2, 2]) / 3.0
    return torch.cat([M[..., :3, 3], phi, sigma[..., None]], -1)


def hat_reference(xi):
    rho, phi, sigma = xi[..., :3], xi[..., 3:6], xi[..., 6]
    M = torch.zeros(*xi.shape[:-1], 4, 4, dtype=xi.dtype)
    M[..., 0, 1], M[..., 0, 2], M[..., 1, 2] = -phi[..., 2], phi[..., 1], -phi[..., 0]
    M[..., 1, 0], M[..., 2, 0], M[..., 2, 1] = phi[..., 2], -phi[..., 1], phi[..., 0]
    for i in range(3):
        M[..., i, i] = sigma
        M[..., i, 3] = rho[..., i]
    return M


def ad_reference(xi):
    """ad(ξ) from commutators: column k is vee([hat ξ, hat e_k])."""
    X = hat_reference(xi)[..., None, :, :]
    E = hat_reference(torch.eye(7, dtype=xi.dtype))
    return vee_reference(X @ E - E @ X).mT


def jac_right_quadrature(xi, nodes=30):
    """Jr(ξ) = ∫₀¹ exp(−u·ad ξ) du by Gauss–Legendre quadrature (the integrand is entire: exact to rounding)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    u = torch.tensor((x + 1.0) / 2.0, dtype=F64)[:, None, None, None]
    w = torch.tensor(w / 2.0, dtype=F64)[:, None, None, None]
    return (w * torch.linalg.matrix_exp(-u * ad_reference(xi)[None])).sum(0)


# --------------------------------------------------------------------------------------------------
# The coefficients of W against mpmath
# --------------------------------------------------------------------------------------------------

def _g(z):
    return mpmath.expm1(z) / z


def _abc_reference(sigma, s):
    """a, b, c at σ and s = θ² from g(z) = (e^z − 1)/z at z = σ + iθ (80 digits; the limits at θ = 0, σ = 0)."""
    sigma, s = mpmath.mpf(sigma), mpmath.mpf(s)
    a = _g(sigma) if sigma != 0 else mpmath.mpf(1)
    if s == 0:
        if sigma == 0:
            return a, mpmath.mpf(1) / 2, mpmath.mpf(1) / 6
        e = mpmath.exp(sigma)
        b = (sigma * e - e + 1) / sigma**2  # g'(σ)
        c = (sigma**2 * e - 2 * sigma * e + 2 * e - 2) / (2 * sigma**3)  # g''(σ)/2
        return a, b, c
    theta = mpmath.sqrt(s)
    gz = _g(mpmath.mpc(sigma, theta))
    return a, gz.imag / theta, (a - gz.real) / s


COEF_POINTS = [(sg, th) for sg in (0.0, 1e-12, -1e-6, 0.3, -0.3, 1 - 1e-9, -1 - 1e-9, 3.0, -3.0)
               for th in (0.0, 1e-12, 1e-6, 0.5, 1 - 1e-9, 1 + 1e-9, 2.0, math.pi)]
COEF_POINTS += [(0.6, 0.8 * (1 - 1e-9)), (0.6, 0.8 * (1 + 1e-9)), (-0.8, 0.6 * (1 - 1e-9)), (-0.8, 0.6 * (1 + 1e-9))]


def test_w_coefficients_against_mpmath():
    sigma = torch.tensor([p[0] for p in COEF_POINTS], dtype=F64)
    s = torch.tensor([p[1] for p in COEF_POINTS], dtype=F64) ** 2
    got = torch.stack(sim3._w_coefs(sigma, s, Coefficients(s)), -1)
    points = zip(sigma.tolist(), s.tolist())  # s as the float64 the functions see
    with mpmath.workdps(80):
        ref = torch.tensor([[float(v) for v in _abc_reference(sg, si)] for sg, si in points], dtype=F64)
    err = ((got - ref).abs() / ref.abs()).max().item()
    assert err <= 4e-15, err  # relative: a, b, c are > 0.04 on the grid


def test_w_derivatives_against_mpmath():
    points = [(sg, th) for sg, th in COEF_POINTS if th > 0]  # mpmath.diff needs the closed form around the point
    sigma = torch.tensor([p[0] for p in points], dtype=F64)
    s = torch.tensor([p[1] for p in points], dtype=F64) ** 2
    got = torch.stack(sim3._w_coefs(sigma, s, Coefficients(s), derivatives=True)[3:], -1)
    ref = []
    with mpmath.workdps(80):
        for sg, si in zip(sigma.tolist(), s.tolist()):
            ref.append([
                float(mpmath.diff(lambda x: _abc_reference(x, si)[0], sg)) if sg != 0 else 0.5,
                float(mpmath.diff(lambda x: _abc_reference(sg, x)[1], si)),
                float(mpmath.diff(lambda x: _abc_reference(sg, x)[2], si)),
                float(mpmath.diff(lambda x: _abc_reference(x, si)[1], sg)),
                float(mpmath.diff(lambda x: _abc_reference(x, si)[2], sg)),
            ])
    ref = torch.tensor(ref, dtype=F64)
    err = rel(got, ref)  # c_s, −0.004 at σ² + θ² = 1⁺, is off by 1.3 eps there: the closed form's eps/ζ²
    assert err <= 2e-15, err


def test_w_series_coefficients_are_the_exact_fractions():
    # spot checks of the tables against hand-computed values: b = ½ + σ/3 − θ²/24 + …, c = ⅙ + σ/8 − θ²/120 + …
    b, c = sim3._w_series(20, 3)[1:3]
    assert (b[0][0], b[0][1], b[1][0], b[0][2]) == (0.5, 1 / 3, -1 / 24, 1 / 8)
    assert (c[0][0], c[0][1], c[1][0]) == (1 / 6, 1 / 8, -1 / 120)
    a = sim3._w_series(20, 1)[0]
    assert a[0][:4] == (1.0, 0.5, 1 / 6, 1 / 24) and all(v == 0.0 for row in a[1:] for v in row)


# --------------------------------------------------------------------------------------------------
# exp and log
# --------------------------------------------------------------------------------------------------
def test_exp_float64_against_matrix_exp():
    xi = sweep()
    err = rel(sim3._exp_impl(xi), torch.linalg.matrix_exp(sim3._hat(xi)))
    assert err <= F64_TOL, err


def test_exp_against_mpmath_on_a_subset():
    # matrix_exp's own error reaches 2.4e-14 at σ = 3, θ ≈ π; 40-digit expm shows ours to be ~6e-15 there
    xi = torch.cat([sweep()[::61], edge_tangents()])
    with mpmath.workdps(40):
        ref = torch.tensor([[[float(v) for v in row] for row in mpmath.expm(mpmath.matrix(H.tolist())).tolist()]
                            for H in sim3._hat(xi)], dtype=F64)
    err = rel(sim3._exp_impl(xi), ref)
    assert err <= 1e-14, err


def test_exp_float32_within_2e_6_of_float64():
    # Relative to each element's largest entry: the block is e^σ·R, and the float32 rounding of R (an ulp or
    # two of 1 on every entry, also on the small ones) is multiplied by e^σ ≈ 20 at σ = 3.
    xi32 = sweep().float()
    err = rel_elementwise_scale(sim3._exp_impl(xi32).double(), sim3._exp_impl(xi32.double()))
    assert err <= F32_TOL, err


def test_log_round_trip_float64():
    xi = sweep()
    X = sim3._exp_impl(xi)
    w = sim3._log_impl(X)
    assert rel(sim3._exp_impl(w), X) <= F64_TOL
    at_pi = (angle(xi) - math.pi).abs() < 1e-12  # there either sign of φ is a logarithm
    assert rel(w[~at_pi], xi[~at_pi]) <= 1e-13
    assert rel(angle(w[at_pi]), angle(xi[at_pi])) <= 1e-15
    assert rel(w[at_pi][:, 6], xi[at_pi][:, 6]) <= 1e-15


def test_log_reads_the_top_rows_only():
    X = sim3._exp_impl(random_tangents(5, seed=3))
    assert torch.equal(sim3._log_impl(X), sim3._log_impl(X[..., :3, :]))


def test_log_float32_within_2e_6_of_float64():
    xi = sweep()
    X32 = sim3._exp_impl(xi.float())
    inside = angle(xi) < math.pi - 1e-3
    err = rel(sim3._log_impl(X32).double()[inside], sim3._log_impl(X32.double())[inside])
    assert err <= F32_TOL, err


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_exact_zero_gives_exact_identity(dtype):
    xi = torch.zeros(2, 7, dtype=dtype)
    eye4, eye7 = torch.eye(4, dtype=dtype), torch.eye(7, dtype=dtype)
    assert torch.equal(sim3._exp_impl(xi), eye4.expand(2, 4, 4))
    assert torch.equal(sim3._log_impl(eye4), torch.zeros(7, dtype=dtype))
    assert torch.equal(sim3._jac_right(xi), eye7.expand(2, 7, 7))
    assert torch.equal(sim3._jac_right_inv(xi), eye7.expand(2, 7, 7))


def test_pure_scale_and_pure_translation():
    # σ alone: exp = diag(e^σ, e^σ, e^σ, 1); ρ alone: exp = [[I, ρ], [0, 1]]
    xi = torch.tensor([[0, 0, 0, 0, 0, 0, 0.7], [1.0, -2.0, 0.5, 0, 0, 0, 0]], dtype=F64)
    X = sim3._exp_impl(xi)
    assert torch.allclose(X[0], torch.diag(torch.tensor([math.exp(0.7)] * 3 + [1.0], dtype=F64)), atol=0, rtol=1e-15)
    expected = torch.eye(4, dtype=F64)
    expected[:3, 3] = xi[1, :3]
    assert torch.equal(X[1], expected)


# --------------------------------------------------------------------------------------------------
# The right Jacobian
# --------------------------------------------------------------------------------------------------
def test_ad_reference_is_the_stated_matrix():
    # the ad of the module docstring, [[φ^ + σI, ρ^, −ρ], [0, φ^, 0], [0, 0, 0]], from the commutators
    xi = random_tangents(4, seed=4)
    rho, phi, sigma = xi[:, :3], xi[:, 3:6], xi[:, 6]
    eye = torch.eye(3, dtype=F64)
    expected = torch.zeros(4, 7, 7, dtype=F64)
    expected[:, :3, :3] = _c.skew3(phi) + sigma[:, None, None] * eye
    expected[:, :3, 3:6] = _c.skew3(rho)
    expected[:, :3, 6] = -rho
    expected[:, 3:6, 3:6] = _c.skew3(phi)
    assert torch.allclose(ad_reference(xi), expected, atol=1e-15, rtol=0)


def test_jac_right_against_quadrature():
    xi = sweep()
    Jr = sim3._jac_right(xi)
    ref = jac_right_quadrature(xi)
    assert rel(Jr, ref) <= F64_TOL
    Jr_inv = sim3._jac_right_inv(xi)
    assert rel(Jr_inv, torch.linalg.inv(ref)) <= F64_TOL
    eye = torch.eye(7, dtype=F64).expand_as(Jr)
    assert rel(Jr_inv @ Jr, eye) <= 1e-14
    assert rel(Jr @ Jr_inv, eye) <= 1e-14


@pytest.mark.parametrize("fn", ["_jac_right", "_jac_right_inv"])
def test_jacobians_float32_within_2e_6_of_float64(fn):
    xi32 = sweep().float()
    f = getattr(sim3, fn)
    err = rel_elementwise_scale(f(xi32).double(), f(xi32.double()))
    assert err <= F32_TOL, err


def test_jac_right_is_the_derivative_of_exp():
    # the defining property: d/dξ log(exp(ξ0)⁻¹·exp(ξ)) at ξ = ξ0 is Jr(ξ0), by autograd through exp and log
    xi = sweep()
    xi0 = torch.cat([xi[angle(xi) < math.pi - 1e-3][::25], edge_tangents()])

    def f(z, z0):
        return sim3._log_impl(torch.linalg.inv(sim3._exp_impl(z0)) @ sim3._exp_impl(z))

    J = vmap(jacrev(f))(xi0, xi0)
    assert rel(J, sim3._jac_right(xi0)) <= 1e-13


def test_jac_left_is_jac_right_of_minus_xi():
    # Jl(ξ) = Jr(−ξ) = Ad(exp ξ)·Jr(ξ), and Jl by quadrature of ∫₀¹ exp(u·ad ξ) du
    xi = sweep()[::3]
    Jl = sim3._jac_right(-xi)
    assert rel(Jl, sim3._adjoint(sim3._exp_impl(xi)) @ sim3._jac_right(xi)) <= F64_TOL
    assert rel(Jl, jac_right_quadrature(-xi)) <= F64_TOL


# --------------------------------------------------------------------------------------------------
# The algebra and the element functions
# --------------------------------------------------------------------------------------------------
def test_hat_vee_dual():
    gen = torch.Generator().manual_seed(5)
    xi = torch.randn(6, 7, generator=gen, dtype=F64)
    assert torch.equal(sim3._hat(xi), hat_reference(xi))
    assert torch.allclose(sim3._vee(sim3._hat(xi)), xi, atol=1e-15, rtol=0)
    M = torch.randn(6, 4, 4, generator=gen, dtype=F64)
    delta = torch.randn(6, 7, generator=gen, dtype=F64)
    lhs = (M * sim3._hat(delta)).sum((-1, -2))
    assert torch.allclose(lhs, (sim3._dual(M) * delta).sum(-1), atol=1e-14, rtol=0)
    # vee is the orthogonal projection's coordinates: M − hat(vee(M)) is orthogonal to the algebra
    E = sim3._hat(torch.eye(7, dtype=F64))
    resid = (M - sim3._hat(sim3._vee(M)))[:, None]
    assert (resid * E).sum((-1, -2)).abs().max() <= 1e-14


def test_log_tangent_and_cotangent():
    gen = torch.Generator().manual_seed(6)
    X = sim3._exp_impl(random_tangents(5, seed=7))
    delta = torch.randn(5, 7, generator=gen, dtype=F64)
    # on the tangent space it reads δ back
    assert torch.allclose(sim3._log_tangent(X, X @ sim3._hat(delta)), delta, atol=1e-13, rtol=0)
    # the cotangent is the adjoint, also for an ambient dX (with a last row, which neither reads)
    dX = torch.randn(5, 4, 4, generator=gen, dtype=F64)
    u = torch.randn(5, 7, generator=gen, dtype=F64)
    lhs = (sim3._log_cotangent(X, u) * dX).sum((-1, -2))
    rhs = (u * sim3._log_tangent(X, dX)).sum(-1)
    assert torch.allclose(lhs, rhs, atol=1e-13, rtol=0)
    assert torch.equal(sim3._log_cotangent(X, u)[..., 3, :], torch.zeros(5, 4, dtype=F64))
    # and it is the orthogonal projection: dX − X·hat(δ) is orthogonal to the tangent space
    tangent = X[:, None] @ sim3._hat(torch.eye(7, dtype=F64))
    resid = dX.clone()
    resid[:, 3] = 0.0
    resid = (resid - X @ sim3._hat(sim3._log_tangent(X, dX)))[:, None]
    assert (resid * tangent).sum((-1, -2)).abs().max() <= 1e-12


def test_inverse():
    X = sim3._exp_impl(sweep()[::7])
    Y = sim3._inverse(X)
    eye = torch.eye(4, dtype=F64).expand_as(X)
    assert rel(X @ Y, eye) <= 1e-13 and rel(Y @ X, eye) <= 1e-13
    assert torch.equal(sim3._inverse(X[..., :3, :]), Y)


def test_adjoint_identity():
    X = sim3._exp_impl(sweep()[::7])
    xi = random_tangents(X.shape[0], seed=8, theta_scale=2.0)
    Ad = sim3._adjoint(X)
    lhs = X @ torch.linalg.matrix_exp(sim3._hat(xi)) @ torch.linalg.inv(X)
    rhs = torch.linalg.matrix_exp(sim3._hat((Ad @ xi[..., None])[..., 0]))
    assert rel_elementwise_scale(lhs, rhs) <= 1e-12
    # Ad(exp ξ) = exp(ad ξ), with ad from the commutators
    z = sweep()[::7]
    assert rel(sim3._adjoint(sim3._exp_impl(z)), torch.linalg.matrix_exp(ad_reference(z))) <= 1e-12
    assert torch.equal(sim3._adjoint(X[..., :3, :]), Ad)


def test_check():
    X = sim3._exp_impl(sweep()[::5])
    assert sim3._check(X, 1e-9).all()
    assert sim3._check(X.float(), 1e-4).all()
    Y = X[:1].clone()
    bad = {
        "non-uniform scale": Y @ torch.diag(torch.tensor([1.0, 1.0, 1.01, 1.0], dtype=F64)),
        "reflection": Y @ torch.diag(torch.tensor([1.0, 1.0, -1.0, 1.0], dtype=F64)),
        "negative scale": Y @ torch.diag(torch.tensor([-1.0, -1.0, -1.0, 1.0], dtype=F64)),
        "zero block": torch.cat([torch.zeros(1, 4, 3, dtype=F64), Y[..., 3:]], -1),
        "shear": Y @ torch.tensor([[1, 1e-3, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=F64),
        "bottom row": Y.clone().index_fill_(-2, torch.tensor([3]), 1e-6),
        "NaN translation": Y.clone().index_fill_(-1, torch.tensor([3]), math.nan),
    }
    for key, Z in bad.items():
        assert not sim3._check(Z, 1e-9).any(), key


def test_project():
    X = sim3._exp_impl(random_tangents(6, seed=9))
    assert torch.allclose(sim3._project(X), X, atol=1e-13, rtol=0)
    gen = torch.Generator().manual_seed(10)
    M = X + 0.1 * torch.randn(6, 4, 4, generator=gen, dtype=F64)
    P = sim3._project(M)
    assert sim3._check(P, 1e-12).all()
    assert torch.equal(P[..., :3, 3], M[..., :3, 3])
    # against numpy's SVD: the polar rotation, and the scale = mean of the (det-signed) singular values
    B = M[..., :3, :3]
    R = nearest_rotation_reference(B)
    sv = torch.from_numpy(np.linalg.svd(B.numpy(), compute_uv=False))
    sv[:, 2] *= torch.sign(torch.linalg.det(B))
    assert torch.allclose(P[..., :3, :3], sv.mean(-1)[:, None, None] * R, atol=1e-13, rtol=0)
    # nearest: no element along the group's directions from P is closer to the block
    dist = (B - P[..., :3, :3]).pow(2).sum((-1, -2))
    for k in range(3, 7):  # the rotation and scale directions (ρ moves the translation only)
        for eps in (1e-4, -1e-4):
            d = torch.zeros(6, 7, dtype=F64)
            d[:, k] = eps
            Q = P @ sim3._exp_impl(d)
            assert ((B - Q[..., :3, :3]).pow(2).sum((-1, -2)) > dist).all(), k


def test_act_jacobians_against_jacrev():
    X = sim3._exp_impl(random_tangents(2, seed=11)).reshape(2, 1, 4, 4)
    p = torch.randn(3, 3, generator=torch.Generator().manual_seed(12), dtype=F64)  # broadcasts to (2, 3)
    J_X, J_p = sim3.act_jacobians(X, p)
    assert J_X.shape == (2, 3, 3, 7) and J_p.shape == (2, 3, 3, 3)
    Xb, pb = X.expand(2, 3, 4, 4).reshape(6, 4, 4), p.expand(2, 3, 3).reshape(6, 3)

    def moved(d, Xi, pi):
        return _c.rigid_act(Xi @ sim3._exp_impl(d), pi)

    ref_X = vmap(jacrev(moved))(torch.zeros(6, 7, dtype=F64), Xb, pb)
    ref_p = vmap(jacrev(lambda q, Xi: _c.rigid_act(Xi, q)))(pb, Xb)
    assert torch.allclose(J_X.reshape(6, 3, 7), ref_X, atol=1e-14, rtol=0)
    assert torch.allclose(J_p.reshape(6, 3, 3), ref_p, atol=1e-15, rtol=0)


# --------------------------------------------------------------------------------------------------
# Gradients
# --------------------------------------------------------------------------------------------------
def grad_check(fn, *xs, second=True):
    # fast mode (random projections of the Jacobian): the full 7 × 7 Jacobians' slow mode would take ~30 s here
    assert gradcheck(fn, xs, check_forward_ad=True, atol=1e-7, rtol=1e-6, fast_mode=True)
    if second:
        assert gradgradcheck(fn, xs, atol=1e-6, rtol=1e-5, fast_mode=True)


def test_gradcheck_exp_and_jacobians():
    points = torch.cat([random_tangents(2, seed=13), edge_tangents()]).requires_grad_()
    for fn in (sim3._exp_impl, sim3._jac_right, sim3._jac_right_inv):
        grad_check(fn, points)


def test_gradcheck_log_along_paths():
    # z ↦ log(X0·exp(z)) near a random element, near the identity, and near θ = π (inside the domain)
    for xi0 in (random_tangents(2, seed=14), 1e-7 * random_tangents(2, seed=15),
                edge_tangents([(math.pi - 0.2, 0.3), (math.pi - 0.2, -1e-9)])):
        X0 = sim3._exp_impl(xi0)
        z = (1e-3 * random_tangents(2, seed=16)).requires_grad_()
        grad_check(lambda z: sim3._log_impl(X0 @ sim3._exp_impl(z)), z)
    # exactly at the identity: first order only, since autograd's second derivative of SO(3)'s plain log is
    # NaN at R = I (|v| at v = 0); the log Function's closed-form backward has none (test_exp_log_functions_*)
    z0 = torch.zeros(2, 7, dtype=F64, requires_grad=True)
    grad_check(lambda z: sim3._log_impl(sim3._exp_impl(z)), z0, second=False)


def test_gradcheck_element_functions():
    gen = torch.Generator().manual_seed(17)
    X = sim3._exp_impl(random_tangents(2, seed=18)).requires_grad_()
    for fn in (sim3._adjoint, sim3._inverse):
        grad_check(fn, X, second=False)
    p = torch.randn(2, 3, generator=gen, dtype=F64, requires_grad=True)
    grad_check(sim3._act_jacobian, X, p, second=False)
    M = (X.detach() + 0.05 * torch.randn(2, 4, 4, generator=gen, dtype=F64)).requires_grad_()
    grad_check(sim3._project, M, second=False)


# the exp and log Functions the base will build from these maths (Function names are unique: built once, here)
_MAPS = _c.exp_log_functions("Sim3Test", sim3._exp_impl, sim3._log_impl, sim3._hat, sim3._dual, sim3._log_tangent,
                             sim3._log_cotangent, sim3._jac_right, sim3._jac_right_inv, read=_c.rigid_top)[:2]


def maps():
    return _MAPS


def test_exp_log_functions_gradcheck():
    exp_fn, log_fn = maps()
    points = torch.cat([random_tangents(2, seed=19), edge_tangents()]).requires_grad_()
    grad_check(exp_fn, points)
    X0 = sim3._exp_impl(random_tangents(2, seed=20))
    z = (0.1 * random_tangents(2, seed=21)).requires_grad_()
    grad_check(lambda z: log_fn(X0 @ exp_fn(z)), z)
    z0 = torch.zeros(2, 7, dtype=F64, requires_grad=True)
    grad_check(lambda z: log_fn(exp_fn(z)), z0)


def test_exp_function_backward_is_autograd_through_exp():
    exp_fn, _ = maps()
    xi = sweep().requires_grad_()
    G = torch.randn(xi.shape[0], 4, 4, generator=torch.Generator().manual_seed(22), dtype=F64)
    (ours,) = torch.autograd.grad((exp_fn(xi) * G).sum(), xi)
    (ref,) = torch.autograd.grad((sim3._exp_impl(xi) * G).sum(), xi)
    assert rel(ours, ref) <= 1e-12
    # forward mode: X·hat(Jr·dξ) against the jvp of autograd through _exp_impl
    dxi = torch.randn(xi.shape, generator=torch.Generator().manual_seed(23), dtype=F64)
    _, jvp_ours = torch.func.jvp(exp_fn, (xi.detach(),), (dxi,))
    _, jvp_ref = torch.func.jvp(sim3._exp_impl, (xi.detach(),), (dxi,))
    assert rel(jvp_ours, jvp_ref) <= 1e-12


def test_log_function_gradient_is_tangent_and_matches_jr_inverse():
    _, log_fn = maps()
    xi = sweep()
    xi = xi[angle(xi) < math.pi - 1e-3][::5]
    X = sim3._exp_impl(xi).requires_grad_()
    u = torch.randn(xi.shape, generator=torch.Generator().manual_seed(24), dtype=F64)
    (G,) = torch.autograd.grad((log_fn(X) * u).sum(), X)
    (G_auto,) = torch.autograd.grad((sim3._log_impl(X) * u).sum(), X)
    tangent = X.detach()[:, None] @ sim3._hat(torch.eye(7, dtype=F64))  # X·hat(e_k)
    pair = (G[:, None] * tangent).sum((-1, -2))
    expected = (u[:, None, :] * sim3._jac_right_inv(xi).mT).sum(-1)  # u·Jr⁻¹·e_k
    assert rel(pair, expected) <= 1e-12
    assert rel(pair, (G_auto[:, None] * tangent).sum((-1, -2))) <= 1e-12
    assert torch.equal(G[:, 3], torch.zeros_like(G[:, 3]))


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_no_nan_in_values_or_gradients_on_the_sweep(dtype):
    # exp, Jr, Jr⁻¹ and Ad by autograd through the plain functions, the log as the base wires it (the Function)
    exp_fn, log_fn = maps()
    xi = sweep().to(dtype).requires_grad_()
    X = sim3._exp_impl(xi)
    outs = {"exp": X, "exp Function": exp_fn(xi), "log": log_fn(X), "log∘exp Functions": log_fn(exp_fn(xi)),
            "jac_right": sim3._jac_right(xi), "jac_right_inv": sim3._jac_right_inv(xi), "adjoint": sim3._adjoint(X)}
    for key, out in outs.items():
        assert torch.isfinite(out).all(), key
        (grad,) = torch.autograd.grad(out.sum() + (out * out).sum(), xi, create_graph=True)
        assert torch.isfinite(grad).all(), key
        (gg,) = torch.autograd.grad(grad.pow(2).sum(), xi, retain_graph=True)
        assert torch.isfinite(gg).all(), key


def test_non_finite_tangent_gives_nan_everywhere_in_the_jacobians():
    xi = random_tangents(3, seed=25)
    xi[1, 0] = math.nan
    for fn in (sim3._jac_right, sim3._jac_right_inv):
        J = fn(xi)
        assert torch.isnan(J[1]).all() and torch.isfinite(J[[0, 2]]).all()
    X = sim3._exp_impl(random_tangents(3, seed=26))
    X[1, 2, 3] = math.inf
    Ad = sim3._adjoint(X)
    assert torch.isnan(Ad[1]).all() and torch.isfinite(Ad[[0, 2]]).all()
