"""Element ops: per-batch-element maps outside the group table that have C++ kernels (csrc/rotation.h,
csrc/group_ops.h).

An :class:`ElementOp` is a map of a fixed number of inputs, each with a fixed trailing shape and one batch
shape, to an output with a fixed trailing shape: the rotation angle, the 6D and quaternion maps, the chordal
distance, the group products, actions and Jacobians. Its Python reference (``forward``, differentiable torch
code or a Function with a closed-form backward) is what the Python backend runs; the C++ backend runs the op
``torchlie::<name>``, whose backward is the op ``<name>_backward`` (the gradients of every input: for two,
stacked along a new dim before the trailing ones when they have one trailing shape, else flattened and
concatenated) and whose double backward is ``<name>_backward_vjp``, taken from the Python reference
(``torchlie/_cpp.py`` registers them, as for exp and log). A loss (two inputs, one value per element) also has
``<name>_reduce(X, Y, mean)``, its mean or sum over the batch in one op: at batch 256 ``Tensor.mean`` and its
backward node cost as much as the loss itself. A loss is symmetric in its inputs (f(X, Y) = f(Y, X)), and has
``<name>_backward_first(grad, X, Y)``, the gradient of X alone (of Y: the same op with X and Y swapped), which
the reduction's backward calls where only one input needs a gradient (a prediction against a fixed target): it
writes half of what the stacked ``<name>_backward`` writes; and ``<name>_reduce_and_grad(X, Y, mean)``, the
reduction and X's gradient for a unit cotangent in one pass over the inputs, which the reduction's forward calls
where an input requires grad, so that its backward only scales that gradient (``<name>_reduce_and_grads``: the
same with both inputs' gradients, where both do). An op whose forward formula differentiates as its
reference (``jets``) also has ``<name>_jvp``, its forward-mode derivative (torch.func, forward-mode AD:
``torchlie/_transforms.py``).

Calling an op dispatches like the group maps (``torchlie/_backend.py``: ``cpp_ops``): the C++ op eagerly and
under torch.compile with the C++ backend, the Python reference under the Python backend; under torch.func
transforms and forward-mode AD, ``torchlie/_transforms.py`` says which. The inputs must already share one batch shape, dtype and device (the public functions
check and broadcast them).
"""

from __future__ import annotations

import math
from typing import Callable, Dict, Tuple

import torch

from . import _backend
from ._common import Tensor

_cpp_ops = _backend.cpp_ops


class ElementOp:
    """``name``: the op's name (``torchlie::<name>``); ``args``: the inputs' names; ``shapes``: their trailing
    shapes; ``out_shape``: the output's trailing shape; ``forward``: the Python reference; ``loss``: a loss
    symmetric in its two inputs (``<name>_reduce``, ``<name>_backward_first``); ``jets``: whether the op has a
    forward-mode kernel ``<name>_jvp(*inputs, tangent)``, its C++ forward evaluated on jets (csrc/jet.h: JvpOp),
    which is right where the reference's forward derivative is the derivative of the formula itself (not for log,
    whose derivative is projected onto the group)."""

    def __init__(self, name: str, args: Tuple[str, ...], shapes: Tuple[Tuple[int, ...], ...],
                 out_shape: Tuple[int, ...], forward: Callable[..., Tensor], loss: bool = False,
                 jets: bool = False):
        if len(args) not in (1, 2) or len(shapes) != len(args):
            raise ValueError(f"torchlie: element op {name} must have one or two inputs with a shape each")
        if loss and (len(args) != 2 or out_shape != () or shapes[0] != shapes[1]):
            raise ValueError(f"torchlie: element op {name}: a loss has two symmetric inputs of one shape and one "
                             "value per element")
        self.name, self.args, self.shapes, self.out_shape, self.forward = name, args, shapes, out_shape, forward
        self.loss, self.jets = loss, jets
        self.kinds = (KINDS + (LOSS_KINDS if loss else ()) + (VALUE_KINDS if self.scalar else ())
                      + (("_jvp",) if jets else ()))
        if name in ELEMENT_OPS:
            raise RuntimeError(f"torchlie: element op {name} defined twice")
        ELEMENT_OPS[name] = self

    @property
    def scalar(self) -> bool:
        """Whether the op has one input and one value per element (``<name>_value_and_grad``)."""
        return len(self.args) == 1 and self.out_shape == ()

    @property
    def stacked(self) -> bool:
        """Whether the backward op stacks two gradients of one trailing shape (else it concatenates them flat)."""
        return len(self.args) == 2 and self.shapes[0] == self.shapes[1]

    @property
    def grad_shape(self) -> Tuple[int, ...]:
        """The trailing shape of the backward op's output: the input's; for two inputs (2, *shape) when they have
        one trailing shape, else (K0 + K1,), both gradients flattened and concatenated."""
        if len(self.args) == 1:
            return self.shapes[0]
        if self.stacked:
            return (2,) + self.shapes[0]
        return (sum(math.prod(s) for s in self.shapes),)

    def split(self, grads: Tensor) -> Tuple[Tensor, ...]:
        """The backward op's output as the gradients of the inputs (the inverse of :meth:`join`)."""
        if len(self.args) == 1:
            return (grads,)
        if self.stacked:
            return tuple(grads.unbind(-len(self.shapes[0]) - 1))
        k0 = math.prod(self.shapes[0])
        return grads[..., :k0].unflatten(-1, self.shapes[0]), grads[..., k0:].unflatten(-1, self.shapes[1])

    def join(self, grads: Tuple[Tensor, ...]) -> Tensor:
        """The gradients of the inputs in the backward op's layout."""
        if len(grads) == 1:
            return grads[0]
        if self.stacked:
            return torch.stack(grads, -len(self.shapes[0]) - 1)
        return torch.cat([g.flatten(g.dim() - len(s)) for g, s in zip(grads, self.shapes)], -1)

    def schema(self, kind: str) -> str:
        """The schema of the op (``kind`` ""), of its backward ("_backward") or of that one's vjp."""
        inputs = ", ".join(f"Tensor {a}" for a in self.args)
        if kind == "":
            return f"({inputs}) -> Tensor"
        if kind in ("_backward", "_backward_first"):
            return f"(Tensor grad, {inputs}) -> Tensor"
        if kind == "_reduce":
            return f"({inputs}, bool mean) -> Tensor"
        if kind == "_reduce_and_grad":
            return f"({inputs}, bool mean) -> (Tensor, Tensor)"
        if kind == "_reduce_and_grads":
            return f"({inputs}, bool mean) -> (Tensor, Tensor, Tensor)"
        if kind == "_value_and_grad":
            return f"({inputs}) -> (Tensor, Tensor)"
        if kind == "_jvp":
            return f"({inputs}, Tensor tangent) -> Tensor"
        outs = ", ".join(["Tensor"] * (len(self.args) + 1))
        return f"(Tensor grad_out, Tensor grad, {inputs}) -> ({outs})"

    def reduce_reference(self, *args) -> Tensor:
        """The reduce op from the Python reference: the mean (``mean`` True) or the sum over the batch."""
        *inputs, mean = args
        out = self.forward(*inputs)
        return out.mean() if mean else out.sum()

    def backward_reference(self, grad: Tensor, *inputs: Tensor) -> Tensor:
        """The backward op from the Python reference: the vector-Jacobian product, stacked for two inputs."""
        _, pullback = torch.func.vjp(self.forward, *inputs)
        return self.join(pullback(grad))

    def backward_first_reference(self, grad: Tensor, X: Tensor, Y: Tensor) -> Tensor:
        """A loss's ``<name>_backward_first`` from the Python reference: the vector-Jacobian product for X alone."""
        _, pullback = torch.func.vjp(lambda X: self.forward(X, Y), X)
        return pullback(grad)[0]

    def per_element(self, g: Tensor, X: Tensor, mean: bool) -> Tensor:
        """The cotangent of each element's value from a loss's cotangent ``g``: g / N for the mean, g for the sum,
        expanded to X's batch shape (an empty batch: a gradient expanded to nothing; csrc/ops.cpp: per_element)."""
        batch = X.shape[:X.dim() - len(self.shapes[0])]
        return (g / batch.numel() if mean else g).expand(batch)

    def unit_cotangent(self, X: Tensor, mean: bool) -> Tensor:
        """:meth:`per_element` of a unit cotangent (the C++ ops' ``unit_cotangent``, csrc/launch.cpp)."""
        return self.per_element(torch.ones((), dtype=X.dtype, device=X.device), X, mean)

    def reduce_and_grad_reference(self, X: Tensor, Y: Tensor, mean: bool) -> Tuple[Tensor, Tensor]:
        """A loss's ``<name>_reduce_and_grad`` from the Python reference: the reduction and the gradient of X for a
        unit cotangent of it."""
        return self.reduce_reference(X, Y, mean), self.backward_first_reference(self.unit_cotangent(X, mean), X, Y)

    def reduce_and_grads_reference(self, X: Tensor, Y: Tensor, mean: bool) -> Tuple[Tensor, Tensor, Tensor]:
        """A loss's ``<name>_reduce_and_grads`` from the Python reference: the reduction and the gradients of X and Y
        for a unit cotangent of it."""
        grads = self.split(self.backward_reference(self.unit_cotangent(X, mean), X, Y))
        return (self.reduce_reference(X, Y, mean),) + grads

    def value_and_grad_reference(self, X: Tensor) -> Tuple[Tensor, Tensor]:
        """A scalar op's ``<name>_value_and_grad`` from the Python reference: the values, and the gradient of each
        element's value (the backward for a cotangent of ones)."""
        return self.forward(X), self.backward_reference(self.unit_cotangent(X, False), X)

    def jvp_reference(self, *args: Tensor) -> Tensor:
        """The jvp op from the Python reference: the output's tangent, the inputs' tangents in one (the backward
        op's layout, :meth:`join`) after the inputs."""
        *inputs, tangent = args
        return torch.func.jvp(self.forward, tuple(inputs), self.split(tangent))[1]

    def __call__(self, *inputs: Tensor) -> Tensor:
        ops = _cpp_ops(inputs[0])
        if ops is None:
            return self.forward(*inputs)
        return ops[self.name](*inputs)

    def reduced(self, X: Tensor, Y: Tensor, mean: bool) -> Tensor:
        """A loss's mean (or sum) over the batch: one op (the C++ op ``<name>_reduce``: one graph node, the
        reduction inside it) or the Python reference's."""
        ops = _cpp_ops(X)
        if ops is None:
            return self.reduce_reference(X, Y, mean)
        return ops[self.name + "_reduce"](X, Y, mean)


ELEMENT_OPS: Dict[str, ElementOp] = {}  # by name, in definition order (csrc/constants.h lists them)
KINDS = ("", "_backward", "_backward_vjp")  # the three ops of each element op
LOSS_KINDS = ("_reduce", "_backward_first", "_reduce_and_grad", "_reduce_and_grads")  # and those of a loss
VALUE_KINDS = ("_value_and_grad",)  # and that of an op of one input and one value per element
