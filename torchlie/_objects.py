"""Object API: ``torchlie.SO2``, ``SO3``, ``SE2``, ``SE3``, ``Sim3``, one class per group wrapping its matrix.

An object holds one tensor, ``.matrix`` of shape ``(*batch, n, n)``, and every method is one call of the
group's functional module (``torchlie.so3.log(X.matrix)`` and so on), so values, gradients, dtypes, devices
and errors are exactly the functional API's. The classes are pytree nodes
(``torch.utils._pytree.register_pytree_node``, one leaf: the matrix), not Tensor subclasses, so
``torch.func.vmap``, ``grad``, ``jacrev`` and ``torch.export`` take and return them, and
``torch.compile(fullgraph=True)`` traces through them (static shapes, and ``dynamic=True`` with one graph for
every batch size), objects in and out. One exception: torch 2.13's Dynamo cannot trace the ``@`` operator on
any non-tensor object (no ``nb_matrix_multiply``; pytorch/pytorch#189585), so inside a compiled region write
``X.compose(Y)`` and ``X.act(p)``; ``@`` there is a graph break (an error with ``fullgraph=True``).

Construction is cheap: ``SO3(M)`` checks that ``M`` is a tensor with the trailing shape ``(3, 3)`` and reads no
data, so it does not check that ``M`` is a rotation. ``SO3.from_matrix(M)`` checks membership with
``torchlie.so3.check`` (which reads the data: a host sync, and a graph break under ``torch.compile``), or
projects onto the group with ``project=True``.

``==`` is not overloaded (it is Python's identity); compare ``torch.equal(X.matrix, Y.matrix)`` or use
``X.minus(Y)``. ``copy.deepcopy``, ``pickle`` and ``torch.save``/``torch.load`` (``weights_only=True``: the
classes are registered with ``torch.serialization.add_safe_globals``) rebuild objects through ``cls(matrix)``.

A new group is a few lines: a subclass of ``SOBase`` (matrix ``n × n``) or ``SEBase`` (homogeneous,
``(n + 1) × (n + 1)``) naming its functional module, tangent dimension and point dimension; the base
registers the pytree node and binds the Jacobians.
"""

from __future__ import annotations

from types import ModuleType
from typing import ClassVar, Dict, Optional, Tuple, Type, TypeVar

import torch
import torch.utils._pytree as _pytree

from . import _common as _c
from . import se2, se3, sim3, so2, so3

Tensor = torch.Tensor

__all__ = ["LieGroup", "SOBase", "SEBase", "SO2", "SO3", "SE2", "SE3", "Sim3"]

G = TypeVar("G", bound="LieGroup")

# functions of the tangent, bound on every concrete class as static methods (SO3.jac_right(omega), ...)
_STATIC = ("hat", "vee", "jac_right", "jac_left", "jac_right_inv", "jac_left_inv")


def _flatten(X: LieGroup):
    return [X.matrix], None


def _flatten_with_keys(X: LieGroup):
    return [(_pytree.GetAttrKey("matrix"), X.matrix)], None


def _batch(cls: type, fn: str, batch) -> Tuple[int, ...]:
    """``f(2, 3)``, ``f((2, 3))`` and ``f(torch.Size([2, 3]))`` alike."""
    if len(batch) == 1 and isinstance(batch[0], (tuple, list, torch.Size)):
        return tuple(batch[0])
    for b in batch:
        if not isinstance(b, (int, torch.SymInt)):
            raise TypeError(f"torchlie.{cls.__name__}.{fn}: batch sizes must be ints, got {type(b).__name__}")
    return tuple(batch)


class LieGroup:
    """Base of the group classes: a batch of group elements held as matrices, ``.matrix`` ``(*batch, n, n)``.

    Class attributes of a concrete group: ``functional`` (the module it wraps, e.g. ``torchlie.so3``),
    ``tangent_dim``, ``point_dim`` (the points it acts on are ``(..., point_dim)``) and ``matrix_dim``.

    Batch behaviour follows tensors: ``X.shape`` is the batch shape (without the matrix dims), ``len(X)``
    its first size, ``X[i]`` indexes the batch dims only and returns the same class, and ``reshape``,
    ``to``, ``detach``, ``clone``, ``requires_grad_`` act on the matrix. ``bool(X)`` is always True.
    ``==`` is Python's identity, not an elementwise comparison.

    ``X @ Y`` composes (the same class), ``X @ p`` acts on a tensor of points ``(..., point_dim)``. Mixing
    groups (``SO3 @ SE3``, an ``SE2`` passed to an ``SO3`` method) raises ``TypeError`` naming both
    classes. Under ``torch.func`` transforms a gradient or Jacobian with respect to an object comes back as
    an object of the same class whose ``.matrix`` is that derivative (not a group element), as in JAX.
    """

    __slots__ = ("matrix",)

    functional: ClassVar[ModuleType]
    tangent_dim: ClassVar[int]
    point_dim: ClassVar[int]
    matrix_dim: ClassVar[int]
    _extra_dim: ClassVar[int] = 0  # matrix_dim - point_dim: 0 for SO(n), 1 for homogeneous matrices

    matrix: Tensor

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not hasattr(cls, "functional"):  # an intermediate base (SOBase, SEBase)
            return
        dof = getattr(cls.functional, "DOF", cls.tangent_dim)
        if dof != cls.tangent_dim:
            raise TypeError(f"{cls.__name__}: tangent_dim {cls.tangent_dim} but {cls.functional.__name__}.DOF is {dof}")
        cls.matrix_dim = cls.point_dim + cls._extra_dim
        cls._shape = (cls.matrix_dim, cls.matrix_dim)
        for name in _STATIC:
            if hasattr(cls.functional, name) and name not in cls.__dict__:
                setattr(cls, name, staticmethod(getattr(cls.functional, name)))

        def unflatten(leaves, context, cls=cls):
            # no checks: torch.func and torch.export rebuild objects around batched, symbolic or
            # derivative tensors (a Jacobian's shape is (*out, *batch, n, n))
            (matrix,) = leaves
            return cls._wrap(matrix)

        _pytree.register_pytree_node(
            cls, _flatten, unflatten,
            serialized_type_name=f"torchlie.{cls.__name__}",
            flatten_with_keys_fn=_flatten_with_keys,
        )
        # torch.load(weights_only=True), the default, may rebuild objects (cls(matrix), see __reduce__): a
        # checkpoint or an exported program's example inputs that hold them
        torch.serialization.add_safe_globals([cls])

    # -------------------------------------------------------------------------------------------- #
    # construction
    # -------------------------------------------------------------------------------------------- #
    def __init__(self, matrix: Tensor):
        """Wrap ``matrix`` ``(*batch, n, n)``; checks the type and trailing shape only and reads no data, so a
        non-member passes, as does another group's matrix of the same shape (``SE2(R)`` of a 3×3 rotation):
        ``from_matrix`` checks membership."""
        if not isinstance(matrix, torch.Tensor):
            n = self.matrix_dim
            self._type_error("__init__", matrix, f"a torch.Tensor of shape (..., {n}, {n})")
        if matrix.shape[-2:] != self._shape:
            self._shape_error("__init__", matrix)
        self.matrix = matrix

    @classmethod
    def _wrap(cls: Type[G], matrix: Tensor) -> G:
        # the results of the functional API have the right shape: no checks
        X = object.__new__(cls)
        X.matrix = matrix
        return X

    @classmethod
    def _type_error(cls, fn: str, got, want: str):
        raise TypeError(f"torchlie.{cls.__name__}.{fn}: expected {want}, got {type(got).__name__}")

    @classmethod
    def _shape_error(cls, fn: str, matrix: Tensor):
        n = cls.matrix_dim
        raise ValueError(
            f"torchlie.{cls.__name__}.{fn}: matrix must have shape (..., {n}, {n}), got {tuple(matrix.shape)}"
        )

    def _same(self, fn: str, other: LieGroup) -> Tensor:
        """``other.matrix`` if ``other`` is of this group; TypeError naming both classes otherwise."""
        same_group = isinstance(other, LieGroup) and other.functional is self.functional
        if type(other) is not type(self) and not same_group:
            name = type(self).__name__
            hint = f" (wrap a matrix as {name}(M))" if isinstance(other, torch.Tensor) else ""
            self._type_error(fn, other, name + hint)
        return other.matrix

    def _tensor(self, fn: str, x, what: str) -> Tensor:
        """``x`` unless it is a group object (TypeError naming both); ``what``: "point" or "tangent"."""
        if isinstance(x, LieGroup):
            dim = self.point_dim if what == "point" else self.tangent_dim
            self._type_error(fn, x, f"a {what} tensor (..., {dim})")
        return x

    @classmethod
    def exp(cls: Type[G], tangent: Tensor) -> G:
        """``(*batch, tangent_dim) -> (*batch)`` object: the exponential map (``functional.exp``)."""
        return cls._wrap(cls.functional.exp(tangent))

    @classmethod
    def identity(cls: Type[G], *batch, dtype: Optional[torch.dtype] = None, device=None) -> G:
        """``identity(*batch)``: identity elements of batch shape ``batch`` (``functional.identity``)."""
        return cls._wrap(cls.functional.identity(*batch, dtype=dtype, device=device))

    @classmethod
    def rand(cls: Type[G], *batch, generator: Optional[torch.Generator] = None, dtype=None, device=None) -> G:
        """``rand(*batch)``: random elements (``functional.rand``: Haar-uniform rotations, standard-normal
        translations)."""
        return cls._wrap(cls.functional.rand(*batch, generator=generator, dtype=dtype, device=device))

    @classmethod
    def from_matrix(cls: Type[G], matrix: Tensor, *, project: bool = False) -> G:
        """``(*batch, n, n)`` -> object, validated.

        ``TypeError`` unless ``matrix`` is a real floating tensor, ``ValueError`` on a wrong trailing shape.
        Then ``project=False`` checks membership with ``functional.check`` (default tolerance per dtype) and
        raises ``ValueError`` listing the first non-members' flat batch indices; the check reads the data
        (one host sync; under ``torch.compile`` a graph break, so there use ``cls(matrix)`` or
        ``project=True``). ``project=True`` returns ``functional.project(matrix)`` instead, the nearest
        group element, without checking. This is where a matrix of another group with the same shape is
        caught (``SE2.from_matrix`` of a 3×3 rotation), which ``SE2(matrix)`` cannot see.
        """
        fn = "from_matrix"
        if not isinstance(matrix, torch.Tensor):
            n = cls.matrix_dim
            cls._type_error(fn, matrix, f"a torch.Tensor of shape (..., {n}, {n})")
        if not matrix.is_floating_point():
            raise TypeError(f"torchlie.{cls.__name__}.{fn}: matrix must have a real floating dtype, got {matrix.dtype}")
        if matrix.shape[-2:] != cls._shape:
            cls._shape_error(fn, matrix)
        if project:
            return cls._wrap(cls.functional.project(matrix))
        if matrix.device.type != "meta":  # meta tensors carry no data to check
            bad = _c.failing_indices(cls.functional.check, matrix)  # host sync
            if bad:
                raise ValueError(
                    f"torchlie.{cls.__name__}.{fn}: matrix is not a {cls.__name__} element (flat batch indices "
                    f"{bad}); from_matrix(..., project=True) projects it onto the group"
                )
        return cls._wrap(matrix)

    # -------------------------------------------------------------------------------------------- #
    # group operations
    # -------------------------------------------------------------------------------------------- #
    def log(self) -> Tensor:
        """``(*batch) -> (*batch, tangent_dim)``: the principal logarithm (``functional.log``)."""
        return self.functional.log(self.matrix)

    def inverse(self: G) -> G:
        """The inverse element (``functional.inverse``)."""
        return self._wrap(self.functional.inverse(self.matrix))

    def adjoint(self) -> Tensor:
        """``(*batch) -> (*batch, tangent_dim, tangent_dim)``: Ad(X), X·exp(ξ)·X⁻¹ = exp(Ad(X)·ξ)."""
        return self.functional.adjoint(self.matrix)

    def compose(self: G, other: G) -> G:
        """``self · other`` (``functional.compose``; batch dims broadcast). Also ``self @ other``."""
        return self._wrap(self.functional.compose(self.matrix, self._same("compose", other)))

    def act(self, p: Tensor) -> Tensor:
        """``(..., point_dim) -> (..., point_dim)``: the action on points (``functional.act``; batch dims
        broadcast). Also ``self @ p``."""
        return self.functional.act(self.matrix, self._tensor("act", p, "point"))

    def plus(self: G, delta: Tensor) -> G:
        """``self · exp(delta)``, ``delta`` ``(..., tangent_dim)`` (``functional.plus``)."""
        return self._wrap(self.functional.plus(self.matrix, self._tensor("plus", delta, "tangent")))

    def minus(self: G, other: G) -> Tensor:
        """``self ⊖ other = log(other⁻¹ · self)``, ``(..., tangent_dim)``, so ``other.plus(self.minus(other))``
        is ``self`` (``functional.minus(self, other)``)."""
        return self.functional.minus(self.matrix, self._same("minus", other))

    def interpolate(self: G, other: G, t) -> G:
        """The geodesic ``self · exp(t · other.minus(self))``; ``t`` a float or a tensor broadcasting with the
        batch (``functional.interpolate``)."""
        return self._wrap(self.functional.interpolate(self.matrix, self._same("interpolate", other), t))

    def check(self, atol: Optional[float] = None) -> Tensor:
        """``(*batch)`` bool tensor: is each element on the group, within ``atol`` (default per dtype;
        ``functional.check``). A tensor, so no host sync; ``from_matrix`` is the constructor that raises."""
        return self.functional.check(self.matrix, atol)

    def __matmul__(self, other):
        if type(other) is type(self):
            return self._wrap(self.functional.compose(self.matrix, other.matrix))
        if isinstance(other, torch.Tensor):
            return self.functional.act(self.matrix, other)
        if isinstance(other, LieGroup):
            return self.compose(other)  # the same group through a subclass, or a TypeError naming both
        return NotImplemented

    def __rmatmul__(self, other):
        if isinstance(other, torch.Tensor):
            raise TypeError(
                f"torchlie.{type(self).__name__}: Tensor @ {type(self).__name__} is not defined; points go on the "
                f"right, X @ p"
            )
        return NotImplemented

    # -------------------------------------------------------------------------------------------- #
    # batch behaviour
    # -------------------------------------------------------------------------------------------- #
    @property
    def shape(self) -> torch.Size:
        """The batch shape (the matrix's shape without its last two dims)."""
        return self.matrix.shape[:-2]

    @property
    def dtype(self) -> torch.dtype:
        """The matrix's dtype."""
        return self.matrix.dtype

    @property
    def device(self) -> torch.device:
        """The matrix's device."""
        return self.matrix.device

    @property
    def requires_grad(self) -> bool:
        """Whether the matrix requires grad."""
        return self.matrix.requires_grad

    def __len__(self) -> int:
        if self.matrix.dim() == 2:
            raise TypeError(f"len() of a {type(self).__name__} with an empty batch shape")
        return self.matrix.shape[0]

    def __bool__(self) -> bool:
        return True  # an object is not a container of truth values; test X.shape for an empty batch

    def __iter__(self):
        if self.matrix.dim() == 2:
            raise TypeError(f"iteration over a {type(self).__name__} with an empty batch shape")
        return (self._wrap(m) for m in self.matrix.unbind(0))

    def __getitem__(self: G, index) -> G:
        """Index the batch dims (the matrix dims are kept whole)."""
        if not isinstance(index, tuple):
            index = (index,)
        return self._wrap(self.matrix[(*index, slice(None), slice(None))])

    def reshape(self: G, *batch) -> G:
        """``reshape(*batch)``: a new batch shape (``-1`` allowed), the matrix dims kept."""
        return self._wrap(self.matrix.reshape(*_batch(type(self), "reshape", batch), *self._shape))

    def to(self: G, *args, **kwargs) -> G:
        """``Tensor.to`` on the matrix (dtype, device); ``TypeError`` for a non-floating dtype."""
        m = self.matrix.to(*args, **kwargs)
        if m is self.matrix:
            return self
        if not m.is_floating_point():
            raise TypeError(f"torchlie.{type(self).__name__}.to: dtype must be real floating, got {m.dtype}")
        return self._wrap(m)

    def detach(self: G) -> G:
        """The same elements, detached from the autograd graph (``Tensor.detach``: shares storage)."""
        return self._wrap(self.matrix.detach())

    def clone(self: G) -> G:
        """A copy of the matrix (``Tensor.clone``: differentiable)."""
        return self._wrap(self.matrix.clone())

    def requires_grad_(self: G, requires_grad: bool = True) -> G:
        """In place on the matrix; returns ``self``."""
        self.matrix.requires_grad_(requires_grad)
        return self

    def __repr__(self) -> str:
        m = self.matrix
        extra = "" if m.device.type == "cpu" else f", device={m.device}"
        if m.requires_grad:
            extra += ", requires_grad=True"
        return f"{type(self).__name__}(shape={tuple(m.shape[:-2])}, dtype={m.dtype}{extra})"

    def __reduce__(self):  # pickle and copy.deepcopy: rebuilt through the constructor
        return type(self), (self.matrix,)


_ROTATIONS: Dict[int, Type[SOBase]] = {}


class SOBase(LieGroup):
    """Rotation groups SO(n): ``.matrix`` ``(*batch, n, n)``, acting on points ``(..., n)`` as R·p.

    ``rotation()`` is the object itself; there is no ``translation()``.
    """

    __slots__ = ()
    _extra_dim = 0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if hasattr(cls, "functional"):
            _ROTATIONS.setdefault(cls.point_dim, cls)

    def rotation(self: G) -> G:
        """The object itself."""
        return self


class SEBase(LieGroup):
    """Rigid motions SE(n): ``.matrix`` ``(*batch, n + 1, n + 1)`` homogeneous [[R, t], [0, 1]], acting on
    points ``(..., n)`` as R·p + t. ``rotation()`` gives the SO(n) object of R, ``translation()`` t.

    ``rotation_class`` defaults to the SO(n) class with the same ``point_dim``.
    """

    __slots__ = ()
    _extra_dim = 1
    rotation_class: ClassVar[Type[SOBase]]

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if hasattr(cls, "functional") and not hasattr(cls, "rotation_class"):
            cls.rotation_class = _ROTATIONS[cls.point_dim]

    def rotation(self) -> SOBase:
        """``(*batch)`` rotation object of the R block (a view of the matrix)."""
        n = self.point_dim
        return self.rotation_class._wrap(self.matrix[..., :n, :n])

    def translation(self) -> Tensor:
        """``(*batch, n)``: t (a view of the matrix)."""
        n = self.point_dim
        return self.matrix[..., :n, n]

    @classmethod
    def from_rt(cls: Type[G], R, t: Tensor) -> G:
        """``R`` ``(..., n, n)`` tensor or rotation object, ``t`` ``(..., n)`` -> [[R, t], [0, 1]].

        Batch dims broadcast. Checks types, shapes, dtype and device (errors name ``from_rt``), not that R is a
        rotation: use ``from_matrix`` on the result for that.
        """
        fn = f"torchlie.{cls.__name__}.from_rt"
        n = cls.point_dim
        rot = cls.rotation_class
        if isinstance(R, LieGroup):
            if not isinstance(R, rot):
                cls._type_error("from_rt", R, f"R as a tensor or a {rot.__name__}")
            R = R.matrix
        if not isinstance(R, torch.Tensor):
            cls._type_error("from_rt", R, f"R as a tensor or a {rot.__name__}")
        if isinstance(t, LieGroup) or not isinstance(t, torch.Tensor):
            cls._type_error("from_rt", t, f"t as a tensor (..., {n})")
        if R.shape[-2:] != (n, n):
            raise ValueError(f"{fn}: R must have shape (..., {n}, {n}), got {tuple(R.shape)}")
        if t.dim() < 1 or t.shape[-1] != n:
            raise ValueError(f"{fn}: t must have shape (..., {n}), got {tuple(t.shape)}")
        if R.dtype != t.dtype or not R.is_floating_point():
            raise TypeError(f"{fn}: R and t must have one real floating dtype, got {R.dtype} and {t.dtype}")
        if R.device != t.device:
            raise ValueError(f"{fn}: R and t must be on one device, got {R.device} and {t.device}")
        try:
            batch = torch.broadcast_shapes(R.shape[:-2], t.shape[:-1])
        except RuntimeError:
            raise ValueError(
                f"{fn}: batch shapes {tuple(R.shape[:-2])} and {tuple(t.shape[:-1])} do not broadcast"
            ) from None
        top = torch.cat([R.expand(*batch, n, n), t.expand(*batch, n)[..., None]], -1)
        bottom = torch.eye(n + 1, dtype=R.dtype, device=R.device)[n:].expand(*batch, 1, n + 1)
        return cls._wrap(torch.cat([top, bottom], -2))


class SO2(SOBase):
    """SO(2), rotations of the plane: ``.matrix`` ``(*batch, 2, 2)``; tangent ``(..., 1)``, the angle θ;
    points ``(..., 2)``. Wraps :mod:`torchlie.so2`."""

    __slots__ = ()
    functional = so2
    tangent_dim = 1
    point_dim = 2


class SO3(SOBase):
    """SO(3), rotations of 3-space: ``.matrix`` ``(*batch, 3, 3)``; tangent ``(..., 3)``, the rotation vector
    ω (axis times angle); points ``(..., 3)``; quaternions ``(..., 4)`` wxyz, w ≥ 0. Wraps :mod:`torchlie.so3`."""

    __slots__ = ()
    functional = so3
    tangent_dim = 3
    point_dim = 3

    @classmethod
    def from_quaternion(cls, q: Tensor, order: str = "wxyz") -> SO3:
        """``(*batch, 4)`` in ``order`` (``"wxyz"`` or ``"xyzw"``; normalised first) -> object (``so3.from_quaternion``)."""
        return cls._wrap(so3.from_quaternion(q, order=order))

    def to_quaternion(self, order: str = "wxyz") -> Tensor:
        """``(*batch) -> (*batch, 4)`` with w ≥ 0, in ``order`` (``"wxyz"`` or ``"xyzw"``; ``so3.to_quaternion``)."""
        return so3.to_quaternion(self.matrix, order=order)


class SE2(SEBase):
    """SE(2), rigid motions of the plane: ``.matrix`` ``(*batch, 3, 3)`` [[R, t], [0, 1]]; tangent ``(..., 3)``
    = [ρx, ρy, θ], translation part first; points ``(..., 2)``. Wraps :mod:`torchlie.se2`."""

    __slots__ = ()
    functional = se2
    tangent_dim = 3
    point_dim = 2


class SE3(SEBase):
    """SE(3), rigid motions of 3-space: ``.matrix`` ``(*batch, 4, 4)`` [[R, t], [0, 1]]; tangent ``(..., 6)``
    = [ρ, φ], translation part first; points ``(..., 3)``. Wraps :mod:`torchlie.se3`."""

    __slots__ = ()
    functional = se3
    tangent_dim = 6
    point_dim = 3

    @classmethod
    def from_quaternion(cls, q: Tensor, t: Optional[Tensor] = None, order: str = "wxyz") -> SE3:
        """``q`` ``(..., 4)`` in ``order`` (``"wxyz"`` or ``"xyzw"``), ``t`` ``(..., 3)`` (default zero) -> object
        with rotation ``so3.from_quaternion(q, order=order)`` and translation ``t``; batch dims broadcast."""
        R = so3.from_quaternion(q, order=order)
        if t is None:
            t = torch.zeros(R.shape[:-1], dtype=R.dtype, device=R.device)
        return cls.from_rt(R, t)

    def to_quaternion(self, order: str = "wxyz") -> Tensor:
        """``(*batch) -> (*batch, 4)``: the rotation's quaternion, w ≥ 0, in ``order`` (``"wxyz"`` or ``"xyzw"``;
        ``so3.to_quaternion``)."""
        return so3.to_quaternion(self.matrix[..., :3, :3], order=order)


class Sim3(LieGroup):
    """Sim(3), similarity transforms of 3-space: ``.matrix`` ``(*batch, 4, 4)`` [[s·R, t], [0, 1]]; tangent
    ``(..., 7)`` = [ρ, φ, σ] (translation, rotation vector, log-scale); points ``(..., 3)``, acted on as
    s·R·p + t. Wraps :mod:`torchlie.sim3`."""

    __slots__ = ()
    _extra_dim = 1
    functional = sim3
    tangent_dim = 7
    point_dim = 3

    def scale(self) -> Tensor:
        """``(*batch)``: s = ‖s·R‖_F/√3, the scale of the block (``torchlie.sim3.log``'s)."""
        return torch.linalg.matrix_norm(self.matrix[..., :3, :3]) / 3.0**0.5

    def rotation(self) -> SO3:
        """``(*batch)`` SO3 object of R = block/s."""
        return SO3._wrap(self.matrix[..., :3, :3] / self.scale()[..., None, None])

    def translation(self) -> Tensor:
        """``(*batch, 3)``: t (a view of the matrix)."""
        return self.matrix[..., :3, 3]
