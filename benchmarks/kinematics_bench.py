"""Benchmark torchlie.kinematics against pytorch-kinematics (pk) on robot models from pybullet_data.

    python benchmarks/kinematics_bench.py [--quick] [--repeats N] [--contention] [--no-ik] [--robots iiwa,panda]
                                          [--urdf PATH[:END_LINK]]

For the KUKA iiwa, the Franka Panda and the xArm6 (serial chains to the end effector, float32), at batch 1,
1000 and 100 000: FK of every frame ("fwd"), FK then the sum of every frame's matrix and its backward to q
("fwd+bwd"), and the end effector's geometric Jacobian in pk's layout ("jacobian"), for

* torchlie eager with the C++ backend, torchlie ``torch.compile(fullgraph=True)``, torchlie eager with the
  Python backend (what a user without a compiler gets);
* pk eager (``forward_kinematics_tensor``, its analytical-gradient path, and ``jacobian_tensor``) and pk
  ``torch.compile(fullgraph=True)`` of the same calls.

Every implementation is timed in turn within each round (interleaved, so a noisy neighbour hits all of them
alike); a sample is the mean of enough back-to-back calls to last ~2 ms. Each cell is the median over
rounds, with (min–max). "pk ÷ torchlie" is the faster of pk eager and pk compiled (medians) over torchlie
eager (C++). ``--contention`` runs a busy loop in another process for the whole run (the second core
loaded). Then IK: 1000 reachable goals per robot (FK of uniform in-limit configurations), float64 and
float32, ``solve_ik`` against pk's ``PseudoInverseIK`` with the same number of retries (10) and tolerances
(1e-4 m, 1e-3 rad): one warm-up run each, then three interleaved timed runs (median). ``--no-fk``: IK only.
``--fixed``: also solve_ik's fixed-iteration mode, eager and compiled, in solves per second.
``--urdf PATH[:END_LINK]`` (repeatable): also that robot, its serial chain to that link, or without
``:END_LINK`` its whole tree (FK rows only, and no IK).

The last two FK columns put "compiled ÷ eager" in context: "compiled − eager" is what compiling torchlie's
call adds, and "torch.compile's cost" is what compiling adds to a single ``torch.sin`` of the same q (the
same call shape: the forward, or the forward and a backward), timed in the same rounds, i.e. the per-call
cost of a compiled function before any work.
"""

import argparse
import importlib.metadata
import os
import platform
import statistics
import subprocess
import sys
import time

import pybullet_data
import pytorch_kinematics as pk
import torch

from _timing import fresh_compile_cache

import torchlie
from torchlie.kinematics import ForwardKinematics, _read_urdf, solve_ik

MODELS = {
    "iiwa": ("kuka_iiwa/model.urdf", "lbr_iiwa_link_7"),
    "panda": ("franka_panda/panda.urdf", "panda_hand"),
    "xarm6": ("xarm/xarm6_robot.urdf", "link6"),
}
IMPLS = ("torchlie C++", "torchlie compiled", "torchlie Python", "pk eager", "pk compiled")


def add_urdf(spec):
    """``--urdf PATH[:END_LINK]``: a robot of the user's, named by its file; without END_LINK, its whole tree."""
    path, end = spec, None
    if not os.path.isfile(spec) and ":" in spec:
        path, end = spec.rsplit(":", 1)
    if not os.path.isfile(path):
        raise SystemExit(f"--urdf {spec!r}: expected PATH or PATH:END_LINK with an existing file")
    name = os.path.splitext(os.path.basename(path))[0] + ("" if end else " (tree)")
    MODELS[name] = (os.path.abspath(path), end)
    return name


def load(model, dtype):
    """pk's serial chain to the model's end link, or its whole tree where it has none. The text is the
    kinematic part torchlie reads (torchlie.kinematics._read_urdf): pk's parser fails on some files'
    transmissions and geometry."""
    text = _read_urdf(os.path.join(pybullet_data.getDataPath(), MODELS[model][0]))
    end = MODELS[model][1]
    chain = pk.build_serial_chain_from_urdf(text, end) if end else pk.build_chain_from_urdf(text)
    return chain.to(dtype=dtype)


def limits(fk):
    """The joint limits, ±π where a joint has none (continuous)."""
    lo = torch.where(torch.isfinite(fk.lower), fk.lower, torch.full_like(fk.lower, -torch.pi))
    hi = torch.where(torch.isfinite(fk.upper), fk.upper, torch.full_like(fk.upper, torch.pi))
    return lo, hi


def fmt(t):
    return f"{t * 1e3:.2f} ms" if t >= 1e-3 else f"{t * 1e6:.1f} µs"


def signed(t):
    return ("−" if t < 0 else "+") + fmt(abs(t))


def cell(ts):
    return f"{fmt(statistics.median(ts))} ({fmt(min(ts))}–{fmt(max(ts))})"


def interleaved(fns, rounds):
    """{name: [seconds per call, one per round]}: each round times every fn in turn, a sample being the mean
    of enough calls to last ~2 ms (after warm-up calls, which also trigger compilation)."""
    inner = {}
    for name, fn in fns.items():
        fn()
        t0 = time.perf_counter()
        fn()
        inner[name] = max(1, int(2e-3 / max(time.perf_counter() - t0, 1e-7)))
    out = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            k = inner[name]
            t0 = time.perf_counter()
            for _ in range(k):
                fn()
            out[name].append((time.perf_counter() - t0) / k)
    return out


def in_backend(backend, fn):
    def run(*args):
        with torchlie.use_backend(backend):
            return fn(*args)
    return run


def fk_rows(model, batches, rounds):
    torch._dynamo.reset()  # the same functions, traced again for this robot (else the recompile limit)
    sc = load(model, torch.float32)
    fk = ForwardKinematics(sc)
    ee = MODELS[model][1]
    ops = {
        "fwd": (lambda q: fk(q), lambda q: sc.forward_kinematics_tensor(q)),
        "fwd+bwd": (lambda q: fk(q).sum(), lambda q: sc.forward_kinematics_tensor(q).sum()),
        "jacobian": (lambda q: fk.jacobian(q, ee, kind="pk"), lambda q: sc.jacobian_tensor(q)),
    }
    if ee is None:  # a whole tree: FK only (pk's Jacobian is a serial chain's)
        del ops["jacobian"]
    sin_op = {"fwd": torch.sin, "fwd+bwd": lambda q: torch.sin(q).sum(), "jacobian": torch.sin}
    rows = []
    for op, (ours, theirs) in ops.items():
        with torchlie.use_backend("cpp"):  # traced under the C++ backend (the backend is read when traced)
            ours_c = torch.compile(ours, fullgraph=True, dynamic=False)
            theirs_c = torch.compile(theirs, fullgraph=True, dynamic=False)
            fns = {"torchlie C++": in_backend("cpp", ours), "torchlie compiled": in_backend("cpp", ours_c),
                   "torchlie Python": in_backend("python", ours), "pk eager": theirs, "pk compiled": theirs_c,
                   # torch.compile's own per-call cost: the same call shape around one torch.sin
                   "sin eager": sin_op[op], "sin compiled": torch.compile(sin_op[op], fullgraph=True, dynamic=False)}
        for B in batches:
            q = torch.rand(B, fk.n_joints, generator=torch.Generator().manual_seed(B)) * 2 - 1
            if op == "fwd+bwd":
                def make(fn):
                    def run():
                        x = q.clone().requires_grad_()
                        fn(x).backward()
                    return run
            else:
                def make(fn):
                    return lambda: fn(q)
            times = interleaved({name: make(fn) for name, fn in fns.items()}, rounds if B < 100_000 else max(3, rounds // 2))
            med = {name: statistics.median(ts) for name, ts in times.items()}
            ratio = min(med["pk eager"], med["pk compiled"]) / med["torchlie C++"]
            floor = med["sin compiled"] - med["sin eager"]
            rows.append((model, B, op, times, ratio, med["torchlie compiled"] / med["torchlie C++"],
                         med["torchlie compiled"] - med["torchlie C++"], floor))
    return rows


def ik_row(model, dtype, runs=3):
    """Both solvers on the same 1000 goals: one untimed warm-up run each, then ``runs`` interleaved timed runs
    (median); success and limits from the last."""
    sc = load(model, dtype)
    fk = ForwardKinematics(sc)
    gen = torch.Generator().manual_seed(0)
    lo, hi = limits(fk)
    q_true = lo + torch.rand(1000, fk.n_joints, generator=gen, dtype=dtype) * (hi - lo)
    T_goal = fk(q_true, frames=[MODELS[model][1]])[:, 0]
    ik = pk.PseudoInverseIK(sc, pos_tolerance=1e-4, rot_tolerance=1e-3, num_retries=10,
                            joint_limits=torch.stack([lo, hi], -1), max_iterations=50,
                            early_stopping_any_converged=True)

    def ours():
        return solve_ik(fk, T_goal, num_retries=10, generator=torch.Generator().manual_seed(1))

    def theirs():
        torch.manual_seed(1)
        return ik.solve(pk.Transform3d(matrix=T_goal, dtype=dtype))

    ours(), theirs()
    t_ours, t_pk = [], []
    for _ in range(runs):
        for fn, ts in ((ours, t_ours), (theirs, t_pk)):
            t0 = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t0)
            if fn is ours:
                res = out
            else:
                sol = out
    in_limits = ((res.q >= fk.lower) & (res.q <= fk.upper)).all(-1).float().mean().item()
    return (res.converged.float().mean().item(), in_limits, statistics.median(t_ours),
            sol.converged_any.float().mean().item(), statistics.median(t_pk))


def fixed_rows(model, dtype, iterations=20, runs=3):
    """solve_ik's fixed-iteration mode (early_exit=False: no restarts, no host syncs) on 1000 goals, eager and
    torch.compile(fullgraph=True) (inductor): seconds (median of ``runs`` after a warm-up), solves per second,
    success; and the compile time."""
    fk = ForwardKinematics(load(model, dtype))
    gen = torch.Generator().manual_seed(0)
    lo, hi = limits(fk)
    q = lo + torch.rand(1000, fk.n_joints, generator=gen, dtype=dtype) * (hi - lo)
    T = fk(q, frames=[MODELS[model][1]])[:, 0]

    def solve(T):
        return solve_ik(fk, T, max_iters=iterations, num_retries=10, early_exit=False)

    torch._dynamo.reset()
    t0 = time.perf_counter()
    compiled = torch.compile(solve, fullgraph=True)
    compiled(T)
    compile_s = time.perf_counter() - t0
    rows = []
    for name, fn in (("eager", solve), ("compiled", compiled)):
        fn(T)
        ts = []
        for _ in range(runs):
            t0 = time.perf_counter()
            res = fn(T)
            ts.append(time.perf_counter() - t0)
        t = statistics.median(ts)
        rows.append((name, t, 1000 / t, res.converged.float().mean().item()))
    return rows, compile_s


def main():
    fresh_compile_cache()
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="batches 1 and 1000 only, 5 rounds")
    ap.add_argument("--repeats", type=int, default=11, help="rounds per measurement (half at batch 100 000)")
    ap.add_argument("--contention", action="store_true", help="a busy loop in another process during the run")
    ap.add_argument("--no-ik", action="store_true")
    ap.add_argument("--no-fk", action="store_true", help="the IK table only")
    ap.add_argument("--fixed", action="store_true", help="also the fixed-iteration IK mode (Panda, float32)")
    ap.add_argument("--robots", default=",".join(MODELS))
    ap.add_argument("--urdf", action="append", default=[], metavar="PATH[:END_LINK]",
                    help="also this robot, to that link or its whole tree (repeatable)")
    args = ap.parse_args()
    batches = [1, 1000] if args.quick else [1, 1000, 100_000]
    rounds = 5 if args.quick else args.repeats
    robots = [r for r in args.robots.split(",") if r] + [add_urdf(spec) for spec in args.urdf]
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.contention else None
    try:
        print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
              f"({torch.get_num_threads()} threads), pytorch-kinematics {importlib.metadata.version('pytorch_kinematics')}, "
              f"torchlie {torchlie.__version__} ({torchlie.cpp_status()}){', busy loop beside it' if busy else ''}\n")
        print("float32; median (min–max) per call over interleaved rounds\n")
        print("| robot | batch | op | " + " | ".join(IMPLS) + " | pk ÷ torchlie | compiled ÷ eager"
              " | compiled − eager | torch.compile's cost |")
        print("|---|---|---|" + "---|" * len(IMPLS) + "---|---|---|---|")
        for model in robots if not args.no_fk else []:
            for m, B, op, times, ratio, comp, extra, floor in fk_rows(model, batches, rounds):
                print(f"| {m} | {B} | {op} | " + " | ".join(cell(times[i]) for i in IMPLS)
                      + f" | {ratio:.1f}× | {comp:.2f} | {signed(extra)} | {signed(floor)} |", flush=True)
        if args.fixed:
            rows, compile_s = fixed_rows("panda", torch.float32)
            print(f"\nsolve_ik(early_exit=False), Panda, float32, 1000 goals, 20 iterations, 10 starts"
                  f" (first compile {compile_s:.0f} s)\n")
            print("| mode | time (median of 3) | solves per second | converged |")
            print("|---|---|---|---|")
            for name, t, sps, conv in rows:
                print(f"| {name} | {t:.3f} s | {sps:.0f} | {conv:.1%} |", flush=True)
        if args.no_ik:
            return
        print("\n| robot | dtype | torchlie solve_ik converged | within limits | time (median of 3) | pk PseudoInverseIK converged"
              " | time (median of 3) | pk ÷ torchlie |")
        print("|---|---|---|---|---|---|---|---|")
        for model in [r for r in robots if MODELS[r][1]]:
            for dtype in (torch.float64, torch.float32):
                c, lim, t, cpk, tpk = ik_row(model, dtype)
                print(f"| {model} | {str(dtype)[6:]} | {c:.1%} | {lim:.1%} | {t:.2f} s | {cpk:.1%} | {tpk:.2f} s | {tpk / t:.1f}× |",
                      flush=True)
    finally:
        if busy is not None:
            busy.kill()


if __name__ == "__main__":
    main()
