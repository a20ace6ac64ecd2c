"""Batched, differentiable matrix exponential and principal matrix logarithm of square matrices.

The maths is docs/theory.md §11: the matrix exponential (its Taylor series, docs/theory.md eq. 41), the
power-series logarithm that converges only for ‖A − I‖ < 1 (docs/theory.md eq. 46), and the principal
logarithm by inverse scaling and squaring with a Padé approximant of log(1 + x) (docs/theory.md eqs. 43-45).

* :func:`expm` — ``(..., n, n)``: scaling and squaring with the [m/m] Padé approximant, m ∈ {3, 5, 7, 9, 13}
  chosen by the 1-norm (docs/theory.md eq. 42; Higham 2005; float32 uses m ≤ 7 with its own θ_m).
* :func:`logm` — ``(..., n, n)``: the principal logarithm, the one whose eigenvalues have imaginary parts
  in (−π, π), defined when A has no eigenvalue on the closed negative real axis (the design document's
  "−1 ∉ eig(A)" is too weak: any eigenvalue ≤ 0 rules it out; docs/theory.md, Errata 5). Inverse scaling and
  squaring (docs/theory.md eq. 43): repeated square roots by the determinant-scaled product-form
  Denman–Beavers iteration (docs/theory.md eq. 44) until ‖A^(1/2^s) − I‖₁ ≤ 0.25, then the [7/7] Padé
  approximant of log(1 + X) in partial fractions (Gauss–Legendre nodes; docs/theory.md eq. 45), times 2^s.
  Real input gives real output; float32/complex64 are computed in double precision (single precision
  would lose ~2e-5 relative over the square roots).
* :func:`logm_series` — the power series (docs/theory.md eq. 46), for teaching and tests.

Derivatives (both maps are Functions): the adjoint of the Fréchet derivative, from the upper-right
block of the same function of the 2n × 2n block matrix [[Aᴴ, Ḡ], [0, Aᴴ]] (Mathias 1996; docs/theory.md
eqs. 47-48), so double backward and higher orders recurse through the same Function. Forward mode uses
[[A, dA], [0, A]].

The number of square roots, Denman–Beavers iterations and squarings depends on the data: in eager mode it
is read from the data (one host sync per step). Under ``torch.compile`` the counts are fixed
(:data:`COMPILED_DB_SCHEDULE`: 8 roots, 62 Denman–Beavers iterations in all; a matrix whose logarithm
needs more gives NaN — in eager mode there is no such limit), and ``expm`` calls ``torch.linalg.matrix_exp``, which is itself traceable.
"""

from __future__ import annotations

from typing import Tuple

import torch

from . import _common as _c
from ._common import Tensor

_traced_under_autodiff = _c.traced_under_autodiff

__all__ = ["expm", "logm", "logm_series"]

# Under torch.compile: Denman–Beavers iterations for each of the (at most 8) square roots. The first
# root starts farthest from I and needs the most; later ones start within ‖X − I‖ ≲ 1.
COMPILED_DB_SCHEDULE = (18, 10, 7, 6, 6, 5, 5, 5)
_MAX_ROOTS = 64
_MAX_DB_ITERS = 60
_LOG_THETA = 0.25  # ‖X − I‖₁ below which the [7/7] Padé approximant of log(1 + x) is used
# the [7/7] approximant's forward error bound |r₇(−‖X‖) − log(1 − ‖X‖)| (Kenney & Laub 1989) is below
# the float64 unit roundoff for ‖X‖ ≤ 0.26 (docs/theory.md eq. 45)
_LOG_PADE_M = 7

# Padé [m/m] coefficients of exp (Higham 2005, "The scaling and squaring method revisited") and the
# 1-norm bound θ_m up to which each is accurate to the unit roundoff of the dtype (docs/theory.md eq. 42).
_EXPM_B = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0, 110880.0,
        3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}
_EXPM_THETA = {
    torch.float64: ((3, 1.495585217958292e-2), (5, 2.539398330063230e-1), (7, 9.504178996162932e-1),
                    (9, 2.097847961257068e0), (13, 5.371920351148152e0)),
    torch.float32: ((3, 4.258730016922831e-1), (5, 1.880152677804762e0), (7, 3.925724783138660e0)),
}


def _gauss_legendre(m: int) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    """Nodes and weights of the m-point Gauss–Legendre rule on [0, 1] (Golub–Welsch)."""
    k = torch.arange(1, m, dtype=torch.float64)
    beta = k / torch.sqrt(4.0 * k * k - 1.0)
    J = torch.diag(beta, 1) + torch.diag(beta, -1)
    x, V = torch.linalg.eigh(J)
    w = 2.0 * V[0] ** 2
    return tuple(((x + 1.0) / 2.0).tolist()), tuple((w / 2.0).tolist())


_GL = _gauss_legendre(_LOG_PADE_M)


@_c.constant_result
def _pade_log_rule() -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    return _GL


@_c.constant_result
def _expm_table(dtype: torch.dtype):
    real = torch.float64 if dtype in (torch.float64, torch.complex128) else torch.float32
    return tuple((m, theta, _EXPM_B[m]) for m, theta in _EXPM_THETA[real])


_DTYPES = (torch.float32, torch.float64, torch.complex64, torch.complex128)


def _prep(fn: str, A: Tensor) -> Tensor:
    if not isinstance(A, torch.Tensor):
        raise TypeError(f"torchlie.linalg.{fn}: A must be a torch.Tensor, got {type(A).__name__}")
    if A.dtype not in _DTYPES + (torch.float16, torch.bfloat16):
        raise TypeError(
            f"torchlie.linalg.{fn}: A must have a floating or complex dtype (float32, float64, complex64,"
            f" complex128; float16/bfloat16 are computed in float32), got {A.dtype}"
        )
    if A.dim() < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"torchlie.linalg.{fn}: A must have shape (..., n, n), got {tuple(A.shape)}")
    return _c.upcast(A)


def _norm1(A: Tensor) -> Tensor:
    return A.abs().sum(-2).amax(-1)


def _eye_like(A: Tensor) -> Tensor:
    return torch.eye(A.shape[-1], dtype=A.dtype, device=A.device)


def _data_count(x: Tensor) -> int:
    """A loop count read from the data (eager only)."""
    return int(x.max().item()) if x.numel() else 0


# ------------------------------------------------------------------------------------------------
# expm
# ------------------------------------------------------------------------------------------------
def _pade_exp(A: Tensor, b) -> Tensor:
    """[m/m] Padé approximant r_m(A) = (V − U)⁻¹(V + U) (Higham 2005, Algorithm 2.3; docs/theory.md eq. 42)."""
    I = _eye_like(A)
    A2 = A @ A
    m = len(b) - 1
    if m < 13:
        powers = [I, A2]
        while len(powers) < (m + 1) // 2:
            powers.append(powers[-1] @ A2)
        U = A @ sum(b[2 * k + 1] * powers[k] for k in range(len(powers)))
        V = sum(b[2 * k] * powers[k] for k in range(len(powers)))
    else:
        A4 = A2 @ A2
        A6 = A4 @ A2
        U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * I)
        V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * I
    return torch.linalg.solve(V - U, V + U)


def _expm_impl(A: Tensor) -> Tensor:
    if torch.compiler.is_compiling() or A.numel() == 0:
        return torch.linalg.matrix_exp(A)
    norm = _norm1(A)
    finite = torch.isfinite(norm)
    norm = torch.where(finite, norm, torch.zeros_like(norm))
    table = _expm_table(A.dtype)
    worst = float(norm.max())
    for m, theta, b in table:  # the cheapest degree that covers the whole batch without scaling
        if worst <= theta:
            out = _pade_exp(A, b)
            break
    else:
        m, theta, b = table[-1]
        s = torch.ceil(torch.log2(norm / theta)).clamp_min(0)
        scale = torch.pow(2.0, -s).to(A.dtype)
        X = _pade_exp(A * scale[..., None, None], b)
        for k in range(_data_count(s)):
            X = torch.where((k < s)[..., None, None], X @ X, X)
        out = X
    return torch.where(finite[..., None, None], out, torch.full_like(out, float("nan")))


def _block(A: Tensor, E: Tensor) -> Tuple[Tensor, Tensor]:
    """[[A, c·E], [0, A]] with c chosen so that ‖c·E‖₁ ≈ ‖A‖₁ (the Fréchet derivative is linear in E)."""
    nA = _norm1(A)
    nE = _norm1(E)
    ok = nE > 0
    c = torch.where(ok, torch.clamp_min(nA, 1.0) / torch.where(ok, nE, torch.ones_like(nE)), torch.ones_like(nE))
    c = c.to(A.dtype)[..., None, None]
    top = torch.cat([A, c * E], -1)
    bottom = torch.cat([torch.zeros_like(A), A], -1)
    return torch.cat([top, bottom], -2), c


def _frechet(fn, A: Tensor, E: Tensor) -> Tensor:
    """L_f(A, E), the upper-right block of f([[A, E], [0, A]]) (docs/theory.md eq. 47)."""
    n = A.shape[-1]
    M, c = _block(A, E)
    return fn(M)[..., :n, n:] / c


def _setup(ctx, inputs, output):
    ctx.save_for_backward(inputs[0])
    ctx.save_for_forward(inputs[0])


def _make(name, impl):
    def backward(ctx, G):
        (A,) = ctx.saved_tensors
        return _frechet(apply, A.mT.conj(), G)

    def jvp(ctx, dA):
        (A,) = ctx.saved_tensors
        return _frechet(apply, A, dA)

    def vmap(info, in_dims, A):
        # the maps are batched already: move the vmapped dim to the front and call them
        (bdim,) = in_dims
        return apply(A if bdim is None else A.movedim(bdim, 0)), (None if bdim is None else 0)

    attrs = dict(
        forward=staticmethod(impl), setup_context=staticmethod(_setup), backward=staticmethod(backward),
        vmap=staticmethod(vmap), __module__="torchlie.linalg",
    )
    eager = type(name, (torch.autograd.Function,), dict(attrs, jvp=staticmethod(jvp)))
    traced = type(name + "Traced", (torch.autograd.Function,), attrs)

    def apply(A):
        if torch.compiler.is_compiling():
            if _traced_under_autodiff():
                _c.refuse_traced_autodiff()
            return traced.apply(A)
        return eager.apply(A)

    return apply


_expm_fn = _make("Expm", _expm_impl)


def expm(A: Tensor) -> Tensor:
    """``(..., n, n) -> (..., n, n)``: the matrix exponential exp(A) = Σ Aᵏ/k! (docs/theory.md eq. 41).

    Real or complex input; float16/bfloat16 are computed in float32. Scaling and squaring with the Padé
    approximant of degree chosen by ‖A‖₁ (docs/theory.md eq. 42). Gradients: the adjoint Fréchet derivative
    (exact, any order).
    A non-finite matrix gives NaN for that batch element only.
    """
    X = _prep("expm", A)
    return _expm_fn(X).to(A.dtype)


# ------------------------------------------------------------------------------------------------
# logm
# ------------------------------------------------------------------------------------------------
def _sqrtm_db(A: Tensor, iters: int, eager: bool) -> Tuple[Tensor, Tensor]:
    """Principal square root by the determinant-scaled product form of Denman–Beavers (Higham 2008, ch. 6;
    docs/theory.md eq. 44).

    M₀ = X₀ = A; μ = |det M|^(−1/2n); X ← ½μX(I + μ⁻²M⁻¹); M ← ½(I + (μ²M + μ⁻²M⁻¹)/2); M → I,
    X → A^(1/2). Returns X and a mask of the batch elements that converged.
    """
    n = A.shape[-1]
    I = _eye_like(A)
    tol = 10.0 * n * torch.finfo(A.dtype).eps
    X, M = A, A
    done = torch.zeros(A.shape[:-2], dtype=torch.bool, device=A.device)
    for _ in range(iters):
        Minv, info = torch.linalg.inv_ex(M)
        bad = info != 0
        mu = torch.linalg.det(M).abs().pow(-0.5 / n)
        mu = torch.where(torch.isfinite(mu) & (mu > 0), mu, torch.ones_like(mu)).to(A.dtype)[..., None, None]
        mu = torch.where((_norm1(M - I) > 1e-2)[..., None, None], mu, torch.ones_like(mu))  # scale early only
        X_new = 0.5 * mu * (X @ (I + Minv / (mu * mu)))
        M_new = 0.5 * (I + 0.5 * (mu * mu * M + Minv / (mu * mu)))
        keep = done[..., None, None]
        X = torch.where(keep, X, X_new)
        M = torch.where(keep, M, M_new)
        done = done | ((_norm1(M - I) <= tol) & ~bad)
        if eager and bool(done.all()):
            break
    return X, done


def _log_pade(X: Tensor) -> Tensor:
    """[m/m] Padé approximant of log(I + X) in partial fractions: Σ w_j·X·(I + x_j·X)⁻¹ (Higham 2001;
    docs/theory.md eq. 45)."""
    I = _eye_like(X)
    nodes, weights = _pade_log_rule()
    out = 0
    for x, w in zip(nodes, weights):
        out = out + w * torch.linalg.solve_ex(I + x * X, X)[0]
    return out


def _logm_impl(A: Tensor) -> Tensor:
    if A.dtype in (torch.float32, torch.complex64):
        # Each square root costs a few units of the working precision, and the last one leaves
        # ‖X − I‖ ~ 0.1, so single precision would end near 2e-5 relative; working in double is cheap.
        wide = torch.float64 if A.dtype == torch.float32 else torch.complex128
        return _logm_impl(A.to(wide)).to(A.dtype)
    eager = not torch.compiler.is_compiling()
    I = _eye_like(A)
    X = A
    s = torch.zeros(A.shape[:-2], dtype=A.real.dtype, device=A.device)
    ok = torch.isfinite(_norm1(A))
    X = torch.where(ok[..., None, None], X, I)
    need = _norm1(X - I) > _LOG_THETA
    for k in range(_MAX_ROOTS if eager else len(COMPILED_DB_SCHEDULE)):
        if eager and not bool(need.any()):
            break
        root, conv = _sqrtm_db(X, _MAX_DB_ITERS if eager else COMPILED_DB_SCHEDULE[k], eager)
        X = torch.where(need[..., None, None], root, X)
        ok = ok & (conv | ~need)
        s = s + need.to(s.dtype)
        need = need & (_norm1(X - I) > _LOG_THETA)
    ok = ok & ~need
    L = _log_pade(X - I) * torch.pow(2.0, s).to(A.dtype)[..., None, None]
    return torch.where(ok[..., None, None], L, torch.full_like(L, float("nan")))


_logm_fn = _make("Logm", _logm_impl)


def _negative_axis_indices(A: Tensor) -> list:
    ev = torch.linalg.eigvals(A)
    scale = _norm1(A).clamp_min(torch.finfo(A.real.dtype).tiny)[..., None]
    on_axis = (ev.imag.abs() <= 1e3 * torch.finfo(A.real.dtype).eps * scale) & (ev.real <= 0)
    return torch.nonzero(on_axis.any(-1).reshape(-1)).flatten().tolist()


def logm(A: Tensor, check: bool = False) -> Tensor:
    """``(..., n, n) -> (..., n, n)``: the principal matrix logarithm (docs/theory.md eqs. 43-45).

    Defined when A has no eigenvalue on the closed negative real axis (0 included); such a batch element
    gives NaN and the rest of the batch is unaffected, or, with ``check=True``, a ``ValueError`` lists the
    offending (flattened) batch indices. Real input gives real output. Gradients: the adjoint Fréchet
    derivative of the principal logarithm (exact, any order).
    """
    X = _prep("logm", A)
    if X.shape[-1] == 0:  # the logarithm of the empty matrix is the empty matrix
        return A.clone()
    if check:
        bad = _negative_axis_indices(X)
        if bad:
            raise ValueError(
                "torchlie.linalg.logm: A has an eigenvalue on the closed negative real axis, so no principal"
                f" logarithm, at flat batch indices {bad[:20]}"
            )
    return _logm_fn(X).to(A.dtype)


def _divergent_indices(D: Tensor) -> list:
    """Flat batch indices where ‖D‖₂ ≥ 1 (non-finite elements are not listed: they give NaN)."""
    finite = torch.isfinite(D).all(-1).all(-1)  # the SVD of the norm would raise on them
    D_finite = torch.where(finite[..., None, None], D.detach(), torch.zeros_like(D.detach()))
    radius = torch.linalg.matrix_norm(D_finite, ord=2) if D.numel() else D.new_zeros(D.shape[:-2]).real
    return torch.nonzero(~(radius < 1).reshape(-1)).flatten().tolist()


def logm_series(A: Tensor, terms: int = 60) -> Tensor:
    """``(..., n, n) -> (..., n, n)``: log(A) = Σₖ₌₁ (−1)^(k+1)(A − I)ᵏ/k, ``terms`` terms
    (docs/theory.md eq. 46).

    For teaching and tests: it converges only for ‖A − I‖ < 1, and slowly near 1 (the error after K
    terms is about ‖A − I‖^(K+1)/(K+1)). Raises ``ValueError`` where ‖A − I‖₂ ≥ 1. Differentiated by
    autograd through the (polynomial) sum. Under ``torch.compile`` and ``torch.export`` the check is skipped
    (it reads data), and such an input gives the divergent partial sum.
    """
    X = _prep("logm_series", A)
    if terms < 1:
        raise ValueError(f"torchlie.linalg.logm_series: terms must be ≥ 1, got {terms}")
    D = X - _eye_like(X)
    bad = [] if torch.compiler.is_compiling() else _divergent_indices(D)  # a data check: eager only
    if bad:
        raise ValueError(
            "torchlie.linalg.logm_series: the power series (docs/theory.md eq. 46) converges only for ‖A − I‖ < 1;"
            f" ‖A − I‖₂ ≥ 1 at flat batch indices {bad[:20]}"
        )
    out = torch.zeros_like(D)
    P = D
    for k in range(1, terms + 1):
        out = out + ((-1.0) ** (k + 1) / k) * P
        P = P @ D
    out = out * (1.0 + _c.nonfinite(D, 2))  # NaN (value and gradient) where D is not finite
    return out.to(A.dtype)

