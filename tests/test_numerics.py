"""The project's accuracy targets (README, "Numerics") over the angle sweep, and the NaN/Inf sweep."""

import math

import pytest
import torch

import torchlie as tl
from helpers import each_group, has_scale, is_homogeneous, name, point_dim
from sweep import errors_float32, errors_float64, sweep_tangents

pytestmark = pytest.mark.both_backends

F64_TOL = 1e-13  # worst measured 8.8e-15 (benchmarks/accuracy.py); a wrong series term shows at ~1e-11
F32_TOL = 2e-6
# Sim(3)'s float32 gradient of Jr⁻¹ (per element, tests/sweep.py): its vjp sums terms scaled by e^σ (2.0e-6 at σ = 2),
# and just above the series switch σ² + θ² = 1 the closed forms lose more (2.3e-6 here at σ = 0.3, θ = 0.99; ~4e-6
# at worst: test_sim3_float32_jacobian_gradients_regression_lose_accuracy_just_above_the_series_switch, a strict xfail)
F32_TOL_SIM3 = {"jac_right_inv grad": 3e-6}


@each_group()
def test_float64_against_independent_references(g):
    err = errors_float64(g)
    bad = {k: v for k, v in err.items() if not v <= F64_TOL}
    assert not bad, bad


@each_group()
def test_float32_within_2e_6_of_float64(g):
    err = errors_float32(g)
    tol = F32_TOL_SIM3 if has_scale(g) else {}
    bad = {k: v for k, v in err.items() if not v <= tol.get(k, F32_TOL)}
    assert not bad, bad


def _vjp_float32_error(fn, xi, cot):
    """Per batch element, max |vjp in float32 − vjp in float64| / max(1, max |vjp in float64|), on the same inputs."""
    from sweep import rel_element

    def vjp(x, c):
        x = x.detach().requires_grad_()
        (gx,) = torch.autograd.grad((fn(x) * c).sum(), x)
        return gx

    xi = xi.float()
    return rel_element(vjp(xi, cot.float()).double(), vjp(xi.double(), cot.float().double()))


@pytest.mark.xfail(raises=AssertionError, strict=True, reason=(
    "torchlie.sim3, float32: the closed forms of W's coefficients' derivatives (sim3._w_coefs), differentiated "
    "once more for the gradients of Jr and Jr⁻¹, lose up to ~4e-6 just above the series switch σ² + θ² = 1 "
    "(~1.4e-6 just below it; ~1.5e-6 above it with float32's switch moved to 2): the switch is too low for the "
    "second derivatives"))
def test_sim3_float32_jacobian_gradients_regression_lose_accuracy_just_above_the_series_switch():
    gen = torch.Generator().manual_seed(0)
    n = 2000
    for theta, sigma in ((0.5, 0.87), (0.99, 0.3)):  # ζ = σ² + θ² = 1.007, 1.070
        axis = torch.randn(n, 3, generator=gen, dtype=torch.float64)
        rho = torch.randn(n, 3, generator=gen, dtype=torch.float64)
        xi = torch.cat([rho, axis / axis.norm(dim=-1, keepdim=True) * theta,
                        torch.full((n, 1), sigma, dtype=torch.float64)], -1)
        cot = torch.randn(n, 7, 7, generator=gen, dtype=torch.float64)
        for fn in (tl.sim3.jac_right, tl.sim3.jac_right_inv):
            err = _vjp_float32_error(fn, xi, cot)
            assert err <= F32_TOL, (theta, sigma, fn.__name__, err)


def _finite(t):
    return bool(torch.isfinite(t).all())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@each_group()
def test_no_nan_or_inf_in_values_or_gradients_on_the_sweep(g, dtype):
    xi = sweep_tangents(g).to(dtype).requires_grad_()
    X = g.exp(xi)
    outs = {
        "exp": X,
        "log": g.log(X),
        "jac_right": g.jac_right(xi),
        "jac_left": g.jac_left(xi),
        "jac_right_inv": g.jac_right_inv(xi),
        "jac_left_inv": g.jac_left_inv(xi),
        "adjoint": g.adjoint(X),
        "minus": g.minus(X, g.identity(dtype=dtype)),
        "interpolate": g.interpolate(g.identity(dtype=dtype), X, 0.3),
    }
    if name(g) == "so3":
        outs["to_quaternion"] = g.to_quaternion(X)
        outs["from_quaternion"] = g.from_quaternion(outs["to_quaternion"])
    for key, out in outs.items():
        assert _finite(out), key
        (grad,) = torch.autograd.grad(out.sum() + (out * out).sum(), xi, create_graph=True)
        assert _finite(grad), key
        (gg,) = torch.autograd.grad(grad.pow(2).sum(), xi, retain_graph=True)
        assert _finite(gg), key


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@each_group()
def test_exact_zero_gives_exact_identity_and_exact_gradients(g, dtype):
    xi = torch.zeros(g.DOF, dtype=dtype, requires_grad=True)
    X = g.exp(xi)
    assert torch.equal(X, g.identity(dtype=dtype))
    assert torch.equal(g.log(X), torch.zeros(g.DOF, dtype=dtype))
    # d exp at 0 is hat: the gradient of ⟨C, exp(ξ)⟩ is dual(C)
    C = torch.randn(g.MATRIX_SHAPE, dtype=dtype)
    (grad,) = torch.autograd.grad((X * C).sum(), xi)
    expected = torch.stack([(g.hat(e) * C).sum() for e in torch.eye(g.DOF, dtype=dtype)])
    assert torch.allclose(grad, expected, atol=1e-6 if dtype == torch.float32 else 1e-15)
    eye = torch.eye(g.DOF, dtype=dtype)
    for f in ("jac_right", "jac_left", "jac_right_inv", "jac_left_inv"):
        assert torch.equal(getattr(g, f)(xi.detach()), eye), f


def test_so3_log_at_pi_about_each_axis():
    for axis in torch.eye(3, dtype=torch.float64):
        for sign in (1.0, -1.0):
            R = tl.so3.exp(sign * math.pi * axis)
            w = tl.so3.log(R)
            assert abs(w.norm().item() - math.pi) < 1e-15
            assert torch.allclose(w.abs(), math.pi * axis, atol=1e-15)
            assert torch.allclose(tl.so3.exp(w), R, atol=1e-15)


def test_so3_log_at_pi_regression_generic_branch_divides_by_sin():
    # the skew-part formula (docs/theory.md eq. 10) divides vee(R − Rᵀ) by 2 sin θ; at θ = π − 1e-9 it keeps
    # only ~6 significant digits, so the log must take the near-π branch (eq. 11) there
    w = torch.tensor([1.0, 2.0, 2.0], dtype=torch.float64) / 3.0 * (math.pi - 1e-9)
    assert (tl.so3.log(tl.so3.exp(w)) - w).abs().max() < 1e-14


def test_so3_log_formula_differentiates_to_jr_inverse_at_every_angle():
    # SE(3)'s and Sim(3)'s logs call the SO(3) formula, and their tests differentiate it by autograd: its
    # branches must give the exact derivative d log(R0·exp(δ))/dδ = Jr(ω0)⁻¹ where selected and stay finite
    # where not (at R0 = I the near-π column is 0, at θ = 0 the generic ratio is 0/0)
    from torchlie import so3

    gen = torch.Generator().manual_seed(3)
    n = torch.nn.functional.normalize(torch.randn(3, dtype=torch.float64, generator=gen), dim=0)
    for theta in (0.0, 1e-12, 0.3, 2.0, 2 * math.pi / 3 - 1e-9, 2 * math.pi / 3 + 1e-9, 3.0, math.pi - 1e-6):
        w0 = theta * n
        R0 = so3._exp_impl(w0)
        J = torch.autograd.functional.jacobian(lambda d: so3._log_impl(R0 @ so3._exp_impl(d)),
                                               torch.zeros(3, dtype=torch.float64))
        assert torch.isfinite(J).all(), theta
        assert (J - tl.so3.jac_right_inv(w0)).abs().max() < 1e-9, theta


def test_so3_log_regression_float32_angle_whose_sin_squared_underflows():
    # at θ = 1e-30 in float32, |v|² = (2 sin θ)² underflows to 0: the ratio θ/(2 sin θ) must take its limit ½
    # there (a ratio of 0 returned ω = 0)
    w = torch.tensor([1e-30, -2e-30, 2e-30], dtype=torch.float32)
    for backend in ("python", "cpp"):
        with tl.use_backend(backend):
            got = tl.so3.log(tl.so3.exp(w))
        assert ((got - w).abs() <= 1e-6 * w.abs()).all(), (backend, got)


def test_exp_of_large_angles_and_log_principal_value():
    w = torch.tensor([0.0, 0.0, 2 * math.pi + 0.5], dtype=torch.float64)
    R = tl.so3.exp(w)
    assert torch.allclose(R, torch.linalg.matrix_exp(tl.so3.hat(w)), atol=1e-13)
    assert torch.allclose(tl.so3.log(R), torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64), atol=1e-13)
    th = torch.tensor([3 * math.pi / 2], dtype=torch.float64)
    assert torch.allclose(tl.so2.log(tl.so2.exp(th)), th - 2 * math.pi, atol=1e-14)


@each_group()
def test_nan_and_inf_propagate_elementwise(g):
    xi = torch.randn(4, g.DOF, dtype=torch.float64)
    xi[1, 0] = float("nan")
    xi[2, -1] = float("inf")
    X = g.exp(xi)
    assert torch.isfinite(X[0]).all() and torch.isfinite(X[3]).all()
    assert torch.isnan(X[1]).any()
    assert not torch.isfinite(X[2]).all()
    good = g.exp(torch.randn(4, g.DOF, dtype=torch.float64))
    good[1, 0, 0] = float("nan")
    w = g.log(good)
    assert torch.isfinite(w[[0, 2, 3]]).all() and torch.isnan(w[1]).any()
    J = g.jac_right(xi)
    assert torch.isfinite(J[0]).all() and torch.isfinite(J[3]).all()


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
@each_group()
def test_half_precision_computed_in_float32(g, dtype):
    # values as accurate as the dtype holds: within one unit of its precision of the float64 result on the
    # same (half-representable) inputs, i.e. computed in float32 and rounded once
    gen = torch.Generator().manual_seed(5)
    xi = torch.randn(10, g.DOF, generator=gen).to(dtype)
    X = g.exp(xi)
    Y = g.exp(torch.randn(10, g.DOF, generator=gen).to(dtype))
    k = point_dim(g)
    p = torch.randn(10, k, generator=gen).to(dtype)
    eps = torch.finfo(dtype).eps
    for fn, args in (
        (g.exp, (xi,)), (g.log, (X,)), (g.jac_right, (xi,)), (g.jac_left_inv, (xi,)), (g.compose, (X, Y)),
        (g.inverse, (X,)), (g.act, (X, p)), (g.adjoint, (X,)), (g.minus, (Y, X)), (g.plus, (X, xi)),
    ):
        out = fn(*args)
        assert out.dtype == dtype, fn.__name__
        ref = fn(*[a.double() for a in args])
        err = ((out.double() - ref).abs() / ref.abs().clamp_min(1.0)).max()
        assert err <= eps, (fn.__name__, float(err))


# regression: check's tolerance was float32's for float16/bfloat16, so it rejected their own (correctly rounded)
# outputs and set_checks(True) made log and compose raise on them
@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
@each_group()
def test_half_precision_regression_check_tolerance_rejected_valid_outputs(g, dtype):
    X = g.exp(torch.randn(200, g.DOF).to(dtype))
    assert g.check(X).all()
    tl.set_checks(True)
    try:
        assert g.log(X).dtype == dtype
        assert g.compose(X, X).dtype == dtype
    finally:
        tl.set_checks(False)


# regression: compose and act multiplied float16/bfloat16 matrices in their own dtype instead of computing in
# float32 and rounding once
@each_group()
def test_half_precision_regression_compose_and_act_computed_in_half(g):
    X = g.rand(50, dtype=torch.float64)
    Xh = X.half()
    assert torch.equal(g.compose(Xh, Xh), g.compose(Xh.float(), Xh.float()).half())
    k = point_dim(g)
    p = torch.randn(50, k).half()
    assert torch.equal(g.act(Xh, p), g.act(Xh.float(), p.float()).half())


def _with_singular_values(n, sigmas, det_sign, seed):
    """Random U·diag(σ)·Vᵀ with det of sign det_sign, U, V Haar (via QR)."""
    gen = torch.Generator().manual_seed(seed)
    U, _ = torch.linalg.qr(torch.randn(n, n, generator=gen, dtype=torch.float64))
    V, _ = torch.linalg.qr(torch.randn(n, n, generator=gen, dtype=torch.float64))
    if torch.linalg.det(U) < 0:
        U[:, 0] = -U[:, 0]
    if torch.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    s = torch.tensor(sigmas, dtype=torch.float64)
    if det_sign < 0:
        s[-1] = -s[-1]  # det M < 0: the smallest singular value carries the sign
    return U @ torch.diag(s) @ V.T


# (singular values, sign of det): random, near-singular, repeated; det < 0 only where the nearest rotation is
# unique (σ_{n-1} > σ_n)
_PROJECT_CASES_3 = [
    ((3.0, 2.0, 1.0), 1), ((3.0, 2.0, 1.0), -1), ((1.5, 1.0, 1e-9), 1), ((1.5, 1.0, 1e-9), -1),
    ((1.0, 1.0, 1e-12), 1), ((2.0, 2.0, 1.0), 1), ((2.0, 2.0, 1.0), -1), ((2.0, 1.0, 1.0), 1),
    ((1.0, 1.0, 1.0), 1), ((4.0, 1e-3, 1e-6), -1),
]
_PROJECT_CASES_2 = [((3.0, 1.0), 1), ((3.0, 1.0), -1), ((1.0, 1e-9), -1), ((2.0, 2.0), 1), ((1.0, 1e-12), 1)]


@each_group()
def test_project_matches_an_svd_with_determinant_fix_reference(g):
    from helpers import nearest_rotation_reference

    n = point_dim(g)
    cases = _PROJECT_CASES_3 if n == 3 else _PROJECT_CASES_2
    rot = torch.stack([_with_singular_values(n, s, d, seed=k) for k, (s, d) in enumerate(cases)])
    gen = torch.Generator().manual_seed(7)
    rot = torch.cat([rot, torch.randn(200, n, n, generator=gen, dtype=torch.float64)])  # both det signs
    ref = nearest_rotation_reference(rot)
    if has_scale(g):  # the nearest s·R: R the nearest rotation, s = tr(RᵀB)/3 (the mean det-signed singular value)
        ref = ref * ((ref * rot).sum((-1, -2)) / n)[:, None, None]
    if not is_homogeneous(g):
        P = g.project(rot)
    else:
        M = torch.zeros(rot.shape[0], n + 1, n + 1, dtype=torch.float64)
        M[:, :n, :n] = rot
        M[:, :n, n] = torch.randn(rot.shape[0], n, generator=gen, dtype=torch.float64)
        M[:, n] = torch.randn(rot.shape[0], n + 1, generator=gen, dtype=torch.float64)  # ignored
        P = g.project(M)
        assert torch.equal(P[:, :n, n], M[:, :n, n])
        assert torch.equal(P[:, n], torch.eye(n + 1, dtype=torch.float64)[n].expand(rot.shape[0], n + 1))
        P = P[:, :n, :n]
    assert (P - ref).abs().max() <= 1e-12, (P - ref).abs().amax((-1, -2))


def test_project_gradient_matches_autograd_through_an_svd_reference():
    # with distinct singular values SVD's own backward is exact: an independent derivative of the polar factor
    def reference(M):
        U, _, Vh = torch.linalg.svd(M)
        d = torch.linalg.det(U @ Vh).detach()
        D = torch.stack([torch.ones_like(d), torch.ones_like(d), d], -1)
        return (U * D[..., None, :]) @ Vh

    M = torch.stack([_with_singular_values(3, s, d, seed=k) for k, (s, d) in
                     enumerate([((3.0, 2.0, 1.0), 1), ((3.0, 2.0, 1.0), -1), ((5.0, 0.5, 0.1), 1)])])
    J = torch.func.jacrev(tl.so3.project)(M)
    J_ref = torch.func.jacrev(reference)(M)
    assert (J - J_ref).abs().max() < 1e-10
