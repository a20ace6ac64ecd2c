"""The C++ backend: build, load, registration, and backend selection.

The C++ sources live in ``csrc/`` (``lie.h`` holds the per-element maths, mirroring the Python backend).
They are compiled on first import with ``torch.utils.cpp_extension`` against the torch that is running,
never against another torch in an isolated build environment, into a directory named by the torch
version and a hash of the sources and flags (``torchlie/_build/`` when writable, else
``~/.cache/torchlie``; ``TORCHLIE_BUILD_DIR`` overrides). A later import loads the built library
directly; an upgraded torch gets a new directory and a new build. Anything that goes wrong (no compiler,
a failed build, a library that no longer loads) leaves the Python backend in use, with a warning, never
an ImportError. ``TORCHLIE_NO_EXT=1`` skips the build.

Registered from Python here, following pytorch/extension-cpp: the fake (meta) kernels of every op, and
the derivatives of the backward ops (``<g>_exp_backward_vjp``, ``<g>_log_backward_vjp``: double backward
and higher), taken from the Python backend's closed-form backward formulas. The autograd kernels of the
forward and backward ops are C++ (``csrc/ops.cpp`` says why).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace
from typing import Callable, Dict, Iterator, Optional

import torch

from . import _common as _c

GROUPS = ("so2", "so3", "se2", "se3")
_SHAPES = {"so2": (1, 2), "so3": (3, 3), "se2": (3, 3), "se3": (6, 4)}  # (dof, n)
_CPU_SOURCES = ("ops.cpp", "launch.cpp", "cpu.cpp")
_CUDA_SOURCES = ("cuda.cu",)
_CFLAGS = ("-O3", "-fno-math-errno", "-fopenmp", "-DNDEBUG")  # at::parallel_for is OpenMP, inline in its header
_CUDA_FLAGS = ("-O3", "--expt-relaxed-constexpr")
_LIB_NAME = "torchlie_ext"

_STATE: Dict[str, object] = {"loaded": False, "reason": "not loaded yet", "path": None, "cuda": False}


# --------------------------------------------------------------------------------------------------
# csrc/constants.h is generated from the Python backend's one threshold table and Taylor coefficients
# --------------------------------------------------------------------------------------------------
def constants_header() -> str:
    """The text of ``csrc/constants.h`` (tests/test_cpp.py checks the file is current)."""
    out = [
        "// Generated from torchlie/_common.py (THRESHOLDS, _TAYLOR) by",
        "//   python -c \"import torchlie._cpp as c; c.write_constants()\"",
        "// Do not edit: tests/test_cpp.py checks that this file is current.",
        "#pragma once",
        "",
        "#include <c10/macros/Macros.h>",
        "",
        "namespace torchlie {",
        "",
        "// the real type of a scalar or of a SIMD pack (simd.h specialises it for its packs)",
        "template <typename T>",
        "struct Real {",
        "  using type = T;",
        "};",
        "",
        "template <typename T>",
        "struct Threshold;",
    ]
    terms = {}
    for dtype, ctype in ((torch.float32, "float"), (torch.float64, "double")):
        t = _c.THRESHOLDS[dtype]
        terms[ctype] = int(t["terms"])
        out += [
            "",
            f"// {dtype}: Taylor branch below s = θ² = small, {terms[ctype]} terms; SO(3) log near π below cos θ = pi_cos",
            "template <>",
            f"struct Threshold<{ctype}> {{",
            f"  static constexpr double small = {t['small']!r};",
            f"  static constexpr double pi_cos = {t['pi_cos']!r};",
            "};",
        ]
    out.append("")
    for key in "ABCDEF":
        out += ["// Horner form of the Taylor series of " + key + "(s), in the precision of T",
                "template <typename T>", f"C10_HOST_DEVICE inline T series_{key}(T s) {{",
                "  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {"]
        for ctype, indent in (("double", "    "), ("float", "    ")):
            if ctype == "float":
                out.append("  } else {")
            c = _c._TAYLOR[key][: terms[ctype]]
            out.append(f"{indent}T r = T({c[-1]!r});")
            out += [f"{indent}r = r * s + T({ck!r});" for ck in reversed(c[:-1])]
            out.append(f"{indent}return r;")
        out += ["  }", "}", ""]
    out += ["}  // namespace torchlie", ""]
    return "\n".join(out)


def source_dir() -> Optional[Path]:
    """``csrc/`` of a source checkout (editable install), else the copy installed as ``torchlie/_csrc``."""
    here = Path(__file__).resolve().parent
    for d in (here.parent / "csrc", here / "_csrc"):
        if (d / "lie.h").is_file():
            return d
    return None


def write_constants() -> None:
    d = source_dir()
    if d is None:
        raise RuntimeError("torchlie: csrc/ not found")
    (d / "constants.h").write_text(constants_header(), encoding="utf-8")


# --------------------------------------------------------------------------------------------------
# Build and load
# --------------------------------------------------------------------------------------------------
def _with_cuda() -> bool:
    if torch.version.cuda is None:
        return False
    from torch.utils.cpp_extension import CUDA_HOME

    return CUDA_HOME is not None


def _cflags():
    """Compiler flags; on x86-64 CPUs with AVX2 and FMA the float32 SIMD packs use them (the build is
    for this machine, and the CPU's features are part of the build directory's name)."""
    flags = list(_CFLAGS)
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split() for line in f if line.startswith("flags")), [])
    except OSError:
        cpu = []
    if "avx2" in cpu and "fma" in cpu:
        flags += ["-mavx2", "-mfma"]
    return flags


def _build_dir(src: Path, cuda: bool) -> Path:
    sources = _CPU_SOURCES + (_CUDA_SOURCES if cuda else ())
    h = hashlib.sha256()
    for name in sorted(sources + ("lie.h", "launch.h", "constants.h", "simd.h")):
        h.update(name.encode() + b"\0" + (src / name).read_bytes())
    h.update(repr((_cflags(), _CUDA_FLAGS if cuda else (), torch.__version__, sys.platform)).encode())
    tag = f"torch{torch.__version__.replace('+', '_')}-{'cuda' if cuda else 'cpu'}-{h.hexdigest()[:12]}"
    env = os.environ.get("TORCHLIE_BUILD_DIR")
    if env:
        root = Path(env)
    elif os.access(Path(__file__).resolve().parent, os.W_OK):
        root = Path(__file__).resolve().parent / "_build"
    else:
        root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "torchlie"
    return root / tag


def _load_extension() -> None:
    """Load (building first if needed) the C++ library; raises with the reason on any failure."""
    src = source_dir()
    if src is None:
        raise RuntimeError("the C++ sources (csrc/) are not installed")
    cuda = _with_cuda()
    d = _build_dir(src, cuda)
    built, failed = d / "BUILT", d / "FAILED"  # BUILT holds the library's path
    if built.is_file():
        lib = built.read_text(encoding="utf-8").strip()
        torch.ops.load_library(lib)
    elif failed.is_file():
        raise RuntimeError(f"an earlier build failed (log: {failed}; delete {d} to build again)")
    else:
        from torch.utils import cpp_extension

        (d / "build").mkdir(parents=True, exist_ok=True)
        sys.stderr.write(f"torchlie: compiling the C++ backend for torch {torch.__version__} into {d} "
                         "(first import only)...\n")
        sources = [str(src / s) for s in _CPU_SOURCES + (_CUDA_SOURCES if cuda else ())]
        try:
            lib = cpp_extension.load(
                _LIB_NAME, sources, extra_cflags=_cflags(), extra_cuda_cflags=list(_CUDA_FLAGS),
                extra_ldflags=["-fopenmp"], extra_include_paths=[str(src)], build_directory=str(d / "build"),
                is_python_module=False, verbose=False,
            )
        except Exception as e:  # noqa: BLE001 - any failure means: use the Python backend
            failed.write_text(f"{type(e).__name__}: {e}\n", encoding="utf-8")
            raise RuntimeError(f"the build failed (log: {failed}; delete {d} to build again): "
                               f"{str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__}")
        built.write_text(str(lib) + "\n", encoding="utf-8")
    _STATE["path"] = str(lib)
    _STATE["cuda"] = cuda


# --------------------------------------------------------------------------------------------------
# Python-side registrations: fake kernels and the derivatives of the backward ops
# --------------------------------------------------------------------------------------------------
def _register(groups) -> None:
    for name in GROUPS:
        dof, n = _SHAPES[name]
        g = groups[name]

        def exp_fake(x, n=n):
            return x.new_empty(x.shape[:-1] + (n, n))

        def log_fake(X, dof=dof):
            return X.new_empty(X.shape[:-2] + (dof,))

        def exp_bwd_fake(grad, x):
            return torch.empty_like(x, memory_format=torch.contiguous_format)

        def log_bwd_fake(grad, X, xi):
            return torch.empty_like(X, memory_format=torch.contiguous_format)

        torch.library.register_fake(f"torchlie::{name}_exp", exp_fake)
        torch.library.register_fake(f"torchlie::{name}_log", log_fake)
        torch.library.register_fake(f"torchlie::{name}_exp_backward", exp_bwd_fake)
        torch.library.register_fake(f"torchlie::{name}_log_backward", log_bwd_fake)

        # the Python backend's first-order formulas, as functions of the backward ops' inputs
        exp_fn, log_fn = g._exp_fn, g._log_fn

        def exp_bwd_ref(grad, x, exp_fn=exp_fn):
            return exp_fn.backward_formula(SimpleNamespace(saved_tensors=(x, exp_fn.impl(x))), grad)

        def log_bwd_ref(grad, X, xi, log_fn=log_fn):
            return log_fn.backward_formula(SimpleNamespace(saved_tensors=(X, xi)), grad)

        for op, ref in ((f"{name}_exp_backward", exp_bwd_ref), (f"{name}_log_backward", log_bwd_ref)):
            torch.library.impl(f"torchlie::{op}_vjp", "CompositeImplicitAutograd")(_vjp_of(ref))
        for op in ("exp", "log", "exp_backward", "log_backward"):
            overload = getattr(torch.ops.torchlie, f"{name}_{op}").default
            OPS[f"{name}_{op}"] = overload
            _c.CPP_EAGER[f"{name}_{op}"] = overload._op


def _vjp_of(ref: Callable) -> Callable:
    """``<op>_vjp(grad_out, *inputs)``: the vector-Jacobian product of a backward op, from its Python formula.

    ``torch.func.vjp`` takes the partial derivatives with respect to the op's own inputs only (autograd
    on the inputs would also run through the graph that made them, counting those paths twice); the
    result is made of differentiable ops, so every higher order works too.
    """

    def vjp(grad_out, *inputs):
        _, pullback = torch.func.vjp(ref, *inputs)
        return pullback(grad_out)

    return vjp


OPS = _c.CPP_OPS


# --------------------------------------------------------------------------------------------------
# Backend selection (public through torchlie.get_backend and friends)
# --------------------------------------------------------------------------------------------------
_NAMES = ("cpp", "python")


def cpp_available() -> bool:
    """Whether the C++ extension is built and loaded in this process."""
    return bool(_STATE["loaded"])


def cpp_status() -> str:
    """One line: where the loaded C++ library is, or why it is not in use."""
    if _STATE["loaded"]:
        return f"loaded from {_STATE['path']} (CUDA kernels: {'yes' if _STATE['cuda'] else 'no'})"
    return f"not available: {_STATE['reason']}"


def get_backend() -> str:
    """``"cpp"`` or ``"python"``: which implementation exp and log of every group use."""
    return "cpp" if _c._BACKEND["cpp"] else "python"


def set_backend(name: str) -> None:
    """Select the backend, ``"cpp"`` or ``"python"``; ``"cpp"`` raises RuntimeError if not available."""
    if name not in _NAMES:
        raise ValueError(f"torchlie.set_backend: backend must be one of {_NAMES}, got {name!r}")
    if name == "cpp" and not cpp_available():
        raise RuntimeError(f"torchlie.set_backend('cpp'): the C++ extension is {cpp_status()}")
    _c._BACKEND["cpp"] = name == "cpp"
    _c._BACKEND["cuda"] = name == "cpp" and bool(_STATE["cuda"])


@contextlib.contextmanager
def use_backend(name: str) -> Iterator[None]:
    """Context manager: ``with torchlie.use_backend("python"): ...`` restores the previous backend after."""
    previous = get_backend()
    set_backend(name)
    try:
        yield
    finally:
        set_backend(previous)


def init(groups) -> None:
    """Called once by ``torchlie/__init__.py``: load the extension, then apply ``TORCHLIE_BACKEND``."""
    if os.environ.get("TORCHLIE_NO_EXT", "") not in ("", "0"):
        _STATE["reason"] = "TORCHLIE_NO_EXT is set"
    else:
        try:
            _load_extension()
            _register(groups)
            _STATE["loaded"] = True
        except Exception as e:  # noqa: BLE001 - never an ImportError: fall back to Python
            _STATE["reason"] = str(e)
            warnings.warn(f"torchlie: the C++ backend is {cpp_status()}; using the Python backend",
                          RuntimeWarning, stacklevel=3)
    requested = os.environ.get("TORCHLIE_BACKEND", "").strip().lower()
    if requested and requested not in _NAMES:
        warnings.warn(f"torchlie: TORCHLIE_BACKEND={requested!r} is not one of {_NAMES}; ignored",
                      RuntimeWarning, stacklevel=3)
        requested = ""
    if requested == "cpp" and not cpp_available():
        warnings.warn("torchlie: TORCHLIE_BACKEND=cpp but the C++ backend is not available; using Python",
                      RuntimeWarning, stacklevel=3)
        requested = "python"
    set_backend(requested or ("cpp" if cpp_available() else "python"))
