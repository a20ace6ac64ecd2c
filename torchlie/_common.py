"""Shared numerics of every group module: thresholds, series coefficients, checks, Function factories.

Nothing here is public. The group modules (``so2``, ``so3``, ``se2``, ``se3``, ``sim3``) write their maths
with these pieces, and the group base (``_group.py``) its validation and derived operations:

* :data:`THRESHOLDS`, the single per-dtype table of numerical thresholds;
* :class:`Coefficients`, the NaN-safe coefficient functions of s = θ² (values and d/ds) used by every
  Rodrigues-type formula and every Jacobian (docs/theory.md eq. 4);
* :func:`make_function`, which turns ``forward`` / ``setup_context`` / ``backward`` / ``jvp`` into a
  modern ``torch.autograd.Function`` (and a twin without ``jvp`` for ``torch.compile``);
* :func:`exp_log_functions`, the generic closed-form derivatives of exp and log, written once for every
  group in terms of its right Jacobian (docs/theory.md eqs. 29-32);
* the rule for non-finite input, and input validation (shapes, dtypes, broadcasting, ``set_checks``).
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import torch

Tensor = torch.Tensor

# --------------------------------------------------------------------------------------------------
# The one table of per-dtype thresholds.
#
# small:     s = θ² below which the Taylor branch of every coefficient is used. Both branches are
#            accurate to rounding on either side of it: the Taylor series below are truncated far past
#            the dtype's precision at s = small, and the closed forms lose at most ~60·eps/s there.
# terms:     how many Taylor terms (powers s^0 … s^(terms-1)) are evaluated.
# pi_cos:    the SO(3) log takes the rotation axis from the symmetric part of R when
#            cos θ < pi_cos (θ > 2π/3), where the skew-part formula (docs/theory.md eq. 10) loses accuracy.
# check_atol: default tolerance of ``check``, by the dtype of the input (float16/bfloat16 are computed in
#            float32, but their own rounding, ~1e-3 and ~1e-2, sets what counts as a group element).
# sim3_small, sim3_weight: Sim(3)'s W coefficients use their double series in σ and θ² below
#            ζ = σ² + θ² = sim3_small (for a and a': σ²), keeping the terms θ²ⁿσᵐ with 2n + m ≤ sim3_weight;
#            the terms left out sum to at most 6e-20 (float64) and 8e-11 (float32) there (torchlie/sim3.py).
# euler_lock_ulps: so3.to_euler takes the gimbal-lock branch within this many ulp of 1 (in radians) of
#            the lock: above the rounding noise of an exact lock, small enough that from_euler(to_euler(R))
#            = R to rounding at every angle (torchlie/_euler.py).
# --------------------------------------------------------------------------------------------------
THRESHOLDS: Dict[torch.dtype, Dict[str, float]] = {
    torch.float32: dict(small=1.0, terms=7, pi_cos=-0.5, check_atol=1e-4, sim3_small=1.0, sim3_weight=12,
                        euler_lock_ulps=128),
    torch.float64: dict(small=1.0, terms=11, pi_cos=-0.5, check_atol=1e-9, sim3_small=1.0, sim3_weight=20,
                        euler_lock_ulps=128),
    torch.float16: dict(check_atol=1e-2),
    torch.bfloat16: dict(check_atol=5e-2),
}


# --------------------------------------------------------------------------------------------------
# Constants for torch.compile. Under torch.compile(dynamic=True) Dynamo turns every float read from a
# module-level table into a symbolic graph input (and fails to lift it into nested Functions); a function
# marked the way torch.compiler.assume_constant_result marks it is run at trace time instead and its result
# baked in. That decorator only sets one attribute, but importing it imports torch._dynamo (~1.8 s, most of
# ``import torchlie``), so the attribute is set here directly (tests/test_compile.py checks that it is what
# the decorator sets).
# --------------------------------------------------------------------------------------------------
def constant_result(fn: Callable) -> Callable:
    """Decorator: what ``torch.compiler.assume_constant_result`` does, without importing torch._dynamo."""
    fn._dynamo_marked_constant = True
    return fn


@constant_result
def threshold(dtype: torch.dtype, key: str) -> float:
    return THRESHOLDS[dtype][key]


@constant_result
def traced_under_autodiff() -> bool:
    """Under torch.compile, when a function is traced: whether a torch.func transform that differentiates (``grad``,
    ``vjp``, ``jacrev``, ``jacfwd``, ``jvp``, ``hessian``; ``vmap`` alone does not) or a forward-mode AD level
    (``torch.autograd.forward_ad.dual_level``) is active. Traced there, the C++ ops and the Python Functions would
    be differentiated through what Dynamo sees of them, not through their derivative rules, and give wrong or no
    derivatives, so the traced paths refuse (:data:`AUTODIFF_UNDER_COMPILE`)."""
    from torch._C._functorch import TransformType
    from torch._functorch.pyfunctorch import retrieve_all_functorch_interpreters

    if torch.autograd.forward_ad._current_level >= 0:
        return True
    return any(i.key() in (TransformType.Grad, TransformType.Jvp) for i in retrieve_all_functorch_interpreters())


AUTODIFF_UNDER_COMPILE = (
    "torchlie: a torch.func transform that differentiates (grad, vjp, jacrev, jacfwd, jvp, hessian) or a forward-mode "
    "AD level inside torch.compile is not supported, since the derivative rules of torchlie's ops cannot be traced "
    "there; without fullgraph=True the transform runs eagerly. Apply the transform outside the compiled function, or "
    "differentiate with torch.autograd (vmap alone compiles).")
"""What the traced paths raise (NotImplementedError) where :func:`traced_under_autodiff`: the ops'
``_backend.traced_ops``, ``_group.try_direct`` and the Functions' twins (here and in linalg). Dynamo meets the raise
while tracing: with ``fullgraph=True`` its error carries this message; without, it runs the transform eagerly, where
torchlie takes its eager transform path (``torchlie/_transforms.py``). Each site reads the one constant-result
function (a guard on every call of the compiled function) and this text only where it raises."""


def refuse_traced_autodiff() -> None:
    """Raise NotImplementedError (:data:`AUTODIFF_UNDER_COMPILE`) where Dynamo traces: called by the traced paths
    inside a differentiating transform (:func:`traced_under_autodiff`) and only there, so that the common path reads
    neither this function nor Dynamo's flag. Under a non-strict torch.export (torch.compiler.is_compiling without
    Dynamo) the paths run as they did before the refusal."""
    if torch.compiler.is_dynamo_compiling():
        raise NotImplementedError(AUTODIFF_UNDER_COMPILE)


# --------------------------------------------------------------------------------------------------
# Coefficient functions of s = θ² (θ ≥ 0), each with its Taylor series and its closed form
# (docs/theory.md eq. 4):
#
#   A = sin θ / θ                      B = (1 - cos θ) / θ²           C = (θ - sin θ) / θ³
#   D = (1 - (θ/2) cot(θ/2)) / θ²      E = (θ² + 2 cos θ - 2) / (2θ⁴)  F = (2θ - 3 sin θ + θ cos θ) / (2θ⁵)
#
# A, B give Rodrigues (eq. 8); B, C the right Jacobian of SO(3) (eq. 12); D its inverse (eq. 13);
# C, E, F the Q block of the SE(3) Jacobian (eq. 22). D is finite for θ < 2π, so at θ = π, where the SO(3)
# log ends.
# --------------------------------------------------------------------------------------------------
_BERNOULLI_2N = [  # |B_{2n}|, n = 1 … 13
    Fraction(1, 6), Fraction(1, 30), Fraction(1, 42), Fraction(1, 30), Fraction(5, 66),
    Fraction(691, 2730), Fraction(7, 6), Fraction(3617, 510), Fraction(43867, 798),
    Fraction(174611, 330), Fraction(854513, 138), Fraction(236364091, 2730), Fraction(8553103, 6),
]

_MAX_TERMS = 13
_TAYLOR: Dict[str, Tuple[float, ...]] = {
    "A": tuple(float(Fraction((-1) ** k, math.factorial(2 * k + 1))) for k in range(_MAX_TERMS)),
    "B": tuple(float(Fraction((-1) ** k, math.factorial(2 * k + 2))) for k in range(_MAX_TERMS)),
    "C": tuple(float(Fraction((-1) ** k, math.factorial(2 * k + 3))) for k in range(_MAX_TERMS)),
    "D": tuple(float(_BERNOULLI_2N[k] / math.factorial(2 * k + 2)) for k in range(_MAX_TERMS)),
    "E": tuple(float(Fraction((-1) ** k, math.factorial(2 * k + 4))) for k in range(_MAX_TERMS)),
    "F": tuple(float(Fraction((-1) ** k * (k + 1), math.factorial(2 * k + 5))) for k in range(_MAX_TERMS)),
}


@constant_result
def _taylor(key: str, terms: int, derivative: bool) -> Tuple[float, ...]:
    c = _TAYLOR[key][:terms]
    return tuple(k * ck for k, ck in enumerate(c))[1:] if derivative else c


def _horner(s: Tensor, c: Sequence[float]) -> Tensor:
    if len(c) == 1:
        return torch.full_like(s, c[0])
    out = s * c[-1] + c[-2]
    for ck in reversed(c[:-2]):
        out = out * s + ck
    return out


class _ClosedForms:
    """The closed forms at s (≥ the threshold), each computed once: they share their trigonometry."""

    def __init__(self, s: Tensor):
        self.s = s
        self.theta = torch.sqrt(s)
        self.memo: Dict[str, Tensor] = {}

    def __getitem__(self, key: str) -> Tensor:
        if key not in self.memo:
            self.memo[key] = getattr(self, "_" + key)()
        return self.memo[key]

    # trigonometry
    def _sin(self):
        return torch.sin(self.theta)

    def _sin_half(self):  # sin(θ/2)
        return torch.sin(0.5 * self.theta)

    def _cos_half(self):  # cos(θ/2)
        return torch.cos(0.5 * self.theta)

    # values
    def _A(self):
        return self["sin"] / self.theta

    def _B(self):  # 2 sin²(θ/2)/θ²: no cancellation, unlike (1 - cos θ)/θ²
        r = self["sin_half"] / self.theta
        return 2.0 * r * r

    def _C(self):
        return (1.0 - self["A"]) / self.s

    def _D(self):
        return (1.0 - 0.5 * self.theta * self["cos_half"] / self["sin_half"]) / self.s

    def _E(self):
        return (0.5 - self["B"]) / self.s

    def _F(self):
        return (3.0 * self["C"] - self["B"]) / (2.0 * self.s)

    # derivatives d/ds
    def _dA(self):
        return 0.5 * (self["C"] - self["B"])

    def _dB(self):
        return (self["A"] - 2.0 * self["B"]) / (2.0 * self.s)

    def _dC(self):
        return (self["B"] - 3.0 * self["C"]) / (2.0 * self.s)

    def _dD(self):
        t, sh = self.theta, self["sin_half"]
        return (0.25 * t * self["cos_half"] / sh - 1.0 + self.s / (8.0 * sh * sh)) / (self.s * self.s)

    def _dE(self):
        return (-self["dB"] - self["E"]) / self.s

    def _dF(self):
        return (0.5 * (3.0 * self["dC"] - self["dB"]) - self["F"]) / self.s


class Coefficients:
    """The coefficient functions of ``s = θ²`` (docs/theory.md eq. 4), NaN-safe in value and in every
    derivative, each computed when first read: ``k = Coefficients(s)``, then ``k.A`` … ``k.F`` (values) and
    ``k.dA`` … ``k.dF`` (their derivatives with respect to s), each shaped like ``s``. The closed forms share
    their trigonometry (sin θ, sin θ/2, cos θ/2 are computed once per object).
    """

    def __init__(self, s: Tensor):
        small_s = threshold(s.dtype, "small")
        self._s = s
        self._terms = int(threshold(s.dtype, "terms"))
        # the branch: lerp(closed, series, w) with w = 1 below the threshold, else 0, selects exactly where both
        # are finite (and several times faster than torch.where here). "Safe where" (docs/theory.md eq. 5): each
        # branch is evaluated where it is finite, the closed forms at s + 2·small below the threshold and the
        # series at min(s, small), so the discarded branch carries no NaN/Inf into the value or the gradient.
        self._small = (s < small_s).to(s.dtype)
        self._closed = _ClosedForms(torch.add(s, self._small, alpha=2.0 * small_s))
        self._series_s = s.clamp_max(small_s)
        self._memo: Dict[str, Tensor] = {}

    def _get(self, key: str, derivative: bool) -> Tensor:
        name = "d" + key if derivative else key
        if name not in self._memo:
            series = _horner(self._series_s, _taylor(key, self._terms, derivative))
            self._memo[name] = torch.lerp(self._closed[name], series, self._small)
        return self._memo[name]

    A = property(lambda self: self._get("A", False), doc="sin θ / θ")
    B = property(lambda self: self._get("B", False), doc="(1 − cos θ) / θ²")
    C = property(lambda self: self._get("C", False), doc="(θ − sin θ) / θ³")
    D = property(lambda self: self._get("D", False), doc="(1 − (θ/2) cot(θ/2)) / θ²")
    E = property(lambda self: self._get("E", False), doc="(θ² + 2 cos θ − 2) / (2θ⁴)")
    F = property(lambda self: self._get("F", False), doc="(2θ − 3 sin θ + θ cos θ) / (2θ⁵)")
    dA = property(lambda self: self._get("A", True), doc="dA/ds")
    dB = property(lambda self: self._get("B", True), doc="dB/ds")
    dC = property(lambda self: self._get("C", True), doc="dC/ds")
    dD = property(lambda self: self._get("D", True), doc="dD/ds")
    dE = property(lambda self: self._get("E", True), doc="dE/ds")
    dF = property(lambda self: self._get("F", True), doc="dF/ds")


# --------------------------------------------------------------------------------------------------
# Small matrix helpers
# --------------------------------------------------------------------------------------------------
def skew3(v: Tensor) -> Tensor:
    """(..., 3) -> (..., 3, 3), the cross-product matrix (its zeros are x·0: NaN where v is not finite).

    Here and elsewhere the zero is written ``x * 0``, not ``x * 0.0``: the same values, but under torch 2.13's
    forward-mode AD the tangent of ``x * 0.0`` (a float32 x) is a float64 zero, which a later matmul rejects
    ("expected scalar type Float but found Double"; tests/test_func_transforms.py runs jacfwd in float32)."""
    x, y, z = v.unbind(-1)
    o = x * 0
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).unflatten(-1, (3, 3))


def skew3_dual(M: Tensor) -> Tensor:
    """(..., 3, 3) -> (..., 3): ``vee(M - Mᵀ)``, the vector with ⟨M, skew3(v)⟩ = skew3_dual(M)·v."""
    return torch.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], dim=-1
    )


def skew2_dual(M: Tensor) -> Tensor:
    """(..., 2, 2) -> (..., 1): ``M10 - M01``, so ⟨M, θ·[[0, -1], [1, 0]]⟩ = skew2_dual(M)·θ."""
    return (M[..., 1, 0] - M[..., 0, 1]).unsqueeze(-1)


def mv(M: Tensor, v: Tensor) -> Tensor:
    """Batched matrix-vector product ``(..., m, n) @ (..., n) -> (..., m)``."""
    return (M @ v.unsqueeze(-1)).squeeze(-1)


def homogeneous(R: Tensor, t: Tensor) -> Tensor:
    """Assemble ``[[R, t], [0, 1]]`` from ``R (..., n, n)`` and ``t (..., n)``.

    The last row is computed as 0·(first row) + [0, …, 0, 1], so it is NaN where the first row is (the
    rule for non-finite input, README "Non-finite input").
    """
    n = R.shape[-1]
    top = torch.cat([R, t.unsqueeze(-1)], dim=-1)
    bottom = top[..., :1, :] * 0
    bottom = torch.cat([bottom[..., :n], bottom[..., n:] + 1.0], dim=-1)
    return torch.cat([top, bottom], dim=-2)


def rigid_compose(T1: Tensor, T2: Tensor) -> Tensor:
    """[[R1, t1], [0, 1]]·[[R2, t2], [0, 1]] = [[R1R2, R1t2 + t1], [0, 1]] (SE(2) and SE(3))."""
    n = T1.shape[-1] - 1
    R1, t1 = T1[..., :n, :n], T1[..., :n, n]
    return homogeneous(R1 @ T2[..., :n, :n], mv(R1, T2[..., :n, n]) + t1)


def rigid_inverse(T: Tensor) -> Tensor:
    """[[Rᵀ, −Rᵀt], [0, 1]]."""
    n = T.shape[-1] - 1
    Rt = T[..., :n, :n].mT
    return homogeneous(Rt, -mv(Rt, T[..., :n, n]))


def rigid_act(T: Tensor, p: Tensor) -> Tensor:
    """R·p + t."""
    n = T.shape[-1] - 1
    return mv(T[..., :n, :n], p) + T[..., :n, n]


def rotation_check(X: Tensor, tol: float) -> Tensor:
    """XᵀX = I and det X = 1 within ``tol``, per batch element."""
    eye = torch.eye(X.shape[-1], dtype=X.dtype, device=X.device)
    orth = (X.mT @ X - eye).abs().amax((-1, -2)) <= tol
    return orth & ((torch.linalg.det(X) - 1.0).abs() <= tol)


def default_check_atol(dtype: torch.dtype, atol) -> float:
    return threshold(dtype, "check_atol") if atol is None else atol


def rigid_check(X: Tensor, tol: float, block_check: Callable[[Tensor, float], Tensor] = rotation_check) -> Tensor:
    """The n × n block passes ``block_check`` (in SO(n), by default) and the bottom row is [0, …, 0, 1],
    within ``tol``."""
    n = X.shape[-1] - 1
    bottom = torch.zeros(n + 1, dtype=X.dtype, device=X.device)
    bottom[n] = 1.0
    finite = torch.isfinite(X[..., :n, n]).all(-1)  # the block tests already fail on NaN
    return block_check(X[..., :n, :n], tol) & ((X[..., n, :] - bottom).abs().amax(-1) <= tol) & finite


def block_upper(A: Tensor, B: Tensor, D: Tensor) -> Tensor:
    """``[[A, B], [0, D]]`` from square blocks."""
    top = torch.cat([A, B], dim=-1)
    bottom = torch.cat([D * 0, D], dim=-1)  # D·0: NaN where D is
    return torch.cat([top, bottom], dim=-2)


# --------------------------------------------------------------------------------------------------
# Non-finite input (README "Non-finite input"): one rule for every function and both backends. A batch
# element with a NaN or ±Inf in the part of an input a function reads gets NaN in every output entry,
# and NaN in every entry of the gradient with respect to that part; the other elements are untouched
# (bit for bit). x·0 is 0 for a finite x and NaN for NaN or ±Inf, so
#   nonfinite(x) = Σ x·0      (0 or NaN per batch element; its own gradient is 0 even there)
#   poison(x) = x·(1 + nonfinite(x))
# is x where the element is finite (a −0 stays −0) and all-NaN where it is not, in value and in gradient
# (∂poison/∂x = 1 + NaN there: the gradient is NaN because the marker multiplies).
# --------------------------------------------------------------------------------------------------
_TRAILING = {1: (-1,), 2: (-2, -1)}


def sum_last(x: Tensor, keepdim: bool = False) -> Tensor:
    """The sum over the last dim, for a short one (a tangent's, a row's) entry by entry: ``x.sum(-1)`` over a
    dim of 3 takes ~10 ms at 10⁶ float64 elements here, the two adds of its entries ~2 ms. Summed in order."""
    items = x.unbind(-1)
    if not items or len(items) > 8:
        return x.sum(-1, keepdim=keepdim)
    out = items[0]
    for item in items[1:]:
        out = out + item
    return out[..., None] if keepdim else out


def sum_squares(v: Tensor, keepdim: bool = False) -> Tensor:
    """Σ v_i² over the last dim (``(..., n) -> (...)``, or ``(..., 1)`` with ``keepdim``): :func:`sum_last`."""
    return sum_last(v * v, keepdim)


def nonfinite(x: Tensor, dims: int) -> Tensor:
    """0 per batch element whose last ``dims`` dims are finite, NaN where any entry is NaN or ±Inf.

    Shape: x's with the last ``dims`` dims kept as size 1.
    """
    if dims == 1:
        return sum_last(x * 0, keepdim=True)
    return (x * 0).sum(_TRAILING[dims], keepdim=True)


def poison(x: Tensor, dims: int) -> Tensor:
    """``x``, with every entry of a batch element NaN (value and gradient) where any of its last ``dims``
    dims is NaN or ±Inf."""
    return x * (nonfinite(x, dims) + 1.0)


def sum_marker(x: Tensor, dims: int) -> Tensor:
    """(Σ x)·0 over the last ``dims`` dims (kept as size 1): 0 per batch element, NaN where an entry is not
    finite, as :func:`nonfinite`, and also where the sum overflows (entries within a factor (entries per
    element) of the dtype's largest value). One pass less than Σ x·0, whose fresh temporary of x's size is
    most of its cost (34.4 against 5.8 ms at 10⁶ float64 (3, 4) blocks here)."""
    return x.sum(_TRAILING[dims], keepdim=True) * 0


def mark_output(out: Tensor, dims: int) -> Tensor:
    """The rule applied to the output of a product of its inputs (compose, act, inverse): there every entry
    read reaches an output entry through a product or a sum, so an element has a non-finite output entry
    exactly when it has a non-finite input entry, and marking the output (the ops of :func:`poison` once,
    instead of once per input) gives all-NaN values and gradients there. Elsewhere ``out`` itself, bit for
    bit."""
    # sum_marker rather than nonfinite: they differ only where the sum overflows, which is NaN here too
    return out * (1.0 + sum_marker(out, dims))


def rigid_top(T: Tensor) -> Tensor:
    """The top rows ``(..., n, n + 1)`` of a homogeneous ``(..., n + 1, n + 1)`` matrix: the part of an SE(n)
    element that the functions read (the last row [0, …, 0, 1] is never read, except by ``check``)."""
    return T[..., :-1, :]


def poison_rigid(T: Tensor) -> Tensor:
    """:func:`rigid_top` of T, poisoned."""
    return poison(rigid_top(T), 2)


# --------------------------------------------------------------------------------------------------
# autograd.Function factory
# --------------------------------------------------------------------------------------------------
_FUNCTIONS: Dict[str, Tuple[type, type]] = {}  # name -> (the Function, its twin for torch.compile)


def make_function(name: str, forward, setup_context, backward, jvp) -> Callable[..., Tensor]:
    """Build a modern ``torch.autograd.Function`` and return its ``apply``.

    ``forward`` takes no ctx; ``setup_context`` saves what ``backward`` and ``jvp`` need;
    ``generate_vmap_rule = True`` lets ``torch.func.vmap`` batch it. ``backward`` and ``jvp`` are written
    with differentiable torch ops (and other such Functions), so double backward and forward-over-reverse
    work. Dynamo cannot trace a Function with a custom ``jvp``, so under ``torch.compile`` an otherwise
    identical twin without ``jvp`` is applied.
    """
    attrs = dict(
        forward=staticmethod(forward),
        setup_context=staticmethod(setup_context),
        backward=staticmethod(backward),
        generate_vmap_rule=True,
        __module__="torchlie",
    )
    if name in _FUNCTIONS:
        raise RuntimeError(f"torchlie: Function {name} defined twice")
    _FUNCTIONS[name] = (
        type(name, (torch.autograd.Function,), dict(attrs, jvp=staticmethod(jvp))),
        type(name + "Traced", (torch.autograd.Function,), attrs),
    )

    # The classes are looked up in the module-level table, not captured: Dynamo resolves a Function's
    # attributes only when it knows where the class came from, and an ``apply`` reached through another
    # function's closure (a Function used inside another's backward) has no such source.
    def apply(*args):
        if torch.compiler.is_compiling():
            if traced_under_autodiff():
                refuse_traced_autodiff()
            return _FUNCTIONS[name][1].apply(*args)
        return _FUNCTIONS[name][0].apply(*args)

    apply.__name__ = name
    return apply


def save_io(ctx, inputs, output):
    """setup_context that saves the first input and the output."""
    ctx.save_for_backward(inputs[0], output)
    ctx.save_for_forward(inputs[0], output)


def save_input(ctx, inputs, output):
    """setup_context that saves the (one) input."""
    ctx.save_for_backward(inputs[0])
    ctx.save_for_forward(inputs[0])


def exp_log_functions(
    name: str,
    exp_impl: Callable[[Tensor], Tensor],
    log_impl: Callable[[Tensor], Tensor],
    hat: Callable[[Tensor], Tensor],
    dual: Callable[[Tensor], Tensor],
    log_tangent: Callable[[Tensor, Tensor], Tensor],
    log_cotangent: Callable[[Tensor, Tensor], Tensor],
    jac_right: Callable[[Tensor], Tensor],
    jac_right_inv: Callable[[Tensor], Tensor],
    read: Callable[[Tensor], Tensor] = lambda X: X,
    log_marks: bool = False,
    jac_right_transpose_mv: Optional[Callable[[Tensor, Tensor], Tensor]] = None,
    jac_right_inv_transpose_mv: Optional[Callable[[Tensor, Tensor], Tensor]] = None,
    dual_of_transpose_product: Optional[Callable[[Tensor, Tensor], Tensor]] = None,
):
    """The closed-form derivatives of exp and log, written once for every group (docs/theory.md eqs. 29-32).

    Non-finite input (README "Non-finite input"): ``read(X)`` is the part of a group element the log
    reads (all of a rotation, the top rows of a homogeneous matrix). A batch element with a NaN or ±Inf
    there, or in a tangent given to exp, gets NaN in every output entry and in every entry of the
    gradient with respect to what was read, as the C++ kernels do (csrc/lie.h: nonfinite). ``log_marks``:
    ``log_impl`` gives those NaN itself (the marker is then not computed again from ``read(X)``).

    exp:  dX = X·hat(Jr(ξ)·dξ), so the gradient is ξ̄ = Jr(ξ)ᵀ·dual(Xᵀ·Ḡ), where ``dual(M)`` is the
          vector with ⟨M, hat(δ)⟩ = dual(M)·δ for every δ (for SO(3): vee(M − Mᵀ)).
    log:  on the group, dX = X·hat(δ) and dξ = Jr(ξ)⁻¹·δ. ``log_tangent(X, dX)`` reads δ off an
          ambient dX (the orthogonal projection of X⁻¹dX onto the algebra, rotation block only), and
          ``log_cotangent(X, u)`` is its adjoint, so the gradient returned lies in the tangent space of
          the group at X (for X on the group it is the gradient of log(project(X))), and the chain rule is
          exact along every differentiable path on the group.

    ``jac_right_transpose_mv(xi, v)`` and ``jac_right_inv_transpose_mv(xi, v)``, where a group gives them, are
    Jr(ξ)ᵀ·v and Jr(ξ)⁻ᵀ·v without forming the matrix (a few products of the tangent's size per element
    instead of a dof × dof matrix); by default the matrix is formed and multiplied. Likewise
    ``dual_of_transpose_product(X, G)`` = dual(Xᵀ·G), by default with the matrix product.
    """
    if dual_of_transpose_product is None:
        def dual_of_transpose_product(X, G):
            return dual(X.mT @ G)
    if jac_right_transpose_mv is None:
        def jac_right_transpose_mv(xi, v):
            return mv(jac_right(xi).mT, v)
    if jac_right_inv_transpose_mv is None:
        def jac_right_inv_transpose_mv(xi, v):
            return mv(jac_right_inv(xi).mT, v)

    # the marker multiplies (x·1 keeps a −0, which x + 0 would turn into +0: atan2 tells them apart at π)
    def exp_forward(xi):
        return exp_impl(xi * (1.0 + nonfinite(xi, 1)))

    # log marks its output, not its input: a pass over the tangent instead of one over the matrix, and the
    # same values (an element with a non-finite entry read is all NaN either way; the others are untouched).
    # The marker is sum_marker of the entries read, as mark_output's: it differs from nonfinite only where their
    # sum overflows (entries within a factor 12 of the dtype's largest value, far from the group)
    def log_forward(X):
        if log_marks:
            return log_impl(X)
        return log_impl(X) * (1.0 + sum_marker(read(X), 2)[..., 0])

    def exp_backward(ctx, grad):
        xi, X = ctx.saved_tensors
        return jac_right_transpose_mv(xi, dual_of_transpose_product(X, grad)) * (1.0 + nonfinite(xi, 1))

    def exp_jvp(ctx, dxi):
        xi, X = ctx.saved_tensors
        return X @ hat(mv(jac_right(xi), dxi))

    def log_backward(ctx, grad):
        X, xi = ctx.saved_tensors
        # ξ is all NaN exactly where X had a non-finite entry read (log's rule): its marker is X's, and cheaper
        return log_cotangent(X, jac_right_inv_transpose_mv(xi, grad) * (1.0 + nonfinite(xi, 1)))

    def log_jvp(ctx, dX):
        X, xi = ctx.saved_tensors
        return mv(jac_right_inv(xi), log_tangent(X, dX))

    return ExpLog(
        exp=make_function(name + "Exp", exp_forward, save_io, exp_backward, exp_jvp),
        log=make_function(name + "Log", log_forward, save_io, log_backward, log_jvp),
        exp_forward=exp_forward, exp_backward=exp_backward, log_forward=log_forward, log_backward=log_backward,
        exp_jvp=exp_jvp, log_jvp=log_jvp,
    )


class ExpLog(NamedTuple):
    """What :func:`exp_log_functions` makes: the two Functions (``apply``), and the formulas they are made of,
    which the C++ backend's Python side uses (the ops defined without the library, double backward, and the
    references of the jvp ops)."""

    exp: Callable[[Tensor], Tensor]
    log: Callable[[Tensor], Tensor]
    exp_forward: Callable[[Tensor], Tensor]  # xi -> X
    exp_backward: Callable  # (ctx with saved_tensors (xi, X), grad X) -> grad xi
    log_forward: Callable[[Tensor], Tensor]  # X -> xi
    log_backward: Callable  # (ctx with saved_tensors (X, xi), grad xi) -> grad X
    exp_jvp: Callable  # (ctx with saved_tensors (xi, X), tangent xi) -> tangent X
    log_jvp: Callable  # (ctx with saved_tensors (X, xi), tangent X) -> tangent xi

    def references(self) -> Dict[str, Callable]:
        """The formulas as functions of the C++ ops' inputs (their Python references), by op kind:
        ``exp_backward(grad, x)``, ``log_backward(grad, X, xi)``, ``exp_jvp(x, t)``, ``log_jvp(X, xi, dX)``."""
        return {
            "exp_backward": lambda grad, x: self.exp_backward(_Saved((x, self.exp_forward(x))), grad),
            "log_backward": lambda grad, X, xi: self.log_backward(_Saved((X, xi)), grad),
            "exp_jvp": lambda x, t: self.exp_jvp(_Saved((x, self.exp_forward(x))), t),
            "log_jvp": lambda X, xi, dX: self.log_jvp(_Saved((X, xi)), dX),
        }


class _Saved(NamedTuple):
    """A stand-in for a Function's ctx: the saved tensors the formulas read."""

    saved_tensors: Tuple[Tensor, ...]


def cast(y: Tensor, dtype: torch.dtype) -> Tensor:
    """``y.to(dtype)``, skipping the call when it is a no-op (it costs ~2 µs at batch 1)."""
    return y if y.dtype == dtype else y.to(dtype)


# --------------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------------
_CHECKS = {"on": False}
_ON_SET_CHECKS: List[Callable[[], None]] = []  # called by set_checks: what derives from _CHECKS (_backend.py)


_DATA_CHECK_REASON = (
    "torchlie.set_checks(True) validates inputs by reading their data, which a graph cannot do: call "
    "torchlie.set_checks(False) before compiling with fullgraph=True or exporting (without fullgraph, the checks "
    "run eagerly between graphs)")


def _run_data_check(check: Callable, *args):
    return check(*args)


# what runs a check that reads data (set_checks(True)): the plain call until checks are first turned on, then the
# same call marked for torch.compile to run eagerly (see set_checks)
_DATA_CHECK: Dict[str, Callable] = {"run": _run_data_check}


def data_check(check: Callable, *args):
    """``check(*args)``, a validation that reads data (a host sync), run eagerly under torch.compile: without
    fullgraph between two graphs, as any data-dependent branch; with ``fullgraph=True`` (or torch.export) Dynamo
    raises its graph-break error, which gives the reason (:data:`_DATA_CHECK_REASON`) and the way out."""
    return _DATA_CHECK["run"](check, *args)


def _mark_data_check_eager() -> None:
    if _DATA_CHECK["run"] is not _run_data_check:
        return
    try:
        try:
            run = torch.compiler.disable(_run_data_check, reason=_DATA_CHECK_REASON)
        except TypeError:  # a torch whose disable takes no reason: Dynamo's message then names the function alone
            run = torch.compiler.disable(_run_data_check)
    except Exception:  # noqa: BLE001 - no Dynamo on this platform: nothing compiles, so the plain call serves
        return
    _DATA_CHECK["run"] = run


def set_checks(enabled: bool) -> None:
    """Turn on (``True``) or off (default) the validation of group-element inputs.

    When on, every function that takes a group element raises ``ValueError`` if ``check(X)`` fails
    for any batch element. This reads data (a host sync), so it is off by default and should stay off
    in hot paths. Under ``torch.compile`` the checks run eagerly between graphs (a graph break); with
    ``fullgraph=True`` or under ``torch.export``, which allow none, Dynamo raises an error that says so. The first
    ``set_checks(True)`` imports ``torch._dynamo`` for this (a second or two, once; ``import torchlie`` does not).
    """
    if enabled:
        _mark_data_check_eager()
    _CHECKS["on"] = bool(enabled)
    for hook in _ON_SET_CHECKS:
        hook()


def get_checks() -> bool:
    """Whether group-element validation (see :func:`set_checks`) is on."""
    return _CHECKS["on"]


_FLOATS = (torch.float16, torch.bfloat16, torch.float32, torch.float64)
_FLOAT_SET = frozenset(_FLOATS)
_HALF_SET = frozenset((torch.float16, torch.bfloat16))


def check_dtype(fn: str, x: Tensor, arg: str = "input") -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"torchlie.{fn}: {arg} must be a torch.Tensor, got {type(x).__name__}")
    if x.dtype not in _FLOATS:
        raise TypeError(
            f"torchlie.{fn}: {arg} must have a real floating dtype (float16, bfloat16, float32, float64),"
            f" got {x.dtype}"
        )


def check_shape(fn: str, x: Tensor, trailing: Tuple[int, ...], arg: str = "input") -> None:
    if not (isinstance(x, torch.Tensor) and x.dtype in _FLOAT_SET):
        check_dtype(fn, x, arg)
    k = len(trailing)
    if x.dim() < k or x.shape[-k:] != trailing:
        want = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        raise ValueError(f"torchlie.{fn}: {arg} must have shape {want}, got {tuple(x.shape)}")


def check_matrix(fn: str, X: Tensor, shape: Tuple[int, int], arg: str, check, what: str) -> None:
    """Validate a group-element argument: shape, dtype and, under ``set_checks(True)``, membership (``check``:
    the group's, bool ``(...)``; ``what`` names the group's element in the error)."""
    check_shape(fn, X, shape, arg)
    if get_checks() and X.device.type != "meta":  # meta tensors carry no data to check
        bad = data_check(failing_indices, check, X)
        if bad:
            raise ValueError(f"torchlie.{fn}: {arg} is not {what} (flat batch indices {bad})")


def failing_indices(check, X: Tensor) -> List[int]:
    """The first 10 flat batch indices where ``check(X)`` (bool, X's batch shape) is False; [] where none is."""
    ok = check(X)
    if bool(ok.all()):
        return []
    return torch.nonzero(~ok.reshape(-1)).flatten().tolist()[:10]


def prep_matrix(fn: str, X: Tensor, shape: Tuple[int, int], arg: str, check, what: str) -> Tensor:
    """:func:`check_matrix`, then the argument upcast to float32 or float64."""
    check_matrix(fn, X, shape, arg, check, what)
    return upcast(X)


def identity_matrix(fn: str, n: int, batch, dtype, device) -> Tensor:
    shape = batch_args(batch)
    dtype = float_dtype(fn, dtype)
    eye = torch.eye(n, dtype=dtype, device=device)
    return eye.expand(*shape, n, n).clone()


def geodesic(fn: str, plus, minus, X1: Tensor, X2: Tensor, t) -> Tensor:
    """X1·exp(t·minus(X2, X1)).

    ``t``: a float, or a real tensor that broadcasts with the batch shape of X1 and X2 like any torch
    operand (dims aligned from the right), and the result's batch shape is the broadcast one: ``(N,)`` for
    a batch ``(N,)`` gives one point per element; ``(T, 1, …, 1)`` gives T points on each geodesic (a path),
    so a ``(N, 1)`` t against a batch ``(N,)`` gives N × N points. Shapes that do not broadcast: ValueError.
    """
    check_interpolation_t(fn, t, X1, "the group elements")
    d = minus(X2, X1)
    return plus(X1, interpolation_t(fn, t, d, d.shape[:-1])[..., None] * d)


def check_interpolation_t(fn: str, t, like: Tensor, what: str) -> None:
    """``t`` of an interpolation (``interpolate``, ``quaternion_slerp``): a float or a real tensor on ``like``'s
    device (``what``: the inputs, as the error names them); TypeError or ValueError, naming ``fn``."""
    if isinstance(t, torch.Tensor):
        if t.device != like.device:
            raise ValueError(f"torchlie.{fn}: t is on {t.device}, {what} on {like.device}")
        if not (t.is_floating_point() or t.dtype in (torch.int8, torch.int16, torch.int32, torch.int64, torch.uint8)):
            raise TypeError(f"torchlie.{fn}: t must be real, got {t.dtype}")
    elif not isinstance(t, (int, float)) or isinstance(t, bool):
        raise TypeError(f"torchlie.{fn}: t must be a float or a tensor, got {type(t).__name__}")


def interpolation_t(fn: str, t, like: Tensor, batch: torch.Size) -> Tensor:
    """A checked ``t`` (:func:`check_interpolation_t`) as a tensor of ``like``'s dtype and device; ValueError unless
    it broadcasts with ``batch``."""
    t = torch.as_tensor(t, dtype=like.dtype, device=like.device)
    if t.shape != batch:
        broadcast_batch(fn, batch, t.shape)
    return t


_FULL_SET = frozenset((torch.float32, torch.float64))


@constant_result
def full_dtype(dtype: torch.dtype) -> bool:
    """float32 or float64: the dtypes the C++ ops compute in (a constant under torch.compile: no guard on the set)."""
    return dtype in _FULL_SET


def plain_pair(X: Tensor, Y: Tensor, n: int) -> bool:
    """Whether two group-element arguments are the common case that needs no more validation and no cast:
    plain float32 or float64 tensors of one shape (..., n, n), dtype and device, with membership checks off.
    False sends the caller to the full validation (which raises the errors)."""
    return (type(X) is Tensor and type(Y) is Tensor and X.dtype in _FULL_SET and X.dtype == Y.dtype
            and X.shape == Y.shape and X.dim() >= 2 and X.shape[-1] == n and X.shape[-2] == n
            and X.device == Y.device and not _CHECKS["on"])


def plain_matrix_vector(X: Tensor, v: Tensor, n: int, k: int) -> bool:
    """:func:`plain_pair` for a group element ``(..., n, n)`` and a vector ``(..., k)`` of the same batch shape (act's
    point, plus's tangent)."""
    return (type(X) is Tensor and type(v) is Tensor and X.dtype in _FULL_SET and X.dtype == v.dtype
            and X.dim() == v.dim() + 1 and X.shape[-1] == n and X.shape[-2] == n and v.shape[-1] == k
            and X.shape[:-2] == v.shape[:-1] and X.device == v.device and not _CHECKS["on"])


def check_pair(fn: str, x: Tensor, y: Tensor, x_event_dims: int, y_event_dims: int) -> None:
    """Two inputs of one function: the same dtype (TypeError) and device (ValueError), and batch shapes
    (all but the last ``*_event_dims`` dims) that broadcast (ValueError); each error names ``fn``."""
    if x.dtype != y.dtype:
        raise TypeError(f"torchlie.{fn}: inputs must have one dtype, got {x.dtype} and {y.dtype}")
    if x.device != y.device:
        raise ValueError(f"torchlie.{fn}: inputs must be on one device, got {x.device} and {y.device}")
    if x_event_dims == y_event_dims and x.shape == y.shape:  # one batch shape (slicing a Size costs ~1 µs)
        return
    bx, by = x.shape[: x.dim() - x_event_dims], y.shape[: y.dim() - y_event_dims]
    if bx != by:
        broadcast_batch(fn, bx, by)


def broadcast_batch(fn: str, *shapes: torch.Size) -> torch.Size:
    try:
        return torch.broadcast_shapes(*shapes)
    except RuntimeError:
        raise ValueError(
            f"torchlie.{fn}: batch shapes {', '.join(str(tuple(s)) for s in shapes)} do not broadcast"
        ) from None


def upcast(x: Tensor) -> Tensor:
    """float16/bfloat16 are computed in float32 (the caller casts the result back)."""
    if x.dtype in _HALF_SET:
        return x.float()
    return x


def batch_args(batch) -> Tuple[int, ...]:
    """Accept ``f(2, 3)``, ``f((2, 3))`` and ``f(torch.Size([2, 3]))``."""
    if len(batch) == 1 and isinstance(batch[0], (tuple, list, torch.Size)):
        batch = tuple(batch[0])
    # a symbolic size (rand(X.shape[:-2]) under torch.compile / torch.export) stays symbolic: int() would specialise it
    return tuple(b if isinstance(b, torch.SymInt) else int(b) for b in batch)


def rng(generator) -> dict:
    """``torch.rand``/``randn`` keywords: ``generator=None`` would select their generator overload, which
    takes no symbolic sizes (``torch.compile(dynamic=True)`` of ``rand(X.shape[:-2])``), so pass it only when set."""
    return {} if generator is None else {"generator": generator}


def float_dtype(fn: str, dtype) -> torch.dtype:
    """``dtype`` (default: torch's default dtype) for the constructors; TypeError unless a real float."""
    dtype = torch.get_default_dtype() if dtype is None else dtype
    if dtype not in _FLOAT_SET:
        raise TypeError(
            f"torchlie.{fn}: dtype must be a real floating dtype (float16, bfloat16, float32, float64), got {dtype}"
        )
    return dtype
