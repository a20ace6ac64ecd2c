"""The C++ backend: build, load, registration, and backend selection.

Build. The C++ sources live in ``csrc/`` (``lie.h`` holds the per-element maths, mirroring the Python
backend). They are compiled on first import with ``torch.utils.cpp_extension`` against the torch that is
running (never against another torch in an isolated build environment), into a directory named by the
torch version and a hash of the sources and flags, under the build root: ``$TORCHLIE_BUILD_DIR`` if set,
else ``$XDG_CACHE_HOME/torchlie``, else ``~/.cache/torchlie``. The package directory is never written
(``pip uninstall`` leaves nothing behind), and nothing in a build directory names an absolute path:
it can be moved or copied and pointed to with ``TORCHLIE_BUILD_DIR``. An upgraded torch or changed sources
get a new directory and a new build. ``python -m torchlie.build`` builds now and says where the library
is; ``python -m torchlie.build --clean`` deletes this torch's build directory first.

What a build directory holds: ``build/`` (cpp_extension's ninja build: objects and the library), ``lock``
(see below), and one of ``BUILT`` (JSON: the library's file name relative to the directory, its size and
sha256) or ``FAILED`` (the compiler's first error line, the compiler the build depended on, the full log).

Nothing wedges an import, and nothing is wrong for good:

* One process builds at a time: it holds ``fcntl.flock`` on ``lock`` (released by the kernel when the
  process dies, however it dies; the file records the holder's pid, host and start time). Holding it,
  a stale ``build/lock`` of cpp_extension's own (which a killed build leaves behind, and which
  cpp_extension waits on forever) is removed. Another importer waits for the lock at most
  ``TORCHLIE_BUILD_TIMEOUT`` seconds (default 300), then uses the Python backend with a warning that
  names the holder and the directory to delete.
* The library is verified before it is loaded: missing, or a size or sha256 other than ``BUILT``
  records (a truncated copy, a killed link), it is relinked, never dlopened (a truncated library crashes
  the process with SIGBUS). A library that passes the check but does not load is deleted and rebuilt
  once; only if that fails too does the Python backend take over (hashing the ~1 MB library costs about
  a millisecond per import).
* A failed build writes ``FAILED``; the warning quotes the compiler's first error line, the log's path
  and the remedy. The marker stops a rebuild at every import only while the compiler is the same (``CXX``
  and what it and ninja resolve to); another compiler, or ``python -m torchlie.build``, retries.
* Ctrl-C (SIGINT) during the build raises KeyboardInterrupt out of ``import torchlie`` and records no
  failure: the next import builds.

Anything that goes wrong leaves the Python backend in use, with a RuntimeWarning, never an ImportError.
``TORCHLIE_NO_EXT`` (1/true/yes/on; 0/false/no/off or empty: not set) skips the build.

Ops. Where the C++ library is not loaded, the ``torchlie::`` ops are still defined, with the same
schemas, from Python (torch.library), implemented by the Python backend's formulas, so that a graph
exported (torch.export) or traced (torch.jit.trace) with the C++ backend loads and runs without it. The
public functions then still call the Python backend (``get_backend()`` is "python").

Registered from Python here, following pytorch/extension-cpp: the fake (meta) kernels of every op, and
the derivatives of the backward ops (``<g>_exp_backward_vjp``, ``<g>_log_backward_vjp``: double backward
and higher), taken from the Python backend's closed-form backward formulas. With the C++ library, the
autograd kernels of the forward and backward ops are C++ (``csrc/ops.cpp`` says why); without it, they
are registered with torch.library.register_autograd.

Backend selection. ``set_backend`` sets the process default; ``use_backend`` overrides it in its own
thread or asyncio task only (a ContextVar; torchlie/_common.py).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import socket
import sys
import time
import warnings
from pathlib import Path
from typing import Callable, Dict, Iterator, List, Optional, Tuple

import torch

from . import _backend
from . import _common as _c
from . import _elementwise, _group, _transforms, sim3

try:
    import fcntl
except ImportError:  # not POSIX: no build lock
    fcntl = None

# the op schemas of every group with C++ kernels, "<g>_<name><schema>" (csrc/constants.h has them for
# csrc/ops.cpp's TORCH_LIBRARY)
SCHEMAS = {
    "exp": "(Tensor x) -> Tensor",
    "log": "(Tensor X) -> Tensor",
    "exp_backward": "(Tensor grad, Tensor x) -> Tensor",
    "log_backward": "(Tensor grad, Tensor X, Tensor xi) -> Tensor",
    "exp_backward_vjp": "(Tensor grad_out, Tensor grad, Tensor x) -> (Tensor, Tensor)",
    "log_backward_vjp": "(Tensor grad_out, Tensor grad, Tensor X, Tensor xi) -> (Tensor, Tensor, Tensor)",
    "exp_jvp": "(Tensor x, Tensor t) -> Tensor",
    "log_jvp": "(Tensor X, Tensor xi, Tensor dX) -> Tensor",
}
# the kinematics ops (csrc/kinematics.cpp; torchlie/kinematics.py): "tree" holds [parent, joint, type] per frame
KINEMATICS_SCHEMAS = {
    "fk": "(Tensor q, Tensor terms, Tensor screws, int[] tree) -> Tensor",
    "fk_backward": "(Tensor grad, Tensor T, Tensor screws, int[] tree) -> Tensor",
    "fk_backward_vjp": "(Tensor grad_out, Tensor grad, Tensor T, Tensor screws, int[] tree) -> (Tensor, Tensor)",
    "fk_jacobian": "(Tensor q, Tensor terms, Tensor screws, int[] tree, int frame, int kind) -> Tensor",
    "ik_terms": "(Tensor q, Tensor terms, Tensor screws, int[] tree, Tensor T_target, int frame, float w_pos,"
                " float w_rot) -> (Tensor, Tensor, Tensor)",
}
_CPU_SOURCES = ("ops.cpp", "launch.cpp", "cpu.cpp", "cpu_element.cpp", "kinematics.cpp")
_CUDA_SOURCES = ("cuda.cu",)
_CFLAGS = ("-O3", "-fno-math-errno", "-fopenmp", "-DNDEBUG")  # at::parallel_for is OpenMP, inline in its header
_CUDA_FLAGS = ("-O3", "--expt-relaxed-constexpr")
_LIB_NAME = "torchlie_ext"
_TIMEOUT = 300.0  # seconds an import waits for another process's build (TORCHLIE_BUILD_TIMEOUT)
_REMEDY = "python -m torchlie.build --clean"

_STATE: Dict[str, object] = {
    "loaded": False, "reason": "not loaded yet", "path": None, "dir": None, "cuda": False,
    "python_ops": False, "deferred": False,
}


# --------------------------------------------------------------------------------------------------
# csrc/constants.h is generated from the Python backend's one threshold table and Taylor coefficients, and
# Sim(3)'s thresholds and double series of W (torchlie/sim3.py, kept beside their series)
# --------------------------------------------------------------------------------------------------
def _wrap(head: str, args, tail: str, indent: str, width: int = 110):
    """``head + ", ".join(args) + tail`` over lines of at most ``width`` characters (continuations at ``indent``)."""
    lines, line = [], head
    for i, arg in enumerate(args):
        piece = arg + (", " if i < len(args) - 1 else tail)
        if len(line) + len(piece.rstrip()) > width and line.strip():
            lines.append(line.rstrip())
            line = indent
        line += piece
    return lines + [line]


def _sim3_series(key: str, table, indent: str):
    """The body of sim3_series_<key>: Σ_n s^n·P_n(σ), Horner in s over the rows n of ``table`` (the coefficients
    of θ²ⁿσᵐ), each row P_n(σ) = Σ_m c_m σ^m by the header's ``horner`` (trailing zero rows and coefficients left
    out); and whether it depends on s (a and a' do not)."""
    rows = [[repr(c) for c in row] for row in table]
    while len(rows) > 1 and not any(float(c) for c in rows[-1]):
        rows.pop()
    out = []
    for i, row in enumerate(reversed(rows)):
        while len(row) > 1 and not float(row[-1]):
            row = row[:-1]
        head = f"{indent}T r = horner(sigma, " if i == 0 else f"{indent}r = r * s + horner(sigma, "
        out += _wrap(head, row, ");", indent + "    ")
    return out + [f"{indent}return r;"], len(rows) > 1


def constants_header() -> str:
    """The text of ``csrc/constants.h`` (tests/test_cpp.py checks the file is current)."""
    out = [
        "// Generated from torchlie/_common.py (THRESHOLDS, _TAYLOR), torchlie/sim3.py (_W_SERIES) and",
        "// the group table (torchlie/_group.py) by",
        "//   python -c \"import torchlie._cpp as c; c.write_constants()\"",
        "// Do not edit: tests/test_cpp.py checks that this file is current.",
        "#pragma once",
        "",
        "#include <c10/macros/Macros.h>",
        "",
        "#include <cstdint>",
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
    out += ["", "template <typename T>", "struct Sim3Threshold;"]
    weights = {}
    for dtype, ctype in ((torch.float32, "float"), (torch.float64, "double")):
        t = {key: _c.THRESHOLDS[dtype]["sim3_" + key] for key in ("small", "weight")}
        weights[ctype] = int(t["weight"])
        out += [
            "",
            f"// {dtype}, Sim(3)'s W (torchlie/_common.py THRESHOLDS sim3_*): the double series below ζ = σ² + θ² = small (a and a':",
            f"// below σ² = small), with the terms θ²ⁿσᵐ of weight 2n + m ≤ {weights[ctype]}",
            "template <>",
            f"struct Sim3Threshold<{ctype}> {{",
            f"  static constexpr double small = {t['small']!r};",
            f"  static constexpr int weight = {weights[ctype]};",
            "};",
        ]
    out += [
        "",
        "// The groups with C++ kernels, from torchlie/_group.py (each Group's name, dof, n and the number of",
        "// entries of an element its maps read): X(grp, Grp, DOF, N, READ, ...) for each, the rest passed on",
        "#define TORCHLIE_GROUPS(X, ...) \\",
    ]
    rows = [f"  X({g.name}, {g.name.upper()}, {g.dof}, {g.n}, {g.read_entries}, __VA_ARGS__)" for g in cpp_groups()]
    out += [row + " \\" for row in rows[:-1]] + [rows[-1], ""]
    out.append("// The schemas of every group's ops (torchlie/_cpp.py SCHEMAS)")
    out += [f'#define TORCHLIE_SCHEMA_{op} "{schema}"' for op, schema in SCHEMAS.items()]
    out.append("// The schemas of the kinematics ops (torchlie/_cpp.py KINEMATICS_SCHEMAS)")
    out += [f'#define TORCHLIE_SCHEMA_{op} "{schema}"' for op, schema in KINEMATICS_SCHEMAS.items()]
    out.append("")
    out += _element_ops_header()
    # the coefficients of _common.Coefficients, and the derivatives d/ds that Sim(3)'s Jacobians read
    for key, derivative in [(key, False) for key in "ABCDEF"] + [("A", True), ("B", True)]:
        fn, what = ("d" + key, f"d{key}/ds") if derivative else (key, f"{key}(s)")
        out += ["// Horner form of the Taylor series of " + what + ", in the precision of T",
                "template <typename T>", f"C10_HOST_DEVICE inline T series_{fn}(T s) {{",
                "  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {"]
        for ctype in ("double", "float"):
            if ctype == "float":
                out.append("  } else {")
            c = _c._taylor(key, terms[ctype], derivative)
            out.append(f"    T r = T({c[-1]!r});")
            out += [f"    r = r * s + T({ck!r});" for ck in reversed(c[:-1])]
            out.append("    return r;")
        out += ["  }", "}", ""]
    out += [
        "// c0 + x·(c1 + x·(c2 + …)), in the precision of T",
        "template <typename T>",
        "C10_HOST_DEVICE inline T horner(T, double c0) {",
        "  return T(c0);",
        "}",
        "template <typename T, typename... Cs>",
        "C10_HOST_DEVICE inline T horner(T x, double c0, Cs... cs) {",
        "  return T(c0) + x * horner(x, cs...);",
        "}",
        "",
    ]
    for f, key in enumerate(sim3._W_KEYS):
        bodies = {ctype: _sim3_series(key, sim3._w_series(w, f + 1)[f], "    ") for ctype, w in weights.items()}
        two = any(uses_s for _, uses_s in bodies.values())
        args = "T sigma, T s" if two else "T sigma"
        out += [f"// Sim(3): the series of {key} (torchlie/sim3.py _W_KEYS) in σ{' and s = θ²' if two else ''}, "
                "in the precision of T",
                "template <typename T>", f"C10_HOST_DEVICE inline T sim3_series_{key}({args}) {{",
                "  if constexpr (sizeof(typename Real<T>::type) == sizeof(double)) {"]
        out += bodies["double"][0] + ["  } else {"] + bodies["float"][0] + ["  }", "}", ""]
    out += ["}  // namespace torchlie", ""]
    return "\n".join(out)


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def _trailing(shape) -> str:
    d = list(shape) + [0] * (3 - len(shape))
    return f"{{{len(shape)}, {{{d[0]}, {d[1]}, {d[2]}}}}}"


def _element_ops_header():
    """The element ops (torchlie/_elementwise.py) for csrc/: their rows, trailing shapes and schemas."""
    out = [
        "// The trailing shape of an op's input or output (rank ≤ 3; rank 0: one entry per batch element)",
        "struct Trailing {",
        "  int rank;",
        "  int64_t d[3];",
        "};",
        "",
        "// The element ops (torchlie/_elementwise.py) by their number of inputs: X(name, Name, ...) for each;",
        "// csrc/rotation.h has the kernels <Name>Op and <Name>BackwardOp",
    ]
    ops = list(_elementwise.ELEMENT_OPS.values())
    for nin in (1, 2):
        rows = [f"  X({op.name}, {_camel(op.name)}, __VA_ARGS__)" for op in ops if len(op.args) == nin]
        out.append(f"#define TORCHLIE_ELEMENT_OPS{nin}(X, ...)" + (" \\" if rows else ""))
        out += [row + " \\" for row in rows[:-1]] + rows[-1:] + [""]
    out.append("// Their trailing shapes: the inputs' and the output's, of the op and of its backward (the gradient first)")
    for op in ops:
        bwd_in = (op.out_shape,) + op.shapes
        out += [
            f"struct {_camel(op.name)}Shapes {{",
            f"  static constexpr Trailing in[{len(op.shapes)}] = {{{', '.join(_trailing(t) for t in op.shapes)}}};",
            f"  static constexpr Trailing out = {_trailing(op.out_shape)};",
            f"  static constexpr Trailing backward_in[{len(bwd_in)}] = {{{', '.join(_trailing(t) for t in bwd_in)}}};",
            f"  static constexpr Trailing backward_out = {_trailing(op.grad_shape)};",
        ] + ([f"  static constexpr Trailing jvp_in[{len(op.shapes) + 1}] = "
              f"{{{', '.join(_trailing(t) for t in op.shapes + (op.grad_shape,))}}};"] if op.jets else []) + [
            "};",
        ]
    out += ["", "// The ops with a forward-mode kernel (their forward on jets, csrc/jet.h: JvpOp), by number of inputs"]
    for nin in (1, 2):
        rows = [f"  X({op.name}, {_camel(op.name)}, __VA_ARGS__)" for op in ops if op.jets and len(op.args) == nin]
        out.append(f"#define TORCHLIE_JVP_OPS{nin}(X, ...)" + (" \\" if rows else ""))
        out += [row + " \\" for row in rows[:-1]] + rows[-1:]
    rows = [f"  X({op.name}, {_camel(op.name)}, __VA_ARGS__)" for op in ops if op.loss]
    out += ["", "// The losses among them (two inputs, one value per element), which also have <name>_reduce",
            "#define TORCHLIE_LOSS_OPS(X, ...)" + (" \\" if rows else "")]
    out += [row + " \\" for row in rows[:-1]] + rows[-1:]
    rows = [f"  X({op.name}, {_camel(op.name)}, __VA_ARGS__)" for op in ops if op.scalar]
    out += ["", "// The ops of one input and one value per element, which also have <name>_value_and_grad",
            "#define TORCHLIE_VALUE_OPS(X, ...)" + (" \\" if rows else "")]
    out += [row + " \\" for row in rows[:-1]] + rows[-1:]
    out += ["", "// Their schemas: the op's, its backward's and that one's vjp (and a loss's reduction)"]
    for op in ops:
        out += [f'#define TORCHLIE_SCHEMA_{op.name}{kind} "{op.schema(kind)}"' for kind in op.kinds]
    return out + [""]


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
# Environment
# --------------------------------------------------------------------------------------------------
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off", "")


def env_flag(name: str) -> bool:
    """A boolean environment variable: 1/true/yes/on, or 0/false/no/off/empty (any case); anything else
    warns and counts as not set."""
    raw = os.environ.get(name)
    if raw is None:
        return False
    value = raw.strip().lower()
    if value in _TRUE:
        return True
    if value not in _FALSE:
        warnings.warn(f"torchlie: {name}={raw!r} is not one of 1/true/yes/on or 0/false/no/off; ignored",
                      RuntimeWarning, stacklevel=2)
    return False


def _timeout() -> float:
    raw = os.environ.get("TORCHLIE_BUILD_TIMEOUT", "").strip()
    if not raw:
        return _TIMEOUT
    try:
        value = float(raw)
    except ValueError:
        value = -1.0
    if not value >= 0:
        warnings.warn(f"torchlie: TORCHLIE_BUILD_TIMEOUT={raw!r} is not a number of seconds; using {_TIMEOUT:g}",
                      RuntimeWarning, stacklevel=2)
        return _TIMEOUT
    return value


# --------------------------------------------------------------------------------------------------
# The build directory
# --------------------------------------------------------------------------------------------------
def _with_cuda() -> bool:
    if torch.version.cuda is None:
        return False
    from torch.utils.cpp_extension import CUDA_HOME

    return CUDA_HOME is not None


_AVX512 = ("avx512f", "avx512dq", "avx512vl", "avx512bw")


def _cpu_features() -> List[str]:
    """The CPU's feature flags as Linux lists them (/proc/cpuinfo's first ``flags`` line); none elsewhere."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            return next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        return []


def _cflags():
    """Compiler flags. On x86-64 CPUs with AVX2 and FMA the SIMD packs use them (8 floats, 4 doubles), and
    with AVX-512 too (F, DQ, VL, BW) 512-bit packs (16 floats, 8 doubles) unless ``TORCHLIE_NO_AVX512`` is set
    (1/true/yes/on). The build is for this machine: the flags are part of the build directory's name."""
    flags = list(_CFLAGS)
    cpu = _cpu_features()
    if "avx2" in cpu and "fma" in cpu:
        flags += ["-mavx2", "-mfma"]
        if all(feature in cpu for feature in _AVX512) and not env_flag("TORCHLIE_NO_AVX512"):
            flags += ["-m" + feature for feature in _AVX512]
    return flags


def build_root() -> Path:
    """``$TORCHLIE_BUILD_DIR``, else ``$XDG_CACHE_HOME/torchlie``, else ``~/.cache/torchlie``."""
    env = os.environ.get("TORCHLIE_BUILD_DIR")
    if env:
        return Path(env).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME")
    return (Path(cache).expanduser() if cache else Path.home() / ".cache") / "torchlie"


def build_dir(src: Optional[Path] = None, cuda: Optional[bool] = None) -> Path:
    """This torch's build directory for these sources and flags (under :func:`build_root`)."""
    src = source_dir() if src is None else src
    cuda = _with_cuda() if cuda is None else cuda
    sources = _CPU_SOURCES + (_CUDA_SOURCES if cuda else ())
    h = hashlib.sha256()
    headers = tuple(sorted(path.name for path in src.glob("*.h")))
    for name in sorted(sources + headers):
        h.update(name.encode() + b"\0" + (src / name).read_bytes())
    h.update(repr((_cflags(), _CUDA_FLAGS if cuda else (), torch.__version__, sys.platform)).encode())
    tag = f"torch{torch.__version__.replace('+', '_')}-{'cuda' if cuda else 'cpu'}-{h.hexdigest()[:12]}"
    return build_root() / tag


def _compiler_identity(cuda: bool) -> str:
    """What a failed build depended on: CXX, and the files it, ninja (and nvcc) resolve to."""
    cxx = os.environ.get("CXX", "c++")  # cpp_extension's compiler
    tools = [cxx, "ninja"]
    if cuda:
        from torch.utils.cpp_extension import CUDA_HOME

        tools.append(os.path.join(CUDA_HOME or "", "bin", "nvcc"))
    out = [f"CXX={os.environ.get('CXX', '(unset)')}"]
    for tool in tools:
        found = shutil.which(tool)
        if found is None:
            out.append(f"{tool}: not found")
            continue
        real = os.path.realpath(found)
        try:
            st = os.stat(real)
            out.append(f"{tool}: {real} ({st.st_size} bytes, mtime {int(st.st_mtime)})")
        except OSError:
            out.append(f"{tool}: {real}")
    return "; ".join(out)


# --------------------------------------------------------------------------------------------------
# The lock
# --------------------------------------------------------------------------------------------------
class _Unavailable(Exception):
    """The C++ backend cannot be used; the message says why and what to do."""


class _BuildLock:
    """``fcntl.flock`` on ``<dir>/lock``, waited for at most ``timeout`` seconds.

    The kernel releases it when its holder exits or is killed, so a dead build never holds it. Where
    the lock file cannot be created (a read-only build directory), nothing is locked: such a directory
    can only be loaded from, never built in.
    """

    def __init__(self, d: Path, timeout: float):
        self.d, self.path, self.timeout, self.fd = d, d / "lock", timeout, None

    def __enter__(self) -> "_BuildLock":
        if fcntl is None:
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            return self
        deadline = time.monotonic() + self.timeout
        waited = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                pass
            owner = self.owner()
            if time.monotonic() >= deadline:
                os.close(fd)
                raise _Unavailable(
                    f"another process ({owner}) is building it in {self.d} and has held its lock for more "
                    f"than {self.timeout:g} s (TORCHLIE_BUILD_TIMEOUT); wait for it and import again, or "
                    f"stop that process, or delete {self.d}")
            if not waited:
                sys.stderr.write(f"torchlie: waiting for another process ({owner}) building the C++ backend "
                                 f"in {self.d} (at most {self.timeout:g} s, TORCHLIE_BUILD_TIMEOUT)...\n")
                waited = True
            time.sleep(0.1)
        self.fd = fd
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
                 .encode())
        return self

    def owner(self) -> str:
        try:
            return self.path.read_text(encoding="utf-8").strip() or "unknown"
        except OSError:
            return "unknown"

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, 0)
            os.close(self.fd)  # releases the flock
            self.fd = None


# --------------------------------------------------------------------------------------------------
# BUILT and FAILED
# --------------------------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write(path: Path, text: str) -> None:
    """Write atomically: a reader sees the old file or the whole new one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _library_file() -> str:
    from torch.utils import cpp_extension

    return "build/" + _LIB_NAME + getattr(cpp_extension, "LIB_EXT", ".so")


def _record_built(d: Path, lib: Path, cuda: bool) -> None:
    rel = lib.resolve().relative_to(d.resolve()).as_posix()
    record = {"library": rel, "size": lib.stat().st_size, "sha256": _sha256(lib), "cuda": cuda,
              "torch": torch.__version__}
    _write(d / "BUILT", json.dumps(record, indent=1) + "\n")


def _verified_library(d: Path) -> Tuple[Optional[Path], str]:
    """The library that BUILT records, if it is there with the recorded size and hash; else (None, why)."""
    try:
        record = json.loads((d / "BUILT").read_text(encoding="utf-8"))
        rel = Path(record["library"])
        size, digest = int(record["size"]), str(record["sha256"])
    except FileNotFoundError:
        return None, "not built yet"
    except (OSError, ValueError, KeyError, TypeError):
        return None, "its record (BUILT) is unreadable"
    if rel.is_absolute() or ".." in rel.parts:
        return None, "its record (BUILT) names a file outside the build directory"
    lib = d / rel
    try:
        actual = lib.stat().st_size
    except OSError:
        return None, f"the library {lib} is missing"
    if actual != size:
        return None, f"the library {lib} has {actual} bytes, not the {size} it was built with"
    if _sha256(lib) != digest:
        return None, f"the library {lib} is not the one that was built (sha256 differs)"
    return lib, ""


def _remove_library(d: Path) -> None:
    for path in (d / "BUILT", d / _library_file()):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def first_error(log: str) -> str:
    """The compiler's first error line in a cpp_extension build log (not ninja's own lines, nor the
    commands it echoes): the first line with "error", else one saying a file is missing."""
    log = re.sub(r"^Error building extension '[^']*':\s*", "", log.strip())
    echoed, lines = set(), []
    for line in log.splitlines():
        line = line.strip()
        step = re.match(r"\[\d+/\d+\]\s*(.*)", line)
        if step:
            echoed.add(step.group(1).strip())
        elif line and line not in echoed and not line.startswith(("FAILED:", "ninja:")):
            lines.append(line)
    for pattern in (r"\berror\b", r"not found|no such file|permission denied|cannot execute|killed"):
        for line in lines:
            if re.search(pattern, line, re.IGNORECASE):
                return line
    return lines[0] if lines else (log.splitlines() or ["(no output)"])[-1]


def _record_failed(d: Path, what: str, error: str, log: str, compiler: str) -> None:
    _write(d / "FAILED", f"{what}\nfirst error: {error}\ncompiler: {compiler}\n\n{log.rstrip()}\n")


def _read_failed(d: Path) -> Optional[Dict[str, str]]:
    try:
        text = (d / "FAILED").read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return None
    except OSError:
        text = ""
    fields = {"what": text.splitlines()[0] if text else "the build failed"}
    for line in text.splitlines()[1:3]:
        key, _, value = line.partition(": ")
        fields[key] = value
    return fields


# --------------------------------------------------------------------------------------------------
# Build and load
# --------------------------------------------------------------------------------------------------
class _BuildError(Exception):
    def __init__(self, log: str):
        super().__init__(log)
        self.log = log


class _LoadError(Exception):
    pass


def _interrupted(e: BaseException) -> bool:
    """Whether a failed build was stopped by SIGINT (ninja gets Ctrl-C too, and exits non-zero first)."""
    cause = e.__cause__
    code = getattr(cause, "returncode", None)
    return "interrupted by user" in str(e) or code in (130, -2)


def _compile(d: Path, src: Path, cuda: bool) -> Path:
    """Build (or relink) the library with cpp_extension and load it; the caller holds the lock."""
    from torch.utils import cpp_extension

    build = d / "build"
    build.mkdir(parents=True, exist_ok=True)
    # cpp_extension's own lock: a killed build leaves it, and cpp_extension would wait on it forever;
    # holding ours, nobody else is building here
    with contextlib.suppress(FileNotFoundError):
        (build / "lock").unlink()
    # a second build in one process (after a library that did not load) must build, under the same name
    versioner = getattr(cpp_extension, "JIT_EXTENSION_VERSIONER", None)
    if versioner is not None:
        versioner.entries.pop(_LIB_NAME, None)
    lib = d / _library_file()
    sys.stderr.write(f"torchlie: compiling the C++ backend for torch {torch.__version__} into {d} "
                     "(first import only; a few minutes)...\n")
    sources = [str(src / s) for s in _CPU_SOURCES + (_CUDA_SOURCES if cuda else ())]
    try:
        path = cpp_extension.load(
            _LIB_NAME, sources, extra_cflags=_cflags(), extra_cuda_cflags=list(_CUDA_FLAGS),
            extra_ldflags=["-fopenmp"], extra_include_paths=[str(src)], build_directory=str(build),
            is_python_module=False, verbose=False,
        )
    except OSError as e:
        if lib.is_file():  # built, but the loader refuses it
            raise _LoadError(str(e)) from e
        raise _BuildError(f"{type(e).__name__}: {e}") from e
    except Exception as e:  # noqa: BLE001 - any build failure means: use the Python backend
        if _interrupted(e):
            raise KeyboardInterrupt("torchlie: the C++ build was interrupted") from e
        raise _BuildError(str(e) if isinstance(e, RuntimeError) else f"{type(e).__name__}: {e}") from e
    return Path(path)


def _load_extension(force: bool = False, clean: bool = False) -> None:
    """Load (building first if needed) the C++ library; raises _Unavailable with the reason.

    ``force`` retries a build that failed with this compiler; ``clean`` empties the build directory first.
    """
    src = source_dir()
    if src is None:
        raise _Unavailable("the C++ sources (csrc/) are not installed")
    cuda = _with_cuda()
    d = build_dir(src, cuda)
    _STATE["dir"] = str(d)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _Unavailable(f"the build directory {d} cannot be created ({e}); set TORCHLIE_BUILD_DIR") from None
    with _BuildLock(d, _timeout()):
        if clean:
            for entry in d.iterdir():
                if entry.name == "lock":
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
        load_failures = []
        lib, why = _verified_library(d)
        if lib is not None:
            try:
                torch.ops.load_library(str(lib))
                _loaded(lib, cuda)
                return
            except OSError as e:
                load_failures.append(str(e))
                sys.stderr.write(f"torchlie: the C++ library {lib} does not load ({e}); rebuilding it\n")
        elif why != "not built yet":
            sys.stderr.write(f"torchlie: {why}; rebuilding it\n")
        # never let ninja find a library it would call up to date: a truncated one would be dlopened
        _remove_library(d)
        compiler = _compiler_identity(cuda)
        failed = _read_failed(d)
        if failed is not None and not force and not load_failures and failed.get("compiler") == compiler:
            raise _Unavailable(
                f"an earlier build with this compiler failed: {failed.get('first error', '?')} (log: "
                f"{d / 'FAILED'}; it is retried when the compiler (CXX) changes; to retry now: {_REMEDY})")
        while True:
            try:
                lib = _compile(d, src, cuda)
            except _BuildError as e:
                error = first_error(e.log)
                _record_failed(d, "the build failed", error, e.log, compiler)
                raise _Unavailable(f"the build failed: {error} (log: {d / 'FAILED'}; to retry: {_REMEDY})") from None
            except _LoadError as e:
                load_failures.append(str(e))
                _remove_library(d)
                if len(load_failures) < 2:
                    sys.stderr.write(f"torchlie: the C++ library just built does not load ({e}); rebuilding it\n")
                    continue
                _record_failed(d, "the library builds but does not load", str(e), "\n".join(load_failures),
                               compiler)
                raise _Unavailable(f"the library built in {d} does not load, after one rebuild: {e} (log: "
                                   f"{d / 'FAILED'}; to retry: {_REMEDY})") from None
            _record_built(d, lib, cuda)
            with contextlib.suppress(FileNotFoundError):
                (d / "FAILED").unlink()
            _loaded(lib, cuda)
            return


def _loaded(lib: Path, cuda: bool) -> None:
    _STATE["path"] = str(lib)
    _STATE["cuda"] = cuda


# --------------------------------------------------------------------------------------------------
# Python-side registrations: fake kernels, the derivatives of the backward ops, and, without the C++
# library, the ops themselves
# --------------------------------------------------------------------------------------------------
def cpp_groups():
    """The groups whose exp and log have C++ kernels (csrc/lie.h), in definition order."""
    return [g for g in _group.GROUPS.values() if g.cpp]


def _launch_fake(name: str, inputs, trailing, out) -> torch.Tensor:
    """The fake (meta) kernel of every group and element op: the checks of csrc/launch.cpp's ``launch_shapes``,
    raising RuntimeError as it does, then an empty output of trailing shape ``out`` in the inputs' batch shape.
    The checks matter eagerly too: a meta input beside a CPU one dispatches to this kernel, and so does an op
    under a fake-tensor mode; without them the op would return an uninitialised tensor where the C++ kernel
    raises (the public functions' direct path, torchlie/_group.py, relies on the op to refuse bad input)."""
    first = inputs[0]
    nbatch = first.dim() - len(trailing[0])
    if not first.dtype.is_floating_point or nbatch < 0:
        raise RuntimeError(f"torchlie::{name}: expected a floating dtype and at least {len(trailing[0])} dims, got "
                           f"{first.dtype} {tuple(first.shape)}")
    batch = tuple(first.shape[:nbatch])
    for j, (t, shape) in enumerate(zip(inputs, trailing)):
        if t.dtype != first.dtype or t.device != first.device or tuple(t.shape) != batch + tuple(shape):
            raise RuntimeError(f"torchlie::{name}: input {j} must have shape {batch} + {tuple(shape)}, dtype "
                               f"{first.dtype} and device {first.device}, got {tuple(t.shape)}, {t.dtype}, {t.device}")
    return first.new_empty(batch + tuple(out))


def _register_fake(name: str, trailing, out) -> None:
    """``torchlie::<name>``'s fake kernel (:func:`_launch_fake`) for inputs of trailing shapes ``trailing``."""
    def fake(*inputs):
        return _launch_fake(name, inputs, trailing, out)

    torch.library.register_fake(f"torchlie::{name}", fake)


def _register() -> Dict[str, Callable]:
    """Fake kernels and the derivatives of the backward ops, for every group; returns the ops by name."""
    ops = {}
    for g in cpp_groups():
        name, tangent, matrix = g.name, (g.dof,), (g.n, g.n)
        _register_fake(f"{name}_exp", (tangent,), matrix)
        _register_fake(f"{name}_log", (matrix,), tangent)
        _register_fake(f"{name}_exp_backward", (matrix, tangent), tangent)
        _register_fake(f"{name}_log_backward", (tangent, matrix, tangent), matrix)
        _register_fake(f"{name}_exp_jvp", (tangent, tangent), matrix)
        _register_fake(f"{name}_log_jvp", (matrix, tangent, matrix), tangent)

        refs = g.maps.references()
        for op in ("exp_backward", "log_backward"):
            torch.library.impl(f"torchlie::{name}_{op}_vjp", "CompositeImplicitAutograd")(
                _transforms.reference_vjp(refs[op]))
        for op in ("exp", "log", "exp_backward", "log_backward"):
            ops[f"{name}_{op}"] = getattr(torch.ops.torchlie, f"{name}_{op}").default
    for e in _elementwise.ELEMENT_OPS.values():
        _register_fake(e.name, e.shapes, e.out_shape)
        _register_fake(f"{e.name}_backward", (e.out_shape,) + e.shapes, e.grad_shape)
        if e.jets:
            _register_fake(f"{e.name}_jvp", e.shapes + (e.grad_shape,), e.out_shape)
        if e.loss:
            def reduce_fake(X, Y, mean, e=e):
                _launch_fake(f"{e.name}_reduce", (X, Y), e.shapes, ())
                return X.new_empty(())

            def reduce_and_grad_fake(X, Y, mean, e=e):
                grad = _launch_fake(f"{e.name}_reduce_and_grad", (X, Y), e.shapes, e.shapes[0])
                return X.new_empty(()), grad

            def reduce_and_grads_fake(X, Y, mean, e=e):
                grad = _launch_fake(f"{e.name}_reduce_and_grads", (X, Y), e.shapes, e.shapes[0])
                return X.new_empty(()), grad, Y.new_empty(Y.shape)

            torch.library.register_fake(f"torchlie::{e.name}_reduce", reduce_fake)
            torch.library.register_fake(f"torchlie::{e.name}_reduce_and_grad", reduce_and_grad_fake)
            torch.library.register_fake(f"torchlie::{e.name}_reduce_and_grads", reduce_and_grads_fake)
            _register_fake(f"{e.name}_backward_first", ((),) + e.shapes, e.shapes[0])
            for kind in _elementwise.LOSS_KINDS:
                ops[e.name + kind] = getattr(torch.ops.torchlie, e.name + kind).default
        if e.scalar:
            def value_and_grad_fake(X, e=e):
                return _launch_fake(f"{e.name}_value_and_grad", (X,), e.shapes, ()), X.new_empty(X.shape)

            torch.library.register_fake(f"torchlie::{e.name}_value_and_grad", value_and_grad_fake)
            for kind in _elementwise.VALUE_KINDS:
                ops[e.name + kind] = getattr(torch.ops.torchlie, e.name + kind).default
        torch.library.impl(f"torchlie::{e.name}_backward_vjp", "CompositeImplicitAutograd")(
            _transforms.reference_vjp(e.backward_reference))
        ops[e.name] = getattr(torch.ops.torchlie, e.name).default
    _register_kinematics()
    for op in ("fk", "fk_backward", "fk_jacobian", "ik_terms"):
        ops[op] = getattr(torch.ops.torchlie, op).default
    _transforms.register()
    return ops


def _register_reduce_and_grad_autograd(e) -> None:
    """The derivatives of a loss's ``<name>_reduce_and_grad`` and ``<name>_reduce_and_grads`` defined from Python
    (the C++ library's autograd kernels call the ops they fuse instead, csrc/ops.cpp: reduce_and_grad_kernel): the
    reduction's gradients, and the vjp of the unit cotangent's gradients (the stacked backward's, with a zero
    cotangent for Y's gradient where the op has X's alone)."""
    ops = torch.ops.torchlie
    first = getattr(ops, f"{e.name}_backward_first").default
    vjp = getattr(ops, f"{e.name}_backward_vjp").default

    def save(ctx, inputs, output):
        X, Y, mean = inputs
        ctx.save_for_backward(X, Y)
        ctx.mean = mean

    def backward(ctx, g_value, g_X, g_Y=None):
        X, Y = ctx.saved_tensors
        G = e.per_element(g_value, X, ctx.mean)
        both = torch.stack((g_X, torch.zeros_like(g_X) if g_Y is None else g_Y), g_X.dim() - len(e.shapes[0]))
        _, vX, vY = vjp(both, e.unit_cotangent(X, ctx.mean), X, Y)
        return first(G, X, Y) + vX, first(G, Y, X) + vY, None

    torch.library.register_autograd(f"torchlie::{e.name}_reduce_and_grad", backward, setup_context=save)
    torch.library.register_autograd(f"torchlie::{e.name}_reduce_and_grads", backward, setup_context=save)


def _register_value_and_grad_autograd(e) -> None:
    """The derivatives of a scalar op's ``<name>_value_and_grad`` defined from Python (the C++ library's autograd
    kernel calls the two ops it fuses instead, csrc/ops.cpp: value_and_grad_kernel): the values' gradient, and the
    vjp of the gradient for the cotangent of ones."""
    ops = torch.ops.torchlie
    bwd = getattr(ops, f"{e.name}_backward").default
    vjp = getattr(ops, f"{e.name}_backward_vjp").default

    def save(ctx, inputs, output):
        ctx.save_for_backward(inputs[0])

    def backward(ctx, g_value, g_grad):  # (an unused output's cotangent comes as zeros)
        (X,) = ctx.saved_tensors
        return bwd(g_value, X) + vjp(g_grad, e.unit_cotangent(X, False), X)[1]

    torch.library.register_autograd(f"torchlie::{e.name}_value_and_grad", backward, setup_context=save)


def _register_kinematics() -> None:
    """Fake kernels of the kinematics ops, and fk_backward_vjp from the Python formula (every order)."""
    from . import kinematics

    torch.library.register_fake(
        "torchlie::fk", lambda q, terms, screws, tree: q.new_empty(q.shape[:-1] + (len(tree) // 3, 4, 4)))
    torch.library.register_fake(
        "torchlie::fk_backward", lambda grad, T, screws, tree: T.new_empty(T.shape[:-3] + (screws.shape[0],)))
    torch.library.register_fake(
        "torchlie::fk_jacobian",
        lambda q, terms, screws, tree, frame, kind: q.new_empty(q.shape[:-1] + (6, screws.shape[0])))

    def ik_terms_fake(q, terms, screws, tree, T_target, frame, w_pos, w_rot):
        n = screws.shape[0]
        return q.new_empty(q.shape[:-1] + (6,)), q.new_empty(q.shape[:-1] + (n, n)), q.new_empty(q.shape[:-1] + (n,))

    torch.library.register_fake("torchlie::ik_terms", ik_terms_fake)

    def fk_backward_vjp(grad_out, grad, T, screws, tree):
        tree = tuple(tree)
        _, pullback = torch.func.vjp(lambda G, Tw: kinematics._fk_vjp(G, Tw, screws, tree), grad, T)
        return pullback(grad_out)

    torch.library.impl("torchlie::fk_backward_vjp", "CompositeImplicitAutograd")(fk_backward_vjp)


def _define_kinematics_ops(lib) -> None:
    """The kinematics ops from Python (the formulas of torchlie/kinematics.py), with their derivatives."""
    from . import kinematics as kin

    for op, schema in KINEMATICS_SCHEMAS.items():
        lib.define(op + schema)
    lib.impl("fk", lambda q, terms, screws, tree: kin._fk_forward(q, terms, screws, tuple(tree)).contiguous(),
             "CompositeExplicitAutograd")
    lib.impl("fk_backward", lambda grad, T, screws, tree: kin._fk_vjp(grad, T, screws, tuple(tree)).contiguous(),
             "CompositeExplicitAutograd")

    def jacobian(q, terms, screws, tree, frame, kind):
        Ts = list(kin._fk_forward(q, terms, screws, tuple(tree)).unbind(-3))
        return kin._frame_jacobian(Ts, screws, tuple(tree), frame, kin._KINDS[kind]).contiguous()

    lib.impl("fk_jacobian", jacobian, "CompositeExplicitAutograd")
    lib.impl("ik_terms", lambda q, terms, screws, tree, T_target, frame, w_pos, w_rot: tuple(
        x.contiguous() for x in kin._ik_terms(q, terms, screws, tuple(tree), T_target, frame, w_pos, w_rot)),
        "CompositeExplicitAutograd")
    ops = torch.ops.torchlie

    def save_fk(ctx, inputs, output):
        ctx.save_for_backward(output, inputs[2])
        ctx.tree = inputs[3]

    def fk_backward(ctx, grad):
        T, screws = ctx.saved_tensors
        return ops.fk_backward.default(grad, T, screws, ctx.tree), None, None, None

    def save_bwd(ctx, inputs, output):
        ctx.save_for_backward(*inputs[:3])
        ctx.tree = inputs[3]

    def fk_bwd_backward(ctx, grad_out):
        return (*ops.fk_backward_vjp.default(grad_out, *ctx.saved_tensors, ctx.tree), None, None)

    torch.library.register_autograd("torchlie::fk", fk_backward, setup_context=save_fk)
    torch.library.register_autograd("torchlie::fk_backward", fk_bwd_backward, setup_context=save_bwd)


def _in_dtype(fn: Callable) -> Callable:
    """``fn`` on float16/bfloat16 inputs computed in float32 (as the C++ kernels do), a contiguous result
    in the inputs' dtype (as the fake kernels say)."""

    def kernel(*args):
        out = fn(*(_c.upcast(a) for a in args))
        return out.to(args[-1].dtype).contiguous()

    return kernel


def _in_dtype_reduce(fn: Callable) -> Callable:
    """:func:`_in_dtype` for a reduce op, whose last argument is the flag ``mean``."""

    def kernel(X, Y, mean):
        return fn(_c.upcast(X), _c.upcast(Y), mean).to(X.dtype)

    return kernel


def _in_dtype_reduce_and_grad(fn: Callable) -> Callable:
    """:func:`_in_dtype_reduce` for a loss's ``<name>_reduce_and_grad`` (and ``_reduce_and_grads``): the reduction
    and contiguous gradients."""

    def kernel(X, Y, mean):
        value, *grads = fn(_c.upcast(X), _c.upcast(Y), mean)
        return (value.to(X.dtype),) + tuple(g.to(X.dtype).contiguous() for g in grads)

    return kernel


def _in_dtype_value_and_grad(fn: Callable) -> Callable:
    """:func:`_in_dtype` for a scalar op's ``<name>_value_and_grad``: the values and the contiguous gradient."""

    def kernel(X):
        value, grad = fn(_c.upcast(X))
        return value.to(X.dtype).contiguous(), grad.to(X.dtype).contiguous()

    return kernel


_PY_LIBRARY = []  # the torch.library.Library of the Python-defined ops (its registrations live as long as it)


def _define_python_ops() -> None:
    """The ``torchlie::`` ops, defined from Python where the C++ library is not loaded: the same schemas,
    the Python backend's formulas as CompositeExplicitAutograd kernels, and their derivatives as autograd
    registrations (the backward ops, then the ``*_vjp`` ops, so every order)."""
    lib = torch.library.Library("torchlie", "DEF")
    _PY_LIBRARY.append(lib)
    for g in cpp_groups():
        for op, schema in SCHEMAS.items():
            lib.define(f"{g.name}_{op}{schema}")
        kernels = dict(g.maps.references(), exp=g.maps.exp_forward, log=g.maps.log_forward)
        for op, fn in kernels.items():
            lib.impl(f"{g.name}_{op}", _in_dtype(fn), "CompositeExplicitAutograd")
    for e in _elementwise.ELEMENT_OPS.values():
        for kind in e.kinds:
            lib.define(f"{e.name}{kind}{e.schema(kind)}")
        lib.impl(e.name, _in_dtype(e.forward), "CompositeExplicitAutograd")
        lib.impl(f"{e.name}_backward", _in_dtype(e.backward_reference), "CompositeExplicitAutograd")
        if e.loss:
            lib.impl(f"{e.name}_reduce", _in_dtype_reduce(e.reduce_reference), "CompositeExplicitAutograd")
            lib.impl(f"{e.name}_backward_first", _in_dtype(e.backward_first_reference), "CompositeExplicitAutograd")
            lib.impl(f"{e.name}_reduce_and_grad", _in_dtype_reduce_and_grad(e.reduce_and_grad_reference),
                     "CompositeExplicitAutograd")
            lib.impl(f"{e.name}_reduce_and_grads", _in_dtype_reduce_and_grad(e.reduce_and_grads_reference),
                     "CompositeExplicitAutograd")
        if e.scalar:
            lib.impl(f"{e.name}_value_and_grad", _in_dtype_value_and_grad(e.value_and_grad_reference),
                     "CompositeExplicitAutograd")
        if e.jets:
            lib.impl(f"{e.name}_jvp", _in_dtype(e.jvp_reference), "CompositeExplicitAutograd")
    _define_kinematics_ops(lib)
    _register()
    for g in cpp_groups():
        _register_autograd(g.name)
    for e in _elementwise.ELEMENT_OPS.values():
        _register_element_autograd(e)
        if e.loss:
            _register_reduce_and_grad_autograd(e)
        if e.scalar:
            _register_value_and_grad_autograd(e)
    _STATE["python_ops"] = True


def _register_element_autograd(e) -> None:
    ops = torch.ops.torchlie
    bwd, vjp = getattr(ops, f"{e.name}_backward").default, getattr(ops, f"{e.name}_backward_vjp").default

    def save_inputs(ctx, inputs, output):
        ctx.save_for_backward(*inputs)

    def backward(ctx, grad):
        g = e.split(bwd(grad, *ctx.saved_tensors))
        return g[0] if len(g) == 1 else g

    def bwd_backward(ctx, grad_out):
        return vjp(grad_out, *ctx.saved_tensors)

    torch.library.register_autograd(f"torchlie::{e.name}", backward, setup_context=save_inputs)
    torch.library.register_autograd(f"torchlie::{e.name}_backward", bwd_backward, setup_context=save_inputs)
    if not e.loss:
        return

    def save_reduce(ctx, inputs, output):
        X, Y, mean = inputs
        ctx.save_for_backward(X, Y)
        ctx.mean = mean

    first = getattr(ops, f"{e.name}_backward_first").default

    def reduce_backward(ctx, grad):
        X, Y = ctx.saved_tensors
        g = e.per_element(grad, X, ctx.mean)
        need_x, need_y = ctx.needs_input_grad[:2]
        if need_x != need_y:  # one input needs a gradient: the loss is symmetric, so one op serves either
            return (first(g, X, Y), None, None) if need_x else (None, first(g, Y, X), None)
        return backward(ctx, g) + (None,)

    def first_backward(ctx, grad_out):  # the stacked backward's derivative, with a zero cotangent for Y's gradient
        both = torch.stack((grad_out, torch.zeros_like(grad_out)), grad_out.dim() - len(e.shapes[0]))
        return vjp(both, *ctx.saved_tensors)

    torch.library.register_autograd(f"torchlie::{e.name}_reduce", reduce_backward, setup_context=save_reduce)
    torch.library.register_autograd(f"torchlie::{e.name}_backward_first", first_backward, setup_context=save_inputs)


def _register_autograd(name: str) -> None:
    ops = torch.ops.torchlie
    exp_bwd, log_bwd = getattr(ops, f"{name}_exp_backward").default, getattr(ops, f"{name}_log_backward").default
    exp_vjp = getattr(ops, f"{name}_exp_backward_vjp").default
    log_vjp = getattr(ops, f"{name}_log_backward_vjp").default

    def save_inputs(ctx, inputs, output):
        ctx.save_for_backward(*inputs)

    def save_log(ctx, inputs, output):
        ctx.save_for_backward(inputs[0], output)

    def exp_backward(ctx, grad):
        return exp_bwd(grad, *ctx.saved_tensors)

    def log_backward(ctx, grad):
        return log_bwd(grad, *ctx.saved_tensors)

    def exp_bwd_backward(ctx, grad_out):
        return exp_vjp(grad_out, *ctx.saved_tensors)

    def log_bwd_backward(ctx, grad_out):
        return log_vjp(grad_out, *ctx.saved_tensors)

    for op, backward, setup in (("exp", exp_backward, save_inputs), ("log", log_backward, save_log),
                                ("exp_backward", exp_bwd_backward, save_inputs),
                                ("log_backward", log_bwd_backward, save_inputs)):
        torch.library.register_autograd(f"torchlie::{name}_{op}", backward, setup_context=setup)


# --------------------------------------------------------------------------------------------------
# Start-up
# --------------------------------------------------------------------------------------------------
def _run_as_build_command() -> bool:
    """Whether this interpreter runs ``python -m torchlie.build`` (which builds and loads itself)."""
    if os.environ.get("_TORCHLIE_BUILD_COMMAND") == "1":
        return True
    argv = list(getattr(sys, "orig_argv", ()))[1:]
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == "-m":
            return i + 1 < len(argv) and argv[i + 1] == "torchlie.build"
        if arg.startswith("-m"):
            return arg[2:] == "torchlie.build"
        if not arg.startswith("-") or arg in ("-c", "-"):
            return False
        i += 2 if arg in ("-X", "-W", "--check-hash-based-pycs") else 1
    return False


def init() -> None:
    """Called once by ``torchlie/__init__.py`` (after the group modules): load the extension, then apply
    ``TORCHLIE_BACKEND``."""
    if _run_as_build_command():
        _STATE["deferred"] = True
        _unavailable("python -m torchlie.build loads it")
        _backend.set_backend("python")
        return
    if env_flag("TORCHLIE_NO_EXT"):
        _unavailable("TORCHLIE_NO_EXT is set")
    else:
        try:
            activate()
        except _Unavailable:
            warnings.warn(f"torchlie: the C++ backend is {cpp_status()}; using the Python backend",
                          RuntimeWarning, stacklevel=3)
    if not cpp_available():
        _python_ops()
    requested = os.environ.get("TORCHLIE_BACKEND", "").strip().lower()
    if requested and requested not in _backend._NAMES:
        warnings.warn(f"torchlie: TORCHLIE_BACKEND={requested!r} is not one of {_backend._NAMES}; ignored",
                      RuntimeWarning, stacklevel=3)
        requested = ""
    if requested == "cpp" and not cpp_available():
        warnings.warn("torchlie: TORCHLIE_BACKEND=cpp but the C++ backend is not available; using Python",
                      RuntimeWarning, stacklevel=3)
        requested = "python"
    _backend.set_backend(requested or ("cpp" if cpp_available() else "python"))


def activate(force: bool = False, clean: bool = False) -> None:
    """Load the C++ library (building it if needed) and register its Python side; on failure, raise
    _Unavailable and record why in cpp_status()."""
    try:
        _load_extension(force=force, clean=clean)
        ops = _register()
    except _Unavailable as e:
        _unavailable(str(e))
        raise
    except Exception as e:  # noqa: BLE001 - never an ImportError: fall back to Python
        _unavailable(f"{type(e).__name__}: {e}")
        raise _Unavailable(_STATE["reason"]) from e
    _STATE["loaded"] = True
    status = f"loaded from {_STATE['path']} (CUDA kernels: {'yes' if _STATE['cuda'] else 'no'})"
    _backend.install(ops, cuda=bool(_STATE["cuda"]), status=status, transforms=_transforms.table)


def _unavailable(reason: str) -> None:
    _STATE["reason"] = reason
    _backend.unavailable(reason)


cpp_available, cpp_status = _backend.cpp_available, _backend.cpp_status


def _python_ops() -> None:
    """Define the ``torchlie::`` ops from Python, unless a library defined them already."""
    if _STATE["python_ops"] or hasattr(torch.ops.torchlie, "so3_exp"):
        return
    try:
        _define_python_ops()
    except Exception as e:  # noqa: BLE001 - the ops are for loading exported graphs; the import goes on
        warnings.warn(f"torchlie: the torchlie:: ops could not be defined from Python ({type(e).__name__}: {e})",
                      RuntimeWarning, stacklevel=4)
