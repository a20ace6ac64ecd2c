"""Quaternions of SO(3) in either order (wxyz, the default, or xyzw): product, conjugate, slerp.

Re-exported as ``torchlie.so3.quaternion_multiply``, ``quaternion_conjugate``, ``quaternion_slerp``.

A quaternion is ``(..., 4)``: ``order="wxyz"`` (scalar first; torchlie, Eigen's constructor, pytorch3d,
pytorch-kinematics) or ``order="xyzw"`` (scalar last; scipy's ``Rotation.from_quat``, ROS, PyPose). Every
function takes ``order=`` and returns the same order; the maths below is written in wxyz. The convention is
Hamilton's, R(q) of docs/theory.md eq. 40a, so that R(q1·q2) = R(q1)·R(q2).
"""

from __future__ import annotations

import torch

from . import _common as _c
from ._common import Coefficients, Tensor

ORDERS = ("wxyz", "xyzw")


def check_order(fn: str, order) -> None:
    """ValueError naming ``fn`` unless ``order`` is one of :data:`ORDERS`."""
    if not (isinstance(order, str) and order in ORDERS):
        raise ValueError(f"torchlie.{fn}: order must be 'wxyz' or 'xyzw', got {order!r}")


def to_wxyz(q: Tensor, order: str) -> Tensor:
    """``q`` in ``order`` -> wxyz (a checked order)."""
    return torch.cat([q[..., 3:], q[..., :3]], -1) if order == "xyzw" else q


def from_wxyz(q: Tensor, order: str) -> Tensor:
    """wxyz -> ``order`` (a checked order)."""
    return torch.cat([q[..., 1:], q[..., :1]], -1) if order == "xyzw" else q


def _multiply(a: Tensor, b: Tensor) -> Tensor:
    """The Hamilton product of wxyz quaternions, batch dims broadcast:
    (w₁w₂ − v₁·v₂, w₁v₂ + w₂v₁ + v₁ × v₂)."""
    w1, x1, y1, z1 = a.unbind(-1)
    w2, x2, y2, z2 = b.unbind(-1)
    return torch.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        -1,
    )


def _conjugate(q: Tensor) -> Tensor:
    """(w, −v) of a wxyz quaternion."""
    return torch.cat([q[..., :1], -q[..., 1:]], -1)


def _pair(fn: str, q1: Tensor, q2: Tensor, order: str):
    check_order(fn, order)
    _c.check_shape(fn, q1, (4,), "q1")
    _c.check_shape(fn, q2, (4,), "q2")
    _c.check_pair(fn, q1, q2, 1, 1)
    return to_wxyz(_c.upcast(q1), order), to_wxyz(_c.upcast(q2), order)


def quaternion_multiply(q1: Tensor, q2: Tensor, order: str = "wxyz") -> Tensor:
    """``(..., 4), (..., 4) -> (..., 4)``: the Hamilton product q1·q2, so that
    ``from_quaternion(q1·q2) = from_quaternion(q1) @ from_quaternion(q2)`` (docs/theory.md eq. 40a).

    Not normalised (the product of unit quaternions is one, up to rounding). Batch dims broadcast; ``order``
    is that of the inputs and of the output. A plain torch composition (bilinear, exact to differentiate).
    """
    a, b = _pair("so3.quaternion_multiply", q1, q2, order)
    # every input entry reaches every output entry through a product: marking the output is the rule
    return _c.cast(from_wxyz(_c.mark_output(_multiply(a, b), 1), order), q1.dtype)


def quaternion_conjugate(q: Tensor, order: str = "wxyz") -> Tensor:
    """``(..., 4) -> (..., 4)``: the conjugate (w, −x, −y, −z), the inverse of a unit quaternion (its rotation
    is ``from_quaternion(q).mT``), in ``order``."""
    fn = "so3.quaternion_conjugate"
    check_order(fn, order)
    _c.check_shape(fn, q, (4,), "q")
    x = to_wxyz(_c.upcast(q), order)
    return _c.cast(from_wxyz(_c.mark_output(_conjugate(x), 1), order), q.dtype)


def _unit(x: Tensor) -> Tensor:
    # as from_quaternion: a zero quaternion stays 0 instead of 0/0
    return x / torch.linalg.vector_norm(x, dim=-1, keepdim=True).clamp_min(torch.finfo(x.dtype).tiny)


def quaternion_slerp(q1: Tensor, q2: Tensor, t, order: str = "wxyz") -> Tensor:
    """``(..., 4), (..., 4), t -> (..., 4)``: spherical linear interpolation (Shoemake 1985) along the shorter
    arc: the quaternion of ``so3.interpolate(from_quaternion(q1), from_quaternion(q2), t)`` (docs/theory.md
    eq. 34), on q1's side (t = 0 gives q1 normalised, t = 1 gives ±q2 normalised).

    q1 and q2 are normalised first (as ``from_quaternion`` does); q2 is replaced by −q2 where q1·q2 < 0, so the
    rotation angle interpolated is at most π. ``t``: a float, or a real tensor that broadcasts with the batch
    like ``interpolate``'s (a ``(T, 1, …, 1)`` t gives T points on each arc); any real t extrapolates along
    the geodesic. Batch dims broadcast; ``order`` is that of the inputs and of the output.

    With r = q1*·q2 = (w, v), w ≥ 0, and φ = atan2(|v|, w) (half the relative angle, ≤ π/2):
    slerp = q1·(cos tφ, t·A(t²φ²)/A(φ²)·v), A(s) = sin θ/θ at θ² = s — the closed form of q1·r^t, with
    sin(tφ)/sin φ written through A so that it is finite at φ = 0 (q1 = ±q2), where the gradients are finite
    and exact (a plain torch composition, differentiated by autograd).
    """
    fn = "so3.quaternion_slerp"
    a, b = _pair(fn, q1, q2, order)
    batch = _c.broadcast_batch(fn, a.shape[:-1], b.shape[:-1])
    _c.check_interpolation_t(fn, t, a, "the quaternions")
    tt = _c.interpolation_t(fn, t, a, batch)
    # the rule for non-finite input: one marker for the three inputs, multiplied into each of them
    m = 1.0 + _c.nonfinite(a, 1) + _c.nonfinite(b, 1) + (tt * 0)[..., None]
    a, b, tt = _unit(a * m), _unit(b * m), tt * m[..., 0]
    r = _multiply(_conjugate(a), b)
    r = torch.where(r[..., :1] < 0, -r, r)  # the shorter arc: −q2 is the same rotation
    w, v = r[..., 0], r[..., 1:]
    n2 = (v * v).sum(-1)
    # "Safe where" (docs/theory.md eq. 5): at v = 0 (q1 = ±q2) φ² = |v|²/w² + O(|v|⁴) is used, exact there in
    # value and in first and second derivatives, and the atan2 branch is evaluated at a substitute |v| = 1
    # where sqrt and atan2 are smooth, so the discarded branch carries no NaN/Inf into the gradient
    zero = n2 == 0
    phi = torch.atan2(torch.sqrt(torch.where(zero, torch.ones_like(n2), n2)), w)
    s = torch.where(zero, n2 / (w * w).clamp_min(torch.finfo(w.dtype).tiny), phi * phi)
    st = tt * tt * s
    k, kt = Coefficients(s), Coefficients(st)
    cos_t = 1.0 - st * kt.B  # cos tφ = 1 − 2 sin²(tφ/2)
    e = torch.cat([cos_t[..., None], (tt * kt.A / k.A)[..., None] * v], -1)
    return _c.cast(from_wxyz(_multiply(a, e), order), q1.dtype)
