"""The C++ ops under torch.func transforms and forward-mode AD (torchlie/_transforms.py).

Each transform runs the C++ ops (the profiler names them) and gives what the Python backend gives, to 1e-12
in float64 over the angle sweep: vmap, jacrev, jacfwd (through the jvp ops), hessian (jacfwd over jacrev),
jacrev over jacfwd, jacrev over jacrev, and a forward-mode dual level. Two forward-mode levels run the
Python backend. The ops' vmap rules are checked on the ops themselves against a loop.
"""

import math

import pytest
import torch
from torch import func
from torch.autograd import forward_ad as fwAD

import torchlie as tl
from torchlie import _cpp

from helpers import THETAS, rotation_part, sample_tangent, tangent_with_angle

pytestmark = pytest.mark.skipif(not tl.cpp_available(), reason=f"C++ backend {tl.cpp_status()}")
CPP_GROUPS = [getattr(tl, g.name) for g in _cpp.cpp_groups()]
each_cpp_group = pytest.mark.parametrize("g", CPP_GROUPS, ids=[g.name for g in _cpp.cpp_groups()])


def _sweep(g, n=4, dtype=torch.float64):
    """Every angle of the sweep, n axes each, and random tangents."""
    gen = torch.Generator().manual_seed(0)
    return torch.cat([tangent_with_angle(g, (n,), t, gen, dtype) for t in THETAS]
                     + [sample_tangent(g, (8,), "random", seed=1, dtype=dtype)])


def _rel(a, b):
    return ((a - b).abs() / b.abs().clamp_min(1.0)).max().item()


def _run(fn, *args):
    """fn(*args) under each backend, and the torchlie ops the C++ run called."""
    with tl.use_backend("cpp"), torch.profiler.profile() as prof:
        got = fn(*args)
    with tl.use_backend("python"):
        ref = fn(*args)
    ops = {e.name.split("::")[1] for e in prof.events() if e.name.startswith("torchlie::")}
    return got, ref, ops


def _dual_jvp(f):
    """The jvp of f through a forward-mode dual level (torch.autograd.forward_ad)."""
    def jvp(x, t):
        with fwAD.dual_level():
            return fwAD.unpack_dual(f(fwAD.make_dual(x, t))).tangent
    return jvp


def _transforms(g):
    """(id, function of (ξ, X), the ops it must run), for exp and log of g."""
    c = g.exp(torch.linspace(-0.5, 0.7, g.DOF, dtype=torch.float64))

    def scalar(x):  # a scalar through exp, the product and log: its Hessian (hessian = jacfwd over jacrev)
        return (g.log(g.compose(g.exp(x), c)) ** 2).sum()

    name = g.__name__.split(".")[-1]
    exp, log, exp_b, log_b = f"{name}_exp", f"{name}_log", f"{name}_exp_backward", f"{name}_log_backward"
    exp_j, log_j = f"{name}_exp_jvp", f"{name}_log_jvp"
    return [
        ("vmap exp", lambda x, X: func.vmap(g.exp)(x), {exp}),
        ("vmap log", lambda x, X: func.vmap(g.log)(X), {log}),
        ("vmap jacrev exp", lambda x, X: func.vmap(func.jacrev(g.exp))(x), {exp, exp_b}),
        ("vmap jacrev log", lambda x, X: func.vmap(func.jacrev(g.log))(X), {log, log_b}),
        ("vmap jacfwd exp", lambda x, X: func.vmap(func.jacfwd(g.exp))(x), {exp, exp_j}),
        # log_jvp's rule: each element's rows of J once, by log_backward (X is not vmapped over the directions)
        ("vmap jacfwd log", lambda x, X: func.vmap(func.jacfwd(g.log))(X), {log, log_j, log_b}),
        ("dual level exp", lambda x, X: _dual_jvp(g.exp)(x, torch.ones_like(x)), {exp, exp_j}),
        ("dual level log", lambda x, X: _dual_jvp(g.log)(X, X.flip(-1)), {log, log_j}),
        ("vmap hessian", lambda x, X: func.vmap(func.hessian(scalar))(x), {exp, log, exp_j, log_j}),
        ("vmap jacrev jacrev", lambda x, X: func.vmap(func.jacrev(func.jacrev(scalar)))(x),
         {exp, log, exp_b, log_b, exp_b + "_vjp", log_b + "_vjp"}),
        ("vmap jacrev jacfwd exp", lambda x, X: func.vmap(func.jacrev(func.jacfwd(g.exp)))(x), {exp, exp_j}),
    ]


TRANSFORM_IDS = [t[0] for t in _transforms(tl.so3)]
_SECOND_ORDER = ("vmap hessian", "vmap jacrev jacrev")
# second derivatives for SO(3) and SE(3) only: the wrappers are the same code for every group, and
# tests/test_func_transforms.py takes every group's hessian under both backends against finite differences
# (Sim(3)'s cases took 9 s)
TRANSFORM_CASES = [pytest.param(g, which, id=f"{tid}-{g.__name__.split('.')[-1]}")
                   for g in CPP_GROUPS for which, tid in enumerate(TRANSFORM_IDS)
                   if tid not in _SECOND_ORDER or g in (tl.so3, tl.se3)]


@pytest.mark.parametrize("g, which", TRANSFORM_CASES)
def test_transforms_run_the_cpp_ops_and_agree_with_the_python_backend(g, which):
    # measured (this machine): ≤ 4.5e-15 relative for every group and transform (se3 hessian)
    _, fn, needed = _transforms(g)[which]
    xi = _sweep(g)
    if TRANSFORM_IDS[which] in _SECOND_ORDER:  # second derivatives: a small batch
        xi = sample_tangent(g, (6,), "random", seed=2)
    with tl.use_backend("python"):
        X = g.exp(xi)
    got, ref, ops = _run(fn, xi, X)
    assert needed <= ops, (needed - ops, ops)
    assert torch.isfinite(ref).all()
    assert _rel(got, ref) <= 1e-12, _rel(got, ref)


@each_cpp_group
def test_float32_jvp_agrees_with_float64(g):
    # per element, relative to its largest entry, within test_cpp.py's float32 bound of the values (2e-6) times
    # 10 for the derivative; log's leaves out θ within 1e-5 of π, where the side of the cut that float32 rounds
    # X to decides the log (the Python backend gives the same 2.08 there). Measured: ≤ 5e-7.
    xi = _sweep(g)
    t = torch.randn(xi.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    away_from_pi = rotation_part(g, xi).norm(dim=-1) < math.pi - 1e-5
    with tl.use_backend("cpp"):
        X = g.exp(xi)
        for f, (a, da), keep in ((g.exp, (xi, t), slice(None)), (g.log, (X, g.hat(t)), away_from_pi)):
            _, ref = func.jvp(f, (a,), (da,))
            _, got = func.jvp(f, (a.float(),), (da.float(),))
            err = (got.double() - ref).abs().flatten(1).amax(1) / ref.abs().flatten(1).amax(1).clamp_min(1.0)
            assert err[keep].max() <= 2e-5, (f.__name__, err[keep].max())


def test_two_forward_mode_levels_run_the_python_backend():
    x = sample_tangent(tl.so3, (3,), "random", seed=4)
    got, ref, ops = _run(lambda v: func.vmap(func.jacfwd(func.jacfwd(tl.so3.exp)))(v), x)
    assert not ops, ops
    assert torch.equal(got, ref)


def test_element_ops_run_their_cpp_ops_under_reverse_and_forward_transforms():
    R1, R2 = tl.so3.rand(5, dtype=torch.float64), tl.so3.rand(5, dtype=torch.float64)
    x = sample_tangent(tl.so3, (5,), "random", seed=5)
    for fn, args, needed in (
        (func.vmap(func.jacrev(tl.so3.jac_right)), (x,), {"so3_jac_right", "so3_jac_right_backward"}),
        (func.vmap(func.jacrev(tl.so3.compose, argnums=(0, 1))), (R1, R2), {"so3_compose", "so3_compose_backward"}),
        (func.vmap(func.jacrev(tl.so3.to_quaternion)), (R1,), {"so3_to_quaternion", "so3_to_quaternion_backward"}),
        (func.vmap(func.jacfwd(tl.so3.jac_right)), (x,), {"so3_jac_right", "so3_jac_right_jvp"}),
        (func.vmap(func.jacfwd(tl.so3.compose, argnums=(0, 1))), (R1, R2), {"so3_compose", "so3_compose_jvp"}),
        # reverse over forward: the jvp op's backward (the Python reference's)
        (func.vmap(func.jacrev(func.jacfwd(tl.so3.jac_right))), (x,), {"so3_jac_right_jvp"}),
        # minus has no jvp op (log's derivative is projected): its Python reference, through log's C++ jvp
        (func.vmap(func.jacfwd(tl.so3.minus, argnums=(0, 1))), (R1, R2), {"so3_log", "so3_log_jvp"}),
    ):
        got, ref, ops = _run(fn, *args)
        assert needed <= ops and "so3_minus" not in ops, (needed, ops)
        for a, b in zip(got if isinstance(got, tuple) else (got,), ref if isinstance(ref, tuple) else (ref,)):
            assert _rel(a, b) <= 1e-12


def _ops(*names):
    return [getattr(torch.ops.torchlie, n).default for n in names]


@each_cpp_group
def test_vmap_rules_of_the_ops_against_a_loop(g):
    # the vmapped dim anywhere in the batch, and an unbatched input beside a batched one; 8 vmapped entries, more
    # than the dof: log_jvp then contracts each entry with the rows of J formed once from log_backward (equal to
    # the op to rounding, not bit for bit)
    name = g.__name__.split(".")[-1]
    xi = sample_tangent(g, (3, 8), "random", seed=6)
    X = g.exp(xi)
    t = torch.randn(xi.shape, dtype=torch.float64)
    dX = torch.randn(X.shape, dtype=torch.float64)
    exp, exp_backward, exp_jvp, log_jvp = _ops(*(f"{name}_{k}" for k in ("exp", "exp_backward", "exp_jvp", "log_jvp")))
    got = func.vmap(exp, in_dims=1)(xi)
    assert torch.equal(got, torch.stack([exp(xi[:, j]) for j in range(8)]))
    got = func.vmap(exp_jvp, in_dims=(None, 1))(xi[:, 0], t)
    assert torch.equal(got, torch.stack([exp_jvp(xi[:, 0], t[:, j]) for j in range(8)]))
    got = func.vmap(exp_backward, in_dims=(1, None))(X, xi[:, 0])
    assert torch.equal(got, torch.stack([exp_backward(X[:, j], xi[:, 0]) for j in range(8)]))
    for n in (8, 1):  # the rows rule, and the generic one (fewer entries than the dof)
        got = func.vmap(log_jvp, in_dims=(None, None, 1))(X[:, 0], g.log(X[:, 0]), dX[:, :n])
        assert _rel(got, torch.stack([log_jvp(X[:, 0], g.log(X[:, 0]), dX[:, j]) for j in range(n)])) <= 1e-14
    # an unread entry (the last row of a homogeneous matrix) poisoned: no NaN, as the op itself
    if g.MATRIX_SHAPE[0] * (g.MATRIX_SHAPE[0] - 1) == tl._group.GROUPS[name].read_entries:
        dX[..., -1, 0] = float("nan")
        got = func.vmap(log_jvp, in_dims=(None, None, 1))(X[:, 0], g.log(X[:, 0]), dX)
        assert torch.isfinite(got).all()


def test_vmap_rule_of_a_loss_reduction_reduces_each_entry():
    R1, R2 = tl.so3.rand(4, 6, dtype=torch.float64), tl.so3.rand(4, 6, dtype=torch.float64)
    (op,) = _ops("so3_relative_angle_reduce")
    for mean in (True, False):
        got = func.vmap(op, in_dims=(0, 0, None))(R1, R2, mean)
        assert torch.allclose(got, torch.stack([op(R1[i], R2[i], mean) for i in range(4)]), rtol=1e-15, atol=0)
        got = func.vmap(op, in_dims=(1, None, None))(R1, R2[:, 0], mean)
        assert torch.allclose(got, torch.stack([op(R1[:, j], R2[:, 0], mean) for j in range(6)]), rtol=1e-15, atol=0)


def _vmap_alone(fn, *args):
    """fn under vmap alone with a gradient taken outside it: (values, input gradients, torchlie ops, other
    events) of each backend; the C++ run's events from the profiler."""
    out = {}
    for backend in ("cpp", "python"):
        leaves = [a.detach().clone().requires_grad_() for a in args]
        with tl.use_backend(backend), torch.profiler.profile() as prof:
            y = func.vmap(fn)(*leaves)
            w = torch.linspace(-1, 1, y.numel(), dtype=y.dtype).view_as(y)
            grads = torch.autograd.grad((y * w).sum(), leaves)
        names = {e.name for e in prof.events()}
        out[backend] = (y, grads, {n.split("::")[1] for n in names if n.startswith("torchlie::")}, names)
    return out


@each_cpp_group
def test_vmap_alone_calls_the_ops_through_their_rules_and_autograd_records_outside(g):
    """Under vmap alone the public maps call the ops, batched by their vmap rules, with no Function around them
    (functorch's generated rule for one costs more than the kernel at 10⁵); a gradient taken outside vmap goes
    through the ops' own autograd kernels on the unbatched tensors and equals the Python backend's."""
    name = g.__name__.split(".")[-1]
    xi = _sweep(g)
    with tl.use_backend("python"):
        X = g.exp(xi)
    for fn, arg, ops in ((g.exp, xi, {f"{name}_exp", f"{name}_exp_backward"}),
                         (g.log, X, {f"{name}_log", f"{name}_log_backward"})):
        runs = _vmap_alone(fn, arg[None].expand(2, *arg.shape))  # a vmapped dim of 2 over the sweep's batch
        (y, (gx,), got_ops, events), (ref, (gref,), _, _) = runs["cpp"], runs["python"]
        assert ops <= got_ops, (ops, got_ops)
        assert not any(e.startswith("Vmapped") for e in events), sorted(e for e in events if "Vmapped" in e)
        assert _rel(y, ref) <= 1e-12 and _rel(gx, gref) <= 1e-12, (_rel(y, ref), _rel(gx, gref))


def test_a_loss_under_vmap_alone_reduces_each_entry_with_the_gradient_outside():
    R1, R2 = tl.so3.rand(3, 5, dtype=torch.float64), tl.so3.rand(3, 5, dtype=torch.float64)
    for loss in (tl.nn.geodesic_loss, tl.nn.chordal_loss):
        runs = _vmap_alone(loss, R1, R2)
        (y, grads, ops, _), (ref, ref_grads, _, _) = runs["cpp"], runs["python"]
        assert y.shape == (3,) and any(op.endswith("_reduce") for op in ops), ops
        assert _rel(y, ref) <= 1e-12 and all(_rel(a, b) <= 1e-12 for a, b in zip(grads, ref_grads))
