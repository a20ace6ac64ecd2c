"""Print the worst float64 and float32 errors of every group and function over the angle sweep.

    python benchmarks/accuracy.py

θ ∈ {0, 1e-12, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 0.1, 1, 2, 3, π−1e-6, π−1e-9, π} along 14 axes
(axis-aligned, diagonal and random). float64 is compared with independent references
(torch.linalg.matrix_exp of the hat matrix, scipy's Rotation, Jr = ∫₀¹exp(−s·ad ξ)ds via expm);
float32 with float64 on the same inputs. Errors are max |a − b| / max(1, |b|).
"""

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))

import sweep  # noqa: E402


def main():
    print("| group | function | float64 vs reference | float32 vs float64 |")
    print("|---|---|---|---|")
    for g, f, e64, e32 in sweep.table():
        fmt = lambda e: "—" if e is None else f"{e:.1e}"
        print(f"| {g} | {f} | {fmt(e64)} | {fmt(e32)} |")


if __name__ == "__main__":
    main()
