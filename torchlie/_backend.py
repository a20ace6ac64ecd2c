"""Which implementation the group maps run: the C++ ops or the Python Functions.

This module owns the backend state and its public switches (``torchlie.get_backend``, ``set_backend``,
``use_backend``). ``torchlie._cpp`` builds and loads the C++ library and hands the op tables over with
:func:`install`; the group base (``_group.py``) asks :func:`cpp_ops` on every call.

The process default is ``_BACKEND["default"]`` (``set_backend``); ``use_backend`` overrides it in its own
thread or asyncio task only, through a ContextVar (None: no override). Both hold one of the two states below,
so eagerly :func:`cpp_ops` reads the effective one with a ContextVar.get() and an ``or``. Dynamo cannot trace
a ContextVar: under torch.compile the override is read once, when the function is traced (a constant_result
function: not guarded), and the default through the dict (guarded: set_backend recompiles).
"""

from __future__ import annotations

import contextlib
import contextvars
from typing import Callable, Dict, Iterator, Optional

import torch
from torch.autograd import forward_ad as _forward_ad

from ._common import (_CHECKS, _ON_SET_CHECKS, Tensor, constant_result, refuse_traced_autodiff,
                      traced_under_autodiff)

BACKEND_PYTHON = {"cpp": False, "cuda": False}
BACKEND_CPP = {"cpp": True, "cuda": False}  # "cuda": whether the loaded library has CUDA kernels
_BACKEND = {"default": BACKEND_PYTHON}
_BACKEND_OVERRIDE: contextvars.ContextVar = contextvars.ContextVar("torchlie_backend", default=None)
CPP_OPS: Dict[str, Callable] = {}  # "so3_exp" -> torch.ops.torchlie.so3_exp.default (traced under compile)
CPP_EAGER: Dict[str, Callable] = {}  # "so3_exp" -> torch.ops.torchlie.so3_exp.default._op (one call less)
_AVAILABLE = {"cpp": False, "status": "not available: not loaded yet"}
_TRANSFORMS: Dict[str, Callable] = {"table": lambda: None}  # torchlie/_transforms.py: table
# What the direct path traces under torch.compile where use_backend sets nothing, by device type: CPP_OPS, or None
# where the default backend is "python" (or its library has no kernels for the device) or membership checks are on
# (set_checks). Derived from _BACKEND and _CHECKS each time either changes (_derive_traced): a traced function
# reads one entry of this dict, which Dynamo guards on every call of the compiled function, instead of the five
# entries it is derived from.
TRACED_DIRECT: Dict[str, Optional[Dict[str, Callable]]] = {"cpu": None, "cuda": None}
_override = _BACKEND_OVERRIDE.get
_is_compiling = is_compiling = torch.compiler.is_compiling
_peek_functorch = torch._C._functorch.peek_interpreter_stack
_NAMES = ("cpp", "python")


def install(ops: Dict[str, Callable], cuda: bool, status: str, transforms: Callable) -> None:
    """Called by ``torchlie._cpp`` once the library is loaded: the ops by name (``"so3_exp"`` -> its
    ``OpOverload``), whether they have CUDA kernels, the line ``cpp_status`` reports, and the function that
    gives the ops to call under torch.func transforms and forward-mode AD (``torchlie._transforms.table``)."""
    CPP_OPS.update(ops)
    _TRANSFORMS["table"] = transforms
    CPP_EAGER.update({name: op._op for name, op in ops.items()})
    BACKEND_CPP["cuda"] = bool(cuda)
    _AVAILABLE.update(cpp=True, status=status)
    _derive_traced()


def _derive_traced() -> None:
    """:data:`TRACED_DIRECT` from the default backend and the checks flag."""
    state = _BACKEND["default"]
    ops = CPP_OPS if state["cpp"] and not _CHECKS["on"] else None
    TRACED_DIRECT.update(cpu=ops, cuda=ops if state["cuda"] else None)


_ON_SET_CHECKS.append(_derive_traced)


def unavailable(reason: str) -> None:
    """Called by ``torchlie._cpp`` when the library is not in use: why."""
    _AVAILABLE.update(cpp=False, status=f"not available: {reason}")


def backend_state() -> Dict[str, bool]:
    """The effective backend of this thread / task: ``use_backend``'s if inside one, else the default."""
    return _BACKEND_OVERRIDE.get() or _BACKEND["default"]


@constant_result
def traced_override():
    """Under torch.compile, when the function is traced: (use_backend's override: None, True for "cpp", False for
    "python"; whether it is traced inside a differentiating torch.func transform or a forward-mode AD level,
    _common.traced_under_autodiff), one constant-result function for both, so that the traced paths pay one guard
    for them."""
    state = _BACKEND_OVERRIDE.get()
    return (None if state is None else state["cpp"]), traced_under_autodiff()


def traced_ops(x: Tensor) -> Optional[Dict[str, Callable]]:
    """:func:`cpp_ops` under torch.compile: :data:`CPP_OPS` (the ``OpOverload``s, which Dynamo traces) where the
    backend read when the function is traced is "cpp" and ``x``'s device has kernels, else None; inside a
    differentiating torch.func transform or a forward-mode AD level it raises instead (_common.refuse_traced_autodiff),
    as the Functions' twins do: Dynamo then runs the transform eagerly (the Python backend's plain torch code, traced
    there, met PyTorch's own internal asserts under jacfwd and left the process's autograd state broken)."""
    cpp, autodiff = traced_override()
    if autodiff:
        refuse_traced_autodiff()
    state = _BACKEND["default"] if cpp is None else BACKEND_CPP if cpp else BACKEND_PYTHON
    if state["cpp"] and (x.is_cpu or (x.is_cuda and state["cuda"])):
        return CPP_OPS
    return None


def cpp_ops(x: Tensor, transforms: bool = True) -> Optional[Dict[str, Callable]]:
    """The table of C++ ops that the maps of ``x`` call, or None for the Python Functions.

    None unless the effective backend (:func:`backend_state`) is "cpp" and the device has kernels. Eagerly
    the table holds the ops' C++ entry points (``OpOverload._op``, one Python call less); under
    torch.compile the ``OpOverload``s, which Dynamo traces. Under torch.func transforms and forward-mode AD,
    the ops wrapped in autograd Functions that those transforms can run (``torchlie/_transforms.py``; None
    where they cannot, and with ``transforms=False``: the kinematics ops have no such wrappers).
    """
    if _is_compiling():
        return traced_ops(x)
    state = _override() or _BACKEND["default"]
    if not state["cpp"]:
        return None
    if not (x.is_cpu or (x.is_cuda and state["cuda"])):
        return None
    if _forward_ad._current_level >= 0 or _peek_functorch() is not None:
        return _TRANSFORMS["table"]() if transforms else None
    return CPP_EAGER


def eager_ops(x) -> Optional[Dict[str, Callable]]:
    """:data:`CPP_EAGER` where a public function may hand its arguments to its C++ op unvalidated, else None.

    The ops check their inputs' shapes, dtypes and devices themselves and raise RuntimeError on anything else
    (``csrc/launch.cpp``), and compute float16/bfloat16 in float32 as the Python path does; a public function
    whose op raises takes its full validation, which raises the documented error. So this is the eager C++
    table only where nothing else must happen first: not under torch.func transforms or forward-mode AD, not
    with membership checks on (``set_checks``), and only for a plain tensor on a device with kernels.

    Eager only: its callers (torchlie/_group.py) ask ``is_compiling()`` first, and under torch.compile take
    ``try_direct``'s traced path instead, without reading this function or the state it reads (each read is a
    guard).
    """
    if _CHECKS["on"] or not isinstance(x, Tensor):
        return None
    state = _override() or _BACKEND["default"]
    if not state["cpp"] or not (x.is_cpu or (x.is_cuda and state["cuda"])):
        return None
    if _forward_ad._current_level >= 0 or _peek_functorch() is not None:
        return None
    return CPP_EAGER


# --------------------------------------------------------------------------------------------------
# The public switches (torchlie.get_backend and friends)
# --------------------------------------------------------------------------------------------------
def cpp_available() -> bool:
    """Whether the C++ extension is built and loaded in this process."""
    return bool(_AVAILABLE["cpp"])


def cpp_status() -> str:
    """One line: where the loaded C++ library is, or why it is not in use."""
    return str(_AVAILABLE["status"])


def _state(fn: str, name: str) -> Dict[str, bool]:
    if name not in _NAMES:
        raise ValueError(f"torchlie.{fn}: backend must be one of {_NAMES}, got {name!r}")
    if name == "python":
        return BACKEND_PYTHON
    if not cpp_available():
        raise RuntimeError(f"torchlie.{fn}('cpp'): the C++ extension is {cpp_status()}")
    return BACKEND_CPP


def get_backend() -> str:
    """``"cpp"`` or ``"python"``: which implementation exp and log of every group use in this thread or
    asyncio task (``use_backend``'s inside one, else the process default)."""
    return "cpp" if backend_state()["cpp"] else "python"


def set_backend(name: str) -> None:
    """Set the process default backend, ``"cpp"`` or ``"python"`` (``"cpp"`` raises RuntimeError if not
    available). Threads and tasks inside a ``use_backend`` block keep that block's backend until it ends.
    """
    _BACKEND["default"] = _state("set_backend", name)
    _derive_traced()


@contextlib.contextmanager
def use_backend(name: str) -> Iterator[None]:
    """Context manager: ``with torchlie.use_backend("python"): ...`` uses that backend in this thread (or
    asyncio task) only, until the block ends; other threads keep theirs.

    Under torch.compile, the backend is read when a function is traced: a function compiled inside the
    block keeps the block's backend (``torch._dynamo.reset()`` to trace it again).
    """
    token = _BACKEND_OVERRIDE.set(_state("use_backend", name))
    try:
        yield
    finally:
        _BACKEND_OVERRIDE.reset(token)
