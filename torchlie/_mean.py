"""Averages of rotations and rigid motions: the chordal L2 mean and the geodesic (Karcher) mean.

Re-exported as ``torchlie.so3.mean`` and ``torchlie.se3.mean``. Both are reductions over one batch dim and
are written once over the group internals (``_group.Group``: validation, the dtype boundary, the backend's
exp and log, plus and minus, docs/theory.md eq. 33).

* ``"chordal"``: the minimiser of Σ w_i·‖R − R_i‖²_F over SO(3), in closed form the nearest rotation of the
  weighted sum, project(Σ w_i·R_i) (docs/theory.md eq. 39); it equals the quaternion mean of Markley et al.
  2007 (scipy's ``Rotation.mean``), as ‖R(q) − R(p)‖²_F = 8·(1 − (q·p)²). Differentiable through so3.project's
  Function.
* ``"geodesic"``: the point M where Σ w_i·(R_i ⊖ M) = 0 (docs/theory.md eq. 33), by a fixed number of
  Gauss–Newton steps M ← M ⊕ Σ w_i·(R_i ⊖ M) from the chordal mean (Hartley et al., "Rotation averaging",
  IJCV 2013, Algorithm 1; Pennec & Arsigny 2013 for SE(3)). No data-dependent exit: a fixed count of steps
  keeps ``torch.compile`` to one graph, and autograd differentiates the steps themselves.
"""

from __future__ import annotations

from typing import Optional

import torch

from . import _common as _c
from ._group import GROUPS

Tensor = torch.Tensor

METHODS = ("chordal", "geodesic")


def _batch_dim(fn: str, X: Tensor, dim) -> int:
    """``dim`` as a non-negative index into X's batch dims (all dims but the last two; negative counts from
    the last batch dim); ValueError out of range."""
    nb = X.dim() - 2
    if not isinstance(dim, int) or isinstance(dim, bool):
        raise TypeError(f"torchlie.{fn}: dim must be an int, got {type(dim).__name__}")
    if not -nb <= dim < nb:
        raise ValueError(
            f"torchlie.{fn}: dim must be a batch dim of the input, in [{-nb}, {nb}) for batch shape "
            f"{tuple(X.shape[:-2])} (the matrix dims are not batch dims), got {dim}"
        )
    return dim % nb


def _weights(fn: str, weights, X: Tensor, d: int) -> Optional[Tensor]:
    """The weights, validated, in X's dtype, expanded to X's batch shape and normalised along ``d`` (None for
    uniform weights)."""
    if weights is None:
        return None
    if not isinstance(weights, torch.Tensor):
        weights = torch.as_tensor(weights)
    if weights.is_complex() or weights.dtype == torch.bool:
        raise TypeError(f"torchlie.{fn}: weights must be real, got {weights.dtype}")
    if weights.device != X.device:
        raise ValueError(f"torchlie.{fn}: weights are on {weights.device}, the input on {X.device}")
    batch = X.shape[:-2]
    try:
        ok = torch.broadcast_shapes(weights.shape, batch) == batch
    except RuntimeError:
        ok = False
    if not ok:
        raise ValueError(
            f"torchlie.{fn}: weights of shape {tuple(weights.shape)} do not broadcast to the batch shape "
            f"{tuple(batch)} (dims aligned from the right)"
        )
    w = weights.to(X.dtype).expand(batch)
    if _c.get_checks() and w.device.type != "meta":  # reads data: only under set_checks(True)
        if not _c.data_check(_weights_valid, w, d):
            raise ValueError(f"torchlie.{fn}: weights must be non-negative with a positive sum along dim")
    return w / w.sum(d, keepdim=True)


def _weights_valid(w: Tensor, d: int) -> bool:
    return bool((w >= 0).all()) and bool((w.sum(d) > 0).all())


def _average(X: Tensor, w: Optional[Tensor], d: int) -> Tensor:
    """Σ w_i·X_i along batch dim ``d`` (the plain mean where w is None); X has two trailing matrix dims."""
    if w is None:
        return X.mean(d)
    return (w[..., None, None] * X).sum(d)


def _karcher(g, M: Tensor, X: Tensor, w: Optional[Tensor], d: int, iterations: int) -> Tensor:
    """``iterations`` Gauss–Newton steps M ← M ⊕ Σ w_i·(X_i ⊖ M) along batch dim ``d`` (docs/theory.md eq. 33)."""
    for _ in range(iterations):
        delta = g._minus(X, M.unsqueeze(d))  # (batch..., dof), X_i ⊖ M
        step = delta.mean(d) if w is None else (w[..., None] * delta).sum(d)
        M = g._plus(M, step)
    return M


def _options(fn: str, method: str, iterations) -> None:
    if method not in METHODS:
        raise ValueError(f"torchlie.{fn}: method must be 'chordal' or 'geodesic', got {method!r}")
    if not isinstance(iterations, int) or isinstance(iterations, bool) or iterations < 0:
        raise ValueError(f"torchlie.{fn}: iterations must be an int ≥ 0, got {iterations!r}")


def _mean(g, X_in: Tensor, arg: str, weights, dim, method: str, iterations) -> Tensor:
    """Both means: the chordal one is the group's projection of the weighted sum (for SE(3) the rigid
    projection: the rotation block's nearest rotation, the averaged translation, and the rule for non-finite
    input over the top rows: a non-finite translation makes the rotation NaN too), then the Karcher steps."""
    fn = f"{g.name}.mean"
    _options(fn, method, iterations)
    X = g._prep(fn, X_in, arg)
    d = _batch_dim(fn, X, dim)
    w = _weights(fn, weights, X, d)
    M = g.project(_average(X, w, d))
    if method == "geodesic":
        M = _karcher(g, M, X, w, d, iterations)
    return _c.cast(M, X_in.dtype)


def so3_mean(R: Tensor, weights: Optional[Tensor] = None, dim: int = 0, method: str = "chordal",
             iterations: int = 10) -> Tensor:
    """``(..., 3, 3) -> (...)`` with batch dim ``dim`` removed: the weighted mean of the rotations along ``dim``.

    ``dim``: a batch dim of R (R's dims but the last two); a negative one counts from the last batch dim, so
    ``dim=-1`` of a ``(B, N, 3, 3)`` R averages the N. ``weights``: None (uniform) or a real tensor that
    broadcasts to R's batch shape (dims aligned from the right, as in torch: a ``(N, 1)`` for ``(N, B, 3, 3)``
    and ``dim=0``), non-negative with a positive sum along ``dim``; they are normalised to sum to 1 along
    ``dim``, and the result is differentiable with respect to them too. The weights' values are checked (a
    host sync) only under ``set_checks(True)``; otherwise a zero sum gives NaN.

    ``method``:

    * ``"chordal"`` (default): the chordal L2 mean, argmin Σ w_i·‖M − R_i‖²_F = project(Σ w_i·R_i)
      (docs/theory.md eq. 39), in closed form; the same as the quaternion mean of Markley et al. 2007
      (``scipy.spatial.transform.Rotation.mean``). Its gradient is that of so3.project (closed form).
    * ``"geodesic"``: the Karcher (geodesic L2) mean, Σ w_i·log(Mᵀ·R_i) = 0, by ``iterations`` (default 10)
      Gauss–Newton steps M ← M·exp(Σ w_i·log(Mᵀ·R_i)) from the chordal mean. The count is fixed (no
      data-dependent exit; one graph under ``torch.compile``, which unrolls the steps, so its tracing time
      grows with ``iterations``), and the gradient is that of the steps. The mean is unique, and the steps
      converge (linearly, faster the tighter the samples), for samples within a ball of radius π/2; for
      samples spread by 0.5 rad (std per axis) 10 steps reach float64 round-off, for 1 rad about 25 (see
      tests/test_mean.py).

    Both are invariant under R_i ↦ A·R_i·B (the mean becomes A·M·B). A batch element along ``dim`` with a NaN
    or ±Inf entry (or a non-finite weight) makes its mean NaN; the other means are untouched. An empty ``dim``
    gives NaN. Errors: ValueError for an unknown method, a bad ``dim`` or ``iterations``, or weights that do not
    broadcast; TypeError for a non-tensor or non-float R.
    """
    return _mean(GROUPS["so3"], R, "R", weights, dim, method, iterations)


def se3_mean(T: Tensor, weights: Optional[Tensor] = None, dim: int = 0, method: str = "chordal",
             iterations: int = 10) -> Tensor:
    """``(..., 4, 4) -> (...)`` with batch dim ``dim`` removed: the weighted mean of the rigid motions along ``dim``.

    ``dim`` and ``weights`` as in :func:`torchlie.so3.mean` (a batch dim of T; weights broadcasting to T's batch
    shape, non-negative, normalised along ``dim``).

    ``method``:

    * ``"chordal"`` (default): the rotation is the chordal mean of the rotation blocks (so3.mean) and the
      translation the weighted mean of the translations: the minimiser of Σ w_i·‖M − T_i‖²_F over SE(3). It
      is invariant under left multiplication, T_i ↦ A·T_i, but not under right multiplication.
    * ``"geodesic"``: the bi-invariant mean (the exponential barycentre of Pennec & Arsigny 2013), the M with
      Σ w_i·log(M⁻¹·T_i) = 0 (se3.minus, docs/theory.md eq. 33), by ``iterations`` (default 10) Gauss–Newton
      steps M ← M·exp(Σ w_i·log(M⁻¹·T_i)) from the chordal mean. SE(3) has no bi-invariant metric, so this is
      not the minimiser of a Riemannian distance, but it is invariant under T_i ↦ A·T_i·B and inversion, and
      its rotation is the Karcher mean of the rotations (the rotation part of log(M⁻¹T_i) is log(R_Mᵀ·R_i)).
      Convergence and gradient as for so3.mean.

    Only the top rows of T are read (the bottom row [0, 0, 0, 1] is not). Non-finite input and errors as in
    :func:`torchlie.so3.mean`.
    """
    return _mean(GROUPS["se3"], T, "T", weights, dim, method, iterations)


# named as the group modules re-export them (so3.mean, se3.mean), as the groups' own functions are
for _fn, _module in ((so3_mean, "torchlie.so3"), (se3_mean, "torchlie.se3")):
    _fn.__name__ = _fn.__qualname__ = "mean"
    _fn.__module__ = _module
del _fn, _module
