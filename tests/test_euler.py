"""so3.from_euler / so3.to_euler against scipy.spatial.transform.Rotation: all 24 convention strings (12
sequences, extrinsic and intrinsic), radians and degrees, random angles and a sweep through gimbal lock;
round trips, ranges, the lock choice (third angle 0), gradients, torch.compile, dtypes, bad input."""

import math
import warnings

import pytest
import torch
from torch.autograd import gradcheck, gradgradcheck

import torchlie as tl

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

pytestmark = pytest.mark.both_backends

TAIT_BRYAN = ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx"]
PROPER = ["xyx", "xzx", "yxy", "yzy", "zxz", "zyz"]
SEQS = TAIT_BRYAN + PROPER + [s.upper() for s in TAIT_BRYAN + PROPER]
OFFSETS = [1e-8, -1e-8, 1e-4, -1e-4]  # from the lock, besides 0
N = 64


def _proper(seq):
    return seq[0].lower() == seq[2].lower()


def _locks(seq):
    """The second angles of gimbal lock."""
    return [0.0, math.pi] if _proper(seq) else [-math.pi / 2, math.pi / 2]


def _random_angles(seq, n=N, seed=0):
    """First and third angles in [−π, π], the second in its range ([0, π] proper, [−π/2, π/2] Tait–Bryan)."""
    g = torch.Generator().manual_seed(seed)
    a = (torch.rand(n, 3, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    a[:, 1] = a[:, 1].abs() if _proper(seq) else a[:, 1] / 2
    return a


def _lock_angles(seq, offset, seed=1):
    """Random first and third angles, the second at each lock plus ``offset``."""
    a = torch.cat([_random_angles(seq, N // 2, seed + k) for k in range(2)])
    a[:, 1] = torch.tensor(_locks(seq), dtype=torch.float64).repeat_interleave(N // 2) + offset
    return a


def _wrapped(d):
    """An angle difference modulo 2π, in [−π, π) (scipy returns −π where we may return π − ulp)."""
    return torch.remainder(d + math.pi, 2 * math.pi) - math.pi


def _scipy_matrix(seq, angles, degrees=False):
    return torch.from_numpy(Rotation.from_euler(seq, angles.numpy(), degrees=degrees).as_matrix())


def _scipy_euler(seq, R, degrees=False):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock warning
        return torch.from_numpy(Rotation.from_matrix(R.numpy()).as_euler(seq, degrees=degrees))


def _all_angles(seq):
    """Random angles (also outside the principal ranges) and the sweep through and near the locks."""
    wide = torch.rand(N, 3, generator=torch.Generator().manual_seed(7), dtype=torch.float64) * 4 * math.pi - 2 * math.pi
    return torch.cat([_random_angles(seq), wide] + [_lock_angles(seq, o) for o in [0.0] + OFFSETS])


@pytest.mark.parametrize("seq", SEQS)
def test_from_euler_matches_scipy(seq):
    a = _all_angles(seq)
    assert (tl.so3.from_euler(a, seq) - _scipy_matrix(seq, a)).abs().max() < 1e-12
    deg = torch.rad2deg(a)
    assert (tl.so3.from_euler(deg, seq, degrees=True) - _scipy_matrix(seq, deg, degrees=True)).abs().max() < 1e-12


def test_from_euler_is_the_product_of_elementary_rotations():
    a = _random_angles("xyz")

    def Rx(t):
        c, s, o, z = t.cos(), t.sin(), torch.ones_like(t), torch.zeros_like(t)
        return torch.stack([o, z, z, z, c, -s, z, s, c], -1).unflatten(-1, (3, 3))

    def Ry(t):
        c, s, o, z = t.cos(), t.sin(), torch.ones_like(t), torch.zeros_like(t)
        return torch.stack([c, z, s, z, o, z, -s, z, c], -1).unflatten(-1, (3, 3))

    def Rz(t):
        c, s, o, z = t.cos(), t.sin(), torch.ones_like(t), torch.zeros_like(t)
        return torch.stack([c, -s, z, s, c, z, z, z, o], -1).unflatten(-1, (3, 3))

    al, be, ga = a.unbind(-1)
    assert torch.allclose(tl.so3.from_euler(a, "xyz"), Rz(ga) @ Ry(be) @ Rx(al), atol=1e-14)
    assert torch.allclose(tl.so3.from_euler(a, "XYZ"), Rx(al) @ Ry(be) @ Rz(ga), atol=1e-14)
    assert torch.allclose(tl.so3.from_euler(a, "zxz"), Rz(ga) @ Rx(be) @ Rz(al), atol=1e-14)
    assert torch.allclose(tl.so3.from_euler(a, "ZXZ"), Rz(al) @ Rx(be) @ Rz(ga), atol=1e-14)


@pytest.mark.parametrize("seq", SEQS)
def test_to_euler_round_trip_everywhere_and_scipy_away_from_lock(seq):
    # every rotation, at and near the lock included: from_euler(to_euler(R)) = R
    a = _all_angles(seq)
    haar = tl.so3.rand(N, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    R = torch.cat([tl.so3.from_euler(a, seq), haar])
    for degrees in (False, True):
        e = tl.so3.to_euler(R, seq, degrees=degrees)
        assert (tl.so3.from_euler(e, seq, degrees=degrees) - R).abs().max() < 1e-12
    # the angles themselves against scipy: random, and 1e-3 or more from the lock (the first and third angles
    # are conditioned like 1/distance: rounding of ~1e-16 in R is ~1e-16/distance in them, in scipy's too)
    far = torch.cat([_random_angles(seq, seed=5)] + [_lock_angles(seq, o) for o in (1e-3, -1e-3, 0.1, -0.1)])
    far = far[torch.stack([(far[:, 1] - lock).abs() for lock in _locks(seq)]).amin(0) >= 1e-3 * (1 - 1e-9)]
    R = tl.so3.from_euler(far, seq)
    assert _wrapped(tl.so3.to_euler(R, seq) - _scipy_euler(seq, R)).abs().max() < 1e-12
    deg = tl.so3.to_euler(R, seq, degrees=True) - _scipy_euler(seq, R, degrees=True)
    assert torch.remainder(deg + 180, 360).sub(180).abs().max() < 1e-10
    # 1e-4 from the lock: within the conditioning
    R = tl.so3.from_euler(torch.cat([_lock_angles(seq, o) for o in (1e-4, -1e-4)]), seq)
    assert _wrapped(tl.so3.to_euler(R, seq) - _scipy_euler(seq, R)).abs().max() < 1e-10


@pytest.mark.parametrize("seq", SEQS)
def test_angles_round_trip_exact_away_from_lock(seq):
    a = torch.cat([_random_angles(seq, seed=11)] + [_lock_angles(seq, o) for o in (1e-2, -1e-2)])
    inside = (a[:, 1] >= 0) & (a[:, 1] <= math.pi) if _proper(seq) else a[:, 1].abs() <= math.pi / 2
    a = a[inside]
    assert _wrapped(tl.so3.to_euler(tl.so3.from_euler(a, seq), seq) - a).abs().max() < 1e-12
    deg = torch.rad2deg(a)
    back = tl.so3.to_euler(tl.so3.from_euler(deg, seq, degrees=True), seq, degrees=True)
    assert torch.remainder(back - deg + 180, 360).sub(180).abs().max() < 1e-10


@pytest.mark.parametrize("seq", SEQS)
def test_ranges_and_gimbal_lock_choice(seq):
    e = tl.so3.to_euler(tl.so3.from_euler(_all_angles(seq), seq), seq)
    assert (e[:, [0, 2]] >= -math.pi).all() and (e[:, [0, 2]] <= math.pi).all()
    lo, hi = (0.0, math.pi) if _proper(seq) else (-math.pi / 2, math.pi / 2)
    assert (e[:, 1] >= lo).all() and (e[:, 1] <= hi).all()
    # exactly at the lock: the third angle is 0 (scipy's choice) and the angles are scipy's
    R = tl.so3.from_euler(_lock_angles(seq, 0.0), seq)
    e = tl.so3.to_euler(R, seq)
    assert (e[:, 2] == 0).all()
    assert _wrapped(e - _scipy_euler(seq, R)).abs().max() < 1e-12
    # 1e-8 off it, the decomposition is exact, so the third angle is not 0 (scipy's 1e-7 tolerance would zero it)
    R = tl.so3.from_euler(_lock_angles(seq, 1e-8), seq)
    assert (tl.so3.to_euler(R, seq)[:, 2].abs() > 1e-6).any()


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_gradients_finite_at_and_near_lock(seq):
    for offset in [0.0] + OFFSETS:
        a = _lock_angles(seq, offset).requires_grad_()
        R = tl.so3.from_euler(a, seq).detach().requires_grad_()
        e = tl.so3.to_euler(R, seq)
        for m in range(3):
            (gR,) = torch.autograd.grad(e[:, m].sum(), R, retain_graph=True)
            assert torch.isfinite(gR).all(), (offset, m)
        (ga,) = torch.autograd.grad(tl.so3.to_euler(tl.so3.from_euler(a, seq), seq).sum(), a)
        assert torch.isfinite(ga).all(), offset


@pytest.mark.parametrize("seq", ["xyz", "XYZ", "zxz", "ZXZ", "yzx", "XZX"])
def test_gradient_at_lock_is_that_of_the_determined_combination(seq):
    # at the lock R depends on the first and third angles only through α ± γ; to_euler returns (α ± γ, β, 0),
    # so along from_euler its Jacobian is [[1, 0, ±1], [0, ±1, 0], [0, 0, 0]] (second row: a subgradient)
    a = _lock_angles(seq, 0.0)[:4]
    for x in a:
        J = torch.autograd.functional.jacobian(lambda y: tl.so3.to_euler(tl.so3.from_euler(y, seq), seq), x)
        assert torch.isfinite(J).all()
        assert J[0, 0] == pytest.approx(1.0, abs=1e-9) and J[0, 2].abs() == pytest.approx(1.0, abs=1e-9)
        assert J[0, 1] == pytest.approx(0.0, abs=1e-9)
        assert (J[2] == 0).all() and J[1, [0, 2]].abs().max() < 1e-9 and J[1, 1].abs() <= 1 + 1e-9


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_gradcheck_away_from_lock(seq, torchlie_backend):
    if torchlie_backend == "cpp":
        pytest.skip("plain torch compositions: the backend plays no part")
    a = _random_angles(seq, 4, seed=21)
    a[:, 1] = a[:, 1].clamp(0.3, math.pi - 0.3) if _proper(seq) else a[:, 1].clamp(-1.2, 1.2)
    x = a.clone().requires_grad_()
    assert gradcheck(lambda y: tl.so3.from_euler(y, seq), (x,), check_forward_ad=True)
    assert gradgradcheck(lambda y: tl.so3.from_euler(y, seq), (x,))
    # to_euler along a smooth parametrisation of rotations (an unnormalised quaternion), so the finite
    # differences stay on the group
    q = tl.so3.to_quaternion(tl.so3.from_euler(a, seq)).requires_grad_()
    assert gradcheck(lambda p: tl.so3.to_euler(tl.so3.from_quaternion(p), seq), (q,), check_forward_ad=True)
    assert gradcheck(lambda y: tl.so3.to_euler(tl.so3.from_euler(y, seq), seq), (x,), check_forward_ad=True)


class _Counter:
    def __init__(self, backend):
        from torch._dynamo.backends.registry import lookup_backend

        self.inner, self.graphs = lookup_backend(backend), 0

    def __call__(self, gm, example_inputs):
        self.graphs += 1
        return self.inner(gm, example_inputs)


def test_compile_fullgraph_dynamic_one_graph(torchlie_backend):
    if torchlie_backend == "cpp":
        pytest.skip("plain torch compositions: the backend plays no part")
    torch._dynamo.reset()

    def fn(a, R):
        return tl.so3.from_euler(a, "xyz"), tl.so3.to_euler(R, "ZXZ", degrees=True)

    counter = _Counter("eager")  # Dynamo alone: the test of torch.compile's tracing, not of a compiler
    compiled = torch.compile(fn, fullgraph=True, dynamic=True, backend=counter)
    with torch._dynamo.config.patch(error_on_recompile=True):
        for n in (5, 7, 11):
            a = _random_angles("xyz", n, seed=n)
            a[0, 1] = math.pi / 2  # a lock in every batch
            a.requires_grad_()
            R = tl.so3.from_euler(a.detach(), "zxz").requires_grad_()
            out, ref = compiled(a, R), fn(a, R)
            for o, r in zip(out, ref):
                assert torch.allclose(o, r, atol=1e-12, rtol=0)
            g = torch.autograd.grad(out[0].sum() + out[1].sum(), (a, R))
            gr = torch.autograd.grad(ref[0].sum() + ref[1].sum(), (a, R))
            for o, r in zip(g, gr):
                assert torch.allclose(o, r, atol=1e-9, rtol=1e-9)
    assert counter.graphs == 1  # one graph for every batch size


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_float32_and_half_precision(seq):
    a = torch.cat([_random_angles(seq, seed=31)] + [_lock_angles(seq, o) for o in (0.1, -0.1)])
    R = tl.so3.from_euler(a, seq)
    assert (tl.so3.from_euler(a.float(), seq).double() - R).abs().max() < 1e-5
    e32 = tl.so3.to_euler(R.float(), seq)
    assert e32.dtype == torch.float32
    assert _wrapped(e32.double() - tl.so3.to_euler(R, seq)).abs().max() < 1e-5
    assert (tl.so3.from_euler(e32, seq).double() - R).abs().max() < 1e-5
    for half in (torch.float16, torch.bfloat16):
        assert tl.so3.from_euler(a.to(half), seq).dtype == half
        Rh = R.to(half)
        eh = tl.so3.to_euler(Rh, seq)
        assert eh.dtype == half
        assert torch.equal(eh, tl.so3.to_euler(Rh.float(), seq).to(half))  # computed in float32


def test_batch_shapes():
    a = _random_angles("xyz", 6).reshape(2, 3, 3)
    R = tl.so3.from_euler(a, "xyz")
    assert R.shape == (2, 3, 3, 3)
    assert tl.so3.to_euler(R, "xyz").shape == (2, 3, 3)
    assert tl.so3.from_euler(a[0, 0], "xyz").shape == (3, 3)
    assert tl.so3.to_euler(R[0, 0], "xyz").shape == (3,)
    assert tl.so3.from_euler(a[:0], "xyz").shape == (0, 3, 3, 3)
    assert tl.so3.to_euler(R[:0], "XYZ").shape == (0, 3, 3)


def test_non_finite_input_poisons_the_batch_element():
    a = _random_angles("xyz", 3).requires_grad_()
    bad = a.detach().clone()
    bad[1, 0] = math.nan
    bad.requires_grad_()
    R = tl.so3.from_euler(bad, "zyz")
    assert R[1].isnan().all() and torch.equal(R[[0, 2]], tl.so3.from_euler(a[[0, 2]], "zyz"))
    (g,) = torch.autograd.grad(R.sum(), bad)
    assert g[1].isnan().all() and torch.isfinite(g[[0, 2]]).all()
    M = tl.so3.from_euler(a.detach(), "xyz")
    M[1, 2, 2] = math.inf
    M.requires_grad_()
    e = tl.so3.to_euler(M, "XZY")
    assert e[1].isnan().all() and torch.isfinite(e[[0, 2]]).all()
    (g,) = torch.autograd.grad(e.sum(), M)
    assert g[1].isnan().all() and torch.isfinite(g[[0, 2]]).all()


@pytest.mark.parametrize("bad", ["xyx ", "xYz", "xxy", "xyy", "xy", "xyzx", "", "abc", "XYx", "x-z"])
def test_bad_sequence_raises_value_error(bad):
    a, R = torch.zeros(3), torch.eye(3)
    with pytest.raises(ValueError, match=r"torchlie\.so3\.from_euler.*xyz.*ZYZ"):
        tl.so3.from_euler(a, bad)
    with pytest.raises(ValueError, match=r"torchlie\.so3\.to_euler.*xyz.*ZYZ"):
        tl.so3.to_euler(R, bad)


@pytest.mark.parametrize("bad", [None, 3, ["x", "y", "z"], b"xyz"])
def test_non_string_sequence_raises_type_error(bad):
    with pytest.raises(TypeError, match=r"torchlie\.so3\.from_euler.*seq"):
        tl.so3.from_euler(torch.zeros(3), bad)
    with pytest.raises(TypeError, match=r"torchlie\.so3\.to_euler.*seq"):
        tl.so3.to_euler(torch.eye(3), bad)


def test_bad_tensors_raise():
    with pytest.raises(ValueError, match=r"torchlie\.so3\.from_euler.*\(\.\.\., 3\)"):
        tl.so3.from_euler(torch.zeros(2, 4), "xyz")
    with pytest.raises(ValueError, match=r"torchlie\.so3\.to_euler.*\(\.\.\., 3, 3\)"):
        tl.so3.to_euler(torch.zeros(2, 4, 4), "xyz")
    with pytest.raises(TypeError, match=r"torchlie\.so3\.from_euler"):
        tl.so3.from_euler(torch.zeros(3, dtype=torch.int64), "xyz")
    with pytest.raises(TypeError, match=r"torchlie\.so3\.to_euler"):
        tl.so3.to_euler(torch.eye(3, dtype=torch.int64), "xyz")
