"""so3.mean and se3.mean: the chordal mean against scipy, the Karcher mean against a long run of its own
iteration and against its first-order condition, invariances, dims and weights, gradients, one compiled graph,
non-finite input and bad input."""

import pytest
import torch
import torch._dynamo.testing

import torchlie as tl

pytestmark = pytest.mark.both_backends

D = torch.float64
METHODS = ["chordal", "geodesic"]


def _cloud(g, n, spread, seed, batch=()):
    """n samples (the first batch dim) about a random centre, exp of a Gaussian tangent of std ``spread``."""
    gen = torch.Generator().manual_seed(seed)
    C = g.rand(*batch, generator=gen, dtype=D)
    xi = spread * torch.randn(n, *batch, g.DOF, generator=gen, dtype=D)
    return g.compose(C, g.exp(xi))


def _weights(shape, seed):
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed), dtype=D) + 0.1


# ------------------------------------------------------------------------------------------------
# chordal: scipy's Rotation.mean (Markley's quaternion mean, the same minimiser)
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("spread", [0.1, 1.0, 10.0])
def test_chordal_mean_matches_scipy(spread):
    Rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    R = _cloud(tl.so3, 40, spread, seed=1)
    w = _weights((40,), seed=2)
    for weights in (None, w):
        M = tl.so3.mean(R, weights)
        ref = Rotation.from_matrix(R.numpy()).mean(weights=None if weights is None else weights.numpy())
        err = (M - torch.from_numpy(ref.as_matrix())).abs().max().item()
        assert err < 1e-12, err
        # SE(3): the rotation is the same mean, the translation the weighted mean
        T = tl.se3.identity(40, dtype=D)
        T[:, :3, :3], T[:, :3, 3] = R, torch.randn(40, 3, generator=torch.Generator().manual_seed(3), dtype=D)
        MT = tl.se3.mean(T, weights)
        t_ref = T[:, :3, 3].mean(0) if weights is None else (w[:, None] * T[:, :3, 3]).sum(0) / w.sum()
        assert (MT[:3, :3] - torch.from_numpy(ref.as_matrix())).abs().max() < 1e-12
        assert (MT[:3, 3] - t_ref).abs().max() < 1e-14 and MT[3].tolist() == [0.0, 0.0, 0.0, 1.0]


# ------------------------------------------------------------------------------------------------
# geodesic: a long run, the first-order condition, slerp
# ------------------------------------------------------------------------------------------------
# (spread, iterations): clustered and well-spread samples with the default 10 steps; very spread ones (std 1 rad
# per axis, some samples more than π/2 from the mean) need more
CLOUDS = [(0.02, None), (0.5, None), (1.0, 25)]


@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
@pytest.mark.parametrize("spread,iterations", CLOUDS, ids=["clustered", "spread", "very_spread"])
def test_karcher_mean_converges_to_the_reference_and_its_first_order_condition(g, spread, iterations):
    X = _cloud(g, 60, spread, seed=3)
    kw = {} if iterations is None else {"iterations": iterations}
    for w in (None, _weights((60,), seed=4)):
        ref = g.mean(X, w, method="geodesic", iterations=200)
        M = g.mean(X, w, method="geodesic", **kw)
        err = (M - ref).abs().max().item()
        assert err < 1e-10, err
        wn = torch.full((60,), 1 / 60, dtype=D) if w is None else w / w.sum()
        grad = (wn[:, None] * g.minus(X, ref)).sum(0)  # Σ w_i·log(M⁻¹X_i) = 0 at the mean
        assert grad.abs().max() < 1e-13, grad
        assert g.check(M).item()
    # the chordal start is not already the Karcher mean: the steps do something
    assert (g.mean(X, method="chordal") - ref).abs().max() > 1e-9 or spread < 0.1


def test_karcher_mean_of_two_rotations_is_the_slerp_point():
    R = _cloud(tl.so3, 2, 1.0, seed=5)
    for t in (0.2, 0.5, 0.9):
        M = tl.so3.mean(R, torch.tensor([1 - t, t], dtype=D), method="geodesic", iterations=30)
        assert (M - tl.so3.interpolate(R[0], R[1], t)).abs().max() < 1e-13


def test_se3_geodesic_rotation_is_the_so3_karcher_mean():
    T = _cloud(tl.se3, 30, 0.7, seed=6)
    w = _weights((30,), seed=7)
    M = tl.se3.mean(T, w, method="geodesic")
    assert (M[:3, :3] - tl.so3.mean(T[:, :3, :3], w, method="geodesic")).abs().max() < 1e-13


# ------------------------------------------------------------------------------------------------
# invariances
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_so3_mean_is_bi_invariant(method):
    R = _cloud(tl.so3, 25, 0.6, seed=8)
    w = _weights((25,), seed=9)
    A, B = tl.so3.rand(2, generator=torch.Generator().manual_seed(10), dtype=D)
    M = tl.so3.mean(R, w, method=method)
    assert (tl.so3.mean(A @ R, w, method=method) - A @ M).abs().max() < 1e-13
    assert (tl.so3.mean(R @ B, w, method=method) - M @ B).abs().max() < 1e-13
    assert (tl.so3.mean(R.mT, w, method=method) - M.mT).abs().max() < 1e-13


def test_se3_means_invariances():
    T = _cloud(tl.se3, 25, 0.6, seed=11)
    w = _weights((25,), seed=12)
    A, B = tl.se3.rand(2, generator=torch.Generator().manual_seed(13), dtype=D)
    for method in METHODS:  # both left-invariant
        M = tl.se3.mean(T, w, method=method)
        assert (tl.se3.mean(A @ T, w, method=method) - A @ M).abs().max() < 1e-12
    # the geodesic (bi-invariant) mean also under right multiplication and inversion (which change the chordal
    # start, so run to convergence); the chordal one not
    M = tl.se3.mean(T, w, method="geodesic", iterations=30)
    assert (tl.se3.mean(T @ B, w, method="geodesic", iterations=30) - M @ B).abs().max() < 1e-12
    Mi = tl.se3.mean(tl.se3.inverse(T), w, method="geodesic", iterations=30)
    assert (Mi - tl.se3.inverse(M)).abs().max() < 1e-12
    Mc = tl.se3.mean(T, w)
    assert (tl.se3.mean(T @ B, w) - Mc @ B).abs().max() > 1e-3


# ------------------------------------------------------------------------------------------------
# dims and weights
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
@pytest.mark.parametrize("method", METHODS)
def test_dim_and_weights_broadcasting(g, method):
    X = _cloud(g, 5, 0.5, seed=14, batch=(3, 4))  # (5, 3, 4, n, n)
    w = _weights((5, 3, 4), seed=15)
    per = torch.stack([torch.stack([g.mean(X[:, i, j], w[:, i, j], method=method) for j in range(4)])
                       for i in range(3)])
    assert g.mean(X, w, method=method).shape == X.shape[1:]
    assert (g.mean(X, w, method=method) - per).abs().max() < 1e-13
    # the same mean with dim moved: negative dims count from the last batch dim (the matrix dims excluded)
    Y = X.movedim(0, 2)  # (3, 4, 5, n, n)
    for dim in (2, -1):
        assert (g.mean(Y, w.movedim(0, 2), dim=dim, method=method) - per).abs().max() < 1e-13
    # weights broadcast to the batch shape: one weight per sample, shared over the other dims
    w5 = _weights((5,), seed=16)
    ref = g.mean(Y, w5.expand(3, 4, 5), dim=-1, method=method)
    assert (g.mean(Y, w5, dim=-1, method=method) - ref).abs().max() == 0
    assert (g.mean(X, w5[:, None, None], method=method) - g.mean(X, w5[:, None, None].expand(5, 3, 4),
                                                                  method=method)).abs().max() == 0
    # normalised: scaling them changes nothing; uniform weights are the default
    assert (g.mean(X, 7.0 * w, method=method) - g.mean(X, w, method=method)).abs().max() < 1e-14
    assert (g.mean(X, torch.ones(5, 1, 1, dtype=D), method=method) - g.mean(X, method=method)).abs().max() < 1e-14
    # a zero weight drops the sample
    w0 = torch.cat([w[:4], torch.zeros_like(w[4:])])
    assert (g.mean(X, w0, method=method) - g.mean(X[:4], w[:4], method=method)).abs().max() < 1e-13


@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
def test_dtypes_are_kept(g):
    X = _cloud(g, 6, 0.3, seed=17)
    for dtype in (torch.float32, torch.bfloat16):
        for method in METHODS:
            M = g.mean(X.to(dtype), method=method)
            assert M.dtype == dtype
            assert (M.double() - g.mean(X, method=method)).abs().max() < (1e-5 if dtype == torch.float32 else 2e-2)


# ------------------------------------------------------------------------------------------------
# gradients
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
@pytest.mark.parametrize("method", METHODS)
def test_gradcheck(g, method):
    # on the group: samples X·exp(δ_i) (log's gradient is the one along the group), and the weights
    X = _cloud(g, 4, 0.5, seed=18, batch=(2,))
    delta = torch.zeros(4, 2, g.DOF, dtype=D, requires_grad=True)
    w = _weights((4, 1), seed=19).requires_grad_()

    def f(delta, w):
        return g.mean(g.plus(X, delta), w, method=method, iterations=2)

    assert torch.autograd.gradcheck(f, (delta, w))


@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
@pytest.mark.parametrize("method", METHODS)
def test_compile_fullgraph_dynamic_one_graph(g, method):
    torch._dynamo.reset()  # f's code is compiled once per case: start from no cache
    cnt = torch._dynamo.testing.CompileCounter()
    # few steps: Dynamo unrolls the loop, so its tracing time grows with the count (and, with the Python
    # backend, tracing SE(3)'s exp and log Functions with their backward takes seconds: the SE(3) steps are
    # compiled without the gradient, which the SO(3) case checks through the same code)
    grad = g is tl.so3 or method == "chordal"

    def f(X, w):
        return g.mean(X, w, dim=-1, method=method, iterations=2)

    compiled = torch.compile(f, fullgraph=True, dynamic=True, backend=cnt)
    with torch._dynamo.config.patch(error_on_recompile=True):
        for n in (5, 7, 11):
            X = _cloud(g, 3, 0.5, seed=n, batch=(n,)).movedim(0, 1)  # (n, 3, m, m): average the 3
            w = _weights((3,), seed=n).requires_grad_(grad)
            out, ref = compiled(X, w), f(X, w)
            assert out.shape == X.shape[:1] + X.shape[2:]
            assert (out - ref).abs().max() < 1e-12
            if grad:
                g_out, g_ref = torch.autograd.grad(out.sum(), w)[0], torch.autograd.grad(ref.sum(), w)[0]
                assert (g_out - g_ref).abs().max() < 1e-10
    assert cnt.frame_count == 1


# ------------------------------------------------------------------------------------------------
# non-finite input: a reduction, so a NaN anywhere in the averaged dim makes that mean NaN
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_sample_makes_its_mean_nan(g, method, bad):
    X = _cloud(g, 5, 0.5, seed=20, batch=(3,))
    clean = g.mean(X, method=method)
    X[2, 1, 0, 1] = bad
    M = g.mean(X, method=method)
    assert M[1].isnan().all()
    assert torch.equal(M[[0, 2]], clean[[0, 2]])
    w = torch.ones(5, 3, dtype=D)
    w[0, 2] = float("nan")  # a non-finite weight too
    assert g.mean(_cloud(g, 5, 0.5, seed=20, batch=(3,)), w, method=method)[2].isnan().all()


def test_se3_mean_does_not_read_the_bottom_row():
    T = _cloud(tl.se3, 5, 0.5, seed=21)
    U = T.clone()
    U[3, 3, 0] = float("nan")
    for method in METHODS:
        assert torch.equal(tl.se3.mean(U, method=method), tl.se3.mean(T, method=method))


# ------------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("g", [tl.so3, tl.se3], ids=["so3", "se3"])
def test_bad_input_names_the_function(g):
    n = tl.so3 is g and "so3" or "se3"
    X = _cloud(g, 5, 0.5, seed=22, batch=(2,))
    f = rf"torchlie\.{n}\.mean: "
    with pytest.raises(ValueError, match=f + r"method must be 'chordal' or 'geodesic', got 'median'"):
        g.mean(X, method="median")
    with pytest.raises(ValueError, match=f + r"dim must be a batch dim .*\[-2, 2\) .*got 2"):
        g.mean(X, dim=2)
    with pytest.raises(ValueError, match=f + r"dim must be a batch dim .*got -3"):
        g.mean(X, dim=-3)
    with pytest.raises(ValueError, match=f + r"dim must be a batch dim .*\[0, 0\)"):
        g.mean(X[0, 0])  # no batch dim
    with pytest.raises(TypeError, match=f + r"dim must be an int"):
        g.mean(X, dim=(0,))
    with pytest.raises(ValueError, match=f + r"weights of shape \(5, 3\) do not broadcast to the batch shape \(5, 2\)"):
        g.mean(X, torch.ones(5, 3, dtype=D))
    with pytest.raises(ValueError, match=f + r"weights of shape \(2, 5, 2\) do not broadcast"):
        g.mean(X, torch.ones(2, 5, 2, dtype=D))  # would broadcast, but to a larger shape
    with pytest.raises(TypeError, match=f + r"weights must be real"):
        g.mean(X, torch.ones(5, 2, dtype=torch.complex128))
    with pytest.raises(ValueError, match=f + r"weights are on meta"):
        g.mean(X, torch.ones(5, 2, dtype=D, device="meta"))
    with pytest.raises(ValueError, match=f + r"iterations must be an int ≥ 0, got -1"):
        g.mean(X, method="geodesic", iterations=-1)
    with pytest.raises(ValueError, match=f + r".* must have shape"):
        g.mean(torch.zeros(5, 3, 4, dtype=D))
    with pytest.raises(TypeError, match=f + r".* real floating dtype"):
        g.mean(X.to(torch.int64))
    with pytest.raises(TypeError, match=f + r".* must be a torch.Tensor"):
        g.mean(X.tolist())
    # the weights' values: checked (a host sync) only under set_checks(True)
    neg = torch.ones(5, 2, dtype=D)
    neg[1, 0] = -1.0
    g.mean(X, neg)
    tl.set_checks(True)
    try:
        with pytest.raises(ValueError, match=f + r"weights must be non-negative with a positive sum"):
            g.mean(X, neg)
        with pytest.raises(ValueError, match=f + r"weights must be non-negative with a positive sum"):
            g.mean(X, torch.zeros(5, 1, dtype=D))
        g.mean(X, torch.ones(5, 2, dtype=D))
    finally:
        tl.set_checks(False)
