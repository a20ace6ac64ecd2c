"""torchlie.linalg: expm, logm, logm_series against scipy and torch, derivatives, transforms, errors."""

import numpy as np
import pytest
import scipy.linalg
import torch
from torch import func
from torch.autograd import gradcheck, gradgradcheck

import torchlie as tl
from torchlie import linalg

SIZES = [2, 3, 4, 6, 10]


def well_conditioned(batch, n, max_norm=2.0, seed=0, dtype=torch.float64):
    """A = expm(B) with ‖B‖₂ ≤ max_norm."""
    gen = torch.Generator().manual_seed(seed)
    B = torch.randn(batch, n, n, generator=gen, dtype=torch.float64)
    B = B / torch.linalg.matrix_norm(B, ord=2)[..., None, None] * max_norm * torch.rand(batch, 1, 1, generator=gen, dtype=torch.float64)
    return torch.linalg.matrix_exp(B).to(dtype), B.to(dtype)


def rel(a, b):
    return ((a - b).norm(dim=(-1, -2)) / b.norm(dim=(-1, -2))).max().item()


@pytest.mark.parametrize("n", SIZES)
def test_logm_matches_scipy_float64(n):
    A, _ = well_conditioned(40, n, seed=n)
    ref = torch.from_numpy(np.stack([scipy.linalg.logm(a) for a in A.numpy()]).real)
    L = linalg.logm(A)
    assert L.dtype == torch.float64 and not L.is_complex()
    assert rel(L, ref) < 1e-12
    assert rel(linalg.expm(L), A) < 1e-12


@pytest.mark.parametrize("n", SIZES + [16])
def test_expm_matches_torch(n):
    _, B = well_conditioned(20, n, max_norm=2.0, seed=n)
    gen = torch.Generator().manual_seed(100 + n)  # not the global RNG: the result must not depend on test order
    big = 15 * torch.randn(5, n, n, dtype=torch.float64, generator=gen)  # exercises scaling and squaring
    tiny = 1e-3 * torch.randn(5, n, n, dtype=torch.float64, generator=gen)  # the low-degree approximants
    for X in (B, big, tiny, torch.cat([B[:3], big[:2], tiny[:2]])):
        assert rel(linalg.expm(X), torch.linalg.matrix_exp(X)) < 1e-13


def test_float32_within_1e_5():
    A, B = well_conditioned(30, 4, seed=1)
    L32 = linalg.logm(A.float())
    assert rel(L32.double(), linalg.logm(A)) < 1e-5
    assert rel(linalg.expm(B.float()).double(), linalg.expm(B)) < 1e-5


def test_complex_input():
    A = torch.randn(3, 4, 4, dtype=torch.complex128) * 0.5
    E = linalg.expm(A)
    assert torch.allclose(E, torch.linalg.matrix_exp(A), atol=1e-13)
    assert torch.allclose(linalg.logm(E), A, atol=1e-12)


def test_logm_of_group_elements_equals_group_logs():
    # the principal logarithm (docs/theory.md eq. 43) and each group's closed-form log agree where both are
    # defined (θ < π), made a test
    gen = torch.Generator().manual_seed(0)
    for g in (tl.so2, tl.so3, tl.se2, tl.se3):
        X = g.rand(200, generator=gen, dtype=torch.float64)
        xi = g.log(X)
        keep = xi[..., -(1 if g in (tl.so2, tl.se2) else 3):].norm(dim=-1) < 3.0
        assert torch.allclose(linalg.logm(X[keep]), g.hat(xi[keep]), atol=1e-12)
        assert torch.allclose(linalg.expm(g.hat(xi)), g.exp(xi), atol=1e-13)


def test_negative_real_eigenvalues_give_nan_only_there():
    A, _ = well_conditioned(4, 3, seed=2)
    A[1] = torch.diag(torch.tensor([-1.0, 2.0, 3.0], dtype=torch.float64))
    A[2] = torch.zeros(3, 3, dtype=torch.float64)  # eigenvalue 0
    L = linalg.logm(A)
    assert torch.isnan(L[1]).all() and torch.isnan(L[2]).all()
    assert torch.isfinite(L[[0, 3]]).all()
    assert torch.allclose(linalg.expm(L[[0, 3]]), A[[0, 3]], atol=1e-12)
    with pytest.raises(ValueError, match=r"negative real axis.*flat batch indices \[1, 2\]"):
        linalg.logm(A, check=True)
    linalg.logm(A[[0, 3]], check=True)


def test_logm_series():
    gen = torch.Generator().manual_seed(3)
    D = torch.randn(5, 3, 3, generator=gen, dtype=torch.float64)
    D = 0.5 * D / torch.linalg.matrix_norm(D, ord=2)[..., None, None]
    A = torch.eye(3, dtype=torch.float64) + D
    assert rel(linalg.logm_series(A, terms=80), linalg.logm(A)) < 1e-12
    with pytest.raises(ValueError, match=r"converges only for ‖A − I‖ < 1.*flat batch indices \[1\]"):
        B = A.clone()
        B[1] = 3 * torch.eye(3, dtype=torch.float64)
        linalg.logm_series(B)
    x = A[:2].clone().requires_grad_()
    assert gradcheck(lambda a: linalg.logm_series(a, terms=40), (x,))


@pytest.mark.parametrize("fn", ["expm", "logm"])
def test_bad_input(fn):
    f = getattr(linalg, fn)
    with pytest.raises(ValueError, match=rf"torchlie\.linalg\.{fn}: A must have shape \(\.\.\., n, n\), got \(3, 4\)"):
        f(torch.zeros(3, 4))
    with pytest.raises(ValueError, match=r"got \(3,\)"):
        f(torch.zeros(3))
    with pytest.raises(TypeError, match=rf"torchlie\.linalg\.{fn}: .* got torch.int64"):
        f(torch.zeros(3, 3, dtype=torch.int64))
    assert f(torch.zeros(0, 2, 2)).shape == (0, 2, 2)
    assert f(torch.eye(3, dtype=torch.float16)).dtype == torch.float16


@pytest.mark.parametrize("fn", ["expm", "logm"])
def test_gradcheck_and_gradgradcheck(fn):
    f = getattr(linalg, fn)
    A, B = well_conditioned(2, 3, max_norm=1.5, seed=4)
    x = (A if fn == "logm" else B).clone().requires_grad_()
    assert gradcheck(f, (x,), check_forward_ad=True)
    assert gradgradcheck(f, (x,), fast_mode=True)


def test_gradient_against_autograd_through_the_series():
    A, _ = well_conditioned(3, 4, max_norm=0.3, seed=5)
    G = torch.randn(3, 4, 4, dtype=torch.float64)
    x = A.clone().requires_grad_()
    (g1,) = torch.autograd.grad((linalg.logm(x) * G).sum(), x)
    (g2,) = torch.autograd.grad((linalg.logm_series(x, terms=120) * G).sum(), x)
    assert torch.allclose(g1, g2, atol=1e-12)
    (g3,) = torch.autograd.grad((linalg.expm(x) * G).sum(), x)
    (g4,) = torch.autograd.grad((torch.linalg.matrix_exp(x) * G).sum(), x)
    assert torch.allclose(g3, g4, atol=1e-12)


@pytest.mark.parametrize("fn", ["expm", "logm"])
def test_torch_func(fn):
    f = getattr(linalg, fn)
    A, B = well_conditioned(3, 3, max_norm=1.0, seed=6)
    X = A if fn == "logm" else B
    assert torch.allclose(func.vmap(f)(X), f(X), atol=1e-13)
    assert torch.allclose(func.vmap(func.vmap(f))(X[:, None]), f(X)[:, None], atol=1e-13)
    Jr = func.jacrev(f)(X[0])
    Jf = func.jacfwd(f)(X[0])
    assert torch.allclose(Jr, Jf, atol=1e-10)
    loss = lambda a: f(a).pow(2).sum()
    H = func.hessian(loss)(X[0])
    H2 = func.jacrev(func.jacrev(loss))(X[0])
    assert torch.allclose(H, H2, atol=1e-8)
    per = func.vmap(func.grad(loss))(X)
    assert torch.allclose(per[1], func.grad(loss)(X[1]), atol=1e-12)


def test_torch_compile_fullgraph():
    torch._dynamo.reset()

    def loss(a):
        return linalg.logm(a).pow(2).sum() + linalg.expm(0.1 * a).sum()

    A, _ = well_conditioned(4, 3, max_norm=1.0, seed=7)
    x = A.clone().requires_grad_()
    ref = loss(x)
    (ref_g,) = torch.autograd.grad(ref, x)
    compiled = torch.compile(loss, fullgraph=True, backend="aot_eager")
    out = compiled(x)
    (g,) = torch.autograd.grad(out, x)
    assert torch.allclose(out, ref, atol=1e-11)
    assert torch.allclose(g, ref_g, atol=1e-10)
    torch._dynamo.reset()
