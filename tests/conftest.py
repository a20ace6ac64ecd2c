"""The core suite runs under both backends: every test in CORE_MODULES is parametrised over
``torchlie_backend`` = "cpp" (skipped where the extension is not available) and "python"."""

import pytest

import torchlie as tl

CORE_MODULES = {
    "test_properties", "test_numerics", "test_gradients", "test_func_transforms", "test_compile",
    "test_errors", "test_review_regressions", "test_nn", "test_nonfinite",
}
BACKENDS = ["cpp", "python"]


def pytest_generate_tests(metafunc):
    if metafunc.module.__name__.split(".")[-1] in CORE_MODULES:
        metafunc.parametrize("torchlie_backend", BACKENDS, indirect=True)


@pytest.fixture(autouse=True)
def torchlie_backend(request):
    name = getattr(request, "param", None)
    if name is None:  # not a core test: the default backend
        yield tl.get_backend()
        return
    if name == "cpp" and not tl.cpp_available():
        pytest.skip(f"C++ backend {tl.cpp_status()}")
    with tl.use_backend(name):
        yield name
