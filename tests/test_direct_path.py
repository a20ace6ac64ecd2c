"""The direct path (torchlie/_group.py): a public function whose C++ op computes exactly what it does hands its
arguments to the op unvalidated, and takes its full validation only where the op refuses them. It must give what
the full path gives — values, dtype, gradients — and raise what the full path raises; and the ops' fake kernels
must refuse what the C++ kernels refuse, since a meta or fake argument dispatches to them."""

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

import torchlie as tl
from torchlie import _group, nn
from helpers import name, point_dim, sample_tangent

needs_cpp = pytest.mark.skipif(not tl.cpp_available(), reason=f"C++ backend {tl.cpp_status()}")
pytestmark = needs_cpp

CPP_GROUPS = [getattr(tl, g.name) for g in _group.GROUPS.values() if g.cpp]
each_cpp_group = pytest.mark.parametrize("g", CPP_GROUPS, ids=[name(g) for g in CPP_GROUPS])


def _cases(g, dtype=torch.float64, batch=(4,)):
    """{public function: arguments} for every function of ``g`` with a direct path."""
    gen = torch.Generator().manual_seed(5)
    X, Y = g.rand(*batch, generator=gen, dtype=torch.float64), g.rand(*batch, generator=gen, dtype=torch.float64)
    xi = sample_tangent(g, batch, "random", seed=3)
    p = torch.randn(*batch, point_dim(g), generator=gen, dtype=torch.float64)
    M = X + 0.1 * torch.randn(X.shape, generator=gen, dtype=torch.float64)
    args = dict(exp=(xi,), log=(X,), compose=(X, Y), inverse=(X,), act=(X, p), adjoint=(X,), jac_right=(xi,),
                jac_left=(xi,), jac_right_inv=(xi,), jac_left_inv=(xi,), plus=(X, xi), minus=(Y, X), project=(M,))
    direct = g._G._direct
    assert direct and set(direct) <= set(args), sorted(direct)
    return {key: tuple(a.to(dtype) for a in args[key]) for key in direct}


class _Ops(TorchDispatchMode):
    """Records the ops a call dispatches (the top-level ones: what the C++ kernels call inside is not seen)."""

    def __init__(self):
        super().__init__()
        self.names = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.names.append(str(func.overloadpacket).replace("torchlie.", "torchlie::"))
        return func(*args, **(kwargs or {}))


def _full(monkeypatch):
    """Every public function on its full path (validation first), as without the direct path (the group functions'
    factories and try_direct, which the others call, all ask _group._eager_ops)."""
    monkeypatch.setattr(_group, "_eager_ops", lambda x: None)


def _views(args):
    """The arguments as transposed-batch views and as zero-stride expansions of one element (same shapes)."""
    return ([a.unsqueeze(0).expand(2, *a.shape).transpose(0, 1).select(1, 1) for a in args],
            [a[:1].expand(a.shape) for a in args])


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32, torch.float16])
@each_cpp_group
def test_direct_path_gives_what_the_full_path_gives(g, dtype, monkeypatch):
    cases = _cases(g, dtype)
    results = {}
    for full in (False, True):
        if full:
            _full(monkeypatch)
        for key, args in cases.items():
            for variant, inputs in enumerate([list(args), *_views(args)]):
                inputs = [a.detach().requires_grad_(dtype != torch.float16) for a in inputs]
                out = getattr(g, key)(*inputs)
                grads = ()
                if dtype != torch.float16:
                    grads = torch.autograd.grad(out, inputs, torch.ones_like(out) / 3)
                results.setdefault((key, variant), []).append((out, grads))
    for (key, variant), ((out, grads), (ref, ref_grads)) in results.items():
        assert out.dtype == ref.dtype == dtype, (key, variant)
        torch.testing.assert_close(out, ref, rtol=0, atol=0, msg=f"{key} {variant}")  # the same op: bit for bit
        for grad, ref_grad in zip(grads, ref_grads):
            torch.testing.assert_close(grad, ref_grad, rtol=0, atol=0, msg=f"{key} {variant} grad")


@each_cpp_group
def test_direct_path_calls_the_op_and_nothing_else(g):
    for key, args in _cases(g).items():
        with _Ops() as ops:
            getattr(g, key)(*args)
        op = "torchlie::" + g._G._direct[key]
        assert ops.names == [op], (key, ops.names)


def _error(fn, *args):
    with pytest.raises(Exception) as info:
        fn(*args)
    return type(info.value), str(info.value)


@each_cpp_group
def test_direct_path_raises_what_the_full_path_raises(g, monkeypatch):
    cases = _cases(g)

    def bad(key, args):
        """Arguments each function refuses: a wrong trailing shape, an integer dtype, two dtypes, a meta tensor
        beside a CPU one, a list."""
        a = args[0]
        yield (a[..., :-1],) + args[1:]
        yield (a.long(),) + args[1:]
        yield ([0.0] * a.shape[-1],) + args[1:]
        if len(args) == 2:
            b = args[1]
            yield a, b.float()
            yield a, b.to("meta")
            yield a, b.tolist()
            yield a, b[..., :-1]
        else:
            yield (a.to("meta")[..., :-1],)

    expected = {}
    for full in (False, True):
        if full:
            _full(monkeypatch)
        for key, args in cases.items():
            for i, inputs in enumerate(bad(key, args)):
                expected.setdefault((key, i), []).append(_error(getattr(g, key), *inputs))
    for case, (direct, full) in expected.items():
        assert direct == full, case
        assert direct[0] in (TypeError, ValueError), (case, direct)
    # membership checks: the direct path is not taken while they are on
    X_bad = g.rand(4, dtype=torch.float64)
    X_bad[1] *= 2.0
    tl.set_checks(True)
    try:
        for key in set(cases) - {"exp", "jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "project"}:
            args = (X_bad,) + cases[key][1:] if key in ("act", "plus") else (X_bad,) * len(cases[key])
            with pytest.raises(ValueError, match=rf"torchlie\.{name(g)}\.{key}: .*flat batch indices \[1\]"):
                getattr(g, key)(*args)
    finally:
        tl.set_checks(False)


@each_cpp_group
def test_python_backend_and_transforms_do_not_take_the_direct_path(g):
    for key, args in _cases(g).items():
        with tl.use_backend("python"), _Ops() as ops:
            getattr(g, key)(*args)
        assert not any(n.startswith("torchlie::") for n in ops.names), (key, ops.names)
    xi = sample_tangent(g, (3,), "random", seed=1)
    J = torch.func.vmap(torch.func.jacrev(g.exp))(xi)  # the transform wrappers (torchlie/_transforms.py)
    assert J.shape == (3, *g.MATRIX_SHAPE, g.DOF)


def test_losses_and_rotation_maps_take_the_direct_path_with_the_full_path_results(monkeypatch):
    gen = torch.Generator().manual_seed(2)
    R1, R2 = tl.so3.rand(5, generator=gen, dtype=torch.float64), tl.so3.rand(5, generator=gen, dtype=torch.float64)
    q = torch.randn(5, 4, generator=gen, dtype=torch.float64)
    x6, x10 = torch.randn(5, 6, generator=gen, dtype=torch.float64), torch.randn(5, 10, generator=gen, dtype=torch.float64)
    calls = [
        (lambda a, b: nn.geodesic_loss(a, b), (R1, R2), "torchlie::so3_relative_angle_reduce"),
        (lambda a, b: nn.chordal_loss(a, b, reduction="sum"), (R1, R2), "torchlie::so3_chordal_reduce"),
        (nn.rotation_angle, (R1,), "torchlie::so3_angle"),
        (tl.so3.to_quaternion, (R1,), "torchlie::so3_to_quaternion"),
        (tl.so3.from_quaternion, (q,), "torchlie::so3_from_quaternion"),
        (nn.sixd_to_matrix, (x6,), "torchlie::so3_from_sixd"),
        (nn.SO3FromSymmetricMatrix(), (x10,), "torchlie::so3_from_symmetric"),
    ]
    direct = []
    for fn, args, op in calls:
        with _Ops() as ops:
            direct.append(fn(*args))
        assert ops.names == [op], ops.names
    for dtype in (torch.float32, torch.float16):  # losses of other dtypes take the full path
        assert nn.geodesic_loss(R1.to(dtype), R2.to(dtype)).dtype == dtype
    with pytest.raises(ValueError, match=r"nn\.geodesic_loss: R_true must have shape"):
        nn.geodesic_loss(R1, R2[..., :2])
    with pytest.raises(ValueError, match=r"so3\.from_quaternion: q must have shape"):
        tl.so3.from_quaternion(q[..., :3])
    _full(monkeypatch)
    for (fn, args, _), out in zip(calls, direct):
        torch.testing.assert_close(out, fn(*args), rtol=0, atol=0)


@each_cpp_group
def test_fake_kernels_refuse_what_the_kernels_refuse(g):
    from torch._subclasses.fake_tensor import FakeTensorMode

    xi = sample_tangent(g, (3,), "random", seed=1)
    X = g.exp(xi)
    exp, log, compose = (getattr(torch.ops.torchlie, f"{g._G.name}_{k}").default for k in ("exp", "log", "compose"))
    for call in (lambda: compose(X, X.to("meta")), lambda: compose(X.to("meta"), X[:2].to("meta")),
                 lambda: log(X.to("meta")[..., :-1]), lambda: exp(xi.to("meta").long())):
        with pytest.raises(RuntimeError, match=r"torchlie::"):
            call()
    assert compose(X.to("meta"), X.to("meta")).shape == X.shape
    with FakeTensorMode() as mode:
        Xf = mode.from_tensor(X)
        with pytest.raises(RuntimeError, match=rf"torchlie::{g._G.name}_compose: input 1"):
            compose(Xf, Xf[:2])
        assert log(Xf).shape == xi.shape
