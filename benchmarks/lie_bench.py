"""exp and log of every group: torchlie's C++ and Python backends against the peers and two floors.

    python benchmarks/lie_bench.py [--quick] [--no-compile] [--dtypes float32,float64] [--groups so3,...]
                                   [--batches 1,1000000]
    python benchmarks/lie_bench.py --api [--quick] [--groups sim3,...]
    python benchmarks/lie_bench.py --transforms [--quick]

``--api``: every public function of every group instead (exp, log, compose, inverse, act, adjoint, the four
Jacobians, plus, minus; so3's quaternion maps), float32, forward and forward+backward, at batch 1 and 10⁶
(``--quick``: 10⁵), under both backends, beside the peers' equivalents on SO(3) and SE(3) (RoMa, PyPose,
kornia, pytorch-kinematics' transforms, and plain torch for the matrix products) and the two floors; then
the targets: at batch 1 forward ≤ 3× and forward+backward ≤ 1.5× the dispatch floor, at the large batch
within 3× of the bandwidth floor and at least as fast as the fastest peer.

``--transforms``: exp, log and jac_right of every group with C++ kernels under torch.func and forward-mode AD (vmap,
vmap∘jacrev, vmap∘jacfwd, grad of a sum, jvp), float32, batch 10⁵ (``--quick``: 10⁴): the C++ backend (the
ops wrapped for the transforms, torchlie/_transforms.py), the Python backend (the only path before those
wrappers) and RoMa under the same transform (so3); min/median/max of interleaved rounds, and the target: the
C++ backend ≥ 5× faster than the Python backend under vmap and vmap∘jacrev.

For each group (so2, so3, se2, se3), map (exp, log), mode (forward; forward+backward = ``y.sum()``
backward to the input with ``torch.autograd.grad``), batch (1, 100, 10⁴, 10⁶) and dtype: the median
time per call of

* ``cpp``: torchlie with the C++ backend; ``python``: the Python backend; ``compiled``: the Python
  backend under ``torch.compile(dynamic=True)``;
* the peers installed here: RoMa (so3), PyPose (so3, se3), kornia.geometry.liegroup (all four),
  pytorch-kinematics' transforms (so3), ``torch.linalg.matrix_exp`` of the hat matrix (exp only);
* two floors measured in the same run: ``bandwidth``, the bytes the op must move (forward: read the
  input, write the output; forward+backward adds the sum's read of the output, the backward's reads of
  its saved tensors and the write of the gradient) divided by the copy bandwidth measured on a 256 MB
  clone (the best of five medians); ``dispatch``, one ``torch.sin(x)`` (forward) or ``torch.sin(x).sum()`` backward (forward+backward)
  on the op's input.

Prints markdown tables (ns per element, or µs per call at batch 1), then the issue's targets with the
measured ratios, and writes benchmarks/output/lie_bench.png. The peers' conventions differ (PyPose and
kornia store poses as quaternion + translation and build the matrix after; PyTorch3D-style transforms
in pytorch-kinematics are transposed), so each peer is timed on its own way of getting the same matrix
or tangent; values are not compared here (tests/ and benchmarks/accuracy.py check ours).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import warnings

import torch

from _timing import fresh_compile_cache

import torchlie as tl

warnings.filterwarnings("ignore")
GROUPS = {"so2": tl.so2, "so3": tl.so3, "se2": tl.se2, "se3": tl.se3}
DOF = {"so2": 1, "so3": 3, "se2": 3, "se3": 6}
MAT = {"so2": 2, "so3": 3, "se2": 3, "se3": 4}


# --------------------------------------------------------------------------------------------------
# the peers: name -> {(group, map): f(input) -> output}
# --------------------------------------------------------------------------------------------------
def peers():
    out = {}
    try:
        import roma

        out["RoMa"] = {("so3", "exp"): roma.rotvec_to_rotmat, ("so3", "log"): roma.rotmat_to_rotvec}
    except ImportError:
        pass
    try:
        import pypose as pp

        out["PyPose"] = {
            ("so3", "exp"): lambda w: pp.so3(w).Exp().matrix(),
            ("so3", "log"): lambda R: pp.mat2SO3(R, check=False).Log().tensor(),
            ("se3", "exp"): lambda x: pp.se3(x).Exp().matrix(),
            ("se3", "log"): lambda T: pp.mat2SE3(T, check=False).Log().tensor(),
        }
    except ImportError:
        pass
    try:
        from kornia.geometry import liegroup as K

        out["kornia"] = {
            ("so2", "exp"): lambda t: K.So2.exp(t[..., 0]).matrix(),
            ("so2", "log"): lambda R: K.So2.from_matrix(R).log(),
            ("so3", "exp"): lambda w: K.So3.exp(w).matrix(),
            ("so3", "log"): lambda R: K.So3.from_matrix(R).log(),
            ("se2", "exp"): lambda x: K.Se2.exp(x).matrix(),
            ("se2", "log"): lambda T: K.Se2.from_matrix(T).log(),
            ("se3", "exp"): lambda x: K.Se3.exp(x).matrix(),
            ("se3", "log"): lambda T: K.Se3.from_matrix(T).log(),
        }
    except ImportError:
        pass
    try:
        from pytorch_kinematics import transforms as pkt

        out["pk"] = {("so3", "exp"): pkt.so3_exp_map, ("so3", "log"): lambda R: pkt.so3_log_map(R)}
    except ImportError:
        pass
    out["matrix_exp"] = {(g, "exp"): (lambda x, g=g: torch.linalg.matrix_exp(GROUPS[g].hat(x))) for g in GROUPS}
    return out


# --------------------------------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------------------------------
def timed(fn, budget=0.6, max_reps=2000):
    """Median seconds per call: warm-up, then repeats filling ~``budget`` seconds (at least 3)."""
    t0 = time.perf_counter()
    fn()  # warm-up, also the estimate of one call
    once = max(time.perf_counter() - t0, 1e-7)
    if once > 0.05:  # slow calls (peers at 10⁶): a second warm-up is a real cost; time 3
        return statistics.median(_once(fn) for _ in range(3))
    fn()
    reps = int(min(max_reps, max(3, budget / once)))
    inner = max(1, int(2e-4 / once))  # very short calls are timed in groups
    times = []
    for _ in range(max(3, reps // inner)):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return statistics.median(times)


def _once(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def make_call(f, x, mode):
    if mode == "fwd":  # x does not require grad: nothing is recorded
        return lambda: f(x)
    xg = x.detach().clone().requires_grad_()

    def call():
        torch.autograd.grad(f(xg).sum(), xg)
    return call


def inputs(group, mapname, batch, dtype):
    gen = torch.Generator().manual_seed(0)
    xi = torch.randn(batch, DOF[group], generator=gen, dtype=dtype)
    if group in ("so3", "se3"):
        xi[:, -3:] *= 1.5
    with tl.use_backend("python"):
        return xi if mapname == "exp" else GROUPS[group].exp(xi)


def bandwidth():
    """Copy bandwidth (bytes read + written per second) of a 256 MB clone: the best of five medians, as
    the floor is what the machine can do (one run here measured 2.0 GB/s at start-up against 7.4 GB/s
    later in the same process)."""
    x = torch.empty(64 * 2 ** 20).uniform_()
    return max(2 * x.numel() * x.element_size() / timed(lambda: x.clone(), budget=1.0) for _ in range(5))


def floor_bytes(group, mapname, mode, batch, dtype):
    esize = torch.finfo(dtype).bits // 8
    tangent, matrix = DOF[group] * esize, MAT[group] ** 2 * esize
    inp, out = (tangent, matrix) if mapname == "exp" else (matrix, tangent)
    if mode == "fwd":
        return batch * (inp + out)
    saved = inp if mapname == "exp" else inp + out  # log saves its output too
    return batch * (inp + out + out + saved + inp)  # forward, sum, backward reads, gradient


# --------------------------------------------------------------------------------------------------
def run(args):
    torch.manual_seed(0)
    dtypes = [getattr(torch, d) for d in args.dtypes.split(",")]
    batches = [1, 100, 10 ** 4] + ([] if args.quick else [10 ** 6])
    if args.quick:
        batches.append(10 ** 5)
    if args.batches:
        batches = [int(b) for b in args.batches.split(",")]
    groups = ["so3", "se3"] if args.quick else list(GROUPS)
    if args.groups:
        groups = args.groups.split(",")
    peer_fns = peers()
    impls = ["cpp", "python"] + ([] if args.no_compile else ["compiled"]) + list(peer_fns)
    results = {}  # (dtype, group, map, mode, batch, impl) -> seconds
    bw_all = bandwidth()  # the same for every dtype: bytes are bytes
    bw = {d: bw_all for d in dtypes}
    for dtype in dtypes:
        for group in groups:
            g = GROUPS[group]
            for mapname in ("exp", "log"):
                ours = getattr(g, mapname)
                compiled = None
                if not args.no_compile:
                    torch._dynamo.reset()
                    compiled = torch.compile(ours, dynamic=True)
                for batch in batches:
                    x = inputs(group, mapname, batch, dtype)
                    for mode in ("fwd", "fb"):
                        key = (dtype, group, mapname, mode, batch)
                        budget = 0.4 if batch < 10 ** 6 else 1.5
                        for impl in impls:
                            if impl == "cpp":
                                if not tl.cpp_available():
                                    continue
                                tl.set_backend("cpp")
                                f = ours
                            elif impl in ("python", "compiled"):
                                tl.set_backend("python")
                                f = ours if impl == "python" else compiled
                            else:
                                f = peer_fns[impl].get((group, mapname))
                                if f is None:
                                    continue
                            try:
                                results[key + (impl,)] = timed(make_call(f, x, mode), budget)
                            except Exception as e:  # a peer without this dtype/shape/derivative
                                print(f"  ({impl} {group} {mapname} {mode} {batch} {dtype}: {type(e).__name__})")
                        tl.set_backend("cpp" if tl.cpp_available() else "python")
                        results[key + ("bandwidth",)] = floor_bytes(group, mapname, mode, batch, dtype) / bw[dtype]
                        xs = x.reshape(batch, -1)
                        results[key + ("dispatch",)] = timed(make_call(torch.sin, xs, mode), budget)
                    print(f"done {dtype} {group} {mapname}", flush=True)
    return results, impls, dtypes, groups, batches, bw


def fmt(t, batch):
    return f"{t * 1e6:.1f} µs" if batch == 1 else f"{t / batch * 1e9:.1f}"


def report(results, impls, dtypes, groups, batches, bw):
    cols = impls + ["bandwidth", "dispatch"]
    print(f"\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"torch {torch.__version__} ({torch.get_num_threads()} threads); copy bandwidth "
          + ", ".join(f"{d}: {b / 1e9:.1f} GB/s" for d, b in bw.items()))
    print(f"torchlie C++ backend: {tl.cpp_status()}\n")
    print("Batch 1: µs per call; larger batches: ns per element. fb = forward + backward.\n")
    for dtype in dtypes:
        for group in groups:
            for mapname in ("exp", "log"):
                present = [c for c in cols if any(k[:3] == (dtype, group, mapname) and k[-1] == c for k in results)]
                print(f"#### {group}.{mapname}, {str(dtype).replace('torch.', '')}\n")
                print("| batch | mode | " + " | ".join(present) + " |")
                print("|---|---|" + "---|" * len(present))
                for batch in batches:
                    for mode in ("fwd", "fb"):
                        key = (dtype, group, mapname, mode, batch)
                        row = [fmt(results[key + (c,)], batch) if key + (c,) in results else "–" for c in present]
                        print(f"| {batch:,} | {mode} | " + " | ".join(row) + " |")
                print()


def targets(results, impls, batches):
    """The issue's targets, float32, with the measured ratios."""
    f32 = torch.float32
    peer_names = [i for i in impls if i not in ("cpp", "python", "compiled")]
    big = max(batches)
    lines = []

    def best_peer(key):
        ts = [(results[key + (p,)], p) for p in peer_names if key + (p,) in results]
        return min(ts) if ts else (None, None)

    for group in ("so3", "se3"):
        for mapname in ("exp", "log"):
            for mode in ("fwd", "fb"):
                key = (f32, group, mapname, mode, big)
                if key + ("cpp",) not in results:
                    continue
                cpp = results[key + ("cpp",)]
                peer, who = best_peer(key)
                floor = results[key + ("bandwidth",)]
                py = results.get(key + ("python",))
                s = f"| {group}.{mapname} {mode} at {big:,} | {cpp / big * 1e9:.1f} ns | "
                s += f"{peer / cpp:.1f}× vs {who} ({peer / big * 1e9:.0f} ns) | " if peer else "– | "
                s += f"{cpp / floor:.1f}× the floor | "
                s += f"{peer / py:.2f}× |" if peer and py else "– |"
                lines.append(s)
    print(f"\n### Targets (float32)\n\n| op | C++ | C++ speed-up over the fastest peer (≥ 10×) | "
          f"C++ ÷ bandwidth floor (≤ 4×) | Python backend speed-up over the fastest peer (≥ 2×) |")
    print("|---|---|---|---|---|")
    print("\n".join(lines))
    print("\n### The Python backend against the fastest peer (not slower)\n")
    print(f"| dtype | op at {big:,} | Python | fastest peer | peer ÷ Python |")
    print("|---|---|---|---|---|")
    for dtype in sorted({k[0] for k in results}, key=str):
        for group in ("so2", "so3", "se2", "se3"):
            for mapname in ("exp", "log"):
                for mode in ("fwd", "fb"):
                    key = (dtype, group, mapname, mode, big)
                    py = results.get(key + ("python",))
                    peer, who = best_peer(key)
                    if py is None or peer is None:
                        continue
                    mark = "" if peer >= py else " (missed)"
                    print(f"| {str(dtype).replace('torch.', '')} | {group}.{mapname} {mode} | {py / big * 1e9:.1f} ns | "
                          f"{who} {peer / big * 1e9:.1f} ns | {peer / py:.2f}×{mark} |")
    print("\n| op at batch 1 | C++ | dispatch floor | ratio (fwd ≤ 3×, fb ≤ 1.5×) | fastest peer | speed-up (≥ 5×) |")
    print("|---|---|---|---|---|---|")
    for group in ("so2", "so3", "se2", "se3"):
        for mapname in ("exp", "log"):
            for mode in ("fwd", "fb"):
                key = (f32, group, mapname, mode, 1)
                if key + ("cpp",) not in results:
                    continue
                cpp, floor = results[key + ("cpp",)], results[key + ("dispatch",)]
                peer, who = best_peer(key)
                print(f"| {group}.{mapname} {mode} | {cpp * 1e6:.1f} µs | {floor * 1e6:.1f} µs | {cpp / floor:.2f}× | "
                      + (f"{who} {peer * 1e6:.0f} µs | {peer / cpp:.1f}× |" if peer else "– | – |"))


def plot(results, impls, batches, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, axes = plt.subplots(2, 4, figsize=(18, 8), sharex=True)
    for row, mode in enumerate(("fwd", "fb")):
        for col, (group, mapname) in enumerate([("so3", "exp"), ("so3", "log"), ("se3", "exp"), ("se3", "log")]):
            ax = axes[row][col]
            for impl in impls + ["bandwidth", "dispatch"]:
                pts = [(b, results[(torch.float32, group, mapname, mode, b, impl)] / b * 1e9) for b in batches
                       if (torch.float32, group, mapname, mode, b, impl) in results]
                if pts:
                    style = "--" if impl in ("bandwidth", "dispatch") else "-o"
                    ax.loglog(*zip(*pts), style, label=impl, ms=3)
            ax.set_title(f"{group}.{mapname} {'forward' if mode == 'fwd' else 'forward+backward'}, float32")
            ax.set_xlabel("batch")
            ax.set_ylabel("ns per element")
            ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"\nPlot: {path}")


# --------------------------------------------------------------------------------------------------
# --api: every public function
# --------------------------------------------------------------------------------------------------
API_GROUPS = {"so2": tl.so2, "so3": tl.so3, "se2": tl.se2, "se3": tl.se3, "sim3": tl.sim3}
# function -> the kinds of its arguments (a tangent, a group element, a point, a wxyz quaternion)
API = {
    "exp": ("tangent",), "log": ("element",), "compose": ("element", "element"), "inverse": ("element",),
    "act": ("element", "point"), "adjoint": ("element",), "jac_right": ("tangent",), "jac_left": ("tangent",),
    "jac_right_inv": ("tangent",), "jac_left_inv": ("tangent",), "plus": ("element", "tangent"),
    "minus": ("element", "element"), "to_quaternion": ("element",), "from_quaternion": ("quaternion",),
}


def api_peers():
    """(group, function) -> {peer: f(*args)} on the same arguments (matrices, wxyz quaternions)."""
    out = {}

    def add(group, fn, peer, f):
        out.setdefault((group, fn), {})[peer] = f

    for group in ("so3", "se3"):  # plain torch: the matrix products without validation or the non-finite rule
        add(group, "compose", "torch", torch.matmul)
    add("so3", "inverse", "torch", lambda R: R.mT)
    add("so3", "act", "torch", lambda R, p: (R @ p[..., None])[..., 0])
    try:
        import roma

        add("so3", "exp", "RoMa", roma.rotvec_to_rotmat)
        add("so3", "log", "RoMa", roma.rotmat_to_rotvec)
        add("so3", "compose", "RoMa", lambda a, b: roma.rotmat_composition((a, b)))
        add("so3", "inverse", "RoMa", roma.rotmat_inverse)
        add("so3", "to_quaternion", "RoMa", roma.rotmat_to_unitquat)
        add("so3", "from_quaternion", "RoMa", roma.unitquat_to_rotmat)
    except ImportError:
        pass
    try:
        import pypose as pp

        add("so3", "jac_right", "PyPose", lambda w: pp.so3(w).Jr())
        add("se3", "jac_right", "PyPose", lambda x: pp.se3(x).Jr())
        add("so3", "exp", "PyPose", lambda w: pp.so3(w).Exp().matrix())
        add("se3", "exp", "PyPose", lambda x: pp.se3(x).Exp().matrix())
    except ImportError:
        pass
    try:
        from kornia.geometry import liegroup as K

        for fn, attr in (("jac_right", "right_jacobian"), ("jac_left", "left_jacobian")):
            if hasattr(K.So3, attr):
                add("so3", fn, "kornia", getattr(K.So3, attr))
        add("so3", "exp", "kornia", lambda w: K.So3.exp(w).matrix())
        add("so3", "log", "kornia", lambda R: K.So3.from_matrix(R).log())
    except ImportError:
        pass
    try:
        from pytorch_kinematics import transforms as pkt

        add("so3", "to_quaternion", "pk", pkt.matrix_to_quaternion)
        add("so3", "from_quaternion", "pk", pkt.quaternion_to_matrix)
        add("so3", "exp", "pk", pkt.so3_exp_map)
    except ImportError:
        pass
    return out


def api_args(g, kinds, batch, gen):
    dof, n = g._G.dof, g._G.n
    made = {
        "tangent": lambda: torch.randn(batch, dof, generator=gen),
        "element": lambda: g.rand(batch, generator=gen),
        "point": lambda: torch.randn(batch, g._G.point_dim, generator=gen),
        "quaternion": lambda: torch.randn(batch, 4, generator=gen),
    }
    return [made[k]() for k in kinds]


def api_call(f, args, mode):
    if mode == "fwd":
        return lambda: f(*args)
    leaves = [a.detach().clone().requires_grad_() for a in args]

    def call():
        torch.autograd.grad(f(*leaves).sum(), leaves)
    return call


def run_api(args):
    big = 10 ** 5 if args.quick else 10 ** 6
    peer_fns = api_peers()
    bw = bandwidth()
    results = {}  # (group, fn, mode, batch, impl) -> seconds
    for group, g in API_GROUPS.items():
        for fn, kinds in API.items():
            if not hasattr(g, fn):
                continue
            for batch in (1, big):
                xs = api_args(g, kinds, batch, torch.Generator().manual_seed(0))
                for mode in ("fwd", "fb"):
                    key = (group, fn, mode, batch)
                    budget = 0.3 if batch == 1 else 1.0
                    impls = [("cpp", getattr(g, fn)), ("python", getattr(g, fn))] if tl.cpp_available() else [
                        ("python", getattr(g, fn))]
                    impls += list(peer_fns.get((group, fn), {}).items())
                    for impl, f in impls:
                        tl.set_backend("python" if impl == "python" else "cpp" if tl.cpp_available() else "python")
                        try:
                            results[key + (impl,)] = timed(api_call(f, xs, mode), budget)
                        except Exception as e:  # a peer without this derivative
                            print(f"  ({impl} {group}.{fn} {mode} {batch}: {type(e).__name__})")
                    tl.set_backend("cpp" if tl.cpp_available() else "python")
                    results[key + ("dispatch",)] = timed(api_call(torch.sin, xs[:1], mode), budget)
                    moved = sum(x.numel() for x in xs) + getattr(g, fn)(*xs).numel()
                    if mode == "fb":  # the sum's read, the saved inputs' reads and the gradients' writes
                        moved += getattr(g, fn)(*xs).numel() + 2 * sum(x.numel() for x in xs)
                    results[key + ("bandwidth",)] = moved * 4 / bw
            print(f"done {group}", flush=True)
    return results, big, bw


def report_api(results, big, bw):
    print(f"\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"torch {torch.__version__} ({torch.get_num_threads()} threads); copy bandwidth {bw / 1e9:.1f} GB/s")
    print(f"torchlie C++ backend: {tl.cpp_status()}\n")
    print(f"float32. Batch 1: µs per call; {big:,}: ns per element. fb = forward + backward. 'peer': the fastest "
          "peer with the function (named), 'floor': dispatch (torch.sin) at batch 1, bandwidth at the large batch.\n")
    misses = []
    for group in API_GROUPS:
        print(f"#### {group}\n")
        print("| function | mode | batch 1: C++ | Python | peer | floor | C++ ÷ floor | "
              f"{big:,}: C++ | Python | peer | floor | C++ ÷ floor |")
        print("|---|---|" + "---|" * 10)
        for fn in API:
            for mode in ("fwd", "fb"):
                cells = []
                for batch in (1, big):
                    key = (group, fn, mode, batch)
                    if key + ("python",) not in results:
                        break
                    ours = results.get(key + ("cpp",), results[key + ("python",)])
                    floor = results[key + ("dispatch" if batch == 1 else "bandwidth",)]
                    peers = [(t, k[-1]) for k, t in results.items() if k[:4] == key and k[-1] not in
                             ("cpp", "python", "dispatch", "bandwidth")]
                    peer = min(peers) if peers else None
                    cells += [fmt(ours, batch), fmt(results[key + ("python",)], batch),
                              f"{fmt(peer[0], batch)} ({peer[1]})" if peer else "–", fmt(floor, batch),
                              f"{ours / floor:.2f}×"]
                    limit = (3.0 if mode == "fwd" else 1.5) if batch == 1 else 3.0
                    if ours / floor > limit:
                        misses.append(f"{group}.{fn} {mode} at {batch:,}: {ours / floor:.2f}× the floor (target ≤ {limit:g}×)")
                    if peer and ours > peer[0]:
                        misses.append(f"{group}.{fn} {mode} at {batch:,}: {peer[0] / ours:.2f}× {peer[1]}'s speed")
                if cells:
                    print(f"| {fn} | {mode} | " + " | ".join(cells) + " |")
        print()
    print("### Missed targets\n")
    print("\n".join(f"- {m}" for m in misses) if misses else "none")


# --------------------------------------------------------------------------------------------------
# --transforms: exp and log under torch.func and forward-mode AD
# --------------------------------------------------------------------------------------------------
TRANSFORM_GROUPS = {"so2": tl.so2, "so3": tl.so3, "se2": tl.se2, "se3": tl.se3, "sim3": tl.sim3}


def transform_cases(f):
    """(name, call on one input) for a map f: the transforms a user applies."""
    from torch import func
    from torch.autograd import forward_ad as fwAD

    def dual(x):
        with fwAD.dual_level():
            return fwAD.unpack_dual(f(fwAD.make_dual(x, torch.ones_like(x)))).tangent

    return [
        ("vmap", lambda x: func.vmap(f)(x)),
        ("vmap∘jacrev", lambda x: func.vmap(func.jacrev(f))(x)),
        ("vmap∘jacfwd", lambda x: func.vmap(func.jacfwd(f))(x)),
        ("grad of sum", lambda x: func.grad(lambda v: f(v).sum())(x)),
        ("jvp", lambda x: func.jvp(f, (x,), (torch.ones_like(x),))[1]),
        ("dual level", dual),
    ]


def run_transforms(args, rounds=5):
    batch = 10 ** 4 if args.quick else 10 ** 5
    roma = peers().get("RoMa", {})
    results = {}  # (group, map, transform, impl) -> [seconds of each round]
    for group, g in TRANSFORM_GROUPS.items():
        gen = torch.Generator().manual_seed(0)
        x = torch.randn(batch, g.DOF, generator=gen) * 0.8
        inputs = {"exp": x, "log": g.exp(x), "jac_right": x}
        for mapname in inputs:
            impls = {"cpp": getattr(g, mapname), "python": getattr(g, mapname)}
            if (group, mapname) in roma:
                impls["RoMa"] = roma[(group, mapname)]
            for tname, _ in transform_cases(impls["cpp"]):
                calls = {impl: dict(transform_cases(f))[tname] for impl, f in impls.items()}
                for impl, call in list(calls.items()):  # warm-up; a call that raises is reported and left out
                    with tl.use_backend("python" if impl == "python" else "cpp"):
                        try:
                            call(inputs[mapname])
                        except RuntimeError as e:
                            print(f"  ({impl} {group}.{mapname} under {tname}: {str(e).splitlines()[0]})")
                            del calls[impl]
                for _ in range(rounds):  # interleaved
                    for impl, call in calls.items():
                        with tl.use_backend("python" if impl == "python" else "cpp"):
                            results.setdefault((group, mapname, tname, impl), []).append(
                                _once(lambda: call(inputs[mapname])))
        print(f"done {group}", flush=True)
    return results, batch


def report_transforms(results, batch):
    print(f"\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"torch {torch.__version__} ({torch.get_num_threads()} threads)")
    print(f"torchlie C++ backend: {tl.cpp_status()}\n")
    print(f"float32, batch {batch:,}; ms per call, min / median / max of 5 interleaved rounds.\n")
    print("| group | map | transform | C++ | Python | RoMa | Python ÷ C++ (medians) |")
    print("|---|---|---|---|---|---|---|")
    misses = []

    def cell(ts):
        return f"{min(ts) * 1e3:.2f} / {statistics.median(ts) * 1e3:.2f} / {max(ts) * 1e3:.2f}" if ts else "–"

    for (group, mapname, tname, impl), ts in results.items():
        if impl != "cpp" or (group, mapname, tname, "python") not in results:
            continue
        py, rm = results[(group, mapname, tname, "python")], results.get((group, mapname, tname, "RoMa"), [])
        speedup = statistics.median(py) / statistics.median(ts)
        print(f"| {group} | {mapname} | {tname} | {cell(ts)} | {cell(py)} | {cell(rm)} | {speedup:.1f}× |")
        if mapname in ("exp", "log") and tname in ("vmap", "vmap∘jacrev") and speedup < 5.0:
            misses.append(f"{group}.{mapname} under {tname}: {speedup:.1f}× the Python backend (target ≥ 5×)")
        if rm and statistics.median(rm) < statistics.median(ts):
            misses.append(f"{group}.{mapname} under {tname}: RoMa {statistics.median(ts) / statistics.median(rm):.2f}× faster")
    print("\n### Missed targets\n")
    print("\n".join(f"- {m}" for m in misses) if misses else "none")


def main():
    fresh_compile_cache()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="so3 and se3 only, batches up to 10⁵ (--api: 10⁵)")
    p.add_argument("--no-compile", action="store_true", help="skip the torch.compile'd Python backend")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--api", action="store_true", help="every public function of every group (float32)")
    p.add_argument("--groups", help="the groups, comma-separated (default: every group; --api: also sim3)")
    p.add_argument("--batches", help="exp/log: the batch sizes, comma-separated (default 1,100,10000,1000000)")
    p.add_argument("--transforms", action="store_true", help="exp and log under torch.func and forward-mode AD")
    args = p.parse_args()
    if args.transforms:
        report_transforms(*run_transforms(args))
        return
    known = API_GROUPS if args.api else GROUPS
    unknown = set(args.groups.split(",")) - set(known) if args.groups else set()
    if unknown:
        p.error(f"--groups: unknown {sorted(unknown)}; choose from {', '.join(known)}")
    if args.api:
        for name in set(API_GROUPS) - set(args.groups.split(",") if args.groups else API_GROUPS):
            del API_GROUPS[name]
        report_api(*run_api(args))
        return
    results, impls, dtypes, groups, batches, bw = run(args)
    report(results, impls, dtypes, groups, batches, bw)
    targets(results, impls, batches)
    plot(results, impls, batches, os.path.join(os.path.dirname(os.path.abspath(__file__)), "output", "lie_bench.png"))


if __name__ == "__main__":
    main()
