"""exp and log of every group, forward and forward+backward, under two checkouts of torchlie, interleaved.

    python benchmarks/ab.py OTHER [--dtype float64] [--batch 10000] [--threads 1] [--rounds 3]
                                  [--transforms] [--other-backend python]

``OTHER`` is the root of another checkout (for instance ``git worktree add /tmp/base <commit>``); its C++
backend is built on first import into the usual cache, beside this checkout's. Each round runs one
subprocess per checkout, alternating, each timing every map of every group (the median of repeated calls,
ns per element); the table gives the median over the rounds and other ÷ this. With ``--threads 1`` and a
batch that fits in cache (the default 10⁴) it compares the kernels' arithmetic rather than the memory
system, whose speed on a shared machine drifts between runs.

``--other-no-avx512`` builds and runs the other checkout with 256-bit SIMD packs (``TORCHLIE_NO_AVX512=1``)
where the CPU has AVX-512: with ``OTHER`` this checkout itself, it measures what the 512-bit packs gain, e.g.
``python benchmarks/ab.py . --other-no-avx512 --dtype float32``.

``--transforms``: each map under ``torch.func.vmap`` and ``vmap(jacrev)`` instead (ms per call), as
``lie_bench.py --transforms`` times them; ``--other-backend python`` runs the other checkout on its Python
backend with ``TORCHLIE_NO_EXT=1`` (nothing built). Together they compare this checkout's C++ path under the
transforms with an earlier checkout's Python path, the only one it had there, e.g. ``c526002^``, the commit
before the C++ ops ran under torch.func: ``python benchmarks/ab.py /tmp/base --transforms --dtype float32
--batch 100000 --threads 2 --other-backend python``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, torch, torchlie as tl
dtype, n, threads = getattr(torch, sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
sys.path.insert(0, sys.argv[4])  # this checkout's benchmarks/
transforms = sys.argv[5] == "transforms"
from _timing import median_time
torch.set_num_threads(threads)
gen = torch.Generator().manual_seed(0)
calls = max(5, int(2e6 // n))
out = {}
for name, dof in (("so2", 1), ("so3", 3), ("se2", 3), ("se3", 6), ("sim3", 7)):
    g = getattr(tl, name)
    if transforms:  # the inputs of lie_bench.py --transforms
        xi = torch.randn(n, dof, generator=gen, dtype=dtype) * 0.8
    else:
        xi = torch.randn(n, dof, generator=gen, dtype=dtype)
    for key, f, a in (("exp", g.exp, xi), ("log", g.log, g.exp(xi))):
        if transforms:
            for mode, fn in (("vmap", torch.func.vmap(f)), ("vmap∘jacrev", torch.func.vmap(torch.func.jacrev(f)))):
                out[f"{name}.{key} {mode}"] = median_time(lambda: fn(a), 5) * 1e3
            continue
        for mode in ("fwd", "fb"):
            arg = a.clone().requires_grad_(mode == "fb")
            run = (lambda: f(arg)) if mode == "fwd" else (lambda: torch.autograd.grad(f(arg).sum(), arg))
            out[f"{name}.{key} {mode}"] = median_time(run, calls) / n * 1e9
print(json.dumps({"file": tl.__file__, "status": tl.cpp_status(), "times": out}))
"""


def _run(root: Path, args, python_backend: bool = False, no_avx512: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    for name in ("TORCHLIE_BACKEND", "TORCHLIE_NO_EXT", "TORCHLIE_NO_AVX512"):
        env.pop(name, None)
    if python_backend:
        env["TORCHLIE_NO_EXT"] = "1"
    if no_avx512:
        env["TORCHLIE_NO_AVX512"] = "1"
    p = subprocess.run([sys.executable, "-c", CHILD, args.dtype, str(args.batch), str(args.threads),
                        str(HERE / "benchmarks"), "transforms" if args.transforms else "maps"], cwd=root,
                       env=env, capture_output=True, text=True, check=True)
    result = json.loads(p.stdout.strip().splitlines()[-1])
    if not Path(result["file"]).resolve().is_relative_to(root.resolve()):
        raise SystemExit(f"ab.py: {root} imported torchlie from {result['file']}")
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("other", type=Path, help="the root of the other checkout")
    p.add_argument("--dtype", default="float64", choices=("float32", "float64"))
    p.add_argument("--batch", type=int, default=10_000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--transforms", action="store_true", help="under vmap and vmap(jacrev), ms per call")
    p.add_argument("--other-backend", choices=("default", "python"), default="default",
                   help="python: the other checkout without its C++ backend (TORCHLIE_NO_EXT=1)")
    p.add_argument("--other-no-avx512", action="store_true",
                   help="the other checkout's C++ backend built with 256-bit packs (TORCHLIE_NO_AVX512=1)")
    args = p.parse_args()
    roots = {"this": HERE, "other": args.other.resolve()}
    samples = {k: [] for k in roots}
    status = {}
    for _ in range(args.rounds):
        for k, root in roots.items():
            other = k == "other"
            r = _run(root, args, python_backend=other and args.other_backend == "python",
                     no_avx512=other and args.other_no_avx512)
            samples[k].append(r["times"])
            status[k] = r["status"]
    for k in roots:
        print(f"{k}: {roots[k]} ({status[k]})")
    unit = "ms per call" if args.transforms else "ns per element (fb = forward + backward)"
    print(f"\n{args.dtype}, batch {args.batch}, {args.threads} thread(s), median of {args.rounds} rounds, {unit}\n")
    print("| map | mode | this | other | other ÷ this |\n|---|---|---|---|---|")
    digits = 2 if args.transforms else 1
    for key in samples["this"][0]:
        a = statistics.median(s[key] for s in samples["this"])
        b = statistics.median(s[key] for s in samples["other"])
        name, mode = key.split()
        print(f"| {name} | {mode} | {a:.{digits}f} | {b:.{digits}f} | {b / a:.2f}× |")


if __name__ == "__main__":
    main()
