"""Mutation check of the test suite: does it catch a wrong formula?

Not part of the default test run (pytest collects ``test_*.py`` only). Run from the repository root, in the
environment of the tests (README, "Development"):

    python tests/mutation_check.py            # every mutation (~20 min on 2 cores: each C++ one rebuilds)
    python tests/mutation_check.py --list     # the mutations, without running them
    python tests/mutation_check.py ID ...     # some of them

Each mutation changes one token of the package in a temporary copy of the repository (torchlie/, csrc/,
tests/), then runs the test files that should notice, with the backend the mutated code serves (the
``-k`` filter picks the core tests' ``[python-…]`` or ``[cpp-…]`` parametrisation). A mutation is killed when
the tests fail, survived when they pass. There is at least one mutation per coefficient table, per branch
condition, per backward formula and per C++ kernel family. Exit status 1 if any mutation survived.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Tuple

ROOT = Path(__file__).resolve().parent.parent

# test selections
NUMERICS = ("tests/test_numerics.py",)
GRADIENTS = ("tests/test_numerics.py", "tests/test_gradients.py", "tests/test_func_transforms.py")
NONFINITE = ("tests/test_nonfinite.py",)
CPP = ("tests/test_numerics.py", "tests/test_cpp.py::test_backends_agree_float32")


@dataclass(frozen=True)
class Mutation:
    id: str
    family: str  # what kind of code it breaks
    path: str
    old: str
    new: str
    tests: Tuple[str, ...]
    backend: str  # "python" or "cpp": which parametrisation of the core tests runs


MUTATIONS = [
    # coefficient tables
    Mutation("bernoulli-D", "coefficient table", "torchlie/_common.py",
             "Fraction(691, 2730)", "Fraction(691, 2370)", NUMERICS, "python"),
    Mutation("taylor-F", "coefficient table", "torchlie/_common.py",
             "(-1) ** k * (k + 1), math.factorial(2 * k + 5)", "(-1) ** k * (k + 2), math.factorial(2 * k + 5)",
             NUMERICS, "python"),
    Mutation("terms-float64", "threshold table", "torchlie/_common.py",
             "small=1.0, terms=11", "small=1.0, terms=6", NUMERICS, "python"),
    Mutation("pi-cos", "threshold table", "torchlie/_common.py",
             "terms=11, pi_cos=-0.5", "terms=11, pi_cos=-0.9999", NUMERICS, "python"),
    # branch conditions
    Mutation("taylor-branch", "branch condition", "torchlie/_common.py",
             "small = s < small_s", "small = s > small_s", NUMERICS, "python"),
    Mutation("log-near-pi", "branch condition", "torchlie/so3.py",
             'near_pi = cos < _c.threshold(R.dtype, "pi_cos")', 'near_pi = cos > _c.threshold(R.dtype, "pi_cos")',
             NUMERICS, "python"),
    Mutation("log-axis-sign", "branch condition", "torchlie/so3.py",
             "(n * v).sum(-1, keepdim=True) < 0, -1.0, 1.0", "(n * v).sum(-1, keepdim=True) > 0, -1.0, 1.0",
             NUMERICS, "python"),
    Mutation("project-det-fix", "branch condition", "torchlie/so3.py",
             "[ones] * (M.shape[-1] - 1) + [d]", "[d] + [ones] * (M.shape[-1] - 1)", NUMERICS, "python"),
    Mutation("quaternion-sign", "branch condition", "torchlie/so3.py",
             "q = torch.where(q[..., :1] < 0, -q, q)", "q = torch.where(q[..., :1] > 0, -q, q)", NUMERICS, "python"),
    # backward formulas
    Mutation("exp-backward", "backward formula", "torchlie/_common.py",
             "return mv(jac_right(xi).mT, dual(X.mT @ grad))", "return mv(jac_right(xi), dual(X.mT @ grad))",
             GRADIENTS, "python"),
    Mutation("log-backward", "backward formula", "torchlie/_common.py",
             "mv(jac_right_inv(xi).mT, grad)", "mv(jac_right_inv(xi), grad)", GRADIENTS, "python"),
    Mutation("exp-jvp", "backward formula", "torchlie/_common.py",
             "return X @ hat(mv(jac_right(xi), dxi))", "return hat(mv(jac_right(xi), dxi)) @ X", GRADIENTS, "python"),
    Mutation("so3-jacobian-backward", "backward formula", "torchlie/so3.py",
             "radial = 2.0 * (da", "radial = 1.0 * (da", GRADIENTS, "python"),
    Mutation("se3-q-block", "Jacobian formula", "torchlie/se3.py",
             "k.E * (P @ PR + RP @ P - 3.0 * PRP)", "k.E * (P @ PR + RP @ P - 2.0 * PRP)", GRADIENTS, "python"),
    Mutation("se2-jacobian-backward", "backward formula", "torchlie/se2.py",
             "gx = g02 * u - g12 * v", "gx = g02 * u + g12 * v", GRADIENTS, "python"),
    Mutation("project-backward", "backward formula", "torchlie/so3.py",
             "skew3_dual(R.mT @ G)))", "skew3_dual(G @ R.mT)))", NUMERICS + ("tests/test_gradients.py",), "python"),
    # the rule for non-finite input
    Mutation("poison-gradient", "non-finite rule", "torchlie/_common.py",
             "return x * (nonfinite(x, dims) + 1.0)", "return x + nonfinite(x, dims)", NONFINITE, "python"),
    # C++ kernel families (each rebuilds the extension in the copy)
    Mutation("cpp-so3-exp", "C++ kernel: exp", "csrc/lie.h",
             "T c = T(1) - B * s;", "T c = T(1) - A * s;", CPP, "cpp"),
    Mutation("cpp-so3-log-near-pi", "C++ kernel: log", "csrc/lie.h",
             "select(dot < T(0), -theta, theta)", "select(dot > T(0), -theta, theta)", CPP, "cpp"),
    Mutation("cpp-se2-log", "C++ kernel: log", "csrc/lie.h",
             "xi[0] = P * X[2] + h * X[5];", "xi[0] = P * X[2] - h * X[5];", CPP, "cpp"),
    Mutation("cpp-so3-log-backward", "C++ kernel: backward", "csrc/lie.h",
             "jac_apply(w, T(-0.5), k.D(), g, u);", "jac_apply(w, T(0.5), k.D(), g, u);", CPP, "cpp"),
    Mutation("cpp-se3-exp-backward", "C++ kernel: backward", "csrc/lie.h",
             "jac_apply(phi, B, C, d_rho, gxi);", "jac_apply(phi, -B, C, d_rho, gxi);", CPP, "cpp"),
    Mutation("cpp-coefficient-D", "C++ kernel: coefficients", "csrc/lie.h",
             "(T(1) - T(0.5) * theta * ch / sh) / sc", "(T(1) - T(0.5) * theta * sh / ch) / sc", CPP, "cpp"),
    Mutation("cpp-simd-sin", "C++ kernel: float32 SIMD", "csrc/simd.h",
             "FloatPack(8.3321608736e-3f)", "FloatPack(8.3321608736e-2f)", CPP, "cpp"),
    Mutation("cpp-nonfinite", "C++ kernel: non-finite rule", "csrc/lie.h",
             "for (int k = 1; k < K; ++k) p = p + (x[k] - x[k]);",
             "for (int k = 1; k < K - 1; ++k) p = p + (x[k] - x[k]);", NONFINITE, "cpp"),
]


def _copy_repo(dst: Path) -> None:
    for name in ("torchlie", "csrc", "tests"):
        shutil.copytree(ROOT / name, dst / name, ignore=shutil.ignore_patterns("__pycache__", "_build"))


def run(m: Mutation, build_root: Path) -> Tuple[bool, float, str]:
    """(killed, seconds, last line of the test output)."""
    with tempfile.TemporaryDirectory(prefix=f"torchlie-mutant-{m.id}-") as tmp:
        work = Path(tmp)
        _copy_repo(work)
        target = work / m.path
        text = target.read_text(encoding="utf-8")
        if text.count(m.old) != 1:
            raise SystemExit(f"mutation {m.id}: {m.old!r} occurs {text.count(m.old)} times in {m.path}, not once")
        target.write_text(text.replace(m.old, m.new), encoding="utf-8")
        env = dict(os.environ, PYTHONPATH=str(work), TORCHLIE_BUILD_DIR=str(build_root))
        for var in ("TORCHLIE_NO_EXT", "TORCHLIE_BACKEND"):
            env.pop(var, None)
        cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-k", m.backend, *m.tests]
        start = time.perf_counter()
        p = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - start
        lines = [line for line in (p.stdout + p.stderr).strip().splitlines() if line.strip()]
        last = lines[-1] if lines else ""
        if m.backend == "cpp" and "skipped" in last and "passed" not in last and "failed" not in last:
            raise SystemExit(f"mutation {m.id}: the C++ backend did not load in the copy ({last})")
        return p.returncode != 0, seconds, last


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ids", nargs="*", help="mutation ids (default: all)")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    args = parser.parse_args()
    chosen = [m for m in MUTATIONS if not args.ids or m.id in args.ids]
    unknown = set(args.ids) - {m.id for m in MUTATIONS}
    if unknown:
        parser.error(f"unknown mutation ids {sorted(unknown)}")
    if args.list:
        for m in chosen:
            print(f"{m.id:24s} {m.family:28s} {m.path}: {m.old!r} -> {m.new!r}")
        return 0
    survived = []
    with tempfile.TemporaryDirectory(prefix="torchlie-mutants-build-") as build_root:
        for m in chosen:
            killed, seconds, last = run(m, Path(build_root))
            print(f"{'killed  ' if killed else 'SURVIVED'} {m.id:24s} {m.family:28s} {seconds:6.1f} s  {last}",
                  flush=True)
            if not killed:
                survived.append(m.id)
    print(f"{len(chosen) - len(survived)} of {len(chosen)} mutations killed"
          + (f"; survived: {', '.join(survived)}" if survived else ""))
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
