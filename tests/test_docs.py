"""Docs stay true: the API reference is regenerated from the docstrings, and every public function has one."""

import pathlib
import subprocess
import sys

import pytest

import torchlie as tl

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_api_reference_is_up_to_date():
    out = subprocess.run([sys.executable, str(ROOT / "docs" / "generate_api.py"), "--check"], capture_output=True)
    assert out.returncode == 0, "docs/api.md is stale: run python docs/generate_api.py"


@pytest.mark.parametrize("mod", [tl.so2, tl.so3, tl.se2, tl.se3, tl.linalg, tl.nn, tl.kinematics])
def test_every_public_function_has_a_docstring(mod):
    for name in mod.__all__:
        doc = getattr(mod, name).__doc__
        assert doc and len(doc.strip()) > 10, f"{mod.__name__}.{name}"


@pytest.mark.parametrize("mod", [tl.so2, tl.so3, tl.se2, tl.se3])
def test_group_docstrings_state_shapes(mod):
    for name in mod.__all__:
        assert "(" in getattr(mod, name).__doc__ and ")" in getattr(mod, name).__doc__, f"{mod.__name__}.{name}"
