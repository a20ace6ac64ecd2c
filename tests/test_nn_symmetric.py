"""nn.SO3FromSymmetricMatrix: the rotation of the smallest eigenvalue's eigenvector of a symmetric 4 × 4 matrix
(Peretroukhin et al., RSS 2020), with the closed-form derivative that stays finite where eigenvalues repeat."""

import pytest
import torch
import torch._dynamo.testing

import torchlie as tl
from torchlie import nn as tnn

pytestmark = pytest.mark.both_backends

D = torch.float64
LAYER = tnn.SO3FromSymmetricMatrix()
_TRIU = torch.triu_indices(4, 4)  # row by row: the layer's documented entry order


def to_matrix(x):
    """The symmetric A of the 10 entries, written independently of the layer."""
    A = torch.zeros(*x.shape[:-1], 4, 4, dtype=x.dtype)
    A[..., _TRIU[0], _TRIU[1]] = x
    return A + A.mT - torch.diag_embed(A.diagonal(dim1=-2, dim2=-1))


def to_entries(A):
    return A[..., _TRIU[0], _TRIU[1]]


def with_eigenvalues(lam, seed):
    """Entries of V·diag(λ)·Vᵀ for a random orthogonal V."""
    gen = torch.Generator().manual_seed(seed)
    V, _ = torch.linalg.qr(torch.randn(4, 4, generator=gen, dtype=D))
    return to_entries(V @ torch.diag(torch.tensor(lam, dtype=D)) @ V.T)


def test_entry_order_is_the_upper_triangle_row_by_row():
    x = torch.arange(10, dtype=D)
    assert to_matrix(x).tolist() == [[0, 1, 2, 3], [1, 4, 5, 6], [2, 5, 7, 8], [3, 6, 8, 9]]


@pytest.mark.parametrize("batch", [(), (1,), (7,), (2, 3, 4)])
def test_output_is_a_rotation_of_the_batch_shape(batch):
    x = torch.randn(*batch, 10, generator=torch.Generator().manual_seed(0), dtype=D)
    R = LAYER(x)
    assert R.shape == batch + (3, 3)
    assert tl.so3.check(R, atol=1e-12).all()


def test_matches_the_eigenvector_definition():
    x = torch.randn(50, 10, generator=torch.Generator().manual_seed(1), dtype=D)
    A = to_matrix(x)
    lam, V = torch.linalg.eigh(A)
    q = V[..., 0]
    R = LAYER(x)
    assert (R - tl.so3.from_quaternion(q)).abs().max() < 1e-13
    # its quaternion is ±q, and q minimises qᵀAq over unit quaternions: the smallest eigenvalue
    qr = tl.so3.to_quaternion(R)
    assert ((qr * q).sum(-1).abs() - 1).abs().max() < 1e-12
    assert ((qr[..., None, :] @ A @ qr[..., :, None])[..., 0, 0] - lam[..., 0]).abs().max() < 1e-12
    other = torch.nn.functional.normalize(torch.randn(50, 100, 4, dtype=D), dim=-1)
    assert ((other[..., None, :] @ A[:, None] @ other[..., :, None])[..., 0, 0] >= lam[:, None, 0] - 1e-12).all()


def test_gradcheck_at_generic_matrices():
    x = torch.randn(3, 10, generator=torch.Generator().manual_seed(2), dtype=D, requires_grad=True)
    assert torch.autograd.gradcheck(LAYER, (x,), check_forward_ad=True)
    assert torch.autograd.gradgradcheck(LAYER, (x,))


REPEATED = [[-1.0, 2.0, 2.0, 5.0], [0.5, 3.0, 4.0, 4.0], [-2.0, 1.0, 1.0, 1.0]]


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "rounded"])
@pytest.mark.parametrize("lam", REPEATED, ids=["l2=l3", "l3=l4", "l2=l3=l4"])
def test_repeated_upper_eigenvalues_give_the_exact_finite_gradient(lam, exact):
    # the eigenvector of the simple λ₁ is smooth there; torch.linalg.eigh's own backward divides by λ₂ − λ₃,
    # which is 0 for the exact case: a diagonal A (the smallest eigenvalue third, so q is the y axis)
    if exact:
        x = to_entries(torch.diag(torch.tensor([lam[1], lam[2], lam[0], lam[3]], dtype=D))).requires_grad_()
        assert (torch.linalg.eigvalsh(to_matrix(x.detach())).diff() == 0).any()
    else:
        x = with_eigenvalues(lam, seed=3).requires_grad_()
        assert (torch.linalg.eigvalsh(to_matrix(x.detach())).diff().abs() < 1e-12).any()
    R = LAYER(x)
    (g,) = torch.autograd.grad((R * torch.linspace(-1, 1, 9, dtype=D).reshape(3, 3)).sum(), x)
    assert torch.isfinite(g).all() and g.abs().max() > 1e-3
    assert torch.autograd.gradcheck(LAYER, (x,), check_forward_ad=True)


def test_repeated_smallest_eigenvalue_gives_a_finite_bounded_gradient():
    # λ₁ = λ₂: the eigenvector is not unique and the true derivative infinite; the gap is clamped at √ε·max|λ|
    x = with_eigenvalues([1.0, 1.0, 3.0, 4.0], seed=4).requires_grad_()
    R = LAYER(x)
    (g,) = torch.autograd.grad(R.sum(), x)
    assert tl.so3.check(R).all()
    assert torch.isfinite(g).all() and g.abs().max() < 10.0 / torch.finfo(D).eps ** 0.5


@pytest.mark.parametrize("dtype", [torch.float32, torch.float16, torch.bfloat16])
def test_dtypes_are_kept(dtype):
    x = torch.randn(6, 10, generator=torch.Generator().manual_seed(5), dtype=D)
    R = LAYER(x.to(dtype))
    assert R.dtype == dtype
    tol = 1e-5 if dtype == torch.float32 else 2e-2
    # the rotation depends on A only up to the rounding of x: compare with the float64 map of the rounded x
    assert (R.double() - LAYER(x.to(dtype).double())).abs().max() < tol


def test_non_finite_entry_makes_its_rotation_and_gradient_nan():
    x = torch.randn(3, 10, generator=torch.Generator().manual_seed(6), dtype=D)
    x[1, 4] = float("nan")
    x.requires_grad_()
    R = LAYER(x)
    assert R[1].isnan().all() and torch.isfinite(R[[0, 2]]).all()
    (g,) = torch.autograd.grad(R.sum(), x)
    assert g[1].isnan().all() and torch.isfinite(g[[0, 2]]).all()


def test_bad_input_names_the_layer():
    f = r"torchlie\.nn\.SO3FromSymmetricMatrix: "
    with pytest.raises(ValueError, match=f + r"x must have shape \(\.\.\., 10\), got \(4, 9\)"):
        LAYER(torch.zeros(4, 9))
    with pytest.raises(TypeError, match=f + r".* real floating dtype"):
        LAYER(torch.zeros(4, 10, dtype=torch.int64))


def test_compile_fullgraph_dynamic_one_graph():
    torch._dynamo.reset()
    cnt = torch._dynamo.testing.CompileCounter()
    layer = tnn.SO3FromSymmetricMatrix()
    compiled = torch.compile(layer, fullgraph=True, dynamic=True, backend=cnt)
    with torch._dynamo.config.patch(error_on_recompile=True):
        for n in (5, 7, 11, 13):
            x = torch.randn(n, 10, generator=torch.Generator().manual_seed(n), dtype=D, requires_grad=True)
            out, ref = compiled(x), layer(x)
            w = torch.linspace(-1, 1, 9, dtype=D).reshape(3, 3)
            (g_out,) = torch.autograd.grad((out * w).sum(), x)
            (g_ref,) = torch.autograd.grad((ref * w).sum(), x)
            assert (out - ref).abs().max() < 1e-12 and (g_out - g_ref).abs().max() < 1e-10
    assert cnt.frame_count == 1


def test_compile_aot_eager_traces_the_backward():
    torch._dynamo.reset()
    layer = tnn.SO3FromSymmetricMatrix()
    compiled = torch.compile(lambda x: layer(x).sum(), fullgraph=True, dynamic=True, backend="aot_eager")
    x = torch.randn(6, 10, generator=torch.Generator().manual_seed(7), dtype=D, requires_grad=True)
    (g,) = torch.autograd.grad(compiled(x), x)
    (g_ref,) = torch.autograd.grad(layer(x).sum(), x)
    assert (g - g_ref).abs().max() < 1e-12
