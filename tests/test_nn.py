"""torchlie.nn: layers and losses — shapes, gradcheck, compile, edge cases (identical, 180° apart)."""

import math

import pytest
import torch
from torch.autograd import gradcheck, gradgradcheck

import torchlie as tl
from helpers import nearest_rotation_reference
from scipy.spatial.transform import Rotation
from torchlie import nn as tnn

pytestmark = pytest.mark.both_backends


def test_exp_layers_shapes_and_values():
    for layer, g in ((tnn.SO2Exp(), tl.so2), (tnn.SO3Exp(), tl.so3), (tnn.SE2Exp(), tl.se2), (tnn.SE3Exp(), tl.se3)):
        x = torch.randn(2, 5, g.DOF, dtype=torch.float64)
        assert torch.allclose(layer(x), torch.linalg.matrix_exp(g.hat(x)), atol=1e-13, rtol=0)
        assert layer(x).shape == (2, 5, *g.MATRIX_SHAPE)


def test_sixd_gram_schmidt():
    x = torch.randn(4, 3, 6, dtype=torch.float64)
    R = tnn.SO3FromSixD()(x)
    assert R.shape == (4, 3, 3, 3) and tl.so3.check(R).all()
    # the first column is the normalised first vector; the second lies in span(a1, a2)
    assert torch.allclose(R[..., 0], x[..., :3] / x[..., :3].norm(dim=-1, keepdim=True), atol=1e-14)
    # a rotation's first two columns map back to itself
    Q = tl.so3.rand(5, dtype=torch.float64)
    assert torch.allclose(tnn.sixd_to_matrix(torch.cat([Q[..., 0], Q[..., 1]], -1)), Q, atol=1e-14)
    assert gradcheck(tnn.sixd_to_matrix, (x[:2].clone().requires_grad_(),))


def test_from_matrix_and_quaternion():
    M = torch.randn(6, 9, dtype=torch.float64)
    R = tnn.SO3FromMatrix()(M)
    assert R.shape == (6, 3, 3) and tl.so3.check(R).all()
    assert torch.allclose(R, nearest_rotation_reference(M.unflatten(-1, (3, 3))), atol=1e-13, rtol=0)
    Q = tl.so3.rand(6, dtype=torch.float64)
    assert torch.allclose(tnn.SO3FromMatrix()(Q), Q, atol=1e-14)
    # finite gradients at coinciding singular values (M = a rotation, all σ = 1)
    x = Q.clone().requires_grad_()
    (g,) = torch.autograd.grad(tnn.SO3FromMatrix()(x).pow(3).sum(), x)
    assert torch.isfinite(g).all()
    assert gradcheck(tnn.SO3FromMatrix(), (x,)) and gradgradcheck(tnn.SO3FromMatrix(), (x,), fast_mode=True)
    q = torch.randn(6, 4, dtype=torch.float64)
    ref = torch.from_numpy(Rotation.from_quat(q[:, [1, 2, 3, 0]].numpy()).as_matrix())  # scipy: xyzw
    assert torch.allclose(tnn.SO3FromQuaternion()(q), ref, atol=1e-14, rtol=0)


def test_geodesic_loss_values():
    R = tl.so3.rand(8, dtype=torch.float64)
    w = torch.randn(8, 3, dtype=torch.float64)
    w = w / w.norm(dim=-1, keepdim=True) * torch.linspace(0, math.pi, 8, dtype=torch.float64)[:, None]
    R2 = tl.so3.compose(R, tl.so3.exp(w))
    ang = tnn.geodesic_loss(R, R2, reduction="none")
    assert torch.allclose(ang, w.norm(dim=-1), atol=1e-12)
    assert torch.allclose(tnn.geodesic_loss(R, R2), ang.mean())
    assert torch.allclose(tnn.geodesic_loss(R, R2, reduction="sum"), ang.sum())
    with pytest.raises(ValueError, match="reduction must be"):
        tnn.geodesic_loss(R, R2, reduction="max")


def test_geodesic_loss_gradient_identical_rotations_and_180_apart():
    R = tl.so3.rand(4, dtype=torch.float64)
    x = R.clone().requires_grad_()
    (g,) = torch.autograd.grad(tnn.geodesic_loss(x, R), x)
    assert torch.equal(g, torch.zeros_like(g))  # the subgradient 0 at zero error, not NaN
    # 180° apart, about axis-aligned and random axes: finite, and the derivative along the group is correct
    axes = torch.cat([torch.eye(3, dtype=torch.float64), torch.randn(1, 3, dtype=torch.float64)])
    axes = axes / axes.norm(dim=-1, keepdim=True)
    R2 = tl.so3.compose(R, tl.so3.exp(math.pi * axes))
    x = R.clone().requires_grad_()
    (g,) = torch.autograd.grad(tnn.geodesic_loss(x, R2, reduction="sum"), x)
    assert torch.isfinite(g).all()
    # moving R towards R2 along the axis lowers the angle at unit rate
    eps = 1e-6
    closer = tl.so3.compose(R, tl.so3.exp(eps * axes))
    d = (tnn.geodesic_loss(closer, R2, reduction="none") - math.pi) / eps
    assert torch.allclose(d, -torch.ones(4, dtype=torch.float64), atol=1e-5)
    # gradcheck along paths on the group, away from 0 and π where the angle has kinks
    z = (0.1 * torch.randn(4, 3, dtype=torch.float64)).requires_grad_()
    R3 = tl.so3.compose(R, tl.so3.exp(torch.tensor([0.3, -0.2, 1.0], dtype=torch.float64)))
    assert gradcheck(lambda z: tnn.geodesic_loss(tl.so3.plus(R, z), R3, reduction="none"), (z,))
    assert gradgradcheck(lambda z: tnn.geodesic_loss(tl.so3.plus(R, z), R3, reduction="none"), (z,))


def test_chordal_and_se3_loss():
    R = tl.so3.rand(5, dtype=torch.float64)
    R2 = tl.so3.rand(5, dtype=torch.float64)
    ang = tnn.geodesic_loss(R, R2, reduction="none")
    # chordal = 4(1 − cos θ)·… = 8 sin²(θ/2)
    assert torch.allclose(tnn.chordal_loss(R, R2, reduction="none"), 8 * torch.sin(ang / 2) ** 2, atol=1e-12)
    T = tl.se3.rand(5, dtype=torch.float64)
    xi = 0.3 * torch.randn(5, 6, dtype=torch.float64)
    T2 = tl.se3.plus(T, xi)
    assert torch.allclose(tnn.se3_loss(T, T2, reduction="none"), xi.pow(2).sum(-1), atol=1e-12)
    w = torch.tensor([1.0, 1.0, 1.0, 0.5, 0.5, 0.5], dtype=torch.float64)
    assert torch.allclose(tnn.se3_loss(T, T2, weights=w), (xi * w).pow(2).sum(-1).mean(), atol=1e-12)
    x = T.clone().requires_grad_()
    (g,) = torch.autograd.grad(tnn.se3_loss(x, T), x)
    assert torch.isfinite(g).all() and torch.equal(g, torch.zeros_like(g))


def test_losses_broadcast_and_compile():
    R = tl.so3.rand(3, 1, dtype=torch.float64)
    R2 = tl.so3.rand(4, dtype=torch.float64)
    assert tnn.geodesic_loss(R, R2, reduction="none").shape == (3, 4)
    torch._dynamo.reset()

    def f(x6, R_true):
        return tnn.geodesic_loss(tnn.sixd_to_matrix(x6), R_true) + tnn.chordal_loss(tnn.SO3Exp()(x6[..., :3]), R_true)

    x6 = torch.randn(5, 6, dtype=torch.float64, requires_grad=True)
    Rt = tl.so3.rand(5, dtype=torch.float64)
    compiled = torch.compile(f, fullgraph=True, backend="aot_eager")
    out = compiled(x6, Rt)
    (g,) = torch.autograd.grad(out, x6)
    ref = f(x6, Rt)
    (g_ref,) = torch.autograd.grad(ref, x6)
    assert torch.allclose(out, ref) and torch.allclose(g, g_ref)
    torch._dynamo.reset()
