"""The both_backends marker of tests/conftest.py: a marked module, class or function is parametrised over the
two backends (ids ``[cpp-…]`` and ``[python-…]``, the backend active inside the test), an unmarked test runs
once under the default backend; the modules of the core suite carry the marker. Each check runs pytest in a
subprocess, from outside the repository."""

import re
import subprocess
import sys
import textwrap
from pathlib import Path

TESTS = Path(__file__).resolve().parent
CORE = [
    "test_properties.py", "test_numerics.py", "test_gradients.py", "test_func_transforms.py", "test_compile.py",
    "test_errors.py", "test_nn.py", "test_nonfinite.py",
]
BACKEND_ID = re.compile(r"\[(cpp|python)[-\]]")


def _pytest(*args, cwd):
    cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "--strict-markers", *map(str, args)]
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    return r.stdout


SYNTHETIC = {
    "test_marked_module.py": """
        import pytest
        import torchlie as tl

        pytestmark = pytest.mark.both_backends


        @pytest.mark.parametrize("n", [1, 2])
        def test_module_level(n, torchlie_backend):
            assert tl.get_backend() == torchlie_backend
    """,
    "test_mixed.py": """
        import pytest
        import torchlie as tl

        DEFAULT = tl.get_backend()


        @pytest.mark.both_backends
        class TestMarkedClass:
            def test_in_class(self, torchlie_backend):
                assert tl.get_backend() == torchlie_backend


        @pytest.mark.both_backends
        def test_marked_function(torchlie_backend):
            assert tl.get_backend() == torchlie_backend


        def test_unmarked(torchlie_backend):
            assert torchlie_backend == tl.get_backend() == DEFAULT


        def test_unmarked_without_the_fixture():
            assert tl.get_backend() == DEFAULT
    """,
}


def test_marker_parametrises_marked_modules_classes_and_functions_only(tmp_path):
    (tmp_path / "conftest.py").write_text((TESTS / "conftest.py").read_text())
    for file, text in SYNTHETIC.items():
        (tmp_path / file).write_text(textwrap.dedent(text))
    out = _pytest("-v", "-rs", tmp_path, cwd=tmp_path)
    results = dict(re.findall(r"^(\S+::\S+) (PASSED|SKIPPED|FAILED|ERROR)", out, re.M))
    expected = {
        f"test_marked_module.py::test_module_level[{b}-{n}]" for b in ("cpp", "python") for n in (1, 2)
    } | {
        f"test_mixed.py::{t}[{b}]" for t in ("TestMarkedClass::test_in_class", "test_marked_function")
        for b in ("cpp", "python")
    } | {"test_mixed.py::test_unmarked", "test_mixed.py::test_unmarked_without_the_fixture"}
    assert set(results) == expected, out
    # the Python variants always run; the C++ ones where the extension is available (skipped otherwise)
    assert all(r == "PASSED" for t, r in results.items() if "[cpp" not in t), out
    assert all(r in ("PASSED", "SKIPPED") for r in results.values()), out


def test_core_modules_run_under_both_backends_and_other_tests_once(tmp_path):
    out = _pytest("--collect-only", "-q", *(TESTS / f for f in CORE), TESTS / "test_conftest.py", cwd=tmp_path)
    ids = [line.strip() for line in out.splitlines() if "::" in line]
    for f in CORE:
        mine = [i for i in ids if i.split("::")[0].endswith(f)]
        assert mine, f"nothing collected from {f}"
        untagged = [i for i in mine if not BACKEND_ID.search(i)]
        assert not untagged, f"{f}: not parametrised over the backends: {untagged[:5]}"
        cpp = sorted(i.replace("[cpp", "[", 1) for i in mine if "[cpp" in i)
        python = sorted(i.replace("[python", "[", 1) for i in mine if "[python" in i)
        assert cpp == python, f"{f}: the cpp and python variants differ"
    here = [i for i in ids if "test_conftest.py" in i]
    assert len(here) == 2 and not any(BACKEND_ID.search(i) for i in here), here
