"""The C++ ops under torch.func transforms and forward-mode AD.

The forward and backward ops have C++ autograd kernels (``csrc/ops.cpp`` says why), and torch.func cannot
run a C++ autograd Function. So under a transform (``vmap``, ``grad``, ``vjp``, ``jacrev``, ``jacfwd``,
``jvp``, ``hessian``) and inside ``torch.autograd.forward_ad.dual_level``, the public functions call, for
each op, a ``torch.autograd.Function`` made here:

- its ``forward`` is the op (no gradient is recorded inside a Function's forward, so the op's autograd
  kernel goes straight to the kernel);
- its ``backward`` is the op's backward op, itself wrapped in such a Function whose backward is the
  ``<op>_backward_vjp`` op (the Python formulas, differentiable to every order); when the backward runs
  under forward-mode AD (``hessian`` = ``jacfwd(jacrev(f))``), the Python backend's backward formulas, whose
  forward derivatives torch has;
- exp and log of every group, and the element ops with ``jets``, also have a ``jvp``: the ops
  ``<g>_exp_jvp(x, t)``, ``<g>_log_jvp(X, ξ, dX)`` (``csrc/group_ops.h``) and ``<op>_jvp(*inputs, tangent)``
  (``csrc/jet.h``: the forward on jets), whose own reverse-mode derivative is the Python reference's
  (:func:`register`).

Every op gets a vmap rule (:func:`register`): the kernels take any leading batch dims, so the vmapped dim
moves to the front (an unbatched input is expanded to it), and the Functions take the same rule, calling the
Function once on the batch (functorch's ``generate_vmap_rule`` would trace their bodies through the ops'
rules, at several times the cost).

Which implementation a call gets (:func:`table`, asked by ``_backend.cpp_ops``):

- only ``vmap`` levels: the ops themselves, batched by their vmap rules (a Function around each would add
  its own cost and nothing else: a gradient outside vmap is recorded by the ops' autograd kernels on the
  unbatched tensors);
- ``vmap`` and reverse-mode levels (``grad``, ``vjp``, ``jacrev``, and any nesting of them): every op
  through its Function;
- one forward-mode level (``jvp``, ``jacfwd``, ``hessian``, a dual level), with any vmap and reverse-mode
  levels: exp, log and the element ops with a jvp op (``jets``: the Jacobians, adjoints, products, inverses,
  actions, the quaternion and 6D maps, the chordal distance) through their Functions; the others (minus, the
  angles, project, the symmetric-matrix map) through their Python references;
- two forward-mode levels or more (``jacfwd(jacfwd(f))``, nested dual levels), or a ``functionalize``
  level: None, the Python backend.
"""

from __future__ import annotations

from typing import Callable, Dict, Optional

import torch
from torch._C._functorch import TransformType
from torch._functorch.pyfunctorch import retrieve_all_functorch_interpreters
from torch.autograd import forward_ad as _forward_ad

from . import _elementwise, _group
from ._common import Tensor, _Saved

_TABLES: Dict[str, Dict[str, Callable]] = {"reverse": {}, "forward": {}, "vmap": {}}
_REVERSE_KINDS = (TransformType.Grad, TransformType.Vmap)
_GROUP_KINDS = ("exp", "log", "exp_backward", "log_backward", "exp_backward_vjp", "log_backward_vjp", "exp_jvp",
                "log_jvp")  # every op of a group


def _forward_levels() -> Optional[int]:
    """How many forward-mode levels are active: jvp transforms, else dual levels (a jvp transform enters the
    one dual level torch has and nests its own levels inside it); None under a transform that is none of
    vmap, grad and jvp."""
    jvps = 0
    for interpreter in retrieve_all_functorch_interpreters():
        kind = interpreter.key()
        if kind == TransformType.Jvp:
            jvps += 1
        elif kind not in _REVERSE_KINDS:
            return None
    return jvps or _forward_ad._current_level + 1


def table() -> Optional[Dict[str, Callable]]:
    """The ops the public functions call under the active transforms (the module docstring), by name."""
    levels = _forward_levels()
    if levels is None or levels > 1:
        return None
    if not levels and all(i.key() == TransformType.Vmap for i in retrieve_all_functorch_interpreters()):
        return _TABLES["vmap"]
    return _TABLES["forward" if levels else "reverse"]


def _in_forward_mode() -> bool:
    return _forward_ad._current_level >= 0 or any(
        i.key() == TransformType.Jvp for i in retrieve_all_functorch_interpreters())


def _function(name: str, forward: Callable, backward: Callable, jvp: Optional[Callable] = None,
              save_output: bool = False, own_vmap: bool = True) -> Callable:
    """A Function's ``apply``: ``forward(*inputs)``; ``backward(grad, *saved)`` and ``jvp(*saved, *tangents)``
    on the saved inputs (and the output, with ``save_output``). Its vmap rule is the ops' (:func:`_batch_rule`:
    the vmapped dims first, one call on the batch); with ``own_vmap=False``, functorch's generated rule, which
    traces ``forward`` through the op's own vmap rule at ~0.4–0.6 ms more a call at 10⁵ here (the log_jvp ops'
    rule gains from seeing which inputs are not vmapped)."""

    def setup_context(ctx, inputs, output):
        saved = tuple(inputs) + ((output,) if save_output else ())
        ctx.save_for_backward(*saved)
        if jvp is not None:
            ctx.save_for_forward(*saved)

    attrs = dict(
        forward=staticmethod(forward),
        setup_context=staticmethod(setup_context),
        backward=staticmethod(lambda ctx, grad: backward(grad, *ctx.saved_tensors)),
        __module__="torchlie",
    )
    if jvp is not None:
        attrs["jvp"] = staticmethod(lambda ctx, *tangents: jvp(*ctx.saved_tensors, *tangents))
    fn = type(name, (torch.autograd.Function,), attrs)
    if own_vmap:  # the ops' rule around the Function (functorch skips a rule when nothing is vmapped)
        fn.vmap = staticmethod(_batch_rule(fn.apply))
    else:
        fn.generate_vmap_rule = True
    return fn.apply


def _backward_function(name: str, backward_op: Callable, vjp_op: Callable) -> Callable:
    """The backward op as a Function, whose own backward is the ``_backward_vjp`` op."""
    return _function(name, backward_op, lambda grad_out, *saved: vjp_op(grad_out, *saved))


def _group_functions(g, ops) -> None:
    name, maps = g.name, g.maps
    op = {kind: getattr(ops, f"{name}_{kind}").default for kind in _GROUP_KINDS}
    exp_bwd = _backward_function(f"{name}_exp_backward", op["exp_backward"], op["exp_backward_vjp"])
    log_bwd = _backward_function(f"{name}_log_backward", op["log_backward"], op["log_backward_vjp"])
    # the jvp ops as Functions whose backward (reverse over forward) is the Python reference's
    refs = maps.references()
    exp_jvp = _function(f"{name}_exp_jvp", op["exp_jvp"], reference_vjp(refs["exp_jvp"]))
    log_jvp = _function(f"{name}_log_jvp", op["log_jvp"], reference_vjp(refs["log_jvp"]), own_vmap=False)

    def exp_backward(grad, x, X):  # under forward mode the formula on the saved X (the reference recomputes it)
        return maps.exp_backward(_Saved((x, X)), grad) if _in_forward_mode() else exp_bwd(grad, x)

    def log_backward(grad, X, xi):
        return refs["log_backward"](grad, X, xi) if _in_forward_mode() else log_bwd(grad, X, xi)

    exp = _function(f"{name}_exp", op["exp"], exp_backward, lambda x, X, t: exp_jvp(x, t), save_output=True)
    log = _function(f"{name}_log", op["log"], log_backward, log_jvp, save_output=True)
    for key, fn in ((f"{name}_exp", exp), (f"{name}_log", log)):
        _TABLES["reverse"][key] = _TABLES["forward"][key] = fn
    _TABLES["vmap"][f"{name}_exp"], _TABLES["vmap"][f"{name}_log"] = op["exp"], op["log"]


def _element_functions(e, ops) -> None:
    op, bwd_op = getattr(ops, e.name).default, getattr(ops, f"{e.name}_backward").default
    bwd = _backward_function(f"{e.name}_backward", bwd_op, getattr(ops, f"{e.name}_backward_vjp").default)

    def backward(grad, *inputs):
        grads = e.split(e.backward_reference(grad, *inputs) if _in_forward_mode() else bwd(grad, *inputs))
        return grads[0] if len(grads) == 1 else grads

    jvp = None
    if e.jets:  # the tangents in the jvp op's layout (an input without one: zeros)
        jvp_op = _function(f"{e.name}_jvp", getattr(ops, f"{e.name}_jvp").default, reference_vjp(e.jvp_reference))
        n = len(e.args)

        def jvp(*saved_and_tangents):
            inputs, tangents = saved_and_tangents[:n], saved_and_tangents[n:]
            tangents = [torch.zeros_like(x) if t is None else t for x, t in zip(inputs, tangents)]
            return jvp_op(*inputs, e.join(tuple(tangents)))

    fn = _function(e.name, op, backward, jvp)
    _TABLES["reverse"][e.name], _TABLES["forward"][e.name] = fn, fn if e.jets else e.forward
    if e.loss:
        def reduce(X, Y, mean, fn=fn):
            per = fn(X, Y)
            return per.mean() if mean else per.sum()

        _TABLES["reverse"][e.name + "_reduce"] = reduce
        _TABLES["forward"][e.name + "_reduce"] = reduce if e.jets else e.reduce_reference
    _TABLES["vmap"][e.name] = op
    if e.loss:
        _TABLES["vmap"][e.name + "_reduce"] = getattr(ops, e.name + "_reduce").default


# --------------------------------------------------------------------------------------------------
# vmap rules and the jvp ops' reverse-mode derivatives
# --------------------------------------------------------------------------------------------------
def _front(a, dim: Optional[int], n: int):
    """A vmap rule's argument with the vmapped dim (of size n) first: moved there, or expanded to it where the
    argument is not vmapped (a view); not a tensor: as it is."""
    if not isinstance(a, torch.Tensor):
        return a
    return a.movedim(dim, 0) if dim is not None else a.expand((n,) + a.shape)


def _batch_rule(op: Callable) -> Callable:
    """The vmap rule of an op whose tensor inputs share one batch shape: the vmapped dim first."""

    def rule(info, in_dims, *args):
        out = op(*(_front(a, d, info.batch_size) for a, d in zip(args, in_dims)))
        return out, (tuple(0 for _ in out) if isinstance(out, tuple) else 0)

    return rule


def _basis(dof: int, like: Tensor) -> Tensor:
    """``(dof, *like.shape)``: the k-th unit vector along the last dim, for every element of ``like``."""
    e = torch.eye(dof, dtype=like.dtype, device=like.device)
    return e.reshape((dof,) + (1,) * (like.dim() - 1) + (dof,)).expand((dof,) + like.shape)


# jacfwd of log vmaps log_jvp over the n² tangent directions with X and ξ shared, and the kernel runs log_backward
# dof times per call (csrc/group_ops.h: LogJvpOp). Where the directions outnumber the dof, the rule forms each
# element's rows of J once (dof calls of log_backward along the unit cotangents) and contracts every direction with
# them. (The same for exp_backward under jacrev, through exp_jvp, measured no faster: the batched matrix products of
# the contraction cost what the saved backward passes did.)
def _log_jvp_rule(g, op, generic: Callable) -> Callable:
    rows = g.read_entries // g.n  # the rows of X that log reads (not the constant last row of SE(n), Sim(3))

    def rule(info, in_dims, X, xi, dX):
        if in_dims[0] is not None or in_dims[1] is not None or info.batch_size <= g.dof:
            return generic(info, in_dims, X, xi, dX)
        J = op["log_backward"](_basis(g.dof, xi), X.expand((g.dof,) + X.shape), xi.expand((g.dof,) + xi.shape))
        dX = dX.movedim(in_dims[2], 0)
        return torch.einsum("b...ij,k...ij->b...k", dX[..., :rows, :], J[..., :rows, :]), 0

    return rule


def _reduce_rule(op: Callable) -> Callable:
    """The vmap rule of a loss's ``<name>_reduce``: the element op, then the mean or sum per vmapped entry."""

    def rule(info, in_dims, X, Y, mean):
        n = info.batch_size
        per = op(_front(X, in_dims[0], n), _front(Y, in_dims[1], n)).reshape(n, -1)
        return (per.mean(1) if mean else per.sum(1)), 0

    return rule


def reference_vjp(reference: Callable) -> Callable:
    """``vjp(grad, *inputs)``: the vector-Jacobian product of a Python reference (the ``_backward_vjp`` ops, the
    jvp ops' backward).

    ``torch.func.vjp`` takes the partial derivatives with respect to the op's own inputs only (autograd on the
    inputs would also run through the graph that made them, counting those paths twice); the result is made
    of differentiable ops, so every higher order works too.
    """

    def vjp(grad, *inputs):
        # dense inputs: a Function's vmap rule expands an unvmapped input (a view with overlapping entries), and
        # the forward-mode references (jvp_reference) cannot make such a tensor dual
        inputs = tuple(a.contiguous() if isinstance(a, Tensor) else a for a in inputs)
        _, pullback = torch.func.vjp(reference, *inputs)
        return pullback(grad)

    return vjp


def _register_jvp_autograd(name: str, reference: Callable) -> None:
    """The jvp op's backward from the Python reference, for a direct call of the op (the public functions call
    it through a Function: torch.func cannot run this registration's Function inside a vmap rule)."""
    vjp = reference_vjp(reference)

    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(*inputs)

    def backward(ctx, grad):
        return vjp(grad, *ctx.saved_tensors)

    torch.library.register_autograd(f"torchlie::{name}", backward, setup_context=setup_context)


def register() -> None:
    """Called once the ``torchlie::`` ops exist (torchlie/_cpp.py): the vmap rules of the group and element
    ops, the autograd of the jvp ops, and the tables of Functions."""
    ops = torch.ops.torchlie
    for g in _group.GROUPS.values():
        if not g.cpp:
            continue
        op = {kind: getattr(ops, f"{g.name}_{kind}").default for kind in _GROUP_KINDS}
        rules = {kind: _batch_rule(fn) for kind, fn in op.items()}
        rules["log_jvp"] = _log_jvp_rule(g, op, rules["log_jvp"])
        for kind, rule in rules.items():
            torch.library.register_vmap(f"torchlie::{g.name}_{kind}", rule)
        refs = g.maps.references()
        for kind in ("exp_jvp", "log_jvp"):
            _register_jvp_autograd(f"{g.name}_{kind}", refs[kind])
        _group_functions(g, ops)
    for e in _elementwise.ELEMENT_OPS.values():
        for kind in ("", "_backward", "_backward_vjp") + (("_jvp",) if e.jets else ()):
            op = getattr(ops, e.name + kind).default
            torch.library.register_vmap(f"torchlie::{e.name}{kind}", _batch_rule(op))
        if e.jets:
            _register_jvp_autograd(f"{e.name}_jvp", e.jvp_reference)
        if e.loss:
            torch.library.register_vmap(f"torchlie::{e.name}_reduce", _reduce_rule(getattr(ops, e.name).default))
            torch.library.register_vmap(f"torchlie::{e.name}_backward_first",
                                        _batch_rule(getattr(ops, e.name + "_backward_first").default))
        _element_functions(e, ops)
