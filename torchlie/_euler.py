"""Euler angles of SO(3): scipy's convention strings, every proper and Tait–Bryan sequence.

Re-exported as ``torchlie.so3.from_euler`` / ``to_euler``.

``seq`` is three axes, as in ``scipy.spatial.transform.Rotation``: lower case ``"xyz"`` … for extrinsic
rotations (about the fixed axes, the first angle applied first), upper case ``"XYZ"`` … for intrinsic ones
(about the rotated axes); consecutive axes differ. Six Tait–Bryan sequences (three distinct axes: xyz, xzy,
yxz, yzx, zxy, zyx) and six proper Euler sequences (first axis = third: xyx, xzx, yxy, yzy, zxz, zyz), each
extrinsic or intrinsic: 24 strings. With Rₐ(φ) the elementary rotation by φ about axis a (right-handed,
acting on column vectors), the angles (α, β, γ) of a sequence a b c give

    extrinsic "abc":  R = R_c(γ)·R_b(β)·R_a(α)        intrinsic "ABC":  R = R_A(α)·R_B(β)·R_C(γ)

so intrinsic "ABC" with (α, β, γ) is extrinsic "cba" with (γ, β, α).
"""

from __future__ import annotations

import math

import torch

from . import _common as _c

Tensor = torch.Tensor

_AXES = "xyz"
_TAIT_BRYAN = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
_PROPER = ("xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
_SEQUENCES = _TAIT_BRYAN + _PROPER + tuple(s.upper() for s in _TAIT_BRYAN + _PROPER)  # scipy's 24 strings


def _parse(fn: str, seq) -> tuple:
    """``seq`` -> (axis indices in the order the rotations are applied, extrinsic?); errors name ``fn``."""
    if not isinstance(seq, str):
        raise TypeError(
            f"torchlie.{fn}: seq must be a str of 3 axes (e.g. 'xyz' extrinsic, 'XYZ' intrinsic), "
            f"got {type(seq).__name__}"
        )
    if seq not in _SEQUENCES:
        raise ValueError(
            f"torchlie.{fn}: seq must be 3 axes, all lower case (extrinsic) or all upper case (intrinsic), "
            f"consecutive axes different: one of {', '.join(_SEQUENCES)}; got {seq!r}"
        )
    extrinsic = seq.islower()
    axes = [_AXES.index(ch) for ch in seq.lower()]
    # intrinsic "ABC" (α, β, γ) = extrinsic "cba" (γ, β, α): the axes in the order they are applied
    return (axes if extrinsic else axes[::-1]), extrinsic


@_c.constant_result
def _lock_tolerance(dtype: torch.dtype) -> float:
    """How close (in radians) the second angle must be to a gimbal lock for the degenerate branch.

    128 ulp of 1: above the rounding noise of an exact lock (the Shepperd quaternion and the angle have errors of
    a few ulp), and small enough that setting the third angle to zero moves R by at most ~2·tolerance (6e-14 in
    float64), so from_euler(to_euler(R)) = R to rounding at every angle. scipy uses 1e-7, at the cost of up to
    ~1e-7 in that round trip. (``euler_lock_ulps`` of the one threshold table, ``_common.THRESHOLDS``.)
    """
    return _c.threshold(dtype, "euler_lock_ulps") * torch.finfo(dtype).eps


def _elementary(axis: int, cos: Tensor, sin: Tensor) -> Tensor:
    """``(...), (...) -> (..., 3, 3)``: the right-handed rotation about coordinate axis ``axis`` by φ,
    given cos φ and sin φ."""
    one, zero = torch.ones_like(cos), torch.zeros_like(cos)
    if axis == 0:
        rows = [one, zero, zero, zero, cos, -sin, zero, sin, cos]
    elif axis == 1:
        rows = [cos, zero, sin, zero, one, zero, -sin, zero, cos]
    else:
        rows = [cos, -sin, zero, sin, cos, zero, zero, zero, one]
    return torch.stack(rows, -1).unflatten(-1, (3, 3))


def from_euler(angles: Tensor, seq: str, degrees: bool = False) -> Tensor:
    """``(..., 3) -> (..., 3, 3)``: the rotation of three Euler angles about the axes of ``seq``.

    ``seq``: one of the 24 strings of scipy's ``Rotation.from_euler`` (module docstring): lower case is
    extrinsic, R = R_c(γ)·R_b(β)·R_a(α) for "abc"; upper case intrinsic, R = R_A(α)·R_B(β)·R_C(γ) for
    "ABC"; ``angles[..., 0]`` is α. ``degrees=True`` reads the angles in degrees. Any angle, no range.

    A plain torch composition (cosines, sines and two 3 × 3 products), exact to rounding and cheap to
    differentiate. A batch element with a NaN or ±Inf angle gets NaN in every entry (README "Non-finite
    input"). A bad ``seq`` raises ``ValueError`` (``TypeError`` for a non-string).
    """
    axes, extrinsic = _parse("so3.from_euler", seq)
    _c.check_shape("so3.from_euler", angles, (3,), "angles")
    x = _c.poison(_c.upcast(angles), 1)  # a non-finite angle makes all three NaN, and so every entry of R
    if degrees:
        x = torch.deg2rad(x)
    cos, sin = torch.cos(x).unbind(-1), torch.sin(x).unbind(-1)
    order = (0, 1, 2) if extrinsic else (2, 1, 0)  # the angles in the order their rotations are applied
    first, second, third = (_elementary(a, cos[n], sin[n]) for a, n in zip(axes, order))
    R = third @ (second @ first)  # each later rotation multiplies from the left
    return _c.cast(R, angles.dtype)


def _safe_norm(u: Tensor, v: Tensor) -> Tensor:
    """√(u² + v²) with the gradient 0, not 0/0, at u = v = 0 (safe where, docs/theory.md eq. 5)."""
    s = u * u + v * v
    zero = s == 0  # not s > 0: a NaN must stay NaN
    return torch.where(zero, torch.zeros_like(s), torch.sqrt(torch.where(zero, torch.ones_like(s), s)))


def _wrap(t: Tensor) -> Tensor:
    """(θ + π) mod 2π − π, as scipy wraps the first and third angles: in [−π, π]."""
    return torch.remainder(t + math.pi, 2.0 * math.pi) - math.pi


def to_euler(R: Tensor, seq: str, degrees: bool = False) -> Tensor:
    """``(..., 3, 3) -> (..., 3)``: Euler angles of ``seq`` of a rotation, scipy's ``Rotation.as_euler``.

    ``seq`` as in :func:`from_euler`, whose inverse this is: from_euler(to_euler(R, seq), seq) = R. Ranges
    (scipy's): the first and third angles in [−π, π], the second in [−π/2, π/2] for the Tait–Bryan sequences
    (three distinct axes) and in [0, π] for the proper ones (first axis = third); degrees with
    ``degrees=True``.

    Method: the quaternion of R (``so3.to_quaternion``, Shepperd's method, docs/theory.md eq. 40), then the
    direct method of Bernardes & Viollet (2022, "Quaternion to Euler angles conversion: a direct, general and
    computationally efficient method", PLoS ONE 17(11)), which scipy ≥ 1.11 uses, branch-free for all 12
    sequences. For the sequence of axes i, j, k in the order applied (extrinsic; an intrinsic one reversed),
    ε = ±1 the parity of (i, j, k) and q = (w, qᵢ, qⱼ, qₖ): for a proper sequence (k := the third axis)
    (a, b, c, d) = (w, qᵢ, qⱼ, ε·qₖ); for a Tait–Bryan one, which the method turns into a proper one by a
    quarter turn, (a, b, c, d) = (w − qⱼ, qᵢ + ε·qₖ, qⱼ + w, ε·qₖ − qᵢ). Then

        θ₂ = 2·atan2(√(c² + d²), √(a² + b²))    (minus π/2 for Tait–Bryan)
        θ₁ = atan2(b, a) − atan2(d, c),   θ₃ = atan2(b, a) + atan2(d, c)   (θ₃ times ε for Tait–Bryan)

    in the order applied (an intrinsic sequence returns (θ₃, θ₂, θ₁)), θ₁ and θ₃ wrapped as scipy wraps them,
    (θ + π) mod 2π − π. The sum and the difference of the coupled angles come from atan2 of well-scaled pairs,
    so the round trip is exact to rounding also next to a gimbal lock.

    Gimbal lock (θ₂ of the proper form within 128 ulp of 0 or π, i.e. the second angle at 0/π for proper and
    ±π/2 for Tait–Bryan sequences): only the sum (at 0) or difference (at π) of the first and third angles is
    determined. As scipy does, the third angle of the result (``[..., 2]``) is set to 0 and the first carries
    the rotation; unlike scipy no warning is issued, and the tolerance is 128 ulp (scipy: 1e-7), so that the
    round trip stays exact (scipy's returns R to ~1e-7 there).

    Gradients: finite everywhere, including at the lock (safe where, docs/theory.md eq. 5: the discarded
    atan2 of the vanishing pair is evaluated at (0, 1)). At the lock the third angle's gradient is 0, the first
    angle's is that of the determined sum (or difference), and the second angle, which depends on R like
    a distance to the lock (a cone point), gets a subgradient: that of one side, or 0 where the vanishing pair
    is exactly 0. Next to the lock the first and third angles are ill-conditioned by nature: their gradients
    grow like 1/(2·distance to the lock) (≈ 1/|2 sin θ₂| proper, 1/|2 cos θ₂| Tait–Bryan), so up to ~2e13 in
    float64 (~3e4 in float32) just outside the tolerance, while the gradient of their sum (or difference)
    stays bounded.

    A batch element with a NaN or ±Inf entry gets NaN in every angle (README "Non-finite input"); a bad
    ``seq`` raises ``ValueError`` (``TypeError`` for a non-string); ``R`` is validated as the other
    so3 functions validate group elements.
    """
    from . import so3

    (i, j, k), extrinsic = _parse("so3.to_euler", seq)
    X = _c.poison(so3._G._prep("so3.to_euler", R, "R"), 2)
    q = so3.to_quaternion(X)  # (..., 4) wxyz
    w, v = q[..., 0], q[..., 1:].unbind(-1)
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # +1 for an even permutation (x, y, z cyclic), −1 for an odd one
    if proper:
        a, b, c, d = w, v[i], v[j], sign * v[k]
    else:
        a, b, c, d = w - v[j], v[i] + sign * v[k], v[j] + w, sign * v[k] - v[i]
    theta2 = 2.0 * torch.atan2(_safe_norm(c, d), _safe_norm(a, b))  # in [0, π]
    tol = _lock_tolerance(theta2.dtype)
    at_0 = theta2 <= tol  # (c, d) ≈ 0: only θ₁ + θ₃ = 2·atan2(b, a) is determined
    at_pi = theta2 >= math.pi - tol  # (a, b) ≈ 0: only θ₃ − θ₁ = 2·atan2(d, c) is determined
    generic = ~(at_0 | at_pi)
    # safe where (docs/theory.md eq. 5): at a lock one of the pairs (a, b), (c, d) vanishes, and atan2's
    # gradient there is 0/0; the branch that reads it is discarded, so it reads (0, 1) instead
    half_sum = torch.atan2(torch.where(at_pi, 0.0, b), torch.where(at_pi, 1.0, a))
    half_diff = torch.atan2(torch.where(at_0, 0.0, d), torch.where(at_0, 1.0, c))
    # the lock (scipy's choice): the result's third angle is 0 and its first carries the determined combination
    locked = torch.where(at_0, 2.0 * half_sum, (-2.0 if extrinsic else 2.0) * half_diff)
    parity = 1.0 if proper else float(sign)
    first_applied, last_applied = half_sum - half_diff, parity * (half_sum + half_diff)
    if extrinsic:
        out0, out2 = first_applied, last_applied
        lock0 = locked
    else:
        out0, out2 = last_applied, first_applied
        lock0 = parity * locked
    out0 = torch.where(generic, out0, lock0)
    out2 = torch.where(generic, out2, torch.zeros_like(out2))
    second = theta2 if proper else theta2 - 0.5 * math.pi
    out = torch.stack([_wrap(out0), second, _wrap(out2)], -1)
    if degrees:
        out = torch.rad2deg(out)
    return _c.cast(out, R.dtype)
