"""Print the worst float64 and float32 errors of every group and function over the angle sweep.

    python benchmarks/accuracy.py

θ ∈ {0, 1e-12, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 0.1, 1, 2, 3, π−1e-6, π−1e-9, π} along 14 axes
(axis-aligned, diagonal and random). float64 is compared with independent references
(torch.linalg.matrix_exp of the hat matrix, scipy's Rotation, Jr = ∫₀¹exp(−s·ad ξ)ds via expm);
float32 with float64 on the same inputs. Errors are max |a − b| / max(1, |b|). One pair of columns per
backend (C++ where the extension is available, and Python); the C++ backend computes exp and log and
their gradients, the rest is shared.
"""

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))

import sweep  # noqa: E402

import torchlie as tl  # noqa: E402


def main():
    backends = (["cpp"] if tl.cpp_available() else []) + ["python"]
    tables = {}
    for b in backends:
        with tl.use_backend(b):
            tables[b] = {(g, f): (e64, e32) for g, f, e64, e32 in sweep.table()}
    fmt = lambda e: "—" if e is None else f"{e:.1e}"
    head = [f"float64 vs reference ({b})" for b in backends] + [f"float32 vs float64 ({b})" for b in backends]
    print("| group | function | " + " | ".join(head) + " |")
    print("|---|---|" + "---|" * len(head))
    for key in tables["python"]:
        row = [fmt(tables[b][key][0]) for b in backends] + [fmt(tables[b][key][1]) for b in backends]
        print(f"| {key[0]} | {key[1]} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
