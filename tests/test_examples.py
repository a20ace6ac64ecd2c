"""The examples run as a user runs them."""

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_quickstart_runs():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py")], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "log(exp(xi)) == xi: True" in out.stdout
    assert "target [0, 0, 1]" in out.stdout


def test_ik_example_runs_and_solves(tmp_path):
    import pytest

    pytest.importorskip("pytorch_kinematics", reason="pytorch-kinematics is a test extra")
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "ik.py"), "--goals", "100", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    line = next(l for l in out.stdout.splitlines() if l.startswith("converged"))
    rate = float(line.split(":")[1].split("%")[0])
    assert rate >= 99.5, line
    assert (tmp_path / "ik_error_per_iteration.png").stat().st_size > 10_000
