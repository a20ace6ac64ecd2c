"""Bad input: clear errors naming the function, the expected and the received shape; set_checks."""

import pytest
import torch

import torchlie as tl
from helpers import each_group, name, point_dim

pytestmark = pytest.mark.both_backends


@each_group()
def test_wrong_trailing_shape(g):
    n = name(g)
    bad = torch.zeros(4, g.DOF + 1, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"torchlie\.{n}\.exp: xi|torchlie\.{n}\.exp: omega|torchlie\.{n}\.exp: theta"):
        g.exp(bad)
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., \d+\), got \(4, \d+\)"):
        g.jac_right(bad)
    m = g.MATRIX_SHAPE[0]
    with pytest.raises(ValueError, match=rf"torchlie\.{n}\.log: .* must have shape \(\.\.\., {m}, {m}\), got \(2, {m + 1}, {m + 1}\)"):
        g.log(torch.zeros(2, m + 1, m + 1, dtype=torch.float64))
    with pytest.raises(ValueError, match=rf"{n}\.log"):
        g.log(torch.zeros(m, dtype=torch.float64))
    with pytest.raises(ValueError, match=rf"{n}\.act: p"):
        g.act(g.identity(dtype=torch.float64), torch.zeros(5, dtype=torch.float64))


@pytest.mark.parametrize("dtype", [torch.int64, torch.bool, torch.complex64])
@each_group()
def test_bad_dtype(g, dtype):
    with pytest.raises(TypeError, match=rf"torchlie\.{name(g)}\.exp: .* real floating dtype .* got {dtype}"):
        g.exp(torch.zeros(3, g.DOF, dtype=dtype))
    m = g.MATRIX_SHAPE[0]
    with pytest.raises(TypeError, match=rf"{name(g)}\.log"):
        g.log(torch.zeros(m, m, dtype=dtype))


@each_group()
def test_not_a_tensor(g):
    with pytest.raises(TypeError, match="must be a torch.Tensor, got list"):
        g.exp([0.0] * g.DOF)


@each_group()
def test_non_broadcastable_batches(g):
    X = g.rand(3, dtype=torch.float64)
    Y = g.rand(4, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.compose: batch shapes \(3,\), \(4,\) do not broadcast"):
        g.compose(X, Y)
    k = point_dim(g)
    with pytest.raises(ValueError, match=rf"{name(g)}\.act: batch shapes"):
        g.act(X, torch.zeros(4, k, dtype=torch.float64))


# regression: inputs of two dtypes reached torch's matmul, whose error did not name the torchlie function
@each_group()
def test_mixed_dtypes_regression_error_did_not_name_the_function(g):
    X = g.rand(2, dtype=torch.float64)
    with pytest.raises(TypeError, match=rf"torchlie\.{name(g)}\.compose: inputs must have one dtype"):
        g.compose(X, X.float())


@each_group()
def test_set_checks_validates_group_elements(g):
    X = g.rand(3, dtype=torch.float64)
    bad = X.clone()
    bad[1] *= 2.0
    assert not tl.get_checks()
    g.log(bad)  # off by default: no data-dependent check
    tl.set_checks(True)
    try:
        assert tl.get_checks()
        with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.log: R? ?.*is not .*flat batch indices \[1\]"):
            g.log(bad)
        with pytest.raises(ValueError, match=r"compose"):
            g.compose(X, bad)
        g.log(X)  # valid input passes
    finally:
        tl.set_checks(False)


@pytest.mark.parametrize("fn_name, call, arg", [
    ("geodesic_loss", lambda bad, R: tl.nn.geodesic_loss(bad, R), "R_pred"),
    ("geodesic_loss", lambda bad, R: tl.nn.geodesic_loss(R, bad, "none"), "R_true"),
    ("chordal_loss", lambda bad, R: tl.nn.chordal_loss(bad, R, "sum"), "R_pred"),
    ("rotation_angle", lambda bad, R: tl.nn.rotation_angle(bad), "R"),
])
def test_set_checks_validates_the_rotations_of_the_nn_losses(fn_name, call, arg):
    """The nn functions that take rotations check them as the group functions do (the direct path steps aside
    under set_checks), float16 included; off by default."""
    R = tl.so3.rand(3, dtype=torch.float64)
    bad = R.clone()
    bad[1] *= 2.0
    call(bad, R)
    tl.set_checks(True)
    try:
        for dtype in (torch.float64, torch.float32, torch.float16):
            with pytest.raises(ValueError, match=rf"torchlie\.nn\.{fn_name}: {arg} is not a rotation matrix "
                                                 r"\(flat batch indices \[1\]\)"):
                call(bad.to(dtype), R.to(dtype))
        assert torch.equal(call(R, R), call(R.clone(), R.clone()))  # valid input passes
    finally:
        tl.set_checks(False)


# --------------------------------------------------------------------------------------------------
# devices, meta tensors, constructors' dtypes, interpolate's t
# --------------------------------------------------------------------------------------------------
def _pairs(g):
    """(name, function, first argument, second argument) of every two-input function."""
    X = g.rand(3, dtype=torch.float64)
    xi = torch.zeros(3, g.DOF, dtype=torch.float64)
    p = torch.zeros(3, point_dim(g), dtype=torch.float64)
    return [("compose", g.compose, X, X), ("act", g.act, X, p), ("plus", g.plus, X, xi),
            ("minus", g.minus, X, X), ("interpolate", lambda a, b: g.interpolate(a, b, 0.5), X, X)]


@each_group()
def test_inputs_on_different_devices_raise_naming_the_devices(g):
    for fn_name, fn, a, b in _pairs(g):
        for x, y in ((a.to("meta"), b), (a, b.to("meta"))):
            with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.{fn_name}: .*(meta and cpu|cpu and meta)"):
                fn(x, y)
    X = g.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"{name(g)}\.interpolate: t is on meta"):
        g.interpolate(X, X, torch.rand(3, dtype=torch.float64, device="meta"))


@pytest.mark.parametrize("checks", [False, True])
@each_group()
def test_meta_tensors_propagate_shapes(g, checks):
    m = g.MATRIX_SHAPE[0]
    X = torch.empty(5, 2, m, m, dtype=torch.float64, device="meta")
    xi = torch.empty(5, 2, g.DOF, dtype=torch.float64, device="meta")
    was = tl.get_checks()
    tl.set_checks(checks)  # the membership check reads data: skipped on meta tensors
    try:
        assert g.exp(xi).shape == X.shape and g.exp(xi).device.type == "meta"
        assert g.log(X).shape == xi.shape
        assert g.compose(X, X).shape == X.shape and g.inverse(X).shape == X.shape
        assert g.minus(X, X).shape == xi.shape and g.plus(X, xi).shape == X.shape
        assert g.interpolate(X, X, 0.3).shape == X.shape
        assert g.jac_right(xi).shape == (5, 2, g.DOF, g.DOF) and g.adjoint(X).shape == (5, 2, g.DOF, g.DOF)
        assert g.hat(xi).shape == X.shape and g.vee(g.hat(xi)).shape == xi.shape
        assert g.check(X).shape == (5, 2)
    finally:
        tl.set_checks(was)


@pytest.mark.parametrize("dtype", [torch.complex64, torch.int64, torch.bool])
@each_group()
def test_constructors_reject_non_real_float_dtypes(g, dtype):
    for ctor in ("rand", "identity"):
        with pytest.raises(TypeError, match=rf"torchlie\.{name(g)}\.{ctor}: dtype must be a real floating dtype"):
            getattr(g, ctor)(2, dtype=dtype)


# regression: identity built an integer "identity matrix" for an integer dtype instead of raising
def test_identity_regression_integer_dtype_accepted():
    with pytest.raises(TypeError, match="floating dtype"):
        tl.se3.identity(2, dtype=torch.int64)


@each_group()
def test_interpolate_t_must_broadcast_with_the_batch(g):
    X1, X2 = g.rand(4, dtype=torch.float64), g.rand(4, dtype=torch.float64)
    with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.interpolate: batch shapes \(4,\), \(3,\) do not broadcast"):
        g.interpolate(X1, X2, torch.rand(3, dtype=torch.float64))
    # t broadcasts like any torch operand: (4, 1) against a batch (4,) gives 4 × 4 points (documented)
    assert g.interpolate(X1, X2, torch.rand(4, 1, dtype=torch.float64)).shape == (4, 4) + g.MATRIX_SHAPE
    with pytest.raises(TypeError, match=r"interpolate: t must be a float or a tensor, got str"):
        g.interpolate(X1, X2, "0.5")
    t = torch.rand(4, dtype=torch.float64)
    assert torch.allclose(g.interpolate(X1, X2, t)[2], g.interpolate(X1[2], X2[2], float(t[2])), atol=1e-12)
    # unbatched ends: t of any shape gives points along the one geodesic
    path = g.interpolate(X1[0], X2[0], torch.linspace(0, 1, 5, dtype=torch.float64))
    assert path.shape == (5,) + g.MATRIX_SHAPE
    assert torch.allclose(path[0], X1[0], atol=1e-12) and torch.allclose(path[-1], X2[0], atol=1e-12)


def test_losses_name_themselves_for_wrong_shapes():
    q = torch.randn(4, 4, dtype=torch.float64)  # quaternions are not rotation matrices
    R = tl.so3.rand(4, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.geodesic_loss: R_pred must have shape \(\.\.\., 3, 3\), got \(4, 4\)"):
        tl.nn.geodesic_loss(q, R)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.rotation_angle: R must have shape"):
        tl.nn.rotation_angle(q)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.se3_loss: T_true must have shape \(\.\.\., 4, 4\)"):
        tl.nn.se3_loss(tl.se3.rand(4), R)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.geodesic_loss: inputs must be on one device"):
        tl.nn.geodesic_loss(R, R.to("meta"))
    assert torch.isnan(tl.nn.rotation_angle(torch.full((3, 3), float("nan"), dtype=torch.float64)))


# regression: chordal_loss and pose_error let torch's broadcast error through (naming neither function), and
# SO3FromMatrix indexed the shape of a 0-d input before so3.project could name the expected shape
def test_losses_and_pose_error_regression_bad_broadcast_errors_unnamed():
    R = tl.so3.rand(2, dtype=torch.float64)
    R3 = tl.so3.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.chordal_loss: batch shapes"):
        tl.nn.chordal_loss(R, R3)
    T, T3 = tl.se3.rand(2, dtype=torch.float64), tl.se3.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.kinematics\.pose_error: batch shapes"):
        tl.kinematics.pose_error(T, T3)
    with pytest.raises(ValueError, match=r"so3\.project: M must have shape \(\.\.\., 3, 3\), got \(\)"):
        tl.nn.SO3FromMatrix()(torch.tensor(1.0, dtype=torch.float64))


# --------------------------------------------------------------------------------------------------
# torchlie.linalg: empty matrices and non-finite elements
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fn", ["expm", "logm", "logm_series"])
def test_linalg_empty_matrices_and_non_finite_elements(fn):
    f = getattr(tl.linalg, fn)
    for shape in ((0, 0), (3, 0, 0)):
        out = f(torch.zeros(shape, dtype=torch.float64))
        assert out.shape == shape
    A = torch.eye(3, dtype=torch.float64).repeat(3, 1, 1) * 1.1
    A[:, 0, 1] = 0.05
    ref = f(A)
    for value in (float("nan"), float("inf")):
        B = A.clone().requires_grad_()
        with torch.no_grad():
            B[1, 2, 0] = value
        out = f(B)
        assert torch.isnan(out[1]).all() and torch.equal(out[[0, 2]], ref[[0, 2]])
        (grad,) = torch.autograd.grad((out * torch.linspace(0.5, 1.5, 9, dtype=torch.float64).reshape(3, 3)).sum(), B)
        assert torch.isnan(grad[1]).all() and torch.isfinite(grad[[0, 2]]).all()
    with pytest.raises(TypeError, match=rf"torchlie\.linalg\.{fn}: A must be a torch.Tensor, got list"):
        f([[1.0]])


def test_logm_series_needs_at_least_one_term():
    A = torch.eye(3, dtype=torch.float64) * 1.1
    for terms in (0, -3):
        with pytest.raises(ValueError, match=rf"torchlie\.linalg\.logm_series: terms must be ≥ 1, got {terms}"):
            tl.linalg.logm_series(A, terms=terms)
    with pytest.raises(ValueError, match=r"logm_series: the power series .* converges only for ‖A − I‖ < 1"):
        tl.linalg.logm_series(torch.eye(3, dtype=torch.float64) * 3.0)
