"""torchlie.nn's layers and losses, and a rotation-regression training step, against the peers' equivalents.

    python benchmarks/nn_bench.py [--quick] [--no-compile] [--no-step] [--repeats N] [--only PIECES]
    python benchmarks/nn_bench.py --floors [--repeats N]

For every layer (SO2Exp … SO3FromSymmetricMatrix) and loss (geodesic_loss, chordal_loss, se3_loss,
rotation_angle), at batch 256 and 10⁵, float32: the time per call of the forward and of forward+backward (the
output's sum, or a loss's scalar as it is, ``torch.autograd.grad`` to the first input, the only one requiring
grad: a loss's prediction against a fixed target), eager and under ``torch.compile(fullgraph=True)`` (the peers
compile too: each is timed on its fastest path, eager or compiled, and both are printed), side by side with
the equivalents installed here:

* RoMa: ``rotvec_to_rotmat``, ``unitquat_to_rotmat`` (of the normalised quaternion, xyzw), ``special_gramschmidt``,
  ``special_procrustes`` (its default, Horn's closed form for 3×3), ``symmatrixvec_to_unitquat``,
  ``rotmat_geodesic_distance`` (also of R and I for the rotation angle);
* pytorch-kinematics' PyTorch3D-style transforms (``pk``): ``quaternion_to_matrix(axis_angle_to_quaternion)``, ``quaternion_to_matrix``,
  ``rotation_6d_to_matrix``, ``so3_relative_angle``, ``so3_rotation_angle``;
* kornia: ``axis_angle_to_rotation_matrix``, ``quaternion_to_rotation_matrix``, liegroup ``So2``/``Se2``/``Se3``
  exp and ``Se3`` log for se3_loss;
* ``torch``: the plain expression where no library has the function (the chordal distance).

Each cell is min / median / max over ``--repeats`` samples, a sample the mean of enough calls to take ~20 ms
(SAMPLE_SECONDS), after a warm-up of as many calls again; the libraries are interleaved sample by sample. Then the
training step — a 32→64→k MLP, the head, the geodesic loss (each library its own), SGD, batch 256 — for each head,
eager and compiled, and the first compile of the step, each in a fresh process with an empty inductor cache. Last, the targets with the measured ratios: each piece's
eager forward+backward ≥ 2× the fastest peer (eager or compiled), compiled never slower than the fastest compiled
peer, the training step faster than RoMa's, eager and compiled, and its first compile no longer than RoMa's.

``--floors`` (~30 s) times only what bounds the ratios that miss: :func:`bench_floors`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

import torch

from _timing import fresh_compile_cache, median_time

import torchlie as tl
from torchlie import nn as tnn

warnings.filterwarnings("ignore")
BATCHES = (256, 100_000)


# --------------------------------------------------------------------------------------------------
# the pieces: name -> (input maker, {library: fn}); fn maps the inputs to a tensor
# --------------------------------------------------------------------------------------------------
def _unit(q):
    return q / q.norm(dim=-1, keepdim=True)


def pieces():
    import_errors = []
    try:
        import roma
    except ImportError:
        roma = None
        import_errors.append("roma")
    try:
        import pytorch_kinematics.transforms as pkt
    except ImportError:
        pkt = None
        import_errors.append("pytorch_kinematics")
    try:
        import kornia.geometry.conversions as KC
        from kornia.geometry import liegroup as KL
    except ImportError:
        KC = KL = None
        import_errors.append("kornia")

    def randn(*shape):
        return lambda b: (torch.randn(b, *shape),)

    def rotations(n):
        return lambda b: tuple(tl.so3.rand(b) for _ in range(n))

    def poses(b):
        return tl.se3.rand(b), tl.se3.rand(b)

    eye = torch.eye(3)
    out = {
        "SO3Exp": (randn(3), {"torchlie": tnn.SO3Exp()}),
        "SO2Exp": (randn(1), {"torchlie": tnn.SO2Exp()}),
        "SE2Exp": (randn(3), {"torchlie": tnn.SE2Exp()}),
        "SE3Exp": (randn(6), {"torchlie": tnn.SE3Exp()}),
        "SO3FromQuaternion": (randn(4), {"torchlie": tnn.SO3FromQuaternion()}),
        "SO3FromSixD": (randn(6), {"torchlie": tnn.SO3FromSixD()}),
        "SO3FromMatrix": (randn(3, 3), {"torchlie": tnn.SO3FromMatrix()}),
        "SO3FromSymmetricMatrix": (randn(10), {"torchlie": tnn.SO3FromSymmetricMatrix()}),
        "geodesic_loss": (rotations(2), {"torchlie": tnn.geodesic_loss}),
        "rotation_angle": (rotations(1), {"torchlie": tnn.rotation_angle}),
        "chordal_loss": (rotations(2), {"torchlie": tnn.chordal_loss,
                                        "torch": lambda a, b: (a - b).pow(2).sum((-1, -2)).mean()}),
        "se3_loss": (poses, {"torchlie": tnn.se3_loss}),
    }
    if roma is not None:
        out["SO3Exp"][1]["RoMa"] = roma.rotvec_to_rotmat
        out["SO3FromQuaternion"][1]["RoMa"] = lambda q: roma.unitquat_to_rotmat(_unit(q))
        out["SO3FromSixD"][1]["RoMa"] = lambda x: roma.special_gramschmidt(x.unflatten(-1, (2, 3)).mT)
        out["SO3FromMatrix"][1]["RoMa"] = roma.special_procrustes
        out["SO3FromSymmetricMatrix"][1]["RoMa"] = lambda x: roma.unitquat_to_rotmat(roma.symmatrixvec_to_unitquat(x))
        out["geodesic_loss"][1]["RoMa"] = lambda a, b: roma.rotmat_geodesic_distance(a, b).mean()
        out["rotation_angle"][1]["RoMa"] = lambda R: roma.rotmat_geodesic_distance(R, eye)
    if pkt is not None:
        out["SO3Exp"][1]["pk"] = lambda v: pkt.quaternion_to_matrix(pkt.axis_angle_to_quaternion(v))
        out["SO3FromQuaternion"][1]["pk"] = pkt.quaternion_to_matrix
        out["SO3FromSixD"][1]["pk"] = pkt.rotation_6d_to_matrix
        out["geodesic_loss"][1]["pk"] = lambda a, b: pkt.so3_relative_angle(a, b).mean()
        out["rotation_angle"][1]["pk"] = pkt.so3_rotation_angle
    if KC is not None:
        out["SO3Exp"][1]["kornia"] = KC.axis_angle_to_rotation_matrix
        out["SO3FromQuaternion"][1]["kornia"] = KC.quaternion_to_rotation_matrix
        out["SO2Exp"][1]["kornia"] = lambda t: KL.So2.exp(t[..., 0]).matrix()
        out["SE2Exp"][1]["kornia"] = lambda v: KL.Se2.exp(v).matrix()
        out["SE3Exp"][1]["kornia"] = lambda v: KL.Se3.exp(v).matrix()
        out["se3_loss"][1]["kornia"] = lambda a, b: (
            (KL.Se3.from_matrix(a).inverse() * KL.Se3.from_matrix(b)).log().pow(2).sum(-1).mean())
    return out, import_errors


# --------------------------------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------------------------------
def _scalar(y):
    """What forward+backward differentiates: a loss's scalar as it is (``loss.backward()``: an extra ``.sum()``
    costs a compiled torchlie loss a kernel that inductor fuses into a peer's), else the output's sum."""
    return y if y.dim() == 0 else y.sum()


def _call(fn, inputs, backward):
    if not backward:
        with torch.no_grad():
            return lambda: fn(*inputs)
    leaves = _leaves(inputs)

    def run():
        torch.autograd.grad(_scalar(fn(*leaves)), leaves[0])

    return run


def _leaves(inputs):
    """The inputs of a forward+backward: the first requires grad (a layer's input, a loss's prediction), the others
    (a loss's target) do not."""
    return [inputs[0].detach().requires_grad_()] + [x.detach() for x in inputs[1:]]


# A sample's length. With 2 ms samples (6 calls of a compiled forward+backward at batch 256), a stall of this
# shared machine moved a cell's median of 5 by up to ~20 % between two runs of the same code (chordal_loss compiled
# at 256: 1.13× and 0.94× of the fastest peer); the script's time goes to compiling, not to these samples.
SAMPLE_SECONDS = 0.02


def _inner(run, target=SAMPLE_SECONDS):
    t0 = time.perf_counter()
    run()
    dt = time.perf_counter() - t0
    return max(1, min(10_000, int(target / max(dt, 1e-7))))


def time_interleaved(runs, repeats):
    """{name: run} -> {name: [seconds per call]}: ``repeats`` samples each, the runs interleaved."""
    for run in runs.values():  # warm-up (and compile)
        for _ in range(3):
            run()
    inner = {name: _inner(run) for name, run in runs.items()}
    for name, run in runs.items():  # a sample's worth more: the first calls after compiling are slower
        for _ in range(inner[name]):
            run()
    out = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            for _ in range(inner[name]):
                run()
            out[name].append((time.perf_counter() - t0) / inner[name])
    return out


def _compiled(fn, backward):
    if backward:
        return torch.compile(lambda *x: _scalar(fn(*x)), fullgraph=True, dynamic=False)
    return torch.compile(fn, fullgraph=True, dynamic=False)


def fmt(ts, batch):
    scale, unit = (1e6, "µs") if batch < 10_000 else (1e3, "ms")
    lo, med, hi = min(ts) * scale, statistics.median(ts) * scale, max(ts) * scale
    return f"{lo:.3g} / **{med:.3g}** / {hi:.3g} {unit}"


def bench_pieces(repeats, compile_, only=None):
    table, errors = pieces()
    results = {}  # (piece, batch, mode) -> {(lib, variant): [times]}
    for name, (make, libs) in table.items():
        if only and name not in only:
            continue
        for batch in BATCHES:
            torch.manual_seed(0)
            inputs = make(batch)
            for backward in (False, True):
                mode = "fwd+bwd" if backward else "fwd"
                runs = {}
                for lib, fn in libs.items():
                    runs[(lib, "eager")] = _call(fn, inputs, backward)
                    if compile_:
                        try:
                            cfn = _compiled(fn, backward)
                            run = _call(cfn, inputs, backward) if not backward else _call_compiled_sum(cfn, inputs)
                            run()
                            runs[(lib, "compiled")] = run
                        except Exception as e:  # noqa: BLE001 - a peer that does not compile
                            print(f"  {lib} {name} does not compile: {type(e).__name__}: {str(e)[:120]}")
                        torch._dynamo.reset()
                results[(name, batch, mode)] = time_interleaved(runs, repeats)
                _print_row(name, batch, mode, results[(name, batch, mode)])
    return results, errors


def _call_compiled_sum(cfn, inputs):
    leaves = _leaves(inputs)

    def run():
        torch.autograd.grad(cfn(*leaves), leaves[0])

    return run


def _print_row(name, batch, mode, row):
    cells = "; ".join(f"{lib} {variant}: {fmt(ts, batch)}" for (lib, variant), ts in row.items())
    print(f"  {name} {batch} {mode}: {cells}", flush=True)


# --------------------------------------------------------------------------------------------------
# the training step, per head
# --------------------------------------------------------------------------------------------------
HEADS = {"exp": 3, "quaternion": 4, "6D": 6, "SVD": 9, "10-D": 10}


def head_fn(lib, head):
    """The map from the MLP's output to a rotation, and the loss, of ``lib`` for ``head`` (None: not there)."""
    if lib == "torchlie":
        layer = {"exp": tnn.SO3Exp(), "quaternion": tnn.SO3FromQuaternion(), "6D": tnn.SO3FromSixD(),
                 "SVD": lambda y: tnn.SO3FromMatrix()(y.unflatten(-1, (3, 3))),
                 "10-D": tnn.SO3FromSymmetricMatrix()}[head]
        return layer, tnn.geodesic_loss
    import roma

    layer = {"exp": roma.rotvec_to_rotmat, "quaternion": lambda q: roma.unitquat_to_rotmat(_unit(q)),
             "6D": lambda x: roma.special_gramschmidt(x.unflatten(-1, (2, 3)).mT),
             "SVD": lambda y: roma.special_procrustes(y.unflatten(-1, (3, 3))),
             "10-D": lambda x: roma.unitquat_to_rotmat(roma.symmatrixvec_to_unitquat(x))}[head]
    return layer, lambda a, b: roma.rotmat_geodesic_distance(a, b).mean()


def make_step(lib, head, compiled, batch=256):
    torch.manual_seed(0)
    layer, loss_fn = head_fn(lib, head)
    net = torch.nn.Sequential(torch.nn.Linear(32, 64), torch.nn.ReLU(), torch.nn.Linear(64, HEADS[head]))
    opt = torch.optim.SGD(net.parameters(), lr=1e-3)
    x, R_true = torch.randn(batch, 32), tl.so3.rand(batch)

    def loss_of(x, R_true):
        return loss_fn(layer(net(x)), R_true)

    f = torch.compile(loss_of, fullgraph=True, dynamic=False) if compiled else loss_of

    def step():
        opt.zero_grad(set_to_none=True)
        f(x, R_true).backward()
        opt.step()

    return step


def first_compile(lib, head):
    """Seconds of the first compiled step in a fresh process with an empty inductor cache, less one step."""
    code = (
        "import time, json, sys; sys.path.insert(0, %r); import nn_bench as b; s = b.make_step(%r, %r, True);"
        "t0 = time.perf_counter(); s(); t1 = time.perf_counter(); s(); s(); t2 = time.perf_counter(); s();"
        "t3 = time.perf_counter(); print(json.dumps(t1 - t0 - (t3 - t2)))"
    ) % (os.path.dirname(os.path.abspath(__file__)), lib, head)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, TORCHINDUCTOR_CACHE_DIR=cache, TORCHINDUCTOR_FX_GRAPH_CACHE="0",
                   TORCHINDUCTOR_AUTOGRAD_CACHE="0", TRITON_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    if out.returncode != 0:
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_steps(repeats, compile_):
    results = {}
    libs = ["torchlie"]
    try:
        import roma  # noqa: F401

        libs.append("RoMa")
    except ImportError:
        pass
    for head in HEADS:
        runs = {}
        for lib in libs:
            runs[(lib, "eager")] = make_step(lib, head, False)
            if compile_:
                runs[(lib, "compiled")] = make_step(lib, head, True)
        results[head] = time_interleaved(runs, repeats)
        if compile_:
            for lib in libs:
                results[head][(lib, "first compile")] = [first_compile(lib, head) or float("nan")]
        cells = "; ".join(f"{lib} {v}: {fmt(ts, 1) if v != 'first compile' else f'{ts[0]:.1f} s'}"
                          for (lib, v), ts in results[head].items())
        print(f"  step {head}: {cells}", flush=True)
        torch._dynamo.reset()
    return results


# --------------------------------------------------------------------------------------------------
# the floors under the ratios that miss (README, "Missed")
# --------------------------------------------------------------------------------------------------
class _TracedChordal(torch.autograd.Function):
    """The mean chordal loss with ``chordal_loss``'s semantics, for inductor to generate: a batch element with a NaN
    or ±Inf entry gives NaN, value and gradient (``0 * x`` is NaN exactly where x is not finite), and the forward
    computes the gradient for a unit cotangent, which the backward scales (the C++ op's design, traced)."""

    @staticmethod
    def forward(ctx, a, c):
        d = a - c
        per = (d * d).sum((-1, -2)) + 0.0 * d.sum((-1, -2))
        ctx.save_for_backward(d * (2.0 / per.numel()) + (0.0 * per)[..., None, None])
        return per.mean()

    @staticmethod
    def backward(ctx, g):
        (grad,) = ctx.saved_tensors
        return grad * g, None


def _traced_atan2_geodesic(a, c):
    """The mean of atan2(|v|, tr M − 1), M = aᵀc and v its skew part, from the entries of M (a batched matmul would
    be an extern call), differentiated by autograd: the angle of ``geodesic_loss`` with less around it (no branch
    near π, where |v| loses the axis; no subgradient at 0; and the entries' derivative off the rotations, not the
    log's): what inductor makes of the angle's formula alone, its intermediates kept for the backward."""
    def m(i, j):
        return (a[..., :, i] * c[..., :, j]).sum(-1)

    v = torch.stack([m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)], -1)
    return torch.atan2(torch.linalg.vector_norm(v, dim=-1), (a * c).sum((-1, -2)) - 1.0).mean()


def bench_floors(repeats, batch=256):
    """What bounds a one-node loss eagerly and an extern op under compile, at ``batch``, float32 (README, "Missed").

    Eager: the autograd engine's cost for a one-node graph, ``torch.autograd.grad(x.sum(), x)``, against
    ``chordal_loss`` (one node) and its plain expression (four): no one-node loss can beat that expression by more
    than the ratio of its time to the floor's. Compiled: the forward (no grad) of ``chordal_loss``, of its op alone
    (``torch.ops.torchlie.so3_chordal_reduce``: the graph torchlie's function traces, without its Python and guards
    around the call) and of the plain expression (inductor fuses it into one kernel): inductor's generated code
    calls an extern op as Python calls any op, which is what separates the last two. Then the compiled
    forward+backward of the cheapest graph, ``(a * c).sum()`` (one generated kernel each way: what any compiled
    function's forward+backward costs before its maths), against the two losses and the plain chordal expression
    (with grad, the plain expression's forward and backward are one generated kernel each), and against what
    inductor generates for the losses' maths: the chordal loss with its non-finite semantics (_TracedChordal), an
    atan2 geodesic formula with less around it than the op (_traced_atan2_geodesic) and RoMa's geodesic distance
    (not exact near π). Last, such calls timed back to back ("hot") and after each call of a compiled
    forward+backward ("cold", as in a compiled training loop), for torchlie's fused loss op, aten's ``sin`` through
    the same path (``torch.ops.aten.sin.default``) and ``torch.sin`` (aten's generated binding)."""
    torch.manual_seed(0)
    R1, R2 = tl.so3.rand(batch), tl.so3.rand(batch)
    leaf = R1.clone().requires_grad_()
    x = torch.randn(batch, 3, 3)
    eager = {
        "grad of x.sum() (one node)": lambda: torch.autograd.grad(leaf.sum(), leaf),
        "chordal_loss (one node)": lambda: torch.autograd.grad(tnn.chordal_loss(leaf, R2), leaf),
        "plain expression (four nodes)": lambda: torch.autograd.grad((leaf - R2).pow(2).sum((-1, -2)).mean(), leaf),
    }
    out = time_interleaved(eager, repeats)
    for name, ts in out.items():
        print(f"  floor eager fwd+bwd {batch}, {name}: {fmt(ts, batch)}", flush=True)
    floor, plain = med(out["grad of x.sum() (one node)"]), med(out["plain expression (four nodes)"])
    print(f"  a one-node loss is at most {plain / floor:.2f}× the plain expression here (its time over the floor's)")
    reduce_op = torch.ops.torchlie.so3_chordal_reduce.default
    graphs = {  # of inputs that do not require grad
        "chordal_loss": torch.compile(tnn.chordal_loss, fullgraph=True, dynamic=False),
        "its op alone": torch.compile(lambda a, c: reduce_op(a, c, True), fullgraph=True, dynamic=False),
        "plain expression": torch.compile(lambda a, c: (a - c).pow(2).sum((-1, -2)).mean(), fullgraph=True,
                                          dynamic=False),
    }
    out = time_interleaved({name: (lambda f=f: f(R1, R2)) for name, f in graphs.items()}, repeats)
    for name, ts in out.items():
        print(f"  floor compiled fwd {batch}, {name}: {fmt(ts, batch)}", flush=True)
    graphs = {  # forward+backward, the first input requiring grad
        "(a * c).sum() (one generated kernel each way)": torch.compile(lambda a, c: (a * c).sum(), fullgraph=True,
                                                                         dynamic=False),
        "chordal_loss": torch.compile(tnn.chordal_loss, fullgraph=True, dynamic=False),
        "plain chordal expression": graphs["plain expression"],
        "chordal, its semantics traced (_TracedChordal)": torch.compile(_TracedChordal.apply, fullgraph=True,
                                                                         dynamic=False),
        "geodesic_loss": torch.compile(tnn.geodesic_loss, fullgraph=True, dynamic=False),
        "geodesic, an atan2 formula traced (_traced_atan2_geodesic)": torch.compile(
            _traced_atan2_geodesic, fullgraph=True, dynamic=False),
    }
    try:
        import roma

        graphs["RoMa's geodesic (arcsine of the chordal distance)"] = torch.compile(
            lambda a, c: roma.rotmat_geodesic_distance(a, c).mean(), fullgraph=True, dynamic=False)
    except ImportError:
        pass
    out = time_interleaved({name: (lambda f=f: torch.autograd.grad(f(leaf, R2), leaf)) for name, f in graphs.items()},
                           repeats)
    for name, ts in out.items():
        print(f"  floor compiled fwd+bwd {batch}, {name}: {fmt(ts, batch)}", flush=True)
    compiled = torch.compile(lambda a, c: (a * c).sum(), fullgraph=True, dynamic=False)
    step = lambda: torch.autograd.grad(compiled(leaf, R2), leaf)  # noqa: E731
    fused_op = torch.ops.torchlie.so3_chordal_reduce_and_grad.default
    calls = {
        "torchlie::so3_chordal_reduce_and_grad": lambda: fused_op(R1, R2, True),
        "torch.ops.aten.sin.default": lambda: torch.ops.aten.sin.default(x),
        "torch.sin": lambda: torch.sin(x),
    }
    step()
    hot, cold = ({name: [] for name in calls} for _ in range(2))
    for _ in range(repeats):  # interleaved, as time_interleaved does
        for name, fn in calls.items():
            hot[name].append(median_time(fn, 1000))
            cold[name].append(median_time(fn, 1000, between=step))
    for name in calls:
        print(f"  floor call {batch}, {name}: hot {fmt(hot[name], batch)}; cold {fmt(cold[name], batch)}", flush=True)
    torch._dynamo.reset()


# --------------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------------
def med(ts):
    return statistics.median(ts)


def report(results, steps):
    print("\n## Layers and losses (float32; min / **median** / max per call)\n")
    libs = []
    for row in results.values():
        for lib, _ in row:
            if lib not in libs:
                libs.append(lib)
    print("| piece | batch | mode | " + " | ".join(f"{lib} eager | {lib} compiled" for lib in libs) + " |")
    print("|---|---|---|" + "---|---|" * len(libs))
    for (name, batch, mode), row in results.items():
        cells = []
        for lib in libs:
            for variant in ("eager", "compiled"):
                ts = row.get((lib, variant))
                cells.append(fmt(ts, batch) if ts else "—")
        print(f"| {name} | {batch} | {mode} | " + " | ".join(cells) + " |")
    print("\n## Targets, by medians\n")
    misses = 0
    for (name, batch, mode), row in results.items():
        if mode != "fwd+bwd":
            continue
        peers = {k: v for k, v in row.items() if k[0] != "torchlie"}
        if not peers:
            continue
        best_peer = min(peers, key=lambda k: med(peers[k]))
        ratio = med(peers[best_peer]) / med(row[("torchlie", "eager")])
        ok = ratio >= 2
        misses += not ok
        print(f"- {name} {batch} fwd+bwd eager: {ratio:.2f}× the fastest peer ({' '.join(best_peer)}) "
              f"{'≥ 2: met' if ok else '< 2: MISSED'}")
        compiled_peers = {k: v for k, v in peers.items() if k[1] == "compiled"}
        if ("torchlie", "compiled") in row and compiled_peers:
            best_c = min(compiled_peers, key=lambda k: med(compiled_peers[k]))
            r = med(compiled_peers[best_c]) / med(row[("torchlie", "compiled")])
            misses += r < 1
            print(f"  compiled: {r:.2f}× the fastest compiled peer ({best_c[0]}) {'met' if r >= 1 else 'MISSED'}")
    for head, row in (steps or {}).items():
        for variant in ("eager", "compiled"):
            if ("RoMa", variant) in row:
                r = med(row[("RoMa", variant)]) / med(row[("torchlie", variant)])
                misses += r < 1
                print(f"- step {head} {variant}: RoMa / torchlie = {r:.2f} {'met' if r > 1 else 'MISSED'}")
        if ("RoMa", "first compile") in row:
            a, b = row[("torchlie", "first compile")][0], row[("RoMa", "first compile")][0]
            misses += not a <= b
            print(f"- step {head} first compile: torchlie {a:.1f} s, RoMa {b:.1f} s {'met' if a <= b else 'MISSED'}")
    print(f"\n{misses} target(s) missed")


def main():
    fresh_compile_cache()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 samples, no compile, no training step")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--no-step", action="store_true")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--only", default="", help="comma-separated pieces (default: all)")
    ap.add_argument("--floors", action="store_true", help="only the floors under the ratios that miss (~1 min)")
    args = ap.parse_args()
    repeats = 3 if args.quick else args.repeats
    compile_ = not (args.quick or args.no_compile)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, torchlie backend {tl.get_backend()}")
    if args.floors:
        bench_floors(repeats)
        return
    results, errors = bench_pieces(repeats, compile_, set(filter(None, args.only.split(","))))
    if errors:
        print("not installed: " + ", ".join(errors))
    steps = None if (args.quick or args.no_step) else bench_steps(repeats, compile_)
    report(results, steps)


if __name__ == "__main__":
    main()
