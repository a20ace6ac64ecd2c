"""exp and log of every group, forward and forward+backward, under two checkouts of torchlie, interleaved.

    python benchmarks/ab.py OTHER [--dtype float64] [--batch 10000] [--threads 1] [--rounds 3]

``OTHER`` is the root of another checkout (for instance ``git worktree add /tmp/base <commit>``); its C++
backend is built on first import into the usual cache, beside this checkout's. Each round runs one
subprocess per checkout, alternating, each timing every map of every group (the median of repeated calls,
ns per element); the table gives the median over the rounds and other ÷ this. With ``--threads 1`` and a
batch that fits in cache (the default 10⁴) it compares the kernels' arithmetic rather than the memory
system, whose speed on a shared machine drifts between runs.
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
from _timing import median_time
torch.set_num_threads(threads)
gen = torch.Generator().manual_seed(0)
calls = max(5, int(2e6 // n))
out = {}
for name, dof in (("so2", 1), ("so3", 3), ("se2", 3), ("se3", 6), ("sim3", 7)):
    g = getattr(tl, name)
    xi = torch.randn(n, dof, generator=gen, dtype=dtype)
    for key, f, a in (("exp", g.exp, xi), ("log", g.log, g.exp(xi))):
        for mode in ("fwd", "fb"):
            arg = a.clone().requires_grad_(mode == "fb")
            run = (lambda: f(arg)) if mode == "fwd" else (lambda: torch.autograd.grad(f(arg).sum(), arg))
            out[f"{name}.{key} {mode}"] = median_time(run, calls) / n * 1e9
print(json.dumps({"file": tl.__file__, "status": tl.cpp_status(), "times": out}))
"""


def _run(root: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("TORCHLIE_BACKEND", None)
    p = subprocess.run([sys.executable, "-c", CHILD, args.dtype, str(args.batch), str(args.threads),
                        str(HERE / "benchmarks")], cwd=root,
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
    args = p.parse_args()
    roots = {"this": HERE, "other": args.other.resolve()}
    samples = {k: [] for k in roots}
    status = {}
    for _ in range(args.rounds):
        for k, root in roots.items():
            r = _run(root, args)
            samples[k].append(r["times"])
            status[k] = r["status"]
    for k in roots:
        print(f"{k}: {roots[k]} ({status[k]})")
    print(f"\n{args.dtype}, batch {args.batch}, {args.threads} thread(s), median of {args.rounds} rounds, ns per "
          "element (fb = forward + backward)\n")
    print("| map | mode | this | other | other ÷ this |\n|---|---|---|---|---|")
    for key in samples["this"][0]:
        a = statistics.median(s[key] for s in samples["this"])
        b = statistics.median(s[key] for s in samples["other"])
        name, mode = key.split()
        print(f"| {name} | {mode} | {a:.1f} | {b:.1f} | {b / a:.2f}× |")


if __name__ == "__main__":
    main()
