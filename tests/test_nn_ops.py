"""The element ops (torchlie/_elementwise.py, csrc/rotation.h, csrc/group_ops.h): the rotation angle, the
geodesic and chordal losses, the 6D and quaternion maps, the right Jacobians of SO(3), SE(2), SE(3) and their
inverses. C++ against the Python reference (values, first and second derivatives), opcheck, compile,
torch.func, the non-finite rule and the angle's derivative at 0 and π."""

import math

import pytest
import torch
from torch.autograd import gradcheck, gradgradcheck
from torch.library import opcheck

import torchlie as tl
from helpers import OPCHECK_CASES, THETAS, torch_threads
from torchlie import _elementwise
from torchlie import nn as tnn

needs_cpp = pytest.mark.skipif(not tl.cpp_available(), reason=f"C++ backend {tl.cpp_status()}")
OPS = _elementwise.ELEMENT_OPS
# the public function of each op (whose tests below reach the op through it)
PUBLIC = {
    "so3_angle": tnn.rotation_angle,
    "so3_relative_angle": lambda a, b: tnn.geodesic_loss(a, b, reduction="none"),
    "so3_chordal": lambda a, b: tnn.chordal_loss(a, b, reduction="none"),
    "so3_from_sixd": tnn.sixd_to_matrix,
    "so3_from_quaternion": tl.so3.from_quaternion,
    "so3_from_symmetric": tnn.SO3FromSymmetricMatrix(),
    "so3_project": tl.so3.project,
    "so3_to_quaternion": tl.so3.to_quaternion,
    # the Jacobians and the adjoint
    **{f"{g}_{fn}": getattr(getattr(tl, g), fn) for g in ("so2", "so3", "se2", "se3", "sim3")
       for fn in ("jac_right", "jac_right_inv", "jac_left", "jac_left_inv", "adjoint")},
    # the products (interpolate calls plus and minus)
    **{f"{g}_{fn}": getattr(getattr(tl, g), fn) for g in ("so2", "so3", "se2", "se3", "sim3")
       for fn in ("compose", "inverse", "minus", "act", "plus")},
}
# the tangent entries of each group's rotation angle
ROTATION_PART = {"so2": slice(0, 1), "so3": slice(0, 3), "se2": slice(2, 3), "se3": slice(3, 6), "sim3": slice(3, 6)}
RIGID = ("se2", "se3", "sim3")  # homogeneous matrices: the last row is not read (its gradient stays 0)


def _group(name):
    return getattr(tl, name.split("_")[0])


def _tangents(name, n, gen, max_angle=math.pi):
    """n tangents of the op's group: the rotation part at every angle of the sweep, then π and ±2.5 (each
    clamped to ±max_angle), about random axes; the rest random; the first one 0."""
    g = name.split("_")[0]
    x = torch.randn(n, _group(name)._G.dof, generator=gen, dtype=torch.float64)
    rot = x[:, ROTATION_PART[g]]
    theta = torch.tensor(THETAS + [math.pi, 2.5, -2.5], dtype=torch.float64).clamp(-max_angle, max_angle)
    rot *= theta[:, None] / rot.norm(dim=-1, keepdim=True)
    x[0] = 0.0
    return x


def _read_part(name, t):
    """The entries of an op's input or output that the rule for non-finite input governs: all but the last row of
    a homogeneous matrix."""
    return t[..., :-1, :] if name.split("_")[0] in RIGID and t.dim() == 3 else t


def _sweep_rotations(dtype=torch.float64, seed=0):
    """Rotations at every angle of the harness's sweep (random axes), about the coordinate axes at π, and I."""
    gen = torch.Generator().manual_seed(seed)
    axes = torch.randn(len(THETAS), 3, generator=gen, dtype=torch.float64)
    axes = axes / axes.norm(dim=-1, keepdim=True)
    w = torch.cat([axes * torch.tensor(THETAS, dtype=torch.float64)[:, None], math.pi * torch.eye(3, dtype=torch.float64)])
    return tl.so3.exp(w).to(dtype)


def _inputs(name, dtype=torch.float64, seed=0):
    gen = torch.Generator().manual_seed(seed)
    R = _sweep_rotations(dtype, seed)
    n = R.shape[0]
    if name in ("so3_angle", "so3_to_quaternion"):
        return (R,)
    if "_jac_" in name:  # the Taylor branch, the closed forms, π
        return (_tangents(name, n, gen).to(dtype),)
    if name.endswith(("_compose", "_inverse", "_minus", "_adjoint", "_act", "_plus")):
        # X2 = X1·exp(ξ) over the sweep; for minus below 3 rad, away from the log's sign choice at π
        g = _group(name)
        X1 = g.rand(n, generator=gen, dtype=torch.float64)
        X2 = g.plus(X1, _tangents(name, n, gen, 3.0 if name.endswith("_minus") else math.pi))
        X1, X2 = X1.to(dtype), X2.to(dtype)
        points = torch.randn(n, g._G.point_dim, generator=gen, dtype=torch.float64).to(dtype)
        return {"compose": (X1, X2), "inverse": (X2,), "adjoint": (X2,), "minus": (X2, X1),
                "act": (X2, points), "plus": (X1, _tangents(name, n, gen).to(dtype))}[name.split("_")[1]]
    if name in ("so3_relative_angle", "so3_chordal"):
        R1 = tl.so3.rand(n, dtype=dtype, generator=gen)
        return R1, tl.so3.compose(R1, R)
    if name == "so3_from_sixd":
        x = torch.randn(n, 6, generator=gen, dtype=dtype)
        x[0] = torch.tensor([2.0, 0, 0, -3.0, 0, 0])  # a2 ∥ a1: u = 0 exactly, the second normalisation clamps
        x[1] = 0.0
        return (x,)
    if name == "so3_from_symmetric":
        x = torch.randn(n, 10, generator=gen, dtype=dtype)
        x[0] = torch.tensor([1.0, 0, 0, 0, 2, 0, 0, 3, 0, 4])  # diagonal: Jacobi has nothing to do
        x[1] = torch.tensor([1.0, 0, 0, 0, 2, 0, 0, 2, 0, 2])  # λ₂ = λ₃ = λ₄
        return (x,)
    if name == "so3_project":
        M = torch.randn(n, 3, 3, generator=gen, dtype=dtype)
        M[0] = R[5]  # a rotation: all singular values 1
        M[1] = R[6] * torch.tensor([3.0, 2.0, -1.0], dtype=dtype)  # det < 0: the determinant fix
        return (M,)
    q = torch.randn(n, 4, generator=gen, dtype=dtype)
    q[0] = 0.0  # ↦ the identity
    q[1] *= 1e-30
    return (q,)


def _values_and_grads(fn, inputs, seed=1):
    leaves = [x.detach().clone().requires_grad_() for x in inputs]
    y = fn(*leaves)
    w = torch.randn(y.shape, generator=torch.Generator().manual_seed(seed), dtype=y.dtype)
    return [y, *torch.autograd.grad((y * w).sum(), leaves)]


def _rel(a, b):
    return ((a - b).abs().max() / b.abs().max().clamp_min(1.0)).item()


@needs_cpp
@pytest.mark.parametrize("name", list(OPS))
def test_cpp_agrees_with_the_python_reference_float64(name):
    inputs = _inputs(name)
    with tl.use_backend("python"):
        ref = _values_and_grads(PUBLIC[name], inputs)
    with tl.use_backend("cpp"):
        got = _values_and_grads(PUBLIC[name], inputs)
    for a, b in zip(got, ref):
        # rows 0, 1 of the 6D and quaternion inputs are degenerate: 0 and parallel, where the clamped
        # normalisations' derivatives (~1/ε) overflow to ±Inf and NaN in both backends
        assert torch.isfinite(a[2:]).all() and a.dtype == b.dtype
        if name == "so3_relative_angle":
            # R1ᵀR2 is formed by each backend with its own rounding (torch's matmul; csrc's 3 × 3 product): the skew
            # part v ≈ 2θn differs by ~1e-16, so the gradient's direction n = v/|v| by ~1e-16/θ (2e-6 at θ = 1e-12)
            theta = torch.tensor(THETAS + [math.pi] * 3, dtype=torch.float64)
            err = (a - b).abs().reshape(a.shape[0], -1).amax(-1)
            assert (err <= 1e-12 + 4e-16 / theta).all(), name
            continue
        assert _rel(a[2:], b[2:]) <= 1e-12, name
    assert torch.allclose(got[0][:2], ref[0][:2], rtol=0, atol=1e-14), name


@needs_cpp
@pytest.mark.parametrize("name", list(OPS))
def test_cpp_agrees_with_the_python_reference_float32(name):
    inputs = _inputs(name, torch.float32)
    with tl.use_backend("python"):
        ref = _values_and_grads(PUBLIC[name], inputs)
    with tl.use_backend("cpp"):
        got = _values_and_grads(PUBLIC[name], inputs)
    theta = torch.tensor(THETAS[2:], dtype=torch.float64)
    for a, b in zip(got, ref):
        # rows 0, 1 of the 6D and quaternion inputs are degenerate; the last three rotations are π about an
        # axis, where the gradient's side is the sign of a rounding error, in float32 different in each backend
        if name == "so3_relative_angle":  # the direction at small θ: see the float64 test
            # and at the sweep's own angles within float32's resolution of π the gradient's side is a rounding
            # error of R1ᵀR2 (formed by each backend with its own rounding), as for the last three
            err = (a[2:-3] - b[2:-3]).abs().reshape(len(theta), -1).amax(-1)
            keep = theta < math.pi - 1e-5
            assert (err[keep] <= 2e-5 + 2e-7 / theta[keep]).all(), name
            continue
        assert _rel(a[2:-3], b[2:-3]) <= 2e-5, name


JETS = [name for name, e in OPS.items() if e.jets]  # the ops with a forward-mode kernel (<op>_jvp)


def _jvp(fn, inputs, seed=3):
    tangents = tuple(torch.randn(x.shape, generator=torch.Generator().manual_seed(seed + j), dtype=x.dtype)
                     for j, x in enumerate(inputs))
    return torch.func.jvp(fn, tuple(inputs), tangents)


@needs_cpp
@pytest.mark.parametrize("name", JETS)
def test_cpp_jvp_agrees_with_the_python_reference_float64(name):
    # torch.func.jvp of the public function: the C++ op <name>_jvp (the forward on jets) against the Python
    # reference's forward-mode autograd, on the sweep; then a non-finite entry poisons its element only
    inputs = _inputs(name)
    with tl.use_backend("python"):
        ref = _jvp(PUBLIC[name], inputs)
    with tl.use_backend("cpp"), torch.profiler.profile() as prof:
        got = _jvp(PUBLIC[name], inputs)
    assert f"torchlie::{name}_jvp" in {e.name for e in prof.events()}
    for a, b in zip(got, ref):  # rows 0, 1 of the 6D and quaternion inputs are degenerate (see above)
        assert torch.isfinite(a[2:]).all() and _rel(a[2:], b[2:]) <= 1e-12, name
    dirty = [x.clone() for x in inputs]
    dirty[0][2].view(-1)[0] = float("nan")
    with tl.use_backend("cpp"):
        value, tangent = _jvp(PUBLIC[name], dirty)
    assert torch.isnan(_read_part(name, tangent)[2]).all()
    assert torch.equal(tangent[3:], got[1][3:])


# The SO(2), SE(2), SE(3) and Sim(3) siblings of the SO(3) products, Jacobians and adjoint are opcheck'ed at batch
# (4,) without gradients only: the autograd kernel, the batch handling (scalar, empty) and the Python-implemented
# <op>_backward_vjp (5-17 s each to trace) are registered by the same code for every element op (csrc/ops.cpp,
# csrc/launch.cpp, torchlie/_cpp.py), which the other ops' cases check; every op's derivatives are gradcheck'ed
# and gradgradcheck'ed below.
FULL_OPCHECK = [name for name in OPS if name.startswith("so3_") or name in ("se3_minus",)]


def _op_args(e, batch, gen):
    inputs = tuple(tl.so3.rand(*batch, dtype=torch.float64, generator=gen) if s == (3, 3) else
                   torch.randn(tuple(batch) + s, dtype=torch.float64, generator=gen) for s in e.shapes)
    grad = torch.randn(tuple(batch) + e.out_shape, dtype=torch.float64, generator=gen)
    grad_out = torch.randn(tuple(batch) + e.grad_shape, dtype=torch.float64, generator=gen)
    return inputs, grad, grad_out


@needs_cpp
@pytest.mark.parametrize("name, batch, requires_grad", [
    (name, batch, grad) for name in OPS for batch, grad in OPCHECK_CASES
    if name in FULL_OPCHECK or (batch, grad) == OPCHECK_CASES[0]])
def test_opcheck_every_element_op(name, batch, requires_grad):
    e = OPS[name]
    inputs, grad, grad_out = _op_args(e, batch, torch.Generator().manual_seed(0))
    calls = [("", inputs), ("_backward", (grad, *inputs))]
    if (batch, requires_grad) == OPCHECK_CASES[0] and name in FULL_OPCHECK:  # the Python-implemented derivative op
        calls.append(("_backward_vjp", (grad_out, grad, *inputs)))
    if e.jets and not requires_grad:
        # the forward-mode op, the tangents in the backward op's gradient layout; its own derivative, torch.func.vjp
        # of torch.func.jvp of the reference, does not trace under symbolic shapes (opcheck's aot_dispatch_dynamic:
        # "Cannot call storage_offset() on tensor with symbolic sizes"): tests/test_transforms_cpp.py runs it eagerly
        calls.append(("_jvp", (*inputs, grad_out)))
    if e.loss:  # (the mean of an empty batch is NaN, which opcheck does not compare equal)
        calls += [("_reduce", (*inputs, False))] + ([("_reduce", (*inputs, True))] if 0 not in batch else [])
        calls.append(("_backward_first", (grad, *inputs)))
        for fused in ("_reduce_and_grad", "_reduce_and_grads"):
            calls += [(fused, (*inputs, False))] + ([(fused, (*inputs, True))] if 0 not in batch else [])
    if e.scalar:
        calls.append(("_value_and_grad", inputs))
    for kind, args in calls:
        args = tuple(a.detach().clone().requires_grad_(requires_grad) if isinstance(a, torch.Tensor) else a
                     for a in args)
        result = opcheck(getattr(torch.ops.torchlie, e.name + kind).default, args)
        assert all(v == "SUCCESS" for v in result.values()), (kind, result)


@pytest.mark.both_backends
@pytest.mark.parametrize("name", list(OPS))
def test_gradcheck_and_gradgradcheck(name, torchlie_backend):
    inputs = [x[:6] for x in _inputs(name, seed=2)]
    if name in ("so3_relative_angle", "so3_angle"):
        # along the group, away from the kinks of the angle at 0 and π
        R = inputs[-1][2:5]
        z = (0.1 * torch.randn(3, 3, dtype=torch.float64)).requires_grad_()
        fn = (lambda z: PUBLIC[name](tl.so3.plus(R, z))) if name == "so3_angle" else (
            lambda z: PUBLIC[name](tl.so3.plus(R, z), R.flip(0)))
        assert gradcheck(fn, (z,)) and gradgradcheck(fn, (z,))
        return
    if name.endswith("_minus"):
        # along the group: log's gradient is that of log(project(X)) (its docstring), not the free matrix's
        g, (Y, X) = _group(name), (x[2:5] for x in inputs)
        z = (0.1 * torch.randn(2, 3, g._G.dof, dtype=torch.float64)).requires_grad_()
        fn = lambda z: PUBLIC[name](g.plus(Y, z[0]), g.plus(X, z[1]))  # noqa: E731
        assert gradcheck(fn, (z,)) and gradgradcheck(fn, (z,))
        return
    leaves = tuple(x[2:5].clone().requires_grad_() for x in inputs)
    assert gradcheck(PUBLIC[name], leaves) and gradgradcheck(PUBLIC[name], leaves)


LOSSES = [name for name, e in OPS.items() if e.loss]


@pytest.mark.both_backends
@pytest.mark.parametrize("name", LOSSES)
def test_loss_backward_first_is_either_half_of_the_stacked_backward(name, torchlie_backend):
    # a loss is symmetric: <op>_backward_first(g, X, Y) is X's gradient, and with X and Y swapped Y's
    e = OPS[name]
    X, Y = _inputs(name)
    assert torch.allclose(e.forward(X, Y), e.forward(Y, X), rtol=0, atol=1e-15)
    g = torch.randn(X.shape[:-2], dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    ops = torch.ops.torchlie
    gX, gY = e.split(getattr(ops, name + "_backward")(g, X, Y))
    assert torch.equal(getattr(ops, name + "_backward_first")(g, X, Y), gX)
    assert torch.allclose(getattr(ops, name + "_backward_first")(g, Y, X), gY, rtol=0, atol=1e-14)


@pytest.mark.both_backends
@pytest.mark.parametrize("name", LOSSES)
@pytest.mark.parametrize("needs", ["first", "second", "both"])
def test_reduced_loss_computes_each_gradient_it_needs_once(name, needs, torchlie_backend):
    # the forward computes the gradient of the one input that requires grad (<op>_reduce_and_grad: X's, else Y's) or
    # of both (<op>_reduce_and_grads), the backward only scales them: neither backward_first nor the stacked backward
    # runs; all equal to the gradients taken with create_graph (the element backward ops); second derivatives too
    fn = {"so3_relative_angle": tnn.geodesic_loss, "so3_chordal": tnn.chordal_loss}[name]
    X, Y = (x[2:9] for x in _inputs(name))
    a, b = X.clone().requires_grad_(), Y.clone().requires_grad_()
    both = torch.autograd.grad(fn(a, b), (a, b))
    a.requires_grad_(needs != "second")
    b.requires_grad_(needs != "first")
    leaves = [x for x in (a, b) if x.requires_grad]
    with torch.profiler.profile() as prof:
        got = torch.autograd.grad(fn(a, b), leaves)
    names = {ev.name for ev in prof.events()}
    if tl.cpp_available() and torchlie_backend == "cpp":
        assert (f"torchlie::{name}_reduce_and_grad" in names) == (needs != "both")
        assert (f"torchlie::{name}_reduce_and_grads" in names) == (needs == "both")
        assert f"torchlie::{name}_backward_first" not in names and f"torchlie::{name}_backward" not in names
    want = [g for g, x in zip(both, (a, b)) if x.requires_grad]
    assert all(torch.allclose(u, v, rtol=0, atol=1e-14) for u, v in zip(got, want))
    higher = torch.autograd.grad(fn(a, b), leaves, create_graph=True)
    assert all(torch.allclose(u, v, rtol=0, atol=1e-14) for u, v in zip(got, higher))
    if needs != "both":  # along the group, away from the kinks of the angle at 0 and π
        R, other = (X, Y) if needs == "first" else (Y, X)
        z = (0.1 * torch.randn(R.shape[0], 3, dtype=torch.float64)).requires_grad_()
        f = (lambda z: fn(tl.so3.plus(R, z), other)) if needs == "first" else (
            lambda z: fn(other, tl.so3.plus(R, z)))
        assert gradgradcheck(f, (z,))


SCALAR_OPS = [name for name, e in OPS.items() if e.scalar]


# the incoming gradient of a scalar op's values: ones expanded (a sum's), another value expanded, per element (a mean's
# is g/N written out), per element with strides; then the sum's ones again, with the graph kept and with create_graph
COTANGENTS = ["ones", "scalar", "mean", "per_element", "strided", "retain_graph", "create_graph"]


def _cotangent(kind, value, dtype):
    n = value.shape[0]
    if kind in ("ones", "retain_graph", "create_graph"):
        return torch.ones((), dtype=dtype).expand(n)
    if kind == "scalar":
        return torch.full((), 2.5, dtype=dtype).expand(n)
    if kind == "mean":
        return torch.ones((), dtype=dtype).expand(n) / n
    w = torch.rand(2 * n, dtype=dtype, generator=torch.Generator().manual_seed(5))
    return w[::2] if kind == "strided" else w[:n].contiguous()


@pytest.mark.both_backends
@pytest.mark.parametrize("name", SCALAR_OPS)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("cotangent", COTANGENTS)
def test_scalar_op_forward_computes_the_gradient_the_backward_scales(name, dtype, cotangent, torchlie_backend):
    # an op of one value per element whose input requires grad: the forward computes the values and their gradient
    # in one pass (<op>_value_and_grad), which the backward hands over (ones) or scales in place by the incoming
    # gradient, without the backward op; with the graph kept, a new product; with create_graph, the backward op. The
    # saved tensors, seen through saved-tensor hooks, say which: the gradient returned is the saved one exactly where
    # it was handed over or scaled in place. All equal the Python reference's gradients.
    fn = PUBLIC[name]
    (X,) = _inputs(name, dtype)
    x = X.clone().requires_grad_()
    saved = []
    with torch.profiler.profile() as prof, torch.autograd.graph.saved_tensors_hooks(
            lambda t: saved.append(t) or t, lambda t: t):
        value = fn(x)
        g = _cotangent(cotangent, value, dtype)
        (got,) = torch.autograd.grad(value, x, g, retain_graph=cotangent == "retain_graph",
                                     create_graph=cotangent == "create_graph")
        if cotangent == "retain_graph":
            (again,) = torch.autograd.grad(value, x, g)
            assert torch.equal(again, got)
    names = {ev.name for ev in prof.events()}
    fused = tl.cpp_available() and torchlie_backend == "cpp"
    assert (f"torchlie::{name}_value_and_grad" in names) == fused
    if fused:
        assert (f"torchlie::{name}_backward" in names) == (cotangent == "create_graph")
        reused = cotangent not in ("retain_graph", "create_graph")
        assert any(t.data_ptr() == got.data_ptr() for t in saved) == reused, saved
    with tl.use_backend("python"):
        (want,) = torch.autograd.grad(fn(x), x, g)
    tol = 1e-14 if dtype == torch.float64 else 2e-6
    torch.testing.assert_close(got, want, rtol=tol, atol=tol)
    # the direct call: the values and the gradient of each, the backward op's for a cotangent of ones
    ops = torch.ops.torchlie
    value, grad = getattr(ops, name + "_value_and_grad")(X)
    assert torch.equal(value, getattr(ops, name)(X))
    ones = torch.ones((), dtype=dtype).expand(value.shape)
    assert torch.equal(grad, getattr(ops, name + "_backward")(ones, X))
    # its derivatives: the values' and the gradient's, against the reference's second derivatives
    if dtype == torch.float64 and cotangent == "ones":
        R = X[2:5]
        z = (0.1 * torch.randn(3, 3, dtype=dtype)).requires_grad_()
        op = getattr(ops, name + "_value_and_grad")
        assert gradcheck(lambda z: op(tl.so3.plus(R, z)), (z,))


@needs_cpp
@pytest.mark.parametrize("name", SCALAR_OPS)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_scalar_op_backward_scales_a_batch_split_across_threads(name, dtype):
    # a batch in two at::parallel_for chunks whose boundary falls inside a SIMD pack of the in-place scaling
    # (csrc/cpu.cpp: scale_rows), per-element and strided cotangents: the backward op's gradients but for the
    # rounding of one product (the saved gradient for a cotangent of ones, times g)
    fn = PUBLIC[name]
    n = 2 * 4096 + 19
    gen = torch.Generator().manual_seed(6)
    X = tl.so3.rand(n, dtype=dtype, generator=gen)
    backward = getattr(torch.ops.torchlie, name + "_backward")
    with torch_threads(2):
        for kind in ("per_element", "strided"):
            x = X.clone().requires_grad_()
            value = fn(x)
            g = _cotangent(kind, value, dtype)
            (got,) = torch.autograd.grad(value, x, g)
            tol = 4 * torch.finfo(dtype).eps
            torch.testing.assert_close(got, backward(g, X), rtol=tol, atol=tol)


@pytest.mark.parametrize("name", SCALAR_OPS)
def test_scalar_op_gradient_under_batched_cotangents_and_transforms(name):
    # the saved gradient scaled by cotangents that are not plain tensors: vmapped over (the vectorized Jacobian,
    # is_grads_batched) and traced (torch.compile), and torch.func.grad, against the Python reference
    fn = PUBLIC[name]
    (X,) = (x[:9] for x in _inputs(name))
    x = X.clone().requires_grad_()
    J = torch.autograd.functional.jacobian(fn, x, vectorize=True)
    with tl.use_backend("python"):
        want = torch.autograd.functional.jacobian(fn, x)
    torch.testing.assert_close(J, want, rtol=1e-14, atol=1e-14)
    torch.testing.assert_close(torch.autograd.functional.jacobian(fn, x, vectorize=False), J, rtol=0, atol=0)
    torch.testing.assert_close(torch.func.grad(lambda y: fn(y).sum())(X), J.sum(0), rtol=1e-14, atol=1e-14)
    compiled = torch.compile(lambda y: fn(y).pow(2).sum(), fullgraph=True, dynamic=True)
    (got,) = torch.autograd.grad(compiled(x), x)
    torch.testing.assert_close(got, (2 * fn(X)[:, None, None] * J.sum(0)), rtol=1e-13, atol=1e-14)


@pytest.mark.both_backends
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_angle_at_zero_and_pi_is_exact_with_finite_gradients(dtype, torchlie_backend):
    R = _sweep_rotations(dtype)
    expected = torch.tensor(THETAS + [math.pi] * 3, dtype=torch.float64)
    x = R.clone().requires_grad_()
    ang = tnn.rotation_angle(x)
    atol = 1e-15 * 8 if dtype == torch.float64 else 4e-7
    assert (ang.double() - expected).abs().max() <= atol
    (g,) = torch.autograd.grad(ang.sum(), x)
    assert torch.isfinite(g).all()
    assert torch.equal(g[0], torch.zeros_like(g[0]))  # θ = 0: the subgradient 0
    # the derivative along the group: d/dt θ(R·exp(t·δ)) = n·δ below π (n the unit axis), ±1 along n at π
    delta = torch.randn(R.shape[0], 3, dtype=dtype, generator=torch.Generator().manual_seed(4))
    rate = (g * (R @ tl.so3.hat(delta))).sum((-1, -2))
    n = tl.so3.log(R.double()).to(dtype)
    n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    assert torch.allclose(rate[1:], (n * delta).sum(-1)[1:], atol=tol, rtol=0)


@pytest.mark.both_backends
def test_geodesic_loss_reductions_and_broadcasting(torchlie_backend):
    R1, R2 = tl.so3.rand(3, 1, dtype=torch.float64), tl.so3.rand(4, dtype=torch.float64)
    per = tnn.geodesic_loss(R1, R2, reduction="none")
    assert per.shape == (3, 4)
    assert torch.allclose(per, tnn.rotation_angle(R1.mT @ R2), atol=1e-14)
    for loss in (tnn.geodesic_loss, tnn.chordal_loss):
        per = loss(R1, R2, reduction="none")
        assert torch.allclose(loss(R1, R2), per.mean(), atol=1e-14)
        assert torch.allclose(loss(R1, R2, reduction="sum"), per.sum(), atol=1e-13)
        x = R1.clone().requires_grad_()
        (g,) = torch.autograd.grad(loss(x, R2), x)
        (g_ref,) = torch.autograd.grad(loss(x, R2, reduction="none").mean(), x)
        assert torch.allclose(g, g_ref, atol=1e-14)
        empty = torch.empty(0, 3, 3, dtype=torch.float64)
        assert loss(empty, empty, reduction="sum").item() == 0 and loss(empty, empty).isnan()
        with pytest.raises(ValueError, match=r"torchlie\.nn\.\w+_loss: reduction must be"):
            loss(R1, R2, reduction="max")
    assert tnn.geodesic_loss(R1.half(), R2.half()).dtype == torch.float16


@pytest.mark.both_backends
@pytest.mark.parametrize("name", list(OPS))
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_entries_poison_only_their_element(name, bad, torchlie_backend):
    inputs = [x[:4] for x in _inputs(name, seed=5)]
    clean = _values_and_grads(PUBLIC[name], inputs)
    for j, x in enumerate(inputs):
        for k in range(_read_part(name, x)[0].numel()):  # the entries read come first (row-major)
            dirty = [y.clone() for y in inputs]
            dirty[j][2].view(-1)[k] = bad
            got = _values_and_grads(PUBLIC[name], dirty)
            for a, b in zip(got, clean):
                assert torch.isnan(_read_part(name, a)[2]).all(), (j, k)
                keep = [0, 1, 3]
                assert torch.allclose(a[keep], b[keep], rtol=0, atol=0, equal_nan=True), (j, k)


@needs_cpp
def test_compile_fullgraph_dynamic_runs_the_ops():
    torch._dynamo.reset()

    def f(x6, q, R_true):
        R = tnn.sixd_to_matrix(x6) @ tl.so3.from_quaternion(q)
        return tnn.geodesic_loss(R, R_true) + tnn.chordal_loss(R, R_true, reduction="sum") + tnn.rotation_angle(R).sum()

    from torch._dynamo.testing import CompileCounterWithBackend

    counter = CompileCounterWithBackend("aot_eager")
    compiled = torch.compile(f, fullgraph=True, dynamic=True, backend=counter)
    for n in (5, 7):
        x6 = torch.randn(n, 6, dtype=torch.float64, requires_grad=True)
        q = torch.randn(n, 4, dtype=torch.float64, requires_grad=True)
        Rt = tl.so3.rand(n, dtype=torch.float64)
        out = compiled(x6, q, Rt)
        ref = f(x6, q, Rt)
        g = torch.autograd.grad(out, (x6, q))
        g_ref = torch.autograd.grad(ref, (x6, q))
        assert torch.allclose(out, ref, atol=1e-13) and all(torch.allclose(a, b, atol=1e-12) for a, b in zip(g, g_ref))
    assert counter.frame_count == 1
    code = "\n".join(str(gm.graph) for gm in counter.graphs)
    for op in ("so3_from_sixd", "so3_from_quaternion", "so3_relative_angle_reduce", "so3_chordal_reduce", "so3_angle"):
        assert f"torchlie.{op}" in code, op
    torch._dynamo.reset()


@needs_cpp
def test_eager_runs_the_cpp_ops_and_torch_func_the_python_reference():
    R1, R2 = tl.so3.rand(6, dtype=torch.float64), tl.so3.rand(6, dtype=torch.float64)
    x = R1.clone().requires_grad_()
    with torch.profiler.profile() as prof:
        torch.autograd.grad(tnn.geodesic_loss(x, R2), x)
    names = {e.name for e in prof.events()}
    assert "torchlie::so3_relative_angle_reduce" in names and "torchlie::so3_relative_angle_reduce_and_grad" in names
    (g,) = torch.autograd.grad(tnn.geodesic_loss(x, R2, reduction="sum"), x)
    # vmap, jacrev and jacfwd (the Python Function, with its jvp) give the same derivative
    jr = torch.func.vmap(torch.func.jacrev(lambda a, b: tnn.geodesic_loss(a, b, reduction="sum")))(R1[:, None], R2[:, None])
    jf = torch.func.vmap(torch.func.jacfwd(lambda a, b: tnn.geodesic_loss(a, b, reduction="sum")))(R1[:, None], R2[:, None])
    assert torch.allclose(jr[:, 0], g, atol=1e-13) and torch.allclose(jf[:, 0], g, atol=1e-13)
    q = torch.randn(6, 4, dtype=torch.float64)
    J = torch.func.jacfwd(tl.so3.from_quaternion)(q[0])
    J_cpp = torch.autograd.functional.jacobian(tl.so3.from_quaternion, q[0])
    assert torch.allclose(J, J_cpp, atol=1e-14)


def test_bad_input_names_the_function():
    R = tl.so3.rand(2)
    with pytest.raises(ValueError, match=r"torchlie\.nn\.chordal_loss: R_true must have shape \(\.\.\., 3, 3\)"):
        tnn.chordal_loss(R, torch.zeros(2, 4, 4))
    with pytest.raises(TypeError, match=r"torchlie\.nn\.geodesic_loss: inputs must have one dtype"):
        tnn.geodesic_loss(R, R.double())
    with pytest.raises(ValueError, match=r"torchlie\.nn\.geodesic_loss: batch shapes \(2,\), \(3,\) do not broadcast"):
        tnn.geodesic_loss(R, tl.so3.rand(3))
    with pytest.raises(TypeError, match=r"torchlie\.nn\.sixd_to_matrix: x must have a real floating dtype"):
        tnn.sixd_to_matrix(torch.zeros(2, 6, dtype=torch.int64))


@needs_cpp
@pytest.mark.parametrize("name", LOSSES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("kind", ["_reduce_and_grad", "_reduce_and_grads"])
def test_reduce_and_grad_is_the_reduction_and_the_gradients_in_one_op(name, dtype, kind):
    # bit for bit the ops it fuses, on both sides of the summation loop: the reduction, and X's gradient for the
    # unit cotangent (<op>_backward_first) or both (the halves of the stacked backward), each gradient in its own
    # contiguous storage; the non-finite rule per element
    ops = torch.ops.torchlie
    fused, reduce = getattr(ops, name + kind), getattr(ops, name + "_reduce")
    first, stacked = getattr(ops, name + "_backward_first"), getattr(ops, name + "_backward")
    gen = torch.Generator().manual_seed(6)
    for n in (1, 7, 4097):
        X, Y = tl.so3.rand(n, generator=gen, dtype=dtype), tl.so3.rand(n, generator=gen, dtype=dtype)
        X[0, 1, 2] = float("nan")
        for mean in (False, True):
            value, *grads = fused(X, Y, mean)
            unit = torch.full((n,), 1 / n if mean else 1.0, dtype=dtype)
            want = [first(unit, X, Y)] if kind == "_reduce_and_grad" else list(stacked(unit, X, Y).unbind(1))
            assert value.isnan() and reduce(X, Y, mean).isnan() and len(grads) == len(want)
            Xc = X.clone()
            Xc[0] = torch.eye(3, dtype=dtype)
            assert torch.equal(fused(Xc, Y, mean)[0], reduce(Xc, Y, mean))
            for grad, w in zip(grads, want):
                assert grad.shape == X.shape and grad.is_contiguous() and grad.dtype == dtype
                assert grad.untyped_storage().nbytes() == grad.numel() * grad.element_size()  # its own storage
                assert grad[0].isnan().all() and torch.equal(grad[1:], w[1:])
        # strided and expanded inputs (read through their strides, or copied): the contiguous inputs' gradients,
        # the reduction's value
        Xs, Ys = Xc.mT.contiguous().mT, Y[:1].expand(n, 3, 3)
        for mean in (False, True):
            got, want = fused(Xs, Ys, mean), fused(Xc, Y[:1].repeat(n, 1, 1), mean)
            assert torch.equal(got[0], reduce(Xs, Ys, mean))
            assert all(torch.equal(u, v) for u, v in zip(got[1:], want[1:]))
    X, Y = tl.so3.rand(2, 3, generator=gen, dtype=torch.float64), tl.so3.rand(2, 3, generator=gen, dtype=torch.float64)
    with tl.use_backend("python"):
        ref = getattr(OPS[name], kind[1:] + "_reference")(X, Y, True)
    got = fused(X, Y, True)
    assert all(g.shape == (2, 3, 3, 3) for g in got[1:])
    assert all(torch.allclose(u, v, rtol=0, atol=1e-14) for u, v in zip(got, ref))
    assert {t.dtype for t in fused(X.half(), Y.half(), False)} == {torch.float16}
    with pytest.raises(RuntimeError, match="must have shape"):
        fused(X, Y[:1], True)
    # called directly, the op is differentiable: every output, both inputs (the derivatives in csrc/ops.cpp),
    # along the group (the angle's derivative is that of the rotations, as in test_gradcheck_and_gradgradcheck)
    X, Y = X.flatten(0, 1)[:5], Y.flatten(0, 1)[:5]
    z = (0.1 * torch.randn(2, 5, 3, generator=gen, dtype=torch.float64)).requires_grad_()
    assert gradcheck(lambda z: fused(tl.so3.plus(X, z[0]), tl.so3.plus(Y, z[1]), True), (z,))


@needs_cpp
@pytest.mark.parametrize("name", LOSSES)
def test_the_forward_gradient_is_scaled_fresh_and_safe_to_reuse(name):
    # the backward hands out the forward's gradient itself only where nothing else sees it again: under
    # retain_graph each call gets its own tensor, a scaled loss scales it, and .grad accumulates over steps
    fn = {"so3_relative_angle": tnn.geodesic_loss, "so3_chordal": tnn.chordal_loss}[name]
    gen = torch.Generator().manual_seed(8)
    X, Y = tl.so3.rand(6, generator=gen, dtype=torch.float64), tl.so3.rand(6, generator=gen, dtype=torch.float64)
    a = X.clone().requires_grad_()
    (want,) = torch.autograd.grad(fn(a, Y), a, create_graph=True)
    want = want.detach()
    L = fn(a, Y)
    (g1,) = torch.autograd.grad(L, a, retain_graph=True)
    g1.zero_()
    (g2,) = torch.autograd.grad(L, a, retain_graph=True)
    (g3,) = torch.autograd.grad(L, a)
    assert torch.equal(g2, want) and torch.equal(g3, want) and g2.data_ptr() != g3.data_ptr()
    (g,) = torch.autograd.grad(0.5 * fn(a, Y), a)
    assert torch.allclose(g, 0.5 * want, rtol=1e-15, atol=0)
    (g,) = torch.autograd.grad(fn(a, Y), a, grad_outputs=torch.tensor(-3.0, dtype=torch.float64))
    assert torch.allclose(g, -3 * want, rtol=1e-15, atol=0)
    for _ in range(2):
        fn(a, Y).backward()
    assert torch.allclose(a.grad, 2 * want, rtol=1e-15, atol=0)
    b = Y.clone().requires_grad_()  # the target's gradient alone: the forward computes it (the loss is symmetric)
    (gb,) = torch.autograd.grad(fn(X, b), b)
    (gb_ref,) = torch.autograd.grad(fn(X, b), b, create_graph=True)
    assert torch.allclose(gb, gb_ref, rtol=0, atol=1e-14)
    # both inputs: both gradients from the forward, each scaled, fresh under retain_graph, and one of them alone
    a.grad = None
    L = 2.0 * fn(a, b)
    ga1, gb1 = torch.autograd.grad(L, (a, b), retain_graph=True)
    ga1.zero_()
    ga2, gb2 = torch.autograd.grad(L, (a, b), retain_graph=True)
    (gb3,) = torch.autograd.grad(L, b)
    # (the stacked kernel's gradients against those of one input: the same formulas, rounded differently)
    assert torch.allclose(ga2, 2 * want, rtol=0, atol=1e-14) and torch.allclose(gb2, 2 * gb_ref, rtol=0, atol=1e-14)
    assert torch.equal(gb1, gb2) and torch.equal(gb2, gb3) and gb2.data_ptr() != gb3.data_ptr()
    L = fn(a, b)
    L.backward()
    assert torch.allclose(a.grad, want, rtol=0, atol=1e-14) and torch.allclose(b.grad, gb_ref, rtol=0, atol=1e-14)


@needs_cpp
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_chordal_loss_over_entries_agrees_with_its_element_kernels(dtype):
    # contiguous float32/float64 CPU inputs of one shape take the kernel over the flat entries (csrc/cpu.cpp:
    # flat_loss), the rest the element kernels (a transposed view of the same values here): the gradients bit for bit,
    # the loss within the rounding of its sum, one result for every thread count, and the non-finite rule per element
    # inside a block of 64 elements and across blocks
    ops = torch.ops.torchlie
    gen = torch.Generator().manual_seed(11)

    def same(u, v):  # bit for bit, NaN where NaN
        torch.testing.assert_close(u, v, rtol=0, atol=0, equal_nan=True)

    for n in (1, 63, 64, 65, 1000, 5000):
        X, Y = tl.so3.rand(n, generator=gen, dtype=dtype), tl.so3.rand(n, generator=gen, dtype=dtype)
        if n >= 65:
            X[64, 2, 1] = float("inf")  # the first element of the second block
            Y[n - 1, 0, 0] = float("nan")
        Xs, Ys = X.mT.contiguous().mT, Y.mT.contiguous().mT  # the same values, strided: the element kernels
        assert not Xs.is_contiguous()
        for mean in (False, True):
            value, gX = ops.so3_chordal_reduce_and_grad(X, Y, mean)
            value_s, gX_s = ops.so3_chordal_reduce_and_grad(Xs, Ys, mean)
            both = ops.so3_chordal_reduce_and_grads(X, Y, mean)
            both_s = ops.so3_chordal_reduce_and_grads(Xs, Ys, mean)
            for u, v in ((gX, gX_s), (both[1], both_s[1]), (both[2], both_s[2]), (both[1], gX), (both[0], value),
                         (ops.so3_chordal_reduce(X, Y, mean), value)):
                same(u, v)
            if n >= 65:
                assert value.isnan() and value_s.isnan()
                bad = torch.zeros(n, dtype=torch.bool)
                bad[[64, n - 1]] = True
                assert gX[bad].isnan().all() and not gX[~bad].isnan().any()
            else:
                torch.testing.assert_close(value, value_s, rtol=16 * torch.finfo(dtype).eps, atol=0)
    X, Y = tl.so3.rand(5000, generator=gen, dtype=dtype), tl.so3.rand(5000, generator=gen, dtype=dtype)
    with torch_threads(2):
        value, gX = ops.so3_chordal_reduce_and_grad(X, Y, True)
    with torch_threads(1):
        value_1, gX_1 = ops.so3_chordal_reduce_and_grad(X, Y, True)
    same(value, value_1)
    same(gX, gX_1)


@needs_cpp
@pytest.mark.parametrize("name", LOSSES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_loss_reductions_on_both_sides_of_the_summation_loop(name, dtype):
    # <op>_reduce sums batches of up to 4096 on the CPU itself (csrc/launch.cpp: reduce_losses), larger ones with
    # aten: both within rounding of a float64 sum of the per-element values; an empty mean is NaN, a sum 0
    op, per_op = getattr(torch.ops.torchlie, f"{name}_reduce"), getattr(torch.ops.torchlie, name)
    gen = torch.Generator().manual_seed(4)
    rtol = 1e-15 if dtype == torch.float64 else 2e-6  # aten's float32 sum above the loop size accumulates in float
    for n in (0, 1, 7, 256, 4096, 4097, 20000):
        X, Y = tl.so3.rand(n, generator=gen, dtype=dtype), tl.so3.rand(n, generator=gen, dtype=dtype)
        per = per_op(X, Y).double()
        for mean in (False, True):
            got = op(X, Y, mean)
            assert got.dtype == dtype and got.shape == ()
            torch.testing.assert_close(got.double(), per.mean() if mean else per.sum(), rtol=rtol, atol=0,
                                       equal_nan=True, msg=f"n={n} mean={mean}")
    X, Y = tl.so3.rand(5, generator=gen, dtype=dtype), tl.so3.rand(5, generator=gen, dtype=dtype)
    X[2, 0, 0] = float("nan")
    assert op(X, Y, True).isnan() and op(X, Y, False).isnan()
    if name == "so3_chordal":  # a finite input whose loss overflows: +Inf, as the plain sum has it
        X[2] = torch.finfo(dtype).max
        assert op(X, Y, True) == math.inf and op(X, Y, False) == math.inf
