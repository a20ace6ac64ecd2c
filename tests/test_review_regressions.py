"""Regression tests for problems found in review (each named after the problem it pins)."""

import pytest
import torch

import torchlie as tl
from helpers import each_group, name


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
@each_group()
def test_half_precision_outputs_pass_check_and_set_checks(g, dtype):
    X = g.exp(torch.randn(200, g.DOF).to(dtype))
    assert g.check(X).all()
    tl.set_checks(True)
    try:
        assert g.log(X).dtype == dtype
        assert g.compose(X, X).dtype == dtype
    finally:
        tl.set_checks(False)


@each_group()
def test_compose_and_act_compute_half_in_float32(g):
    X = g.rand(50, dtype=torch.float64)
    Xh = X.half()
    assert torch.equal(g.compose(Xh, Xh), g.compose(Xh.float(), Xh.float()).half())
    k = g.MATRIX_SHAPE[0] - (1 if name(g).startswith("se") else 0)
    p = torch.randn(50, k).half()
    assert torch.equal(g.act(Xh, p), g.act(Xh.float(), p.float()).half())


@each_group()
def test_mixed_dtypes_raise_type_error_naming_the_function(g):
    X = g.rand(2, dtype=torch.float64)
    with pytest.raises(TypeError, match=rf"torchlie\.{name(g)}\.compose: inputs must have one dtype"):
        g.compose(X, X.float())


def test_se3_check_rejects_nan_translation():
    T = tl.se3.rand(2, dtype=torch.float64)
    T[0, 0, 3] = float("nan")
    assert tl.se3.check(T).tolist() == [False, True]


def test_identity_rejects_integer_dtype():
    with pytest.raises(TypeError, match="floating dtype"):
        tl.se3.identity(2, dtype=torch.int64)


def test_project_with_nan_gives_nan_only_there():
    M = torch.randn(3, 3, 3, dtype=torch.float64)
    M[1, 0, 0] = float("nan")
    P = tl.so3.project(M)
    assert torch.isnan(P[1]).all() and tl.so3.check(P[[0, 2]]).all()


def test_project_gradient_nan_only_where_nearest_rotation_is_not_unique():
    M = torch.randn(4, 3, 3, dtype=torch.float64)
    M[2] = torch.diag(torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))  # rank 1
    x = M.clone().requires_grad_()
    (g,) = torch.autograd.grad(tl.so3.project(x).pow(2).sum() + tl.so3.project(x)[..., 0, 1].sum(), x)
    assert torch.isnan(g[2]).all() and torch.isfinite(g[[0, 1, 3]]).all()


def test_zero_quaternion_maps_to_identity_with_finite_gradient():
    q = torch.zeros(2, 4, dtype=torch.float64, requires_grad=True)
    R = tl.so3.from_quaternion(q)
    assert torch.equal(R.detach(), torch.eye(3, dtype=torch.float64).expand(2, 3, 3))
    (g,) = torch.autograd.grad(R.sum(), q)
    assert torch.isfinite(g).all()


def test_losses_and_pose_error_name_themselves_on_bad_broadcast():
    R = tl.so3.rand(2, dtype=torch.float64)
    R3 = tl.so3.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.chordal_loss: batch shapes"):
        tl.nn.chordal_loss(R, R3)
    T, T3 = tl.se3.rand(2, dtype=torch.float64), tl.se3.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.kinematics\.pose_error: batch shapes"):
        tl.kinematics.pose_error(T, T3)
    with pytest.raises(ValueError, match=r"so3\.project: M must have shape \(\.\.\., 3, 3\), got \(\)"):
        tl.nn.SO3FromMatrix()(torch.tensor(1.0, dtype=torch.float64))
