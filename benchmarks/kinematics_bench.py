"""Benchmark torchlie.kinematics against pytorch-kinematics on the KUKA iiwa and the Franka Panda.

    python benchmarks/kinematics_bench.py [--quick] [--no-compile]

FK forward, forward+backward (sum of all frames' matrices, backward to q) and the end-effector Jacobian at
batch 1, 1000 and 100 000 (float32), eager and torch.compile'd, torchlie against pk's
``forward_kinematics_tensor`` (its analytical-gradient path) and ``jacobian_tensor``; then IK on 1000
random reachable goals (FK of uniform in-limit configurations, float64, 10 retries, tolerances 1e-4 m and
1e-3 rad) against pk's PseudoInverseIK with the same retries. Median wall times; markdown tables.
"""

import argparse
import os
import platform
import re
import time

import pybullet_data
import pytorch_kinematics as pk
import torch

import torchlie
from _timing import median_time
from torchlie.kinematics import ForwardKinematics, solve_ik

MODELS = {"iiwa": ("kuka_iiwa/model.urdf", "lbr_iiwa_link_7"), "panda": ("franka_panda/panda.urdf", "panda_hand")}


def load(model, dtype):
    text = open(os.path.join(pybullet_data.getDataPath(), MODELS[model][0])).read()
    text = re.sub(r"<transmission.*?</transmission>", "", text, flags=re.S)
    return pk.build_serial_chain_from_urdf(text.encode(), MODELS[model][1]).to(dtype=dtype)



def fmt(t):
    return f"{t * 1e3:.2f} ms" if t >= 1e-3 else f"{t * 1e6:.0f} µs"


def fk_table(model, batches, compile_, repeats):
    sc = load(model, torch.float32)
    fk = ForwardKinematics(sc)
    n = fk.n_joints
    ee = MODELS[model][1]

    def ours_fwd(q):
        return fk(q)

    def ours_loss(q):
        return fk(q).sum()

    def ours_jac(q):
        return fk.jacobian(q, ee, kind="pk")

    compiled = {}
    if compile_:
        compiled = {
            "fwd": torch.compile(ours_fwd, fullgraph=True, dynamic=False),
            "loss": torch.compile(ours_loss, fullgraph=True, dynamic=False),
            "jac": torch.compile(ours_jac, fullgraph=True, dynamic=False),
        }
    rows = []
    for B in batches:
        q = torch.rand(B, n) * 2 - 1

        def fb(loss):
            def run():
                x = q.clone().requires_grad_()
                loss(x).backward()
            return run

        r = repeats if B < 100_000 else max(3, repeats // 2)
        res = {
            "fwd": (median_time(lambda: ours_fwd(q), r), median_time(lambda: sc.forward_kinematics_tensor(q), r)),
            "fwd+bwd": (median_time(fb(ours_loss), r), median_time(fb(lambda x: sc.forward_kinematics_tensor(x).sum()), r)),
            "jacobian": (median_time(lambda: ours_jac(q), r), median_time(lambda: sc.jacobian_tensor(q), r)),
        }
        comp = {}
        if compile_:
            comp = {
                "fwd": median_time(lambda: compiled["fwd"](q), r),
                "fwd+bwd": median_time(fb(compiled["loss"]), r),
                "jacobian": median_time(lambda: compiled["jac"](q), r),
            }
        for op, (ours, theirs) in res.items():
            c = comp.get(op)
            best = min(ours, c) if c is not None else ours
            rows.append((model, B, op, ours, c, theirs, theirs / best))
    return rows


def ik_row(model):
    sc = load(model, torch.float64)
    fk = ForwardKinematics(sc)
    gen = torch.Generator().manual_seed(0)
    q_true = fk.lower + torch.rand(1000, fk.n_joints, generator=gen, dtype=torch.float64) * (fk.upper - fk.lower)
    T_goal = fk(q_true, frames=[MODELS[model][1]])[:, 0]
    t0 = time.perf_counter()
    res = solve_ik(fk, T_goal, num_retries=10, generator=torch.Generator().manual_seed(1))
    t_ours = time.perf_counter() - t0
    in_limits = ((res.q >= fk.lower) & (res.q <= fk.upper)).all(-1).float().mean().item()
    torch.manual_seed(1)
    ik = pk.PseudoInverseIK(sc, pos_tolerance=1e-4, rot_tolerance=1e-3, num_retries=10,
                            joint_limits=torch.stack([fk.lower, fk.upper], -1), max_iterations=50,
                            early_stopping_any_converged=True)
    t0 = time.perf_counter()
    sol = ik.solve(pk.Transform3d(matrix=T_goal))
    t_pk = time.perf_counter() - t0
    return model, res.converged.float().mean().item(), in_limits, t_ours, sol.converged_any.float().mean().item(), t_pk


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="batches 1 and 1000 only, fewer repeats")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--repeats", type=int, default=11)
    args = ap.parse_args()
    batches = [1, 1000] if args.quick else [1, 1000, 100_000]
    repeats = 3 if args.quick else args.repeats
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} ({torch.get_num_threads()} threads),"
          f" pytorch-kinematics {getattr(pk, '__version__', '0.10')}, torchlie {torchlie.__version__}\n")
    print("| robot | batch | op | torchlie eager | torchlie compiled | pk | pk ÷ best torchlie |")
    print("|---|---|---|---|---|---|---|")
    for model in MODELS:
        for m, B, op, ours, comp, theirs, ratio in fk_table(model, batches, not args.no_compile, repeats):
            print(f"| {m} | {B} | {op} | {fmt(ours)} | {fmt(comp) if comp is not None else '—'} | {fmt(theirs)} | {ratio:.1f}× |")
    print()
    print("| robot | torchlie solve_ik converged | within limits | time | pk PseudoInverseIK converged | time |")
    print("|---|---|---|---|---|---|")
    for model in MODELS:
        m, c, lim, t, cpk, tpk = ik_row(model)
        print(f"| {m} | {c:.1%} | {lim:.1%} | {t:.2f} s | {cpk:.1%} | {tpk:.2f} s |")


if __name__ == "__main__":
    main()
