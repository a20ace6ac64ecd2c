"""torch.compile(fullgraph=True): forward and backward with no graph break, eager results; with
dynamic=True one graph serves every batch size; ``import torchlie`` leaves torch._dynamo unimported."""

import os
import re
import subprocess
import sys
import textwrap

import pytest
import torch
from torch._dynamo.backends.registry import lookup_backend

import torchlie as tl
from torchlie import _backend
import public_api as api
from helpers import each_group, name, point_dim, sample_tangent

pytestmark = pytest.mark.both_backends


@pytest.fixture(autouse=True)
def _fresh_dynamo():
    torch._dynamo.reset()
    yield
    torch._dynamo.reset()


def _loss(g, backend):
    """Under the Python backend, a loss through most of a group's functions; under the C++ backend through
    the ones whose code differs by backend (exp and log: the C++ ops and their backward ops), as
    public_api._maps_fn: the rest is the same Python code, traced under the Python backend."""
    k = point_dim(g)

    def loss(xi, X0):
        X = g.compose(X0, g.exp(xi))
        w = g.log(X)
        if backend == "cpp":
            return (w * w).sum()
        J = g.jac_right_inv(w) @ g.jac_left(xi)[..., :, :1]
        return (w * w).sum() + J.sum() + g.adjoint(X).sum() + g.act(g.inverse(X), X[..., :k, 0]).sum()

    return loss


class GraphCounter:
    """A torch.compile backend that counts the graphs it is given and hands them to ``backend``."""

    def __init__(self, backend: str):
        self.inner = lookup_backend(backend)
        self.graphs = 0

    def __call__(self, gm, example_inputs):
        self.graphs += 1
        return self.inner(gm, example_inputs)


def _one_graph(fn, backend):
    """``fn`` compiled with fullgraph=True, dynamic=True, raising on any recompile; and its counter."""
    counter = GraphCounter(backend)
    return torch.compile(fn, fullgraph=True, dynamic=True, backend=counter), counter


@each_group()
def test_fullgraph_dynamic_forward_and_backward_match_eager(g, torchlie_backend):
    # AOTAutograd (aot_eager) traces the backward too: the closed-form backward passes at a symbolic batch,
    # one graph for batches with elements near π and near the identity (both sides of every branch)
    loss = _loss(g, torchlie_backend)
    compiled, counter = _one_graph(loss, "aot_eager")
    with torch._dynamo.config.patch(error_on_recompile=True):
        for n in (5, 8):  # the first differs from every fixed size (duck sizing would tie them)
            xi = sample_tangent(g, (n,), "random", seed=n).requires_grad_()
            X0 = g.exp(sample_tangent(g, (n,), "near_pi" if n % 2 else "near_identity", seed=n + 1))
            out = compiled(xi, X0)
            (grad,) = torch.autograd.grad(out, xi)
            ref = loss(xi, X0)
            (ref_grad,) = torch.autograd.grad(ref, xi)
            assert torch.allclose(out, ref, atol=1e-12)
            assert torch.allclose(grad, ref_grad, atol=1e-12)
    assert counter.graphs == 1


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


@pytest.mark.parametrize("case_id", api.CASE_IDS)
def test_every_public_function_one_graph_for_ten_batch_sizes(case_id, torchlie_backend):
    """Every public function (each group's __all__, linalg, nn, ForwardKinematics and pose_error), compiled
    with fullgraph=True (a graph break raises) and dynamic=True: one graph for ten batch sizes (a recompile
    raises, naming the guard), eager values and gradients at each. Dynamo alone (backend="eager"); the
    backward graphs are traced by the aot_eager test above."""
    if case_id == "linalg" and torchlie_backend == "cpp":
        pytest.skip("torchlie.linalg does not depend on the backend")
    c = api.case(case_id, torchlie_backend)  # under "cpp", cut to what differs by backend (api._maps_fn)
    compiled, counter = _one_graph(c.fn, "eager")
    with torch._dynamo.config.patch(error_on_recompile=True):
        for n in api.BATCH_SIZES:
            args = [a.requires_grad_(i in c.grad_args) for i, a in enumerate(c.make(n))]
            wrt = [args[i] for i in c.grad_args]
            out = compiled(*args)
            grads = torch.autograd.grad(sum(o.sum() for o in api.floating(out)), wrt)
            ref = c.fn(*args)
            ref_grads = torch.autograd.grad(sum(o.sum() for o in api.floating(ref)), wrt)
            api.assert_same(out, ref)
            api.assert_same(grads, ref_grads, tol=1e-8)
    assert counter.graphs == 1


def test_import_does_not_import_dynamo(torchlie_backend):
    """``import torchlie`` (with the C++ backend, or with TORCHLIE_NO_EXT=1) does not import torch._dynamo
    (~1.8 s), and the first compile in the process works, at a symbolic batch."""
    env = dict(os.environ)
    env.pop("TORCHLIE_BACKEND", None)
    if torchlie_backend == "python":
        env["TORCHLIE_NO_EXT"] = "1"
    else:
        env.pop("TORCHLIE_NO_EXT", None)
    script = textwrap.dedent(
        f"""
        import sys
        import torch
        import torchlie as tl
        assert tl.get_backend() == {torchlie_backend!r}, tl.cpp_status()
        assert "torch._dynamo" not in sys.modules, "import torchlie imported torch._dynamo"
        f = torch.compile(lambda w: tl.se3.log(tl.se3.exp(w)), fullgraph=True, dynamic=True, backend="eager")
        for n in (5, 7):
            w = torch.randn(n, 6, dtype=torch.float64)
            assert torch.allclose(f(w), tl.se3.log(tl.se3.exp(w)), atol=1e-12)
        print("ok")
        """
    )
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-3000:]


def test_constant_result_marks_a_function_as_assume_constant_result_does():
    from torchlie import _common

    def ours():
        return 1.0

    def theirs():
        return 1.0

    torch.compiler.assume_constant_result(theirs)
    _common.constant_result(ours)
    assert ours.__dict__ == theirs.__dict__ and ours.__dict__  # the same (non-empty) mark, nothing else
    assert _common.threshold.__dict__ == theirs.__dict__


def test_where_chain_pick_equals_take_along_dim():
    """so3's gather-free selection (take_along_dim guarded on the batch size under dynamic shapes) picks
    the same entries bit for bit, with the same gradient, and an unpicked NaN stays out of both."""
    gen = torch.Generator().manual_seed(0)
    for dim, shape in ((-1, (7, 3, 3)), (-2, (7, 4, 4))):
        x = torch.randn(*shape, generator=gen, dtype=torch.float64)
        k = torch.randint(0, shape[dim], (7,), generator=gen)
        x[torch.arange(7), (k + 1) % shape[dim]] = float("nan")  # an unpicked row (a column once transposed)
        if dim == -1:
            x = x.mT.contiguous()
        x.requires_grad_()
        w = torch.randn(7, shape[1], generator=gen, dtype=torch.float64)
        picked = tl.so3._pick(x, k[:, None], dim)
        index = k[:, None, None] if dim == -2 else k[:, None, None].expand(7, shape[1], 1)
        ref = torch.take_along_dim(x, index, dim=dim).squeeze(dim)
        assert torch.equal(picked, ref) and torch.isfinite(picked).all()
        (g,) = torch.autograd.grad((picked * w).sum(), x)
        (g_ref,) = torch.autograd.grad((ref * w).sum(), x)
        assert torch.equal(g, g_ref)


# The public functions outside the group table with a direct path: under torch.compile, plain arguments (float32 or
# float64, one batch shape) go straight to the traced op, reading few module attributes, each of which Dynamo
# guards on every call of the compiled function (torchlie/_group.py: try_direct)
def _rotations(n, dtype=torch.float32):
    return tl.so3.rand(n, generator=torch.Generator().manual_seed(n), dtype=dtype)


_TRACED_DIRECT = {
    "so3.from_quaternion": (lambda q: tl.so3.from_quaternion(q), lambda n: (torch.randn(n, 4),)),
    "so3.to_quaternion": (lambda R: tl.so3.to_quaternion(R), lambda n: (_rotations(n),)),
    "nn.SO3FromSixD": (tl.nn.SO3FromSixD(), lambda n: (torch.randn(n, 6),)),
    "nn.SO3FromSymmetricMatrix": (tl.nn.SO3FromSymmetricMatrix(), lambda n: (torch.randn(n, 10),)),
    "nn.rotation_angle": (lambda R: tl.nn.rotation_angle(R), lambda n: (_rotations(n),)),
    "nn.geodesic_loss": (lambda A, B: tl.nn.geodesic_loss(A, B), lambda n: (_rotations(n), _rotations(n + 1)[1:])),
    "nn.chordal_loss": (lambda A, B: tl.nn.chordal_loss(A, B, "sum"), lambda n: (_rotations(n), _rotations(n + 1)[1:])),
    # the group functions with an op (_group.Group._direct), one of each kind of arguments
    "so3.exp": (lambda x: tl.so3.exp(x), lambda n: (torch.randn(n, 3),)),
    "se3.log": (lambda T: tl.se3.log(T), lambda n: (tl.se3.rand(n, generator=torch.Generator().manual_seed(n)),)),
    "so3.jac_right": (lambda x: tl.so3.jac_right(x), lambda n: (torch.randn(n, 3),)),
    "so3.compose": (lambda A, B: tl.so3.compose(A, B), lambda n: (_rotations(n), _rotations(n + 1)[1:])),
    "se3.act": (lambda T, p: tl.se3.act(T, p), lambda n: (tl.se3.rand(n), torch.randn(n, 3))),
    "se2.plus": (lambda X, d: tl.se2.plus(X, d), lambda n: (tl.se2.rand(n), torch.randn(n, 3))),
}


def _recorded_compile(fn, fullgraph=True):
    """``fn`` compiled with a backend that records each graph's calls (getattr, x.is_cpu, left out) and a guard
    filter that records the global guards: (compiled, guards, graphs)."""
    guards, graphs = [], []

    def record(entries):
        guards.extend(e.name for e in entries if e.is_global)
        return [True] * len(entries)

    def backend(gm, example_inputs):
        graphs.append([str(node.target) for node in gm.graph.nodes
                       if node.op == "call_function" and node.target is not getattr])
        return gm

    return torch.compile(fn, fullgraph=fullgraph, backend=backend, options={"guard_filter_fn": record}), guards, graphs


@pytest.mark.parametrize("fn_name", list(_TRACED_DIRECT))
def test_traced_direct_path_reads_few_module_attributes_and_falls_back(fn_name, torchlie_backend):
    fn, make = _TRACED_DIRECT[fn_name]
    compiled, guards, graphs = _recorded_compile(fn)
    args = make(4)
    assert torch.equal(compiled(*args), fn(*args))
    if torchlie_backend == "cpp":
        # one op call, and at most 28 global guards inside the fixture's use_backend block (16 to 27 here; the
        # full path installs 37 to 66; outside a block 10 to 20, test_traced_direct_path_follows_the_default_state)
        targets = graphs[0]
        assert [t for t in targets if "torchlie" in t] and len(targets) == 1, targets
        assert len(guards) <= 28, guards
    # what the traced test sends to the full path: float16 (computed in float32), and for the losses batch shapes
    # that broadcast; the same values as eagerly
    torch._dynamo.reset()
    half = [a.half() for a in args]
    assert torch.equal(compiled(*half), fn(*half))
    if len(args) == 2:
        torch._dynamo.reset()
        pair = (args[0][:1], args[1])
        assert torch.equal(compiled(*pair), fn(*pair))


@pytest.mark.skipif(not tl.cpp_available(), reason="the direct path's op is the C++ library's")
@pytest.mark.parametrize("fn_name", ["so3.to_quaternion", "nn.geodesic_loss", "nn.rotation_angle"])
def test_traced_direct_path_follows_the_default_state(fn_name, torchlie_backend):
    """Outside use_backend, the traced direct path reads the backend and the checks flag through one guarded
    entry (torchlie/_backend.py: TRACED_DIRECT): few guards, and set_checks / set_backend after compiling still
    retrace (membership checks raise; the Python backend calls no op)."""
    if torchlie_backend == "python":
        pytest.skip("runs once, outside the fixture's use_backend block, on the process default")
    fn, make = _TRACED_DIRECT[fn_name]
    torch._dynamo.reset()
    compiled, guards, graphs = _recorded_compile(fn, fullgraph=False)  # a membership check reads data: a break
    args = make(4)
    bad = (args[0] * 2,) + tuple(args[1:])
    outside = _backend._BACKEND_OVERRIDE.set(None)
    try:
        assert tl.get_backend() == "cpp"
        assert torch.equal(compiled(*args), fn(*args))
        assert len(graphs) == 1 and any("torchlie" in t for t in graphs[0]) and len(guards) <= 21, (graphs, guards)
        tl.set_checks(True)  # the full path, traced again, checks membership
        with pytest.raises(ValueError, match="is not a rotation matrix"):
            compiled(*bad)
        tl.set_checks(False)
        assert torch.equal(compiled(*bad), fn(*bad))
        tl.set_backend("python")
        assert torch.allclose(compiled(*args), fn(*args), rtol=1e-6, atol=1e-6)
        assert not any("torchlie" in t for t in graphs[-1]), graphs[-1]
    finally:
        tl.set_checks(False)
        tl.set_backend("cpp")
        _backend._BACKEND_OVERRIDE.reset(outside)
        torch._dynamo.reset()


_DATA_CHECKED = {  # a function whose set_checks(True) validation reads data: (fn, valid args, invalid args, message)
    "so3.log": (tl.so3.log, lambda R: (R,), lambda R: (2 * R,), "is not a rotation matrix"),
    "nn.geodesic_loss": (tl.nn.geodesic_loss, lambda R: (R, R.flip(0)), lambda R: (2 * R, R), "is not a rotation"),
    "so3.mean weights": (lambda R, w: tl.so3.mean(R, weights=w), lambda R: (R, torch.ones(4)),
                         lambda R: (R, -torch.ones(4)), "weights must be non-negative"),
}


@pytest.mark.parametrize("fn_name", list(_DATA_CHECKED))
def test_set_checks_under_compile_runs_eagerly_and_fullgraph_says_why_not(fn_name, torchlie_backend):
    """set_checks(True) under torch.compile: without fullgraph the checks run eagerly between graphs (ValueError on
    bad input, eager results on good input); with fullgraph=True Dynamo's error names the reason and the way out
    (set_checks(False)), not a data-dependent guard deep in torchlie."""
    fn, good, bad, message = _DATA_CHECKED[fn_name]
    R = tl.so3.rand(4, dtype=torch.float64)
    tl.set_checks(True)
    try:
        with pytest.raises(torch._dynamo.exc.Unsupported, match=r"reading their data.*set_checks\(False\)"):
            torch.compile(fn, fullgraph=True)(*good(R))
        torch._dynamo.reset()
        compiled = torch.compile(fn)
        with pytest.raises(ValueError, match=message):
            compiled(*bad(R))
        assert torch.allclose(compiled(*good(R)), fn(*good(R)), atol=1e-12)
    finally:
        tl.set_checks(False)


# torch.func transforms that differentiate, and forward-mode AD, inside a compiled function: the traced paths would
# be differentiated through what Dynamo sees of the ops and Functions, not through their derivative rules (wrong or
# missing derivatives), so torchlie's traced paths refuse there (_common.refuse_traced_autodiff): fullgraph=True
# raises naming torchlie, and without fullgraph Dynamo runs the transform eagerly, with eager results. Never a wrong
# result. vmap alone compiles.
_R2 = tl.so3.rand(5, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
_DIFFERENTIATED = {
    "so3.exp": (tl.so3.exp, lambda: torch.randn(5, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)),
    "so3.log": (tl.so3.log, lambda: tl.so3.rand(5, generator=torch.Generator().manual_seed(3), dtype=torch.float64)),
    "se3.act": (lambda T: tl.se3.act(T, _R2[:, 0]), lambda: tl.se3.rand(5, generator=torch.Generator().manual_seed(4),
                                                                         dtype=torch.float64)),
    "nn.geodesic_loss": (lambda R: tl.nn.geodesic_loss(R, _R2, reduction="none"),
                         lambda: tl.so3.rand(5, generator=torch.Generator().manual_seed(5), dtype=torch.float64)),
    "linalg.expm": (tl.linalg.expm, lambda: 0.3 * torch.randn(5, 3, 3, generator=torch.Generator().manual_seed(6),
                                                             dtype=torch.float64)),
}
_TRANSFORMS = {
    "jacrev": lambda f: torch.func.vmap(torch.func.jacrev(f)),
    "jacfwd": lambda f: torch.func.vmap(torch.func.jacfwd(f)),
    "grad": lambda f: torch.func.grad(lambda a: f(a).square().sum()),
    "jvp": lambda f: (lambda a: torch.func.jvp(f, (a,), (torch.ones_like(a),))[1]),
    "hessian": lambda f: torch.func.hessian(lambda a: f(a).square().sum()),
}
_REFUSED = r"NotImplementedError.*torchlie: a torch.func transform that differentiates"


@pytest.mark.parametrize("transform", list(_TRANSFORMS))
@pytest.mark.parametrize("fn_name", list(_DIFFERENTIATED))
def test_differentiating_transforms_inside_compile_are_refused_or_right(fn_name, transform, torchlie_backend):
    """With fullgraph=True torchlie's refusal, on both backends; without fullgraph the eager result."""
    fn, make = _DIFFERENTIATED[fn_name]
    g, x = _TRANSFORMS[transform](fn), make()
    expected = g(x)
    with pytest.raises(Exception, match=_REFUSED):  # Dynamo wraps the refusal in its own error
        torch.compile(g, fullgraph=True)(x)
    torch._dynamo.reset()
    assert torch.allclose(torch.compile(g)(x), expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("fn_name", ["so3.exp", "nn.geodesic_loss"])
def test_vmap_alone_compiles_with_fullgraph(fn_name, torchlie_backend):
    fn, make = _DIFFERENTIATED[fn_name]
    x = make()
    assert torch.allclose(torch.compile(torch.func.vmap(fn), fullgraph=True)(x), torch.func.vmap(fn)(x),
                          rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("fn_name", ["so3.exp", "so3.log", "linalg.expm"])
def test_forward_ad_inside_compile_raises_with_fullgraph(fn_name, torchlie_backend):
    from torch.autograd import forward_ad

    fn, make = _DIFFERENTIATED[fn_name]

    def tangent(x):
        with forward_ad.dual_level():
            return forward_ad.unpack_dual(fn(forward_ad.make_dual(x, torch.ones_like(x)))).tangent

    with pytest.raises(Exception, match=_REFUSED):
        torch.compile(tangent, fullgraph=True)(make())
