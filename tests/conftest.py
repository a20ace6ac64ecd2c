"""Backends of the suite: a test marked ``both_backends`` (a module via ``pytestmark =
pytest.mark.both_backends``, a class or a function) is parametrised over ``torchlie_backend`` = "cpp"
(skipped where the extension is not available) and "python", as the first part of its id
(``test_x[cpp-so3]``, ``test_x[python-so3]``; tests/mutation_check.py selects them with ``-k``). Every other
test runs once, under the default backend.

Under pytest-xdist (README: ``-n 2``) each worker process and every subprocess it starts uses one thread: two
processes of two threads each on two cores thrash (the rotation-regression example took 10× longer)."""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["OMP_NUM_THREADS"] = "1"  # before torch starts its thread pool; inherited by subprocesses
    os.environ.setdefault("TORCHINDUCTOR_COMPILE_THREADS", "1")  # no pool of compile processes per worker

import pytest
import torch

import torchlie as tl

if os.environ.get("PYTEST_XDIST_WORKER"):
    torch.set_num_threads(1)

BACKENDS = ["cpp", "python"]


def pytest_configure(config):
    # -n 2 with xdist's default "load" hands each worker its share of the tests up front; the suite's long
    # compile tests then left one core idle for minutes at the end. Workers that run out steal instead.
    if getattr(config.option, "dist", "no") == "load" and config.pluginmanager.hasplugin("xdist"):
        config.option.dist = "worksteal"
    config.addinivalue_line(
        "markers", "both_backends: run the test under the C++ and the Python backend (fixture torchlie_backend)"
    )


def pytest_generate_tests(metafunc):
    if metafunc.definition.get_closest_marker("both_backends") is not None:
        metafunc.parametrize("torchlie_backend", BACKENDS, indirect=True)


@pytest.fixture(autouse=True)
def torchlie_backend(request):
    torch.manual_seed(0)  # each test draws the same numbers whatever ran before it (xdist's order varies)
    name = getattr(request, "param", None)
    if name is None:  # not marked both_backends: the default backend
        yield tl.get_backend()
        return
    if name == "cpp" and not tl.cpp_available():
        pytest.skip(f"C++ backend {tl.cpp_status()}")
    with tl.use_backend(name):
        yield name
