"""The examples run as a user runs them."""

import os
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


def run_quick(script, *args, launcher=None, timeout=600):
    env = dict(os.environ, TORCHLIE_EXAMPLES_QUICK="1")
    cmd = (launcher or [sys.executable]) + [str(ROOT / "examples" / script), *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout


def value_after(text, prefix):
    line = next(l for l in text.splitlines() if l.startswith(prefix))
    return line[len(prefix):].strip()


def test_rotation_regression_reaches_under_5_degrees(tmp_path):
    out = run_quick("rotation_regression.py", "--out", str(tmp_path))
    best = value_after(out, "best representation:")
    median = float(best.split("median test error")[1].split("deg")[0])
    assert median < 5.0, best
    assert (tmp_path / "rotation_regression_learning_curves.png").exists()


def test_pose_graph_error_falls_100x(tmp_path):
    out = run_quick("pose_graph.py", "--out", str(tmp_path))
    ratio = float(value_after(out, "cost (sum of squared residuals):").split("(")[1].split("x")[0])
    assert ratio >= 100
    assert (tmp_path / "pose_graph_trajectories.png").exists()


def test_kinematics_calibration_recovers_corrections(tmp_path):
    import pytest

    pytest.importorskip("pytorch_kinematics", reason="pytorch-kinematics is a test extra")
    out = run_quick("kinematics_training.py", "--out", str(tmp_path))
    errs = value_after(out, "max |recovered - true|:")
    base, tool = (float(part.split()[-1]) for part in errs.split(","))
    assert base < 1e-3 and tool < 1e-3, errs


def test_compile_workflow_same_loss_and_gradients():
    out = run_quick("compile_workflow.py")
    assert value_after(out, "same loss and gradients:") == "True"


def test_distributed_gradients_match_single_process():
    import socket

    with socket.socket() as s:  # a free port on the loopback interface
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
                "--master-port", str(port)]
    out = run_quick("distributed.py", launcher=torchrun)
    worst = float(value_after(out, "max |DDP gradient - single-process gradient| over all steps:"))
    assert worst < 1e-6
