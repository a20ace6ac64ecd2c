"""The cost of the object API: ``torchlie.SO3`` etc. against the functional call they wrap.

    python benchmarks/objects_bench.py [--repeats 21] [--inner 200] [--groups so2,so3,se2,se3]

For exp, log, compose (``X @ Y``), act (``X @ p``) and inverse of each group, at batch 1 and 1000 (float32,
CPU, the active backend), the functional call (``so3.compose(X, Y)``) and the object call (``X @ Y``) are
timed in alternation: each repeat times ``--inner`` calls of one, then of the other, so both see the same
phase of the machine. Per-call times in µs: min / median / max over the repeats, and the overhead column,
median(object) − median(functional). The target is an overhead of at most 2 µs at batch 1.

(benchmarks/_timing.py's ``median_time`` times one callable at a time; this script needs the two variants
interleaved and the min and max too, so it times its own loops.)
"""

import argparse
import os
import platform
import statistics
import time

import torch

import torchlie as tl

OPS = ("exp", "log", "compose", "act", "inverse")


def cases(g, cls, n):
    """(op, functional callable, object callable) at batch ``n``."""
    gen = torch.Generator().manual_seed(n)
    xi = torch.randn(n, g.DOF, generator=gen) * 0.5
    X, Y = g.exp(xi), g.exp(xi.flip(0))
    p = torch.randn(n, cls.point_dim, generator=gen)
    OX, OY = cls(X), cls(Y)
    return {
        "exp": (lambda: g.exp(xi), lambda: cls.exp(xi)),
        "log": (lambda: g.log(X), lambda: OX.log()),
        "compose": (lambda: g.compose(X, Y), lambda: OX @ OY),
        "act": (lambda: g.act(X, p), lambda: OX @ p),
        "inverse": (lambda: g.inverse(X), lambda: OX.inverse()),
    }


def per_call(fn, inner):
    t0 = time.perf_counter()
    for _ in range(inner):
        fn()
    return (time.perf_counter() - t0) / inner * 1e6


def interleaved(f_fun, f_obj, repeats, inner):
    for _ in range(3):  # warm-up: first calls, allocator, caches
        f_fun()
        f_obj()
    fun, obj = [], []
    for _ in range(repeats):
        fun.append(per_call(f_fun, inner))
        obj.append(per_call(f_obj, inner))
    return fun, obj


def stats(ts):
    return f"{min(ts):.2f} / {statistics.median(ts):.2f} / {max(ts):.2f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--inner", type=int, default=200, help="calls per timed loop (at batch 1000: a tenth)")
    ap.add_argument("--groups", default="so2,so3,se2,se3")
    ap.add_argument("--batches", default="1,1000")
    args = ap.parse_args()
    classes = {"so2": tl.SO2, "so3": tl.SO3, "se2": tl.SE2, "se3": tl.SE3}
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads), torchlie {tl.__version__}, backend {tl.get_backend()}")
    print(f"float32, CPU; {args.repeats} interleaved repeats of {args.inner} calls (batch 1); µs per call\n")
    print("| group | batch | op | functional min / median / max | object min / median / max | overhead (median) |")
    print("|---|---|---|---|---|---|")
    for gid in args.groups.split(","):
        g, cls = getattr(tl, gid), classes[gid]
        for n in (int(b) for b in args.batches.split(",")):
            inner = args.inner if n == 1 else max(1, args.inner // 10)
            for op, (f_fun, f_obj) in cases(g, cls, n).items():
                fun, obj = interleaved(f_fun, f_obj, args.repeats, inner)
                over = statistics.median(obj) - statistics.median(fun)
                print(f"| {gid} | {n} | {op} | {stats(fun)} | {stats(obj)} | {over:+.2f} |")


if __name__ == "__main__":
    main()
