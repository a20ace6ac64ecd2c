"""torch.compile(fullgraph=True): forward and backward with no graph break, eager results."""

import pytest
import torch

import torchlie as tl
from helpers import each_group, name, sample_tangent


@pytest.fixture(autouse=True)
def _fresh_dynamo():
    torch._dynamo.reset()
    yield
    torch._dynamo.reset()


def _loss(g):
    def loss(xi, X0):
        X = g.compose(X0, g.exp(xi))
        w = g.log(X)
        J = g.jac_right_inv(w) @ g.jac_left(xi)[..., :, :1]
        k = X.shape[-1] - (1 if name(g).startswith("se") else 0)
        return (w * w).sum() + J.sum() + g.adjoint(X).sum() + g.act(g.inverse(X), X[..., :k, 0]).sum()

    return loss


@each_group()
def test_fullgraph_forward_and_backward_match_eager(g):
    xi = sample_tangent(g, (4,), "random", seed=0).requires_grad_()
    X0 = g.exp(sample_tangent(g, (4,), "near_pi", seed=1))
    loss = _loss(g)
    ref = loss(xi, X0)
    (ref_grad,) = torch.autograd.grad(ref, xi)
    compiled = torch.compile(loss, fullgraph=True, backend="aot_eager")
    out = compiled(xi, X0)
    (grad,) = torch.autograd.grad(out, xi)
    assert torch.allclose(out, ref, atol=1e-12)
    assert torch.allclose(grad, ref_grad, atol=1e-12)


def test_fullgraph_dynamic_shapes_so3_and_se3():
    for g in (tl.so3, tl.se3):
        torch._dynamo.reset()

        def loss(xi, X0):
            return (g.log(g.compose(X0, g.exp(xi))) ** 2).sum()

        compiled = torch.compile(loss, fullgraph=True, dynamic=True, backend="aot_eager")
        for n in (3, 5, 8):
            xi = sample_tangent(g, (n,), "random", seed=n).requires_grad_()
            X0 = g.exp(sample_tangent(g, (n,), "near_identity", seed=n + 1))
            out = compiled(xi, X0)
            (grad,) = torch.autograd.grad(out, xi)
            ref = loss(xi, X0)
            (ref_grad,) = torch.autograd.grad(ref, xi)
            assert torch.allclose(out, ref, atol=1e-10)
            assert torch.allclose(grad, ref_grad, atol=1e-10)


def test_fullgraph_inductor_so3_float32():
    # inductor (the default backend) end to end; kept small: C++ compilation dominates its time
    def f(w):
        return (tl.so3.log(tl.so3.exp(w)) ** 2).sum()

    compiled = torch.compile(f, fullgraph=True)
    w = sample_tangent(tl.so3, (6,), "random", seed=2, dtype=torch.float32).requires_grad_()
    out = compiled(w)
    (grad,) = torch.autograd.grad(out, w)
    ref = f(w)
    (ref_grad,) = torch.autograd.grad(ref, w)
    assert torch.allclose(out, ref, atol=1e-5)
    assert torch.allclose(grad, ref_grad, atol=1e-5)


def test_fullgraph_quaternions():
    def f(w):
        q = tl.so3.to_quaternion(tl.so3.exp(w))
        return (tl.so3.from_quaternion(q) ** 3).sum() + q.sum()

    compiled = torch.compile(f, fullgraph=True, backend="aot_eager")
    w = sample_tangent(tl.so3, (5,), "near_pi", seed=3).requires_grad_()
    out = compiled(w)
    (grad,) = torch.autograd.grad(out, w)
    ref = f(w)
    (ref_grad,) = torch.autograd.grad(ref, w)
    assert torch.allclose(out, ref, atol=1e-12) and torch.allclose(grad, ref_grad, atol=1e-12)


@each_group()
def test_every_public_function_traces_with_no_graph_break(g):
    """Dynamo alone (backend="eager"): fullgraph=True raises on any graph break, in any public function;
    dynamic=True, checked at two batch sizes against eager (static shapes: the tests above)."""
    k = g.MATRIX_SHAPE[0] - (1 if name(g).startswith("se") else 0)

    def everything(xi, X, Y, p, t):
        out = [g.exp(xi), g.log(X), g.hat(xi), g.vee(g.hat(xi)), g.compose(X, Y), g.inverse(X), g.act(X, p),
               g.adjoint(X), g.plus(X, xi), g.minus(Y, X), g.interpolate(X, Y, t), g.project(X + 0.01),
               g.jac_right(xi), g.jac_left(xi), g.jac_right_inv(xi), g.jac_left_inv(xi),
               g.identity(3, dtype=xi.dtype), g.rand(3, dtype=xi.dtype) * 0, g.check(X).to(xi.dtype)]
        if name(g) == "so3":
            out += [g.to_quaternion(X), g.from_quaternion(g.to_quaternion(X))]
        return sum(o.sum() for o in out)

    compiled = torch.compile(everything, fullgraph=True, backend="eager", dynamic=True)
    for n in (3, 4):
        xi = sample_tangent(g, (n,), "random", seed=n).requires_grad_()
        X = g.exp(sample_tangent(g, (n,), "near_pi", seed=n + 1))
        Y = g.exp(sample_tangent(g, (n,), "near_identity", seed=n + 2))
        p = torch.randn(n, k, dtype=torch.float64)
        t = torch.rand(n, dtype=torch.float64)
        out = compiled(xi, X, Y, p, t)
        (grad,) = torch.autograd.grad(out, xi)
        ref = everything(xi, X, Y, p, t)
        (ref_grad,) = torch.autograd.grad(ref, xi)
        assert torch.allclose(out, ref, atol=1e-9) and torch.allclose(grad, ref_grad, atol=1e-9)
