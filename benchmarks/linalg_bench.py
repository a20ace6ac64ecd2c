"""Benchmark torchlie.linalg against scipy and torch.

    python benchmarks/linalg_bench.py [--n 10000] [--scipy-n 10000] [--repeats 7]

logm: one batched call on n 4×4 float64 matrices A = expm(B), ‖B‖₂ ≤ 2, against a Python loop of
scipy.linalg.logm over them (over the first --scipy-n, scaled to n). expm: against
torch.linalg.matrix_exp on the same B. Median wall times; prints a markdown table.
"""

import argparse
import os
import platform
import time

import numpy as np
import scipy
import scipy.linalg
import torch

import torchlie
from _timing import median_time
from torchlie import linalg



def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--scipy-n", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    gen = torch.Generator().manual_seed(0)
    B = torch.randn(args.n, 4, 4, generator=gen, dtype=torch.float64)
    B = B / torch.linalg.matrix_norm(B, ord=2)[..., None, None] * 2 * torch.rand(args.n, 1, 1, generator=gen, dtype=torch.float64)
    A = torch.linalg.matrix_exp(B)
    An = A[: args.scipy_n].numpy()

    t_logm = median_time(lambda: linalg.logm(A), args.repeats)
    t0 = time.perf_counter()
    ref = [scipy.linalg.logm(a) for a in An]
    t_scipy = (time.perf_counter() - t0) * args.n / len(An)
    err = (linalg.logm(A[: len(An)]) - torch.from_numpy(np.stack(ref).real)).abs().max().item()
    t_expm = median_time(lambda: linalg.expm(B), args.repeats)
    t_torch = median_time(lambda: torch.linalg.matrix_exp(B), args.repeats)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads), scipy {scipy.__version__}, torchlie {torchlie.__version__}")
    print(f"batch: {args.n} matrices 4×4 float64; scipy loop timed on {len(An)}" + (" and scaled" if len(An) != args.n else ""))
    print()
    print("| op | torchlie | reference | ratio |")
    print("|---|---|---|---|")
    print(f"| logm (batched) vs scipy.linalg.logm loop | {t_logm * 1e3:.1f} ms | {t_scipy * 1e3:.0f} ms | {t_scipy / t_logm:.0f}× faster |")
    print(f"| expm vs torch.linalg.matrix_exp | {t_expm * 1e3:.2f} ms | {t_torch * 1e3:.2f} ms | {t_expm / t_torch:.2f}× the time |")
    print()
    print(f"max |logm − scipy| over the scipy batch: {err:.1e}")


if __name__ == "__main__":
    main()
