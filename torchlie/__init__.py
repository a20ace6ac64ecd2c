"""torchlie: batched Lie-group maths for PyTorch with closed-form autograd.

Modules: :mod:`torchlie.so2`, :mod:`torchlie.so3`, :mod:`torchlie.se2`, :mod:`torchlie.se3`, :mod:`torchlie.sim3`
(groups), :mod:`torchlie.linalg` (general matrices), :mod:`torchlie.kinematics` (pytorch-kinematics chains),
:mod:`torchlie.nn` (layers and losses). Object API: :class:`torchlie.SO2`, ``SO3``, ``SE2``, ``SE3``, ``Sim3``.
"""

from ._common import get_checks, set_checks
from . import so2, so3, se2, se3, sim3  # noqa: E402  (first: their order is the C++ op table's)
from ._objects import SO2, SO3, SE2, SE3, Sim3  # noqa: E402
from . import kinematics, linalg, nn  # noqa: E402
from . import _cpp  # noqa: E402
from ._backend import cpp_available, cpp_status, get_backend, set_backend, use_backend  # noqa: E402

_cpp.init()

__version__ = "0.1.0"
__all__ = [
    "kinematics", "linalg", "nn", "so2", "so3", "se2", "se3", "sim3", "set_checks", "get_checks",
    "get_backend", "set_backend", "use_backend", "cpp_available", "cpp_status", "__version__",
    "SO2", "SO3", "SE2", "SE3", "Sim3",
]
