"""The C++ backend: its ops (opcheck), agreement with the Python backend, compile capture, backend
selection and every fallback path (no extension, failed build, stale library).

The rest of the core suite also runs under both backends (tests/conftest.py).
"""

import asyncio
import json
import math
import os
import re
import shutil
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
import torch
import torch.utils.cpp_extension
from torch.library import opcheck

import torchlie as tl
from torchlie import _backend, _common, _cpp, _elementwise

from helpers import (KINDS, OPCHECK_CASES, THETAS, has_scale, name, rotation_part, sample_tangent, tangent_with_angle,
                     torch_threads)

needs_cpp = pytest.mark.skipif(not tl.cpp_available(), reason=f"C++ backend {tl.cpp_status()}")
REPO = Path(__file__).resolve().parent.parent

# The groups with C++ kernels, from the registry (torchlie._group.GROUPS, cpp=True): every test of the ops runs
# for each of them, whatever the rest of the suite's group list holds
CPP_GROUPS = [getattr(tl, g.name) for g in _cpp.cpp_groups()]
each_cpp_group = pytest.mark.parametrize("g", CPP_GROUPS, ids=[g.name for g in _cpp.cpp_groups()])
SIGMAS = [0.0, 1e-8, -1e-8, 1e-3, -1e-3, 0.5, -0.5, 1.0, -1.0, 3.0, -3.0]  # the log-scales of the sweep (Sim(3))
F32_TOL = 2e-6  # float32 against float64, per element's largest entry (tests/test_sim3.py's bound)


def test_constants_header_is_generated_from_the_python_tables():
    assert (REPO / "csrc" / "constants.h").read_text(encoding="utf-8") == _cpp.constants_header()


def _sweep(g, n=16, seed=0, dtype=torch.float64):
    """Every angle of the sweep, ``n`` axes each (for a group with a log-scale, with every σ of SIGMAS)."""
    gen = torch.Generator().manual_seed(seed)
    scales = SIGMAS if has_scale(g) else ["random"]
    return torch.cat([tangent_with_angle(g, (n,), t, gen, dtype, scale=sg) for t in THETAS for sg in scales])


def _rel(a, b):
    """max |a − b| / max(1, |b|), entrywise."""
    return ((a - b).abs() / b.abs().clamp_min(1.0)).max().item()


def _rel_per_element(a, b):
    """Per batch element: max |a − b| over its entries / max(1, its largest |b|), shape (N,)."""
    d = (a - b).abs().flatten(1).amax(1)
    return d / b.abs().flatten(1).amax(1).clamp_min(1.0)


def _op(group, kind):
    return getattr(torch.ops.torchlie, f"{name(group)}_{kind}").default


def _op_inputs(g, batch, dtype, seed=0):
    xi = sample_tangent(g, batch, "random", seed=seed, dtype=dtype)
    X = g.exp(xi)
    gen = torch.Generator().manual_seed(seed + 1)
    gX = torch.randn(X.shape, generator=gen, dtype=dtype)
    gxi = torch.randn(xi.shape, generator=gen, dtype=dtype)
    return {
        "exp": (xi,),
        "log": (X,),
        "exp_backward": (gX, xi),
        "log_backward": (gxi, X, g.log(X)),
        # the derivatives of the backward ops (double backward), implemented in Python
        "exp_backward_vjp": (torch.randn(xi.shape, generator=gen, dtype=dtype), gX, xi),
        "log_backward_vjp": (torch.randn(X.shape, generator=gen, dtype=dtype), gxi, X, g.log(X)),
        # the forward-mode derivatives (torch.func and forward-mode AD)
        "exp_jvp": (xi, torch.randn(xi.shape, generator=gen, dtype=dtype)),
        "log_jvp": (X, g.log(X), torch.randn(X.shape, generator=gen, dtype=dtype)),
    }


@needs_cpp
@each_cpp_group
@pytest.mark.parametrize("batch, requires_grad", OPCHECK_CASES)
def test_opcheck_every_op(g, batch, requires_grad):
    for kind, args in _op_inputs(g, batch, torch.float64).items():
        if kind.endswith("_vjp") and (requires_grad or batch != (4,)):
            continue  # the Python-implemented derivative ops: once per group (tracing them is slow)
        if kind.endswith("_jvp") and requires_grad and name(g) != "so3":
            continue  # the jvp ops' derivatives are the Python references' (for Sim(3) ~30 s to trace): once
        args = tuple(a.detach().clone().requires_grad_(requires_grad) for a in args)
        result = opcheck(_op(g, kind), args)
        assert all(v == "SUCCESS" for v in result.values()), (kind, result)


def _values_and_grads(g, xi, X, seed=3):
    """exp, log and their gradients, as one list (the first-order kernels are C++ in the C++ backend; the
    second derivatives are the Python formulas in both, so they are checked against finite differences in
    test_second_and_third_derivatives_against_finite_differences instead)."""
    x = xi.detach().clone().requires_grad_()
    Xr = X.detach().clone().requires_grad_()
    E, L = g.exp(x), g.log(Xr)
    gen = torch.Generator().manual_seed(seed)
    GE = torch.randn(E.shape, generator=gen, dtype=E.dtype)
    GL = torch.randn(L.shape, generator=gen, dtype=L.dtype)
    (gx,) = torch.autograd.grad(E, x, GE)
    (gX,) = torch.autograd.grad(L, Xr, GL)
    return [E, L, gx, gX]


@needs_cpp
@each_cpp_group
def test_backends_agree_on_the_angle_sweep_float64(g):
    # the sweep, plus the three sample kinds of the harness; measured (this machine): ≤ 2.5e-15 for SO(2) … SE(3),
    # 3.9e-14 for Sim(3) (exp grad at θ = π, σ = 3, where the entries are ~e^σ)
    xi = torch.cat([_sweep(g)] + [sample_tangent(g, (16,), k, seed=1) for k in KINDS])
    with tl.use_backend("python"):
        X = g.exp(xi)
        ref = _values_and_grads(g, xi, X)
    with tl.use_backend("cpp"):
        got = _values_and_grads(g, xi, X)
    for what, a, b in zip(["exp", "log", "exp grad", "log grad"], ref, got):
        assert torch.isfinite(b).all(), what
        assert _rel(b, a) <= 1e-12, (what, _rel(b, a))


@needs_cpp
def test_backends_agree_bit_for_bit_on_signed_zeros_at_pi():
    # the sign of a zero picks ±π in atan2: the non-finite marker must leave −0 alone in both backends
    z = -0.0
    R2 = torch.tensor([[[-1.0, 0.0], [z, -1.0]], [[-1.0, z], [0.0, -1.0]]], dtype=torch.float64)
    T2 = torch.tensor([[[-1.0, 0.0, 1.0], [z, -1.0, 2.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    T3 = torch.eye(4, dtype=torch.float64).repeat(2, 1, 1)
    T3[:, 1, 1] = T3[:, 2, 2] = -1.0
    T3[1, 2, 1] = z
    cases = [(tl.so2.log, R2), (tl.se2.log, T2), (tl.so3.log, T3[:, :3, :3]), (tl.se3.log, T3), (tl.sim3.log, T3)]
    for fn, x in cases:
        with tl.use_backend("python"):
            ref = fn(x)
        with tl.use_backend("cpp"):
            got = fn(x)
        assert torch.equal(got, ref) and torch.equal(got.signbit(), ref.signbit()), (fn, got, ref)
    with tl.use_backend("cpp"):
        assert tl.so2.log(R2)[:, 0].tolist() == [-math.pi, math.pi]


@needs_cpp
@each_cpp_group
def test_backends_agree_float32(g):
    xi = torch.cat([sample_tangent(g, (64,), k, seed=2, dtype=torch.float32) for k in KINDS])
    with tl.use_backend("python"):
        X = g.exp(xi)
        ref = _values_and_grads(g, xi, X)
    with tl.use_backend("cpp"):
        got = _values_and_grads(g, xi, X)
    for a, b in zip(ref, got):
        # both backends round differently in float32 (the same formulas, in another order)
        assert (a - b).abs().max().item() <= 2e-5 * (1.0 + a.abs().amax().item())


@needs_cpp
@each_cpp_group
def test_float32_kernels_within_the_float32_bound_of_float64(g):
    # the C++ float32 kernels (SIMD packs on the CPU) against the Python backend in float64, on the same float32
    # inputs; the log (and its gradient) away from θ = π, where float32 rounding of X makes the axis ambiguous
    # (tests/test_sim3.py does the same). Measured (this machine): ≤ 7.6e-7 (Sim(3) exp grad).
    xi64 = torch.cat([_sweep(g, n=8)] + [sample_tangent(g, (16,), k, seed=1) for k in KINDS])
    with tl.use_backend("python"):
        X32 = g.exp(xi64).float()
    xi32 = xi64.float()
    gen = torch.Generator().manual_seed(2)
    GX = torch.randn(X32.shape, generator=gen, dtype=torch.float32)
    gxi = torch.randn(xi32.shape, generator=gen, dtype=torch.float32)
    L32 = _op(g, "log")(X32)
    got = {"exp": _op(g, "exp")(xi32), "log": L32, "exp_backward": _op(g, "exp_backward")(GX, xi32),
           "log_backward": _op(g, "log_backward")(gxi, X32, L32)}
    refs = tl._group.GROUPS[name(g)].maps.references()
    exp_bwd_ref, log_bwd_ref = refs["exp_backward"], refs["log_backward"]
    with tl.use_backend("python"):
        L64 = g.log(X32.double())
        ref = {"exp": g.exp(xi32.double()), "log": L64, "exp_backward": exp_bwd_ref(GX.double(), xi32.double()),
               "log_backward": log_bwd_ref(gxi.double(), X32.double(), L64)}
    inside = rotation_part(g, xi64).norm(dim=-1) < math.pi - 1e-3
    for kind, a in ref.items():
        assert got[kind].dtype == torch.float32 and torch.isfinite(got[kind]).all(), kind
        err = _rel_per_element(got[kind].double(), a)
        err = err[inside] if kind.startswith("log") else err
        assert err.max().item() <= F32_TOL, (kind, err.max().item())


@needs_cpp
@each_cpp_group
def test_gradcheck_and_gradgradcheck_through_the_ops(g):
    xi = sample_tangent(g, (3,), "random", seed=4).requires_grad_()
    exp, log = _op(g, "exp"), _op(g, "log")
    # log's gradient is the one tangent to the group (as in the Python backend), so log is checked along
    # group paths: exact there, not for ambient perturbations of a matrix
    X = exp(xi).detach()
    for f in (exp, lambda x: log(exp(x)), lambda x: log(X @ exp(x))):
        assert torch.autograd.gradcheck(f, (xi,))
        assert torch.autograd.gradgradcheck(f, (xi,))
    # the backward ops on their own, and third order through the whole chain
    grads = [a.detach().clone().requires_grad_() for a in _op_inputs(g, (3,), torch.float64)["exp_backward"]]
    assert torch.autograd.gradcheck(_op(g, "exp_backward"), tuple(grads))
    assert torch.autograd.gradgradcheck(_op(g, "exp_backward"), tuple(grads))


@needs_cpp
@each_cpp_group
def test_second_and_third_derivatives_against_finite_differences(g):
    # the C++ ops' higher derivatives (the *_vjp ops) against numerical derivatives of their first ones, on
    # both sides of the Taylor switch (θ² = 1) and near π
    gen = torch.Generator().manual_seed(5)
    xi = torch.cat([tangent_with_angle(g, (1,), t, gen) for t in (1e-3, 0.999, 1.001, 2.0, 3.0)])
    xi = xi.requires_grad_()
    with tl.use_backend("cpp"):
        Y = g.exp(sample_tangent(g, (5,), "random", seed=6))
        for f in (g.exp, lambda x: g.log(g.compose(Y, g.exp(x)))):
            assert torch.autograd.gradgradcheck(f, (xi,))

            def first(x, f=f):  # third derivatives of f: second derivatives of its gradient
                (gx,) = torch.autograd.grad((f(x) ** 2).sum(), x, create_graph=True)
                return gx

            assert torch.autograd.gradgradcheck(first, (xi,), fast_mode=True)


# A batch whose chunks of at::parallel_for (2 threads, 1024 elements or more each) end inside a SIMD pack: the
# elements compared alone are the first and last of the batch and those around the chunks' boundary
_SPLIT_BATCH = 2 * 1024 + 19
_ALONE = [*range(0, 19), *range(1020, 1050), *range(_SPLIT_BATCH - 19, _SPLIT_BATCH)]


def _element_op_calls(dtype):
    """(label, op, inputs, output index) for every element op's forward, backward and a loss's fused
    gradients, with finite random inputs (the values need not be group elements for this comparison)"""
    gen = torch.Generator().manual_seed(7)
    rand = lambda *shape: torch.randn(_SPLIT_BATCH, *shape, generator=gen, dtype=dtype)  # noqa: E731
    ops = torch.ops.torchlie
    for op in _elementwise.ELEMENT_OPS.values():
        inputs = tuple(rand(*shape) for shape in op.shapes)
        yield op.name, getattr(ops, op.name).default, inputs, None
        yield op.name + "_backward", getattr(ops, op.name + "_backward").default, (rand(*op.out_shape), *inputs), None
        if op.loss:  # the sums' gradients (mean=False: the unit cotangent does not depend on the batch size)
            yield op.name + "_backward_first", getattr(ops, op.name + "_backward_first").default, (rand(), *inputs), None
            yield op.name + "_reduce_and_grad", getattr(ops, op.name + "_reduce_and_grad").default, (*inputs, False), 1
            for k in (1, 2):
                yield op.name + "_reduce_and_grads", getattr(ops, op.name + "_reduce_and_grads").default, (*inputs, False), k
        if op.scalar:  # the values and their gradients
            for k in (0, 1):
                yield op.name + "_value_and_grad", getattr(ops, op.name + "_value_and_grad").default, inputs, k


@needs_cpp
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_batched_kernels_store_each_element_as_computed_alone(dtype):
    """Every C++ op's batch result, element by element, equals that element computed alone, bit for bit: the
    kernels run whole SIMD packs through an in-register transpose whose full-width stores run on into the next
    elements' entries (csrc/cpu.h: packs_to_rows), a pack's last lanes and a batch of one lane by lane."""
    with torch_threads(2):
        calls = list(_element_op_calls(dtype))
        for g in CPP_GROUPS:
            for kind, args in _op_inputs(g, (_SPLIT_BATCH,), dtype).items():
                if not kind.endswith("_vjp"):  # the vjp ops are Python
                    calls.append((f"{name(g)}_{kind}", _op(g, kind), args, None))
        for label, op, args, index in calls:
            pick = (lambda out: out) if index is None else (lambda out: out[index])  # noqa: E731
            batched = pick(op(*args))
            alone = torch.cat([pick(op(*(a[i:i + 1] if isinstance(a, torch.Tensor) else a for a in args)))
                               for i in _ALONE])
            torch.testing.assert_close(batched[_ALONE], alone, rtol=0, atol=0, equal_nan=True, msg=label)


@needs_cpp
@each_cpp_group
def test_ops_accept_strided_expanded_and_half_inputs(g):
    xi = sample_tangent(g, (6, 5), "random", seed=6)
    X = g.exp(xi)
    exp, log = _op(g, "exp"), _op(g, "log")
    torch.testing.assert_close(exp(xi.mT.contiguous().mT), exp(xi))  # same values, other strides
    torch.testing.assert_close(log(X.transpose(0, 1)), log(X).transpose(0, 1))
    G = torch.ones(()).double().expand(X.shape)  # the zero-stride gradient of .sum()
    torch.testing.assert_close(_op(g, "exp_backward")(G, xi), _op(g, "exp_backward")(G.contiguous(), xi))
    for dtype in (torch.float16, torch.bfloat16):
        out = exp(xi.to(dtype))
        assert out.dtype == dtype
        torch.testing.assert_close(out.double(), exp(xi.to(dtype).double()), atol=2e-2, rtol=2e-2)


@needs_cpp
def test_op_errors_name_the_op_and_shapes():
    with pytest.raises(RuntimeError, match=r"torchlie::so3_exp: input 0 must have shape"):
        torch.ops.torchlie.so3_exp(torch.zeros(4, 2))
    with pytest.raises(RuntimeError, match="floating"):
        torch.ops.torchlie.so3_exp(torch.zeros(4, 3, dtype=torch.int64))
    with pytest.raises(RuntimeError, match="one dtype"):
        torch.ops.torchlie.so3_exp_backward(torch.zeros(4, 3, 3), torch.zeros(4, 3, dtype=torch.float64))


@needs_cpp
def test_compiled_graph_calls_the_cpp_ops():
    graphs = []

    def capture(gm, example_inputs):
        graphs.append(gm.code)
        return gm

    def f(w):
        return tl.se3.log(tl.se3.exp(w)).sum()

    w = torch.randn(5, 6, requires_grad=True)
    with tl.use_backend("cpp"):
        out = torch.compile(f, fullgraph=True, backend=capture)(w)
        out.backward()
        (ref,) = torch.autograd.grad(f(w), w)
    assert "torchlie.se3_exp" in graphs[0] and "torchlie.se3_log" in graphs[0]
    torch.testing.assert_close(w.grad, ref)
    with tl.use_backend("python"):
        torch._dynamo.reset()
        graphs.clear()
        torch.compile(f, fullgraph=True, backend=capture)(w)
        assert "torchlie" not in graphs[0]


@needs_cpp
@each_cpp_group
def test_compiled_fullgraph_dynamic_is_one_graph_of_the_cpp_ops(g):
    # exp, log and their gradients under torch.compile(fullgraph=True, dynamic=True): one graph for every batch
    # size (it calls the C++ ops), and the eager values and gradients
    graphs = []

    def capture(gm, example_inputs):
        graphs.append(gm.code)
        return gm

    def f(x, X):
        return g.exp(x), g.log(X)

    torch._dynamo.reset()
    compiled = torch.compile(f, fullgraph=True, dynamic=True, backend=capture)
    # batch sizes other than 0, 1 and the matrix sizes, which Dynamo specialises or duck-sizes with them
    with tl.use_backend("cpp"), torch._dynamo.config.patch(error_on_recompile=True):
        for n in (5, 7, 11, 16):
            xi = sample_tangent(g, (n,), "random", seed=n)
            X = g.exp(xi)
            x, Xr = xi.clone().requires_grad_(), X.clone().requires_grad_()
            outs = compiled(x, Xr)
            grads = torch.autograd.grad(sum((o * o).sum() for o in outs), (x, Xr))
            x0, X0 = xi.clone().requires_grad_(), X.clone().requires_grad_()
            ref = f(x0, X0)
            ref_grads = torch.autograd.grad(sum((o * o).sum() for o in ref), (x0, X0))
            for a, b in zip(outs + grads, ref + ref_grads):
                torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert len(graphs) == 1, len(graphs)
    assert f"torchlie.{name(g)}_exp" in graphs[0] and f"torchlie.{name(g)}_log" in graphs[0], graphs[0]
    torch._dynamo.reset()


@needs_cpp
@each_cpp_group
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_ops_follow_the_non_finite_rule(g, dtype):
    # one batch element with NaN/±Inf in an entry the op reads: NaN in every output entry of that element (in
    # every gradient entry of what was read: the last row of a homogeneous matrix stays 0); the other elements
    # bit for bit those of the clean batch. 9 elements: the float32 SIMD packs of 8 and a partial pack.
    n, k = g.MATRIX_SHAPE[0], g.DOF
    inputs = _op_inputs(g, (9,), dtype, seed=7)
    rows = int(tl._group.GROUPS[name(g)].read_entries) // n  # the rows of an element the maps read
    for kind in ("exp", "log", "exp_backward", "log_backward", "exp_jvp", "log_jvp"):
        args = inputs[kind]
        clean = _op(g, kind)(*args)
        group_arg = {"exp_backward": 1, "log_backward": 1}.get(kind, 0)  # x of exp, X of log
        for bad in (math.nan, math.inf, -math.inf):
            for entry in (0, k - 1) if args[group_arg].dim() == 2 else ((0, 0), (rows - 1, n - 1)):
                poisoned = [a.clone() for a in args]
                poisoned[group_arg][(8, *entry) if isinstance(entry, tuple) else (8, entry)] = bad
                out = _op(g, kind)(*poisoned)
                assert torch.equal(out[:8], clean[:8]), (kind, bad, entry)
                if kind == "log_backward" and rows < n:
                    assert out[8, rows:].eq(0).all() and out[8, :rows].isnan().all(), (kind, bad, entry)
                else:
                    assert out[8].isnan().all(), (kind, bad, entry, out[8])


_SIMD_CHECK = r"""
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <vector>
#include "simd.h"
using torchlie::FloatPack;
constexpr int kL = torchlie::kFloatLanes;

// |got − exact| in units of the float spacing at exact (the smaller one at a power of 2); a special value
// (NaN, ±Inf, an overflow) other than libm's counts as infinitely wrong
static double ulps(float got, double exact) {
  if (isnan(exact)) return isnan(got) ? 0.0 : INFINITY;
  if (fabs(exact) > 3.4028234663852886e38) return isinf(got) && (got > 0) == (exact > 0) ? 0.0 : INFINITY;
  if (isnan(got) || isinf(got)) return INFINITY;
  const float e = fabsf((float)exact);
  double spacing = (double)nextafterf(e, INFINITY) - e;
  if (e > 0) spacing = fmin(spacing, e - (double)nextafterf(e, 0.0f));
  if (!(spacing > 0)) spacing = ldexp(1.0, -149);
  return fabs((double)got - exact) / spacing;
}

template <typename F, typename R>
static void run(const char* name, const std::vector<float>& xs, F f, R ref) {
  double worst = 0;
  float at = 0;
  for (size_t i = 0; i < xs.size(); i += kL) {
    FloatPack p;
    for (int l = 0; l < kL; ++l) p.x[l] = xs[i + l < xs.size() ? i + l : i];
    const FloatPack y = f(p);
    for (size_t l = 0; l < kL && i + l < xs.size(); ++l) {
      const double u = ulps(y.x[l], ref((double)xs[i + l]));
      if (!(u <= worst)) worst = u, at = xs[i + l];
    }
  }
  printf("%s %.4f %.9g\n", name, worst, at);
}

int main() {
  std::vector<float> ex, em, lg;
  for (int i = 0; i <= 2000000; ++i) ex.push_back(-104.0f + 193.0f * i / 2000000.0f);  // to both overflows
  for (int i = 0; i <= 2000000; ++i) em.push_back(-32.0f + 94.0f * i / 2000000.0f);
  for (int k = -45; k <= 1; ++k)  // small arguments, relative accuracy
    for (int j = 1; j < 1000; ++j) {
      const float v = (float)(j * pow(10.0, k));
      for (float w : {v, -v}) ex.push_back(w), em.push_back(w);
    }
  for (uint32_t b = 1; b < 0x7f800000u; b += 997) {  // every binade of the positive floats, subnormals included
    float v;
    memcpy(&v, &b, 4);
    lg.push_back(v);
  }
  for (int j = -200000; j <= 200000; ++j) lg.push_back(1.0f + j * 5.96046448e-8f);  // around 1
  for (float v : {0.0f, -0.0f, INFINITY, -INFINITY, NAN, -1.0f, 1.0f, 88.72283f, 88.7228394f, 89.0f, 1000.0f,
                  -87.33655f, -103.97f, -1000.0f, 1e-45f, 1e-40f, 3.4028235e38f})
    ex.push_back(v), em.push_back(v), lg.push_back(v);
  printf("pack_bytes %d\n", torchlie::kPackBytes);
  run("exp", ex, [](FloatPack x) { return torchlie::exp_(x); }, [](double x) { return exp(x); });
  run("expm1", em, [](FloatPack x) { return torchlie::expm1_(x); }, [](double x) { return expm1(x); });
  run("log", lg, [](FloatPack x) { return torchlie::log_(x); }, [](double x) { return log(x); });
  return 0;
}
"""


def _pack_flags(pack_bytes):
    """The extension's compiler flags for simd.h's packs of ``pack_bytes`` (32: AVX2 or SSE, 64: AVX-512), or a
    skip where this CPU cannot run them."""
    with pytest.MonkeyPatch.context() as m:
        m.setenv("TORCHLIE_NO_AVX512", "1")
        narrow = [f for f in _cpp._cflags() if f != "-fopenmp"]
    if pack_bytes == 32:
        return narrow
    wide = [f for f in _cpp._cflags() if f != "-fopenmp"]  # the narrow flags where TORCHLIE_NO_AVX512 is set
    if wide == narrow:
        pytest.skip("this CPU has no AVX-512 (F, DQ, VL, BW), or TORCHLIE_NO_AVX512 is set")
    return wide


def _simd_check(tmp_path, source, pack_bytes):
    """Compiles ``source`` (a check program on csrc/simd.h) with the extension's flags for packs of
    ``pack_bytes`` and runs it: its lines "name worst_ulps at..." as {name: worst_ulps} (``pack_bytes``: the
    width it was built with), and its output."""
    cxx = os.environ.get("CXX", "c++")
    if shutil.which(cxx) is None:
        pytest.skip(f"no C++ compiler ({cxx})")
    flags = _pack_flags(pack_bytes)
    (tmp_path / "check.cpp").write_text(source)
    inc = torch.utils.cpp_extension.include_paths()[0]
    cmd = [cxx, "-std=c++17", *flags, f"-I{inc}", f"-I{REPO / 'csrc'}", str(tmp_path / "check.cpp"), "-o",
           str(tmp_path / "check")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-4000:]
    out = subprocess.run([str(tmp_path / "check")], capture_output=True, text=True, timeout=120, check=True).stdout
    return {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}, out


@pytest.mark.parametrize("pack_bytes", [32, 64])
def test_simd_exp_expm1_log_against_libm(tmp_path, pack_bytes):
    # simd.h's float32 exp, expm1 and log (Sim(3)'s kernels run them a pack at a time) against libm in double,
    # built with the extension's flags for both pack widths: within 2 ulp of the correctly rounded result over
    # their whole range, and libm's special values. Measured (x86-64): 1.0, 1.4 and 0.75 ulp with AVX2 and with
    # AVX-512.
    worst, out = _simd_check(tmp_path, _SIMD_CHECK, pack_bytes)
    assert worst.pop("pack_bytes") == pack_bytes, out
    assert set(worst) == {"exp", "expm1", "log"}, out
    assert all(u <= 2.0 for u in worst.values()), out


_SIMD_DOUBLE_CHECK = r"""
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <vector>
#include "simd.h"
using torchlie::DoublePack;
constexpr int kL = torchlie::kDoubleLanes;

// |got − exact| in units of the double spacing at exact (the smaller one at a power of 2); a special value
// (NaN, ±Inf, an overflow) other than the exact one counts as infinitely wrong
static double ulps(double got, long double exact) {
  if (isnan(exact)) return isnan(got) ? 0.0 : INFINITY;
  if (fabsl(exact) > 1.7976931348623157e308L) return isinf(got) && (got > 0) == (exact > 0) ? 0.0 : INFINITY;
  if (isnan(got) || isinf(got)) return INFINITY;
  const double e = fabs((double)exact);
  long double spacing = (long double)nextafter(e, INFINITY) - e;
  if (e > 0) spacing = fminl(spacing, e - (long double)nextafter(e, 0.0));
  if (!(spacing > 0)) spacing = ldexpl(1.0L, -1074);
  return (double)(fabsl((long double)got - exact) / spacing);
}

template <typename F, typename R>
static void run(const char* name, const std::vector<double>& xs, const std::vector<double>& ys, F f, R ref) {
  double worst = 0, at = 0, at2 = 0;
  for (size_t i = 0; i < xs.size(); i += kL) {
    DoublePack p, q;
    for (int l = 0; l < kL; ++l) {
      const size_t k = i + l < xs.size() ? i + l : i;
      p.x[l] = xs[k];
      q.x[l] = ys.empty() ? 0.0 : ys[k];
    }
    const DoublePack y = f(p, q);
    for (size_t l = 0; l < kL && i + l < xs.size(); ++l) {
      const double u = ulps(y.x[l], ref((long double)xs[i + l], ys.empty() ? 0.0L : (long double)ys[i + l]));
      if (!(u <= worst)) worst = u, at = xs[i + l], at2 = ys.empty() ? 0.0 : ys[i + l];
    }
  }
  printf("%s %.4f %.17g %.17g\n", name, worst, at, at2);
}

int main() {
  std::vector<double> trig, ex, em, lg, ay, ax, none;
  for (int i = 0; i <= 2000000; ++i) trig.push_back(-20.0 + 40.0 * i / 2000000.0);
  for (int i = 0; i <= 200000; ++i) trig.push_back(-1.2e5 + 2.4e5 * i / 200000.0);  // to the libm lanes
  for (int j = -5000; j <= 5000; ++j)  // next to multiples of π/2
    for (double d : {-1e-9, 0.0, 1e-9}) trig.push_back(j * 1.5707963267948966 + d);
  for (int i = 0; i <= 2000000; ++i) ex.push_back(-746.0 + 1456.0 * i / 2000000.0);  // to both overflows
  for (int i = 0; i <= 2000000; ++i) em.push_back(-42.0 + 84.0 * i / 2000000.0);
  for (int k = -320; k <= 0; ++k)  // small arguments, relative accuracy
    for (int j = 1; j < 100; ++j) {
      const double v = j * pow(10.0, k);
      for (double w : {v, -v}) ex.push_back(w), em.push_back(w), trig.push_back(w);
    }
  for (uint64_t b = 1; b < 0x7ff0000000000000ULL; b += 0x7ff0000000000000ULL / 3000000) {  // every binade
    double v;
    memcpy(&v, &b, 8);
    lg.push_back(v);
  }
  for (int j = -200000; j <= 200000; ++j) lg.push_back(1.0 + j * 1.1102230246251565e-16 * 1000);  // around 1
  const double specials[] = {0.0, -0.0, INFINITY, -INFINITY, NAN, -1.0, 1.0, 709.782712893384, 709.79, 710.0,
                             1000.0, -745.1332191019412, -745.2, -746.0, -1000.0, 5e-324, 1e-310,
                             1.7976931348623157e308, 40.0, -40.0, 40.5, 1e5, -1e5, 1e300};
  for (double v : specials) ex.push_back(v), em.push_back(v), lg.push_back(v), trig.push_back(v);
  // atan2 over magnitudes, signs and zeros
  const double mags[] = {1.7976931348623157e308, 1.5e308, 9e307, 0.0, 1e-300, 1e-20, 1e-8, 0.001, 0.1, 0.19891236737965800, 0.2, 0.4142135623730950,
                         0.5, 0.6681786379192989, 0.7, 1.0, 1.5, 3.0, 10.0, 1e8, 1e20, 1e300};
  for (double a : mags)
    for (double b : mags)
      for (double sy : {1.0, -1.0})
        for (double sx : {1.0, -1.0}) ay.push_back(sy * a), ax.push_back(sx * b);
  for (int i = 0; i <= 1000000; ++i) {  // around the circle
    const double t = -3.2 + 6.4 * i / 1000000.0;
    ay.push_back(sin(t) * 2.5), ax.push_back(cos(t) * 2.5);
  }
  for (int i = 0; i <= 1000000; ++i) {  // the ratio over [0, 2]
    ay.push_back(2.0 * i / 1000000.0), ax.push_back(1.0);
  }
  printf("pack_bytes %d\n", torchlie::kPackBytes);
  run("sin", trig, none, [](DoublePack x, DoublePack) { return torchlie::sin_(x); }, [](long double x, long double) { return sinl(x); });
  run("cos", trig, none, [](DoublePack x, DoublePack) { return torchlie::cos_(x); }, [](long double x, long double) { return cosl(x); });
  run("atan2", ay, ax, [](DoublePack y, DoublePack x) { return torchlie::atan2_(y, x); },
      [](long double y, long double x) { return atan2l(y, x); });
  run("exp", ex, none, [](DoublePack x, DoublePack) { return torchlie::exp_(x); }, [](long double x, long double) { return expl(x); });
  run("expm1", em, none, [](DoublePack x, DoublePack) { return torchlie::expm1_(x); },
      [](long double x, long double) { return expm1l(x); });
  run("log", lg, none, [](DoublePack x, DoublePack) { return torchlie::log_(x); }, [](long double x, long double) { return logl(x); });
  return 0;
}
"""


@pytest.mark.parametrize("pack_bytes", [32, 64])
def test_simd_double_against_long_double(tmp_path, pack_bytes):
    # simd.h's float64 pack (every float64 CPU kernel runs on it): sin, cos, atan2, exp, expm1 and log against
    # the x87 long-double libm (64-bit significands, so the reference is exact to ~1/2000 ulp of a double),
    # built with the extension's flags for both pack widths: within 2.5 ulp over their whole range (libm's own
    # lanes included for sin/cos beyond 10⁵), and libm's special values. Measured (x86-64, AVX2 and AVX-512
    # alike): sin 1.33, cos 1.24, atan2 2.04, exp 0.99, expm1 1.71, log 0.81 ulp.
    worst, out = _simd_check(tmp_path, _SIMD_DOUBLE_CHECK, pack_bytes)
    assert worst.pop("pack_bytes") == pack_bytes, out
    assert set(worst) == {"sin", "cos", "atan2", "exp", "expm1", "log"}, out
    assert all(u <= 2.5 for u in worst.values()), out


_ROWS_CHECK = r"""
#include <stdio.h>
#include <sys/mman.h>
#include <unistd.h>
#include <vector>
#include "cpu.h"
using namespace torchlie;

// n entries of S that end where an unreadable, unwritable page begins: an access past them faults
template <typename S>
static S* before_guard(size_t n) {
  const size_t page = sysconf(_SC_PAGESIZE), bytes = (n * sizeof(S) + page - 1) / page * page;
  char* base = static_cast<char*>(mmap(nullptr, bytes + page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0));
  mprotect(base + bytes, page, PROT_NONE);
  return reinterpret_cast<S*>(base + bytes) - n;
}

// load_packs then store_packs over rows of K entries (contiguous, strided, one element for all, a short last
// block): the entries come back where they were, and nothing past the m rows is written; then a whole
// contiguous block whose rows end at a guard page, loaded and stored (no access past its last row)
template <typename P, int K>
static int round_trip() {
  using S = typename Real<P>::type;
  constexpr int L = cpu::kLanes<P>;
  int bad = 0;
  for (int m = 1; m <= L; ++m)
    for (int layout = 0; layout < 3; ++layout) {  // contiguous; strided (rows of K + 3, entries 2 apart); s0 = 0
      const int64_t s1 = layout == 1 ? 2 : 1, s0 = layout == 1 ? 2 * K + 3 : (layout == 2 ? 0 : K);
      std::vector<S> in(3 * L * (2 * K + 3) + 1), out(2 * L * K + 7, S(-7));
      for (size_t j = 0; j < in.size(); ++j) in[j] = S(j + 1);
      P packs[K];
      cpu::load_packs<K>(Arg{in.data(), s0, s1}, L, m, packs);
      cpu::store_packs<K>(packs, m, out.data() + K);
      for (int l = 0; l < m; ++l)
        for (int k = 0; k < K; ++k) bad += out[K + l * K + k] != in[(L + (layout == 2 ? 0 : l)) * s0 + k * s1];
      for (int j = 0; j < K; ++j) bad += out[j] != S(-7);
      for (size_t j = K + m * K; j < out.size(); ++j) bad += out[j] != S(-7);
    }
  S* in = before_guard<S>(L * K);
  S* out = before_guard<S>(L * K);
  for (int j = 0; j < L * K; ++j) in[j] = S(j + 1);
  P packs[K];
  cpu::load_packs<K>(Arg{in, K, 1}, 0, L, packs);
  cpu::store_packs<K>(packs, L, out);
  for (int j = 0; j < L * K; ++j) bad += out[j] != in[j];
  return bad;
}

// every remainder of K modulo 16, 8 and 4 with up to three whole blocks of entries, and the ops' widest rows (49)
template <typename P, int... K>
static int all_widths(std::integer_sequence<int, K...>) {
  return (round_trip<P, K + 1>() + ...) + round_trip<P, 49>();
}

int main() {
  printf("pack_bytes %d\n", kPackBytes);
  printf("float %d\n", all_widths<FloatPack>(std::make_integer_sequence<int, 33>{}));
  printf("double %d\n", all_widths<DoublePack>(std::make_integer_sequence<int, 33>{}));
  return 0;
}
"""


@pytest.mark.parametrize("pack_bytes", [32, 64])
def test_cpu_rows_to_packs_and_back(tmp_path, pack_bytes):
    # cpu.h's loads of rows into packs (8 × 8 or 4 × 4 transposes in registers, two of them per AVX-512 pack) and
    # stores back, for rows of 1 to 33 and of 49 entries (every remainder modulo 16, 8 and 4; the ops' widest), float and double, every count of elements in
    # a short last block, contiguous, strided and broadcast (stride 0) inputs: the round trip is exact, nothing
    # outside the block's rows is written, and a block that ends at a guard page is read and written without a
    # fault (a read or write past its last row would kill the check program)
    bad, out = _simd_check(tmp_path, _ROWS_CHECK, pack_bytes)
    assert bad == {"pack_bytes": pack_bytes, "float": 0, "double": 0}, out


@needs_cpp
def test_forward_ad_and_functorch_match_independent_references():
    gen = torch.Generator().manual_seed(0)
    w = torch.randn(4, 3, dtype=torch.float64, generator=gen)
    w = w * (3.0 / w.norm(dim=-1, keepdim=True)).clamp(max=1.0)  # |ω| ≤ 3 < π: log ∘ exp is the identity
    v = torch.randn(4, 3, dtype=torch.float64, generator=gen)
    with tl.use_backend("cpp"):
        _, jvp = torch.func.jvp(tl.so3.exp, (w,), (v,))
        jac = torch.func.vmap(torch.func.jacfwd(lambda x: tl.so3.log(tl.so3.exp(x))))(w)
    # independent references: the matrix exponential's own jvp; log ∘ exp is the identity for |ω| < π
    _, jvp_ref = torch.func.jvp(lambda x: torch.linalg.matrix_exp(tl.so3.hat(x)), (w,), (v,))
    torch.testing.assert_close(jvp, jvp_ref, rtol=0, atol=1e-13)
    assert (w.norm(dim=-1) < math.pi).all()
    torch.testing.assert_close(jac, torch.eye(3, dtype=torch.float64).expand(4, 3, 3), rtol=0, atol=1e-13)


@pytest.mark.skipif(shutil.which("nvcc") is None, reason="nvcc not installed")
def test_cuda_source_compiles_with_nvcc(tmp_path):
    # No GPU here: the CUDA kernels (csrc/cuda.cu, on lie.h) are at least compiled, against this torch's
    # headers. A CPU build of torch lacks one generated CUDA header, stubbed for the check. Unoptimised and
    # to PTX only (no ptxas): every host and device template is still parsed and instantiated, in 61 s
    # instead of 128 s with the build's -O3 and SASS.
    stub = tmp_path / "c10" / "cuda" / "impl"
    stub.mkdir(parents=True)
    (stub / "cuda_cmake_macros.h").write_text("#pragma once\n")
    inc = Path(torch.utils.cpp_extension.include_paths()[0])
    flags = [f for f in _cpp._CUDA_FLAGS if not f.startswith("-O")]
    cmd = ["nvcc", "-std=c++17", *flags, "-O0", "-Xcicc", "-O0", "-arch=compute_75", "-code=compute_75",
           f"-I{tmp_path}", f"-I{inc}",
           f"-I{inc / 'torch' / 'csrc' / 'api' / 'include'}", f"-I{REPO / 'csrc'}", "-c",
           str(REPO / "csrc" / "cuda.cu"), "-o", str(tmp_path / "cuda.o")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-4000:]


def test_backend_selection_api():
    start = tl.get_backend()
    assert start == ("cpp" if tl.cpp_available() else "python")
    with tl.use_backend("python"):
        assert tl.get_backend() == "python"
    assert tl.get_backend() == start
    with pytest.raises(ValueError, match="one of"):
        tl.set_backend("cuda")
    with pytest.raises(ValueError):
        with tl.use_backend("fortran"):
            pass
    assert tl.get_backend() == start
    assert isinstance(tl.cpp_status(), str)



@pytest.fixture
def selectable(monkeypatch):
    """Both backends selectable, and the process default restored after. Only the selection is
    exercised (no op is called), so without the C++ library "cpp" is made selectable."""
    if not tl.cpp_available():
        monkeypatch.setitem(_backend._AVAILABLE, "cpp", True)
    default = _backend._BACKEND["default"]
    yield
    _backend._BACKEND["default"] = default
    _backend._derive_traced()


def _seen():
    """This thread's backend, as get_backend and as the hot path (cpp_ops) see it."""
    name = tl.get_backend()
    assert (_backend.cpp_ops(torch.zeros(3)) is not None) == (name == "cpp")
    return name


def test_use_backend_is_per_thread(selectable):
    tl.set_backend("python")
    inside, both_out = threading.Barrier(3), threading.Barrier(3)
    a_out, default_changed = threading.Event(), threading.Event()
    seen = {}

    def worker(name, other_exits_first):
        with tl.use_backend(name):
            inside.wait(timeout=30)  # both blocks (and the main thread's check) overlap here
            seen[name, "inside"] = _seen()
            default_changed.wait(timeout=30)
            seen[name, "after set_backend"] = _seen()  # the block's backend still wins
            if other_exits_first:
                a_out.wait(timeout=30)
                seen[name, "other out"] = _seen()  # the other thread leaving changes nothing here
        if not other_exits_first:
            a_out.set()
        both_out.wait(timeout=30)
        seen[name, "out"] = _seen()

    threads = [threading.Thread(target=worker, args=("cpp", False)),
               threading.Thread(target=worker, args=("python", True))]
    for t in threads:
        t.start()
    inside.wait(timeout=30)
    seen["main", "inside"] = _seen()  # the default, untouched by either block
    tl.set_backend("cpp")
    default_changed.set()
    both_out.wait(timeout=30)
    for t in threads:
        t.join(timeout=30)
    assert seen == {
        ("cpp", "inside"): "cpp", ("python", "inside"): "python", ("main", "inside"): "python",
        ("cpp", "after set_backend"): "cpp", ("python", "after set_backend"): "python",
        ("python", "other out"): "python", ("cpp", "out"): "cpp", ("python", "out"): "cpp",
    }
    assert _seen() == "cpp"


def test_use_backend_is_per_asyncio_task(selectable):
    tl.set_backend("python")
    seen = []

    async def task(name, entered, go):
        with tl.use_backend(name):
            entered.set()
            await go.wait()  # the other task runs its block meanwhile
            seen.append((name, _seen()))
        seen.append((name + " out", _seen()))

    async def main():
        e1, e2, go = asyncio.Event(), asyncio.Event(), asyncio.Event()
        t1 = asyncio.create_task(task("cpp", e1, go))
        t2 = asyncio.create_task(task("python", e2, go))
        await e1.wait()
        await e2.wait()
        seen.append(("main", _seen()))
        go.set()
        await asyncio.gather(t1, t2)

    asyncio.run(main())
    assert sorted(seen) == sorted([("main", "python"), ("cpp", "cpp"), ("python", "python"),
                                   ("cpp out", "python"), ("python out", "python")])


def test_no_ext_accepts_the_usual_boolean_spellings(monkeypatch):
    for value, expected in (("1", True), ("TRUE", True), ("yes", True), ("On", True), ("0", False),
                            ("false", False), ("No", False), ("off", False), ("", False), (" ", False)):
        monkeypatch.setenv("TORCHLIE_NO_EXT", value)
        assert _cpp.env_flag("TORCHLIE_NO_EXT") is expected, value
    monkeypatch.setenv("TORCHLIE_NO_EXT", "maybe")
    with pytest.warns(RuntimeWarning, match="TORCHLIE_NO_EXT='maybe'"):
        assert _cpp.env_flag("TORCHLIE_NO_EXT") is False
    monkeypatch.delenv("TORCHLIE_NO_EXT")
    assert _cpp.env_flag("TORCHLIE_NO_EXT") is False


# --------------------------------------------------------------------------------------------------
# fallback paths, each in a fresh interpreter
# --------------------------------------------------------------------------------------------------
_PROBE = textwrap.dedent("""
    import warnings
    warnings.simplefilter("always")
    import torch, torchlie as tl
    R = tl.so3.exp(torch.tensor([[0.0, 0.0, 3.0]]))
    assert abs(tl.so3.log(R)[0, 2].item() - 3.0) < 1e-6
    print("BACKEND", tl.get_backend(), tl.cpp_available())
""")


def _run(env_extra, code=_PROBE, args=()):
    env = dict(os.environ, **env_extra)
    for name in ("TORCHLIE_BACKEND", "TORCHLIE_NO_EXT"):
        if name not in env_extra:
            env.pop(name, None)
    p = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout, p.stderr


def test_set_backend_cpp_without_the_extension_raises():
    code = textwrap.dedent("""
        import torchlie as tl
        try:
            tl.set_backend("cpp")
        except RuntimeError as e:
            print("RAISED", e)
        print("BACKEND", tl.get_backend())
    """)
    out, _ = _run({"TORCHLIE_NO_EXT": "1"}, code)
    assert "RAISED torchlie.set_backend('cpp'): the C++ extension is not available: TORCHLIE_NO_EXT is set" in out
    assert "BACKEND python" in out


def test_missing_cpp_sources_fall_back_with_a_warning(tmp_path):
    # an installed package without its csrc/ copy (torchlie/_csrc): Python backend, and a warning that says so
    shutil.copytree(REPO / "torchlie", tmp_path / "torchlie", ignore=shutil.ignore_patterns("__pycache__", "_csrc"))
    env = dict(os.environ, PYTHONPATH=str(tmp_path), TORCHLIE_BUILD_DIR=str(tmp_path / "build"))
    for name in ("TORCHLIE_BACKEND", "TORCHLIE_NO_EXT"):
        env.pop(name, None)
    p = subprocess.run([sys.executable, "-c", _PROBE], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    assert "BACKEND python False" in p.stdout
    assert "the C++ sources (csrc/) are not installed" in p.stderr
    assert not (tmp_path / "build").exists()  # nothing was built


def test_no_ext_environment_variable_gives_the_python_backend():
    out, err = _run({"TORCHLIE_NO_EXT": "1"})
    assert "BACKEND python False" in out
    assert "Warning" not in err  # a deliberate choice, not a failure


def test_failed_build_falls_back_with_a_warning(tmp_path):
    # no compiler: the build fails, import still works, and the failure is remembered for this compiler
    env = {"TORCHLIE_BUILD_DIR": str(tmp_path), "CXX": str(tmp_path / "no-such-compiler")}
    out, err = _run(env)
    assert "BACKEND python False" in out
    (failed,) = tmp_path.glob("*/FAILED")
    assert "C++ backend is not available: the build failed" in err
    assert f"{tmp_path / 'no-such-compiler'}: not found" in err  # the first error line
    assert str(failed) in err and "python -m torchlie.build --clean" in err
    out, err = _run(env)  # second import: no second build attempt, the same error quoted
    assert "BACKEND python False" in out and "earlier build with this compiler failed" in err
    assert "no-such-compiler: not found" in err and "compiling" not in err


def test_library_that_no_longer_loads_is_rebuilt_else_falls_back_with_a_warning(tmp_path, monkeypatch):
    # what an extension built for another torch looks like to the loader: a library that fails to load,
    # though it is the file BUILT records. It is deleted and rebuilt; with no compiler that fails too.
    monkeypatch.setenv("TORCHLIE_BUILD_DIR", str(tmp_path))
    d = _cpp.build_dir()
    (d / "build").mkdir(parents=True)
    lib = d / "build" / "torchlie_ext.so"
    lib.write_bytes(b"not a shared library")
    (d / "BUILT").write_text(json.dumps({"library": "build/torchlie_ext.so", "size": lib.stat().st_size,
                                         "sha256": _cpp._sha256(lib)}))
    out, err = _run({"TORCHLIE_BUILD_DIR": str(tmp_path), "CXX": str(tmp_path / "no-such-compiler")})
    assert "BACKEND python False" in out
    assert f"{lib} does not load" in err and "rebuilding" in err
    assert "C++ backend is not available: the build failed" in err and "python -m torchlie.build --clean" in err
    assert not lib.exists() and not (d / "BUILT").exists()


@needs_cpp
def test_no_ext_false_keeps_the_extension_and_an_unknown_value_warns():
    out, err = _run({"TORCHLIE_NO_EXT": "false"})
    assert "BACKEND cpp True" in out and "Warning" not in err
    out, err = _run({"TORCHLIE_NO_EXT": "sometimes"})
    assert "BACKEND cpp True" in out and "TORCHLIE_NO_EXT='sometimes'" in err


# --------------------------------------------------------------------------------------------------
# without the library the torchlie:: ops still exist (from Python): exported and traced graphs run
# --------------------------------------------------------------------------------------------------
def test_python_schemas_are_the_ones_csrc_defines():
    # csrc/ops.cpp defines each op with the schema macro generated from _cpp.SCHEMAS (constants.h is checked
    # current by test_constants_header_is_generated_from_the_python_tables)
    text = (REPO / "csrc" / "ops.cpp").read_text(encoding="utf-8")
    defined = re.findall(r'm\.def\(#grp "_(\w+)" TORCHLIE_SCHEMA_(\w+)\)', text)
    assert [op for op, _ in defined] == list(_cpp.SCHEMAS)
    assert all(op == macro for op, macro in defined)
    header = (REPO / "csrc" / "constants.h").read_text(encoding="utf-8")
    schemas = dict(re.findall(r'#define TORCHLIE_SCHEMA_(\w+) "(.*)"', header))
    elements = {e.name + kind: e.schema(kind) for e in _elementwise.ELEMENT_OPS.values() for kind in e.kinds}
    assert schemas == {**_cpp.SCHEMAS, **_cpp.KINEMATICS_SCHEMAS, **elements}
    # the kinematics ops (csrc/kinematics.cpp), each with its own macro
    kin = re.findall(r'm\.def\("(\w+)" TORCHLIE_SCHEMA_(\w+)\)', (REPO / "csrc" / "kinematics.cpp").read_text(encoding="utf-8"))
    assert [op for op, _ in kin] == list(_cpp.KINEMATICS_SCHEMAS) and all(op == macro for op, macro in kin)
    for op, schema in _cpp.KINEMATICS_SCHEMAS.items():
        assert str(getattr(torch.ops.torchlie, op).default._schema) == f"torchlie::{op}{schema}"
    # the element ops: each defined with its own macro, and every one of them registered in this process
    defined = re.findall(r'm\.def\(#op (?:"(\w+)" )?TORCHLIE_SCHEMA_##op(?:##(\w+))?\)', text)
    assert sorted(a for a, _ in defined) == sorted(b for _, b in defined)
    assert {a for a, _ in defined} | {""} == {kind for e in _elementwise.ELEMENT_OPS.values() for kind in e.kinds}
    for e in _elementwise.ELEMENT_OPS.values():
        for kind in e.kinds:
            assert str(getattr(torch.ops.torchlie, e.name + kind).default._schema) == f"torchlie::{e.name}{kind}" + e.schema(kind)


_FALLBACK_OPS = textwrap.dedent("""
    import json, torch, torchlie as tl
    from torch.library import opcheck
    assert tl.get_backend() == "python" and not tl.cpp_available()
    names = [f"{g}_{k}" for g in json.loads(%r) for k in json.loads(%r)] + json.loads(%r)
    print(json.dumps({n: str(getattr(torch.ops.torchlie, n).default._schema) for n in names}))
    w = torch.randn(4, 3, dtype=torch.float64)
    X = tl.so3.exp(w)
    g = torch.randn(4, 3, 3, dtype=torch.float64)
    for op, args in (("so3_exp", (w,)), ("so3_log", (X,)), ("so3_exp_backward", (g, w)),
                     ("so3_log_backward", (w, X, tl.so3.log(X))), ("so3_relative_angle", (X, X.flip(0))),
                     ("so3_relative_angle_reduce", (X, X.flip(0), True)), ("so3_project", (g,))):
        args = tuple(a.clone().requires_grad_() if isinstance(a, torch.Tensor) else a for a in args)
        result = opcheck(getattr(torch.ops.torchlie, op).default, args)
        assert all(v == "SUCCESS" for v in result.values()), (op, result)
    # a scalar op's value_and_grad (its reference differentiates with torch.func, which opcheck's schema check cannot
    # run under its mode): the op and its backward for ones, and its Python-registered derivatives
    ops = torch.ops.torchlie
    value, grad = ops.so3_angle_value_and_grad(X)
    assert torch.equal(value, ops.so3_angle(X))
    assert torch.allclose(grad, ops.so3_angle_backward(torch.ones(4, dtype=torch.float64), X), rtol=0, atol=1e-15)
    z = torch.zeros(4, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda z: ops.so3_angle_value_and_grad(tl.so3.plus(X, z)), (z,))
    # the kinematics ops, on a revolute joint about z and a prismatic one along x below it, then a fixed frame
    S = torch.eye(4, dtype=torch.float64).repeat(3, 1, 1)
    S[:, :3, 3] = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64)
    screws = torch.tensor([[0, 0, 0, 0, 0, 1], [1, 0, 0, 0, 0, 0]], dtype=torch.float64)
    terms = tl.kinematics._local_terms(S, screws, [0, 1, -1])
    tree = [-1, 0, 1, 0, 1, 2, 1, -1, 0]
    q = torch.randn(4, 2, dtype=torch.float64)
    T = torch.ops.torchlie.fk(q, terms, screws, tree)
    for op, args in (("fk", (q.clone().requires_grad_(), terms, screws, tree)),
                     ("fk_backward", (torch.randn_like(T), T, screws, tree)),
                     ("fk_jacobian", (q, terms, screws, tree, 2, 1))):
        result = opcheck(getattr(torch.ops.torchlie, op).default, args)
        assert all(v == "SUCCESS" for v in result.values()), (op, result)
""")


@needs_cpp
def test_fallback_defines_the_ops_with_the_same_schemas():
    # the ops defined from Python where the library is not loaded, against the C++ library's (this process)
    groups = [g.name for g in _cpp.cpp_groups()]
    elements = [e.name + kind for e in _elementwise.ELEMENT_OPS.values() for kind in e.kinds]
    elements += list(_cpp.KINEMATICS_SCHEMAS)
    out, err = _run({"TORCHLIE_NO_EXT": "1"},
                    _FALLBACK_OPS % (json.dumps(groups), json.dumps(list(_cpp.SCHEMAS)), json.dumps(elements)))
    schemas = json.loads(out.splitlines()[-1])
    assert len(schemas) == len(groups) * len(_cpp.SCHEMAS) + len(elements)
    for name, schema in schemas.items():
        assert schema == str(getattr(torch.ops.torchlie, name).default._schema)


_EXPORT = textwrap.dedent("""
    import sys, torch, torchlie as tl
    out = sys.argv[1]
    assert tl.get_backend() == "cpp"

    class Round(torch.nn.Module):
        def __init__(self, g):
            super().__init__()
            self.g = g

        def forward(self, w):
            return self.g.log(self.g.exp(w))

    ref = {}
    for name, g, dof in (("so3", tl.so3, 3), ("se3", tl.se3, 6), ("sim3", tl.sim3, 7)):
        w = torch.randn(5, dof, dtype=torch.float64, generator=torch.Generator().manual_seed(dof))
        ep = torch.export.export(Round(g), (w,))
        assert f"torchlie.{name}_exp" in ep.graph_module.code, ep.graph_module.code
        torch.export.save(ep, f"{out}/{name}.pt2")
        torch.jit.trace(Round(g), (w,)).save(f"{out}/{name}.jit")
        ref[name] = (w, Round(g)(w))
    torch.save(ref, f"{out}/ref.pt")
""")

_LOAD = textwrap.dedent("""
    import sys, torch, torchlie as tl
    out = sys.argv[1]
    assert tl.get_backend() == "python" and not tl.cpp_available()
    for name, (w, expected) in torch.load(f"{out}/ref.pt").items():
        g = getattr(tl, name)
        for how, module in (("export", torch.export.load(f"{out}/{name}.pt2").module()),
                            ("jit", torch.jit.load(f"{out}/{name}.jit"))):
            x = w.clone().requires_grad_()
            got = module(x)
            assert (got - expected).abs().max().item() <= 1e-12, (name, how)
            (grad,) = torch.autograd.grad(got.pow(2).sum(), x)  # gradients flow through the Python ops
            y = w.clone().requires_grad_()
            (ref,) = torch.autograd.grad(g.log(g.exp(y)).pow(2).sum(), y)
            assert (grad - ref).abs().max().item() <= 1e-12, (name, how, "grad")
            print("OK", name, how)
""")


@needs_cpp
def test_exported_and_traced_graphs_run_without_the_library(tmp_path):
    _run({}, _EXPORT, args=[str(tmp_path)])
    out, _ = _run({"TORCHLIE_NO_EXT": "1"}, _LOAD, args=[str(tmp_path)])
    assert out.split() == [w for n in ("so3", "se3", "sim3") for h in ("export", "jit") for w in ("OK", n, h)]


@needs_cpp
def test_backend_environment_variable():
    out, _ = _run({"TORCHLIE_BACKEND": "python"})
    assert "BACKEND python True" in out
    out, err = _run({"TORCHLIE_BACKEND": "rust"})
    assert "BACKEND cpp True" in out and "TORCHLIE_BACKEND='rust'" in err
    out, err = _run({"TORCHLIE_BACKEND": "cpp", "TORCHLIE_NO_EXT": "1"})
    assert "BACKEND python False" in out and "not available" in err
