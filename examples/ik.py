"""Solve inverse kinematics for a batch of Franka Panda goals with torchlie.kinematics.

    python examples/ik.py [--goals 500] [--out examples/output]

Goals are forward kinematics of random in-limit configurations (so they are reachable); the solver is
batched Levenberg–Marquardt on the SE(3) log error with joint limits and random restarts. Prints the
success rate and errors, and saves a PNG of the median position error per iteration.
"""

import argparse
import os
import pathlib
import re
import time

import torch

import torchlie as tl
from torchlie.kinematics import ForwardKinematics, pose_error, solve_ik


def panda_chain():
    import pybullet_data
    import pytorch_kinematics as pk

    path = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
    text = re.sub(r"<transmission.*?</transmission>", "", open(path).read(), flags=re.S)
    return pk.build_serial_chain_from_urdf(text.encode(), "panda_hand").to(dtype=torch.float64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--goals", type=int, default=500)
    ap.add_argument("--retries", type=int, default=10)
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent / "output"))
    args = ap.parse_args()

    fk = ForwardKinematics(panda_chain())
    gen = torch.Generator().manual_seed(0)
    q_true = fk.lower + torch.rand(args.goals, fk.n_joints, generator=gen, dtype=torch.float64) * (fk.upper - fk.lower)
    T_goal = fk(q_true, frames=["panda_hand"])[:, 0]

    t0 = time.perf_counter()
    res = solve_ik(fk, T_goal, num_retries=args.retries, generator=gen)
    elapsed = time.perf_counter() - t0
    T = fk(res.q, frames=["panda_hand"])[:, 0]
    err = pose_error(T, T_goal)
    in_limits = ((res.q >= fk.lower) & (res.q <= fk.upper)).all(-1)
    print(f"{args.goals} Panda goals, {args.retries} starts each, solved in {elapsed:.2f} s")
    print(f"converged (1e-4 m, 1e-3 rad): {res.converged.float().mean():.1%}, within joint limits: {in_limits.float().mean():.1%}")
    print(f"position error: median {err[:, :3].norm(dim=-1).median():.1e} m, max {err[:, :3].norm(dim=-1).max():.1e} m")
    print(f"rotation error: median {err[:, 3:].norm(dim=-1).median():.1e} rad, max {err[:, 3:].norm(dim=-1).max():.1e} rad")
    print(f"body-frame twist error (se3 log) max: {tl.se3.minus(T_goal, T).norm(dim=-1).max():.1e}")

    os.makedirs(args.out, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = res.err_history.clamp_min(1e-12).numpy()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(range(len(h)), h, marker="o")
    ax.axhline(1e-4, color="gray", linestyle="--", label="tolerance 1e-4 m")
    ax.set_xlabel("iteration")
    ax.set_ylabel("median position error of the best start [m]")
    ax.set_title("torchlie.kinematics.solve_ik, Franka Panda")
    ax.legend()
    fig.tight_layout()
    png = os.path.join(args.out, "ik_error_per_iteration.png")
    fig.savefig(png, dpi=120)
    print(f"plot: {png}")


if __name__ == "__main__":
    main()
