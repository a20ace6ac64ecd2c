"""The group base: what every group shares, written once.

A group module states its maths and nothing else — the exp and log formulas, hat, vee, the right Jacobian
and its inverse, the adjoint, the action's Jacobian, membership check, projection, sampling — as a
:class:`Group` (:func:`rotation_group` for SO(n), :func:`rigid_group` for SE(n) over its rotation group),
and takes its public functions from it::

    _G = rotation_group("so3", dof=3, n=3, ...)
    (exp, log, ...) = _G.functions()

The base owns, once for every group:

* validation at the public entry only (shapes, dtypes, broadcasting; group membership under
  ``set_checks(True)``) — the derived operations call the unvalidated internals;
* the dtype boundary: float16/bfloat16 are computed in float32 and the result rounded once, at the end;
* backend dispatch of exp and log (the C++ ops where the backend is "cpp", the Python Functions else);
* the rule for non-finite input (README "Non-finite input") on every output;
* the derived operations: plus, minus, interpolate (docs/theory.md eqs. 33-34), jac_left = jac_right(−ξ)
  and its inverse (eq. 2), identity, and the Jacobians of the product, inverse, action and minus in the
  right-perturbation convention (eqs. 35-38);
* the op table of the C++ backend: :data:`GROUPS` lists every group with its sizes, from which
  ``torchlie._cpp`` registers the ops and fake kernels and writes the sizes the C++ sources use.

The public functions keep each group's parameter names (``so3.exp(omega)``, ``se3.exp(xi)``) and
docstrings (given by the group, or written here from a template with the group's shapes).
"""

from __future__ import annotations

from typing import Callable, Dict, Optional, Tuple

import torch

from . import _backend
from . import _common as _c
from ._common import _CHECKS, Tensor, mark_output, mv, nonfinite, poison
from ._elementwise import ElementOp

# every group's public functions, in this order (a group module's __all__ starts with these)
FUNCTIONS = (
    "exp", "log", "hat", "vee", "compose", "inverse", "act", "adjoint",
    "jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "plus", "minus", "interpolate",
    "identity", "rand", "project", "check",
    "compose_jacobians", "inverse_jacobian", "act_jacobians", "minus_jacobians",
)

GROUPS: Dict[str, "Group"] = {}  # name -> Group, in the order the modules define them


def _read_all(X: Tensor) -> Tensor:
    return X


def _transpose(R: Tensor) -> Tensor:  # the inverse of a rotation
    return R.mT.contiguous()


def _one_batch(A: Tensor, B: Tensor) -> Tuple[Tensor, Tensor]:
    """Two inputs broadcast to one batch shape (the element ops take one; expanded views, no copy)."""
    return (A, B) if A.shape == B.shape else torch.broadcast_tensors(A, B)


def _one_batch_with_vector(A: Tensor, v: Tensor) -> Tuple[Tensor, Tensor]:
    """A matrix ``(..., n, n)`` and a vector ``(..., k)`` argument broadcast to one batch shape (expanded views, no
    copy): the element ops take one."""
    batch_A, batch_v = A.shape[:-2], v.shape[:-1]
    if batch_A == batch_v:
        return A, v
    batch = torch.broadcast_shapes(batch_A, batch_v)
    return A.expand(batch + A.shape[-2:]), v.expand(batch + v.shape[-1:])


# --------------------------------------------------------------------------------------------------
# The direct path: a public function whose C++ op has its exact semantics calls the op on its arguments first
# (_backend.eager_ops says where it may, asked only outside torch.compile). The op checks them itself
# (csrc/launch.cpp); where it raises, the full function runs and raises its own, documented error. A cheap test
# first sends the arguments that need broadcasting, which the ops refuse, to the full function, since a raised and
# caught error costs ~18 µs.
# --------------------------------------------------------------------------------------------------
_eager_ops = _backend.eager_ops
_is_compiling = _backend.is_compiling
_traced_ops = _backend.traced_ops
_traced_override = _backend.traced_override
_TRACED_DIRECT = _backend.TRACED_DIRECT
_FULL_SET = _c._FULL_SET


def try_direct(op: str, shapes: Tuple[Tuple[int, ...], ...], *args) -> Optional[Tensor]:
    """The op ``op`` of ``args`` on the direct path, or None where that path is not taken (the caller then runs its
    full function): the public functions whose op has their semantics (the quaternion maps, the nn losses and
    layers; under torch.compile also the group functions with an op, whose eager path is _direct_one/_direct_two).
    ``shapes``: the trailing shapes of the leading tensor arguments (one or two; non-empty), which the traced path
    tests.

    Under torch.compile the traced op where the arguments are plain: float32 or float64 tensors of one dtype,
    device and batch shape, with the trailing ``shapes``; else None, and the full function, traced, validates them
    and raises its errors (and runs the membership checks of ``set_checks(True)``). Dynamo guards every global that
    a traced function reads and every function it calls, and each call of the compiled function checks those
    guards again: the traced path is written in this one function, reads the backend and the checks flag from one
    dict (_backend.TRACED_DIRECT, unless a use_backend block was open when the function was traced) and asks the
    tensor for its dtype's kind and size instead of a set of dtypes, so that it installs 10 to 20 global guards
    outside a use_backend block, 16 to 27 inside one (tests/test_compile.py; the group functions' 34 to 51 on their
    full paths, the nn functions' 37 to 66; README "Speed": what they cost). Inside a differentiating torch.func
    transform or a forward-mode AD level it raises, whichever path the arguments would take
    (_common.refuse_traced_autodiff)."""
    if _is_compiling():
        override, autodiff = _traced_override()
        if autodiff:  # inside a differentiating transform: the derivative rules would not be traced
            _c.refuse_traced_autodiff()
        X, s0 = args[0], shapes[0]
        if not (isinstance(X, Tensor) and X.is_floating_point() and X.element_size() > 2
                and X.shape[-len(s0):] == s0):
            return None
        if len(shapes) == 2:
            Y, s1 = args[1], shapes[1]
            if not (isinstance(Y, Tensor) and Y.dtype == X.dtype and Y.device == X.device
                    and Y.shape[-len(s1):] == s1 and Y.shape[:-len(s1)] == X.shape[:-len(s0)]):
                return None
        if override is None:
            ops = _TRACED_DIRECT["cpu"] if X.is_cpu else _TRACED_DIRECT["cuda"] if X.is_cuda else None
        else:
            ops = None if _CHECKS["on"] else _traced_ops(X)
        return None if ops is None else ops[op](*args)
    ops = _eager_ops(args[0])
    if ops is not None and (len(shapes) == 1 or _plain_pair(args[0], args[1])):
        try:
            return ops[op](*args)
        except RuntimeError:
            pass
    return None


def _plain_pair(X: Tensor, Y) -> bool:
    """Two arguments that a loss's op takes as they are: tensors of one shape, float32 or float64 (the ops do not
    broadcast; the rest goes to the full function without the op's raised and caught error, ~18 µs)."""
    return isinstance(Y, Tensor) and X.shape == Y.shape and X.dtype in _FULL_SET


# The two factories below inline try_direct's eager body: through it (one more call and *args) so3.exp at batch 1
# took ~0.1 µs more, 1.60 against 1.49–1.55 µs (interleaved timeit, best of 5 × 20000 calls, the quiet rounds);
# under torch.compile they call it (what it costs is paid once, when the function is traced)
def _direct_one(op: str, full: Callable, n: int, k: int) -> Callable:
    """``full(x)`` of an (n, n) matrix for k = 0, else a k-vector, through the op ``op`` (under torch.compile, the
    traced op where try_direct takes it; n and k as in _direct_two)."""
    def direct(x):
        if _is_compiling():
            out = try_direct(op, ((n, n) if k == 0 else (k,),), x)
            return full(x) if out is None else out
        ops = _eager_ops(x)
        if ops is not None:
            try:
                return ops[op](x)
            except RuntimeError:
                pass
        return full(x)
    return direct


def _direct_two(op: str, full: Callable, one_batch: Callable[[Tensor, Tensor], bool], n: int, k: int) -> Callable:
    """``full(A, B)`` of an (n, n) matrix and, for k = 0, another, else a k-vector, through the op ``op`` where
    ``one_batch(A, B)`` says they have one batch shape (the ops do not broadcast; under torch.compile, the traced op
    where try_direct takes it: n and k, not the shapes, are the closure's, since Dynamo guards each entry of a
    closure's tuple on every call)."""
    def direct(A, B):
        if _is_compiling():
            out = try_direct(op, ((n, n), (n, n) if k == 0 else (k,)), A, B)
            return full(A, B) if out is None else out
        ops = _eager_ops(A)
        if ops is not None and isinstance(B, Tensor) and one_batch(A, B):
            try:
                return ops[op](A, B)
            except RuntimeError:
                pass
        return full(A, B)
    return direct


def _one_shape(X: Tensor, Y: Tensor) -> bool:
    """Two group elements: one batch shape."""
    return X.shape == Y.shape


def _matrix_and_vector(n: int, k: int) -> Callable[[Tensor, Tensor], bool]:
    """A group element ``(..., n, n)`` and a vector ``(..., k)``: one batch shape, as far as their ranks and sizes
    tell (cheaper than comparing the shapes' slices; the op refuses the rest)."""
    def one_batch(X: Tensor, v: Tensor) -> bool:
        return X.ndim == v.ndim + 1 and X.numel() * k == v.numel() * n * n
    return one_batch


def _named(fn: Callable, *names: str) -> Callable:
    """``fn`` with its first parameters renamed to ``names`` (the group's own names: ``so3.exp(omega)``,
    ``se3.compose(T1, T2)``), so that keyword calls and ``inspect.signature`` see them. The parameters must
    not be captured by an inner function (they would be cell variables, named elsewhere)."""
    code = fn.__code__
    # Dynamo reads locals and closure variables by name: a parameter must not share one with either
    assert not (set(code.co_varnames[: len(names)]) | set(names)) & set(code.co_cellvars + code.co_freevars), fn
    fn.__code__ = code.replace(co_varnames=tuple(names) + code.co_varnames[len(names):])
    return fn


class Group:
    """One matrix Lie group: its sizes and maths, and the public functions derived from them.

    Sizes and names: ``name`` (``"so3"``), ``dof`` (tangent entries), ``n`` (matrices are n × n),
    ``point_dim`` (the points it acts on), ``tangent`` and ``element`` (the parameter names of its
    functions, e.g. ``"omega"``, ``"R"``), ``what`` (an element, in an error message: "a rotation matrix").

    Maths, every function on validated tensors of float32 or float64:

    * ``exp(xi)``, ``log(X)``: the maps' forward formulas; with ``hat``, ``dual`` (the vector with
      ⟨M, hat(δ)⟩ = dual(M)·δ), ``log_tangent`` / ``log_cotangent`` (docs/theory.md eqs. 31-32) and the
      Jacobians, they give the exp and log Functions with closed-form derivatives (``_common.exp_log_functions``);
    * ``vee(M)`` (of the part ``read`` returns), ``jac_right(xi)``, ``jac_right_inv(xi)``: differentiable;
    * ``compose(X, Y)``, ``inverse(X)``, ``act(X, p)``, ``adjoint(X)``, ``act_jacobian(X, p)`` (the
      Jacobian of X·p with respect to X, ``(..., point_dim, dof)``);
    * ``check(X, tol)`` → bool ``(...)``, ``project(M)``, ``rand(shape, dtype, device, generator)``;
    * optional, for the exp and log Functions' backward: ``jac_right_transpose_mv(xi, v)`` = Jr(ξ)ᵀ·v and
      ``jac_right_inv_transpose_mv(xi, v)`` = Jr(ξ)⁻ᵀ·v without forming the matrix, and
      ``dual_of_transpose_product(X, G)`` = dual(Xᵀ·G) without the matrix product;
    * ``read(X)``: the part of an element the maps read (all of a rotation; the top rows of a homogeneous
      matrix, whose last row is constant) — the non-finite rule looks there; ``log_marks``: whether ``log``
      applies that rule itself (else its output is marked from ``read(X)``, one more pass over the matrix).

    ``cpp``: whether csrc/ has exp and log kernels for it; ``cpp_inverse``: whether it has kernels of the group's
    own ``inverse`` (and so of minus; the transpose and the rigid inverse have generic ones); ``cpp_tangent_maps``: whether it has kernels of the
    linear maps of its tangent space, Jr, Jr⁻¹, Jl, Jl⁻¹ and Ad (csrc/group_ops.h: the element ops
    ``<name>_jac_right``, ``<name>_jac_right_inv``, ``<name>_jac_left``, ``<name>_jac_left_inv`` and
    ``<name>_adjoint``, of which the public Jacobians, the adjoint and the
    Jacobians of minus and of the inverse are made; the exp and log Functions keep the Python ones, their
    reference). ``docs``: the docstrings of its public functions
    by name; a function without one gets the template of :data:`_DOCS` with the group's shapes.
    """

    def __init__(self, name: str, *, dof: int, n: int, point_dim: int, tangent: str, element: str, what: str,
                 exp, log, hat, dual, vee, log_tangent, log_cotangent, jac_right, jac_right_inv, compose,
                 inverse, act, adjoint, act_jacobian, check, project, rand, read=_read_all,
                 log_marks: bool = False, cpp: bool = False,
                 cpp_tangent_maps: bool = False, docs: Optional[Dict[str, str]] = None,
                 jac_right_transpose_mv=None, jac_right_inv_transpose_mv=None, dual_of_transpose_product=None,
                 cpp_inverse: bool = False):
        self.name, self.dof, self.n, self.point_dim = name, dof, n, point_dim
        self.tangent, self.element, self.what = tangent, element, what
        self.hat, self.dual, self.vee, self.jac_right, self.jac_right_inv = hat, dual, vee, jac_right, jac_right_inv
        self.compose, self.inverse, self.act, self.adjoint = compose, inverse, act, adjoint
        self.act_jacobian, self.check, self.project, self.rand, self.read = act_jacobian, check, project, rand, read
        self.cpp, self.cpp_tangent_maps = cpp, cpp_tangent_maps
        # csrc/group_ops.h has kernels of the transpose and the rigid inverse for every group using them, and of
        # a group's own inverse where it says so (Sim(3): cpp_inverse); minus is made of the inverse
        self.cpp_inverse = cpp and (cpp_inverse or inverse in (_transpose, _c.rigid_inverse))
        self.docs = dict(docs or {})
        # the entries of an element the maps read (the C++ kernels' non-finite rule, csrc/lie.h READ)
        self.read_entries = int(read(torch.empty(n, n, device="meta")).numel())
        self.maps = _c.exp_log_functions(name.upper(), exp, log, hat, dual, log_tangent, log_cotangent,
                                         jac_right, jac_right_inv, read=read, log_marks=log_marks,
                                         jac_right_transpose_mv=jac_right_transpose_mv,
                                         jac_right_inv_transpose_mv=jac_right_inv_transpose_mv,
                                         dual_of_transpose_product=dual_of_transpose_product)
        if name in GROUPS:
            raise RuntimeError(f"torchlie: group {name!r} defined twice")
        GROUPS[name] = self
        self._internals()

    # ----------------------------------------------------------------------------------------------
    # The unvalidated internals the derived operations call (inputs already checked and upcast)
    # ----------------------------------------------------------------------------------------------
    def _internals(self) -> None:
        exp_fn, log_fn = self.maps.exp, self.maps.log
        compose, inverse = self.compose, self.inverse
        if self.cpp:
            exp_op, log_op, cpp_ops = f"{self.name}_exp", f"{self.name}_log", _backend.cpp_ops

            def exp_(x):
                ops = cpp_ops(x)
                return exp_fn(x) if ops is None else ops[exp_op](x)

            def log_(X):
                ops = cpp_ops(X)
                return log_fn(X) if ops is None else ops[log_op](X)
        else:
            exp_, log_ = exp_fn, log_fn

        # the product, the inverse, minus (eq. 33) and the action: the element ops <name>_compose, _inverse,
        # _minus, _act where csrc/group_ops.h has them (the generic ones; a group with its own keeps it), else these
        def compose_ref(A, B):
            return mark_output(compose(A, B), 2)

        def inverse_ref(A):
            return mark_output(inverse(A), 2)

        def minus_ref(Y, X):  # one output marker for the product and the inverse
            return log_(mark_output(compose(inverse(X), Y), 2))

        square = (self.n, self.n)
        X, X1, X2 = self.element, self.element + "1", self.element + "2"  # the ops' argument names
        compose_op, inverse_op, minus_op = compose_ref, inverse_ref, minus_ref
        if self.cpp and compose in (torch.matmul, _c.rigid_compose):
            compose_op = ElementOp(f"{self.name}_compose", (X1, X2), (square,) * 2, square, compose_ref, jets=True)
            if self.cpp_inverse:
                inverse_op = ElementOp(f"{self.name}_inverse", (X,), (square,), square, inverse_ref, jets=True)
                minus_op = ElementOp(f"{self.name}_minus", (X2, X1), (square,) * 2, (self.dof,), minus_ref)

        def act_ref(A, q):
            return mark_output(self.act(A, q), 1)

        act_op = act_ref
        if self.cpp and self.act in (mv, _c.rigid_act):
            act_op = ElementOp(f"{self.name}_act", (X, "p"), (square, (self.point_dim,)), (self.point_dim,), act_ref,
                               jets=True)

        def act_(A, q):
            return act_op(*_one_batch_with_vector(A, q))

        def compose_(X, Y):
            return compose_op(*_one_batch(X, Y))

        def plus_ref(A, d):  # X·exp(δ): the product's output marker covers both
            return compose_ref(A, exp_(d))

        plus_op = plus_ref
        if isinstance(compose_op, ElementOp):  # csrc/group_ops.h: PlusOp, the product of the group's exp
            plus_op = ElementOp(f"{self.name}_plus", (X, "delta"), (square, (self.dof,)), square, plus_ref, jets=True)

        def plus_(A, d):
            return plus_op(*_one_batch_with_vector(A, d))

        def minus_(Y, X):
            return minus_op(*_one_batch(Y, X))

        self._exp, self._log, self._plus, self._minus = exp_, log_, plus_, minus_
        self._compose, self._inverse, self._act = compose_, inverse_op, act_
        tangent, jac = ((self.dof,),), (self.dof, self.dof)
        self._jr = self._tangent_map("jac_right", (self.tangent,), tangent, jac, lambda x: self.jac_right(poison(x, 1)))
        self._jr_inv = self._tangent_map("jac_right_inv", (self.tangent,), tangent, jac,
                                         lambda x: self.jac_right_inv(poison(x, 1)))
        # Jl(ξ) = Jr(−ξ), Jl(ξ)⁻¹ = Jr(−ξ)⁻¹ (docs/theory.md eq. 2)
        self._jl = self._tangent_map("jac_left", (self.tangent,), tangent, jac, lambda x: self.jac_right(poison(-x, 1)))
        self._jl_inv = self._tangent_map("jac_left_inv", (self.tangent,), tangent, jac,
                                         lambda x: self.jac_right_inv(poison(-x, 1)))
        self._ad = self._tangent_map("adjoint", (X,), (square,), jac,
                                     lambda A: self.adjoint(poison(self.read(A), 2)))
        # the public functions that an op computes exactly as they do (the direct path, above), by the op's name
        ops = dict(compose=compose_op, inverse=inverse_op, minus=minus_op, act=act_op, plus=plus_op,
                   jac_right=self._jr, jac_left=self._jl, jac_right_inv=self._jr_inv, jac_left_inv=self._jl_inv,
                   adjoint=self._ad, project=self.project)
        self._direct = {key: op.name for key, op in ops.items() if isinstance(op, ElementOp)}
        if self.cpp:
            self._direct.update(exp=exp_op, log=log_op)

    def _tangent_map(self, key: str, args, shapes, out_shape, reference: Callable) -> Callable:
        """Jr, Jr⁻¹ or Ad as the public functions call them, on validated tensors: the element op
        ``<name>_<key>`` with ``reference`` (which applies the non-finite rule) as its Python backend where
        csrc/ has its kernel, else ``reference``."""
        if not self.cpp_tangent_maps:
            return reference
        return ElementOp(f"{self.name}_{key}", args, shapes, out_shape, reference, jets=True)

    def _membership(self, X: Tensor) -> Tensor:
        return self.check(_c.upcast(X), _c.default_check_atol(X.dtype, None))

    def _prep(self, fn: str, X: Tensor, arg: str) -> Tensor:
        """A group-element argument: shape, dtype and (under ``set_checks(True)``) membership; upcast."""
        return _c.prep_matrix(fn, X, (self.n, self.n), arg, self._membership, self.what)

    def _check(self, fn: str, X: Tensor, arg: str) -> None:
        """:meth:`_prep`'s checks alone, for functions outside the group that take its elements (the nn losses)."""
        _c.check_matrix(fn, X, (self.n, self.n), arg, self._membership, self.what)

    def _marker(self, *parts: Tuple[Tensor, int]) -> Tensor:
        """1 + Σ nonfinite(part): 1 per batch element where every (tensor, event dims) part is finite, NaN
        elsewhere; shaped (batch..., 1, 1) to multiply matrices."""
        m = 1.0
        for x, dims in parts:
            p = nonfinite(x, dims)
            m = m + (p[..., None] if dims == 1 else p)
        return m

    # ----------------------------------------------------------------------------------------------
    # The public functions
    # ----------------------------------------------------------------------------------------------
    def functions(self) -> Tuple[Callable, ...]:
        """The public functions, in the order of :data:`FUNCTIONS`, with the group's parameter names,
        ``__module__`` and docstrings."""
        g, name = self, self.name
        dof, n, point_dim = self.dof, self.n, self.point_dim
        tangent_shape, matrix_shape, point_shape = (dof,), (n, n), (point_dim,)
        check_shape, check_pair, upcast, cast = _c.check_shape, _c.check_pair, _c.upcast, _c.cast
        prep, read, marker = self._prep, self.read, self._marker
        exp_, log_, plus_, minus_ = self._exp, self._log, self._plus, self._minus
        product, inverted, ad, acted = self._compose, self._inverse, self._ad, self._act
        hat, vee, compose, inverse, act = self.hat, self.vee, self.compose, self.inverse, self.act
        jr, jr_inv, jl, jl_inv = self._jr, self._jr_inv, self._jl, self._jl_inv
        adjoint, act_jacobian = self.adjoint, self.act_jacobian
        f = {k: f"{name}.{k}" for k in FUNCTIONS}  # the names errors give
        # the argument names (strings) errors give; not the parameters' names, which _named sets to the same text
        arg_x, arg_X, arg_X1, arg_X2 = self.tangent, self.element, self.element + "1", self.element + "2"

        def exp(x):
            check_shape(f["exp"], x, tangent_shape, arg_x)
            return cast(exp_(upcast(x)), x.dtype)

        def log(X):
            return cast(log_(prep(f["log"], X, arg_X)), X.dtype)

        def hat_(x):
            check_shape(f["hat"], x, tangent_shape, arg_x)
            return hat(poison(x, 1))

        def vee_(M):
            check_shape(f["vee"], M, matrix_shape, "M")
            return vee(poison(read(M), 2))

        plain_pair, plain_matrix_vector = _c.plain_pair, _c.plain_matrix_vector

        def compose_(X, Y):
            if plain_pair(X, Y, n):
                return product(X, Y)
            A, B = prep(f["compose"], X, arg_X1), prep(f["compose"], Y, arg_X2)
            check_pair(f["compose"], X, Y, 2, 2)
            return cast(product(A, B), X.dtype)

        def inverse_(X):
            return cast(inverted(prep(f["inverse"], X, arg_X)), X.dtype)

        def act_(X, p):
            if plain_matrix_vector(X, p, n, point_dim):
                return acted(X, p)
            A = prep(f["act"], X, arg_X)
            check_shape(f["act"], p, point_shape, "p")
            check_pair(f["act"], X, p, 2, 1)
            return cast(acted(A, upcast(p)), p.dtype)

        def adjoint_(X):
            return cast(ad(prep(f["adjoint"], X, arg_X)), X.dtype)

        def jacobian(fn, J):
            def jac(x):
                check_shape(fn, x, tangent_shape, arg_x)
                return cast(J(upcast(x)), x.dtype)
            return _named(jac, arg_x)

        def plus(X, delta):
            if plain_matrix_vector(X, delta, n, dof):
                return plus_(X, delta)
            A = prep(f["plus"], X, arg_X)
            check_shape(f["plus"], delta, tangent_shape, "delta")
            check_pair(f["plus"], X, delta, 2, 1)
            return cast(plus_(A, upcast(delta)), X.dtype)

        def minus(Y, X):
            if plain_pair(Y, X, n):
                return minus_(Y, X)
            B, A = prep(f["minus"], Y, arg_X2), prep(f["minus"], X, arg_X1)
            check_pair(f["minus"], Y, X, 2, 2)
            return cast(minus_(B, A), Y.dtype)

        def interpolate(X, Y, t):
            A, B = prep(f["interpolate"], X, arg_X1), prep(f["interpolate"], Y, arg_X2)
            check_pair(f["interpolate"], X, Y, 2, 2)
            return cast(_c.geodesic(f["interpolate"], plus_, minus_, A, B, t), X.dtype)

        def identity(*batch, dtype: Optional[torch.dtype] = None, device=None) -> Tensor:
            return _c.identity_matrix(f["identity"], n, batch, dtype, device)

        def rand(*batch, generator: Optional[torch.Generator] = None, dtype=None, device=None) -> Tensor:
            shape = _c.batch_args(batch)
            return g.rand(shape, _c.float_dtype(f["rand"], dtype), device, generator)

        def project(M):
            check_shape(f["project"], M, matrix_shape, "M")
            return cast(g.project(upcast(M)), M.dtype)

        def check(X, atol: Optional[float] = None) -> Tensor:
            check_shape(f["check"], X, matrix_shape, arg_X)
            return g.check(upcast(X), _c.default_check_atol(X.dtype, atol))

        eye = torch.eye(dof)

        def compose_jacobians(X, Y):
            A, B = prep(f["compose_jacobians"], X, arg_X1), prep(f["compose_jacobians"], Y, arg_X2)
            check_pair(f["compose_jacobians"], X, Y, 2, 2)
            A, B = poison(read(A), 2), poison(read(B), 2)  # the non-finite rule reaches the gradient through these
            m = marker((A, 2), (B, 2))
            J_XY_X = adjoint(read(inverse(B))) * m  # eq. 35: Ad(Y⁻¹)
            J_XY_Y = eye.to(A) * m  # the identity, with the batch shape and the non-finite rule
            return cast(J_XY_X, X.dtype), cast(J_XY_Y, X.dtype)

        def inverse_jacobian(X):
            return cast(-ad(prep(f["inverse_jacobian"], X, arg_X)), X.dtype)  # eq. 36

        def act_jacobians(X, p):
            A = prep(f["act_jacobians"], X, arg_X)
            check_shape(f["act_jacobians"], p, point_shape, "p")
            check_pair(f["act_jacobians"], X, p, 2, 1)
            A, q = poison(read(A), 2), poison(upcast(p), 1)
            batch = torch.broadcast_shapes(A.shape[:-2], q.shape[:-1])
            A, q = A.expand(batch + A.shape[-2:]), q.expand(batch + q.shape[-1:])
            m = marker((A, 2), (q, 1))
            J_Xp_X = act_jacobian(A, q) * m  # eq. 37
            J_Xp_p = A[..., :point_dim, :point_dim] * m  # the linear part of x ↦ X·x
            return cast(J_Xp_X, p.dtype), cast(J_Xp_p, p.dtype)

        def minus_jacobians(Y, X):
            B, A = prep(f["minus_jacobians"], Y, arg_X2), prep(f["minus_jacobians"], X, arg_X1)
            check_pair(f["minus_jacobians"], Y, X, 2, 2)
            d = minus_(B, A)
            return cast(jr_inv(d), Y.dtype), cast(-jl_inv(d), Y.dtype)  # eq. 38: Jr⁻¹(d), −Jl⁻¹(d)

        fns = dict(
            exp=_named(exp, arg_x), log=_named(log, arg_X), hat=_named(hat_, arg_x), vee=vee_,
            compose=_named(compose_, arg_X1, arg_X2), inverse=_named(inverse_, arg_X), act=_named(act_, arg_X),
            adjoint=_named(adjoint_, arg_X), jac_right=jacobian(f["jac_right"], jr), jac_left=jacobian(f["jac_left"], jl),
            jac_right_inv=jacobian(f["jac_right_inv"], jr_inv), jac_left_inv=jacobian(f["jac_left_inv"], jl_inv),
            plus=_named(plus, arg_X),
            minus=_named(minus, arg_X2, arg_X1), interpolate=_named(interpolate, arg_X1, arg_X2),
            identity=identity, rand=rand, project=project, check=_named(check, arg_X),
            compose_jacobians=_named(compose_jacobians, arg_X1, arg_X2),
            inverse_jacobian=_named(inverse_jacobian, arg_X), act_jacobians=_named(act_jacobians, arg_X),
            minus_jacobians=_named(minus_jacobians, arg_X2, arg_X1),
        )
        vectors = dict(act=point_dim, plus=dof)  # the functions of an element and a vector: its size
        for key, op in self._direct.items():
            full = fns[key]
            if key in ("compose", "minus"):
                direct = _direct_two(op, full, _one_shape, n, 0)
            elif key in vectors:
                direct = _direct_two(op, full, _matrix_and_vector(n, vectors[key]), n, vectors[key])
            else:
                of_tangent = key == "exp" or key.startswith("jac_")
                direct = _direct_one(op, full, n, dof if of_tangent else 0)
            fns[key] = _named(direct, *full.__code__.co_varnames[: full.__code__.co_argcount])
        module = f"torchlie.{name}"
        for key, fn in fns.items():
            fn.__name__ = fn.__qualname__ = key
            fn.__module__ = module
            fn.__doc__ = self.docs.get(key) or _DOCS[key].format(**self._doc_names())
        return tuple(fns[k] for k in FUNCTIONS)

    def _doc_names(self) -> Dict[str, str]:
        e = self.element
        return dict(
            X=e, X1=e + "1", X2=e + "2", tangent=f"(..., {self.dof})", matrix=f"(..., {self.n}, {self.n})",
            point=f"(..., {self.point_dim})", jac=f"(..., {self.dof}, {self.dof})",
            act_jac=f"(..., {self.point_dim}, {self.dof})", rot=f"(..., {self.point_dim}, {self.point_dim})",
            n=str(self.n), inv="ᵀ" if self.read is _read_all else "⁻¹",
        )


# the docstrings of the derived functions, and the defaults of the others
_DOCS = {
    "compose": "``{matrix}, {matrix} -> {matrix}``: {X1}·{X2}, batch dims broadcast.",
    "inverse": "``{matrix} -> {matrix}``: {X}{inv}.",
    "act": "``{matrix}, {point} -> {point}``: {X}·p, batch dims broadcast.",
    "plus": "``{matrix}, {tangent} -> {matrix}``: {X}·exp(δ).",
    "minus": "``{matrix}, {matrix} -> {tangent}``: log({X1}{inv}·{X2}), so plus({X1}, minus({X2}, {X1})) = {X2}.",
    "interpolate": ("Geodesic {X1}·exp(t·log({X1}{inv}{X2})); ``t`` is a float or a tensor broadcasting with the "
                    "batch."),
    "identity": "``identity(*batch) -> (*batch, {n}, {n})``.",
    "compose_jacobians": (
        "``{matrix}, {matrix} -> ({jac}, {jac})``: the Jacobians (J_Z_{X1}, J_Z_{X2}) of Z = {X1}·{X2} in the right "
        "convention, Z(X·exp(δ)) ≈ Z·exp(J·δ): Ad({X2}⁻¹) and the identity (docs/theory.md eq. 35); batch dims "
        "broadcast."),
    "inverse_jacobian": ("``{matrix} -> {jac}``: the Jacobian of {X}⁻¹ in the right convention, −Ad({X}) "
                         "(docs/theory.md eq. 36)."),
    "act_jacobians": (
        "``{matrix}, {point} -> ({act_jac}, {rot})``: the Jacobians (J_out_{X}, J_out_p) of out = {X}·p, with "
        "respect to {X} (right perturbation: d/dδ ({X}·exp(δ))·p at δ = 0, docs/theory.md eq. 37) and to p; "
        "batch dims broadcast."),
    "minus_jacobians": (
        "``{matrix}, {matrix} -> ({jac}, {jac})``: the Jacobians (J_d_{X2}, J_d_{X1}) of d = minus({X2}, {X1}) "
        "in the right convention: Jr⁻¹(d) and −Jl⁻¹(d) (docs/theory.md eq. 38)."),
    "jac_left": "``{tangent} -> {jac}``: Jl(ξ) = Jr(−ξ).",
    "jac_left_inv": "``{tangent} -> {jac}``: Jl(ξ)⁻¹ = Jr(−ξ)⁻¹.",
}


# --------------------------------------------------------------------------------------------------
# The two families
# --------------------------------------------------------------------------------------------------
def rotation_group(name: str, *, n: int, **maths) -> Group:
    """SO(n): compose, inverse and act are the matrix product, the transpose and R·p; check is RᵀR = I and
    det R = 1 (``_common.rotation_check``); the maps read every entry."""
    maths.setdefault("compose", torch.matmul)
    maths.setdefault("inverse", _transpose)
    maths.setdefault("act", mv)
    maths.setdefault("check", _c.rotation_check)
    return Group(name, n=n, point_dim=n, **maths)


def rigid_group(name: str, rotation: Group, **maths) -> Group:
    """SE(n) over its rotation group SO(n): homogeneous matrices [[R, t], [0, 1]] (``_common.homogeneous``),
    with compose, inverse, act, check, project and rand written once over the rotation block; the maps read
    the top rows only."""
    k = rotation.n

    def project(M):
        top = _c.poison_rigid(M)
        return _c.homogeneous(rotation.project(top[..., :k, :k]), top[..., :k, k])

    def rand(shape, dtype, device, generator):  # the rotation first, then the translation
        R = rotation.rand(shape, dtype, device, generator)
        t = torch.randn(*shape, k, dtype=dtype, device=device, **_c.rng(generator))
        return _c.homogeneous(R, t)

    def check(X, tol):
        return _c.rigid_check(X, tol, rotation.check)

    maths.setdefault("compose", _c.rigid_compose)
    maths.setdefault("inverse", _c.rigid_inverse)
    maths.setdefault("act", _c.rigid_act)
    maths.setdefault("check", check)
    maths.setdefault("project", project)
    maths.setdefault("rand", rand)
    return Group(name, n=k + 1, point_dim=k, read=_c.rigid_top, **maths)
