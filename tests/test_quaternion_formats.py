"""Quaternion order (wxyz / xyzw) against scipy, the quaternion product, conjugate and slerp, and the compact
pose formats se3 [t, q] (pose7) and se2 [x, y, θ]."""

import math

import pytest
import scipy
import torch
from scipy.spatial.transform import Rotation
from torch._dynamo.backends.registry import lookup_backend
from torch.autograd import gradcheck

import torchlie as tl
from torchlie import nn as tnn

pytestmark = pytest.mark.both_backends

so3, se3, se2 = tl.so3, tl.se3, tl.se2
F64 = dict(dtype=torch.float64)
WXYZ_TO_XYZW = [1, 2, 3, 0]
XYZW_TO_WXYZ = [3, 0, 1, 2]


def _gen(seed):
    return torch.Generator().manual_seed(seed)


def _quats(n, seed):
    return torch.randn(n, 4, generator=_gen(seed), **F64)


def _unit(q):
    return q / q.norm(dim=-1, keepdim=True)


def _close_up_to_sign(a, b, atol):
    # q and −q are one rotation: compare with the sign that fits each element best
    err = torch.minimum((a - b).abs().amax(-1), (a + b).abs().amax(-1))
    return bool((err <= atol).all()), err.max().item()


def _scipy_matrix(q_xyzw):
    return torch.from_numpy(Rotation.from_quat(q_xyzw.numpy()).as_matrix())


# ------------------------------------------------------------------------------------------------
# order=
# ------------------------------------------------------------------------------------------------
def test_to_and_from_quaternion_agree_with_scipy_in_both_orders():
    q = _quats(64, 0)
    R_ref = _scipy_matrix(q[:, WXYZ_TO_XYZW])
    assert (so3.from_quaternion(q) - R_ref).abs().max() < 1e-12
    assert (so3.from_quaternion(q[:, WXYZ_TO_XYZW], order="xyzw") - R_ref).abs().max() < 1e-12
    assert (so3.from_quaternion(q, order="wxyz") - R_ref).abs().max() < 1e-12
    R = so3.rand(64, generator=_gen(1), **F64)
    q_xyzw = torch.from_numpy(Rotation.from_matrix(R.numpy()).as_quat())  # scipy: scalar last
    ok, err = _close_up_to_sign(so3.to_quaternion(R, order="xyzw"), q_xyzw, 1e-12)
    assert ok, err
    ok, err = _close_up_to_sign(so3.to_quaternion(R), q_xyzw[:, XYZW_TO_WXYZ], 1e-12)
    assert ok, err
    if tuple(int(p) for p in scipy.__version__.split(".")[:2]) >= (1, 14):  # scalar_first
        q_wxyz = torch.from_numpy(Rotation.from_matrix(R.numpy()).as_quat(scalar_first=True))
        ok, err = _close_up_to_sign(so3.to_quaternion(R, order="wxyz"), q_wxyz, 1e-12)
        assert ok, err
        R2 = torch.from_numpy(Rotation.from_quat(q.numpy(), scalar_first=True).as_matrix())
        assert (so3.from_quaternion(q) - R2).abs().max() < 1e-12


def test_xyzw_output_keeps_w_nonnegative_and_is_the_reordered_wxyz():
    R = so3.rand(100, generator=_gen(2), **F64)
    q = so3.to_quaternion(R)
    q_xyzw = so3.to_quaternion(R, order="xyzw")
    assert (q_xyzw[:, 3] >= 0).all()
    assert torch.equal(q_xyzw, q[:, WXYZ_TO_XYZW])


def test_regression_xyzw_quaternion_read_as_wxyz_rotated_differently_order_keyword_avoids_it():
    # a ROS/scipy quaternion [x, y, z, w] handed to a wxyz reader silently gives another rotation
    q_xyzw = _unit(_quats(16, 3))[:, WXYZ_TO_XYZW]
    R_ref = _scipy_matrix(q_xyzw)
    assert (so3.from_quaternion(q_xyzw) - R_ref).abs().amax((-2, -1)).min() > 1e-3  # the bug
    assert (so3.from_quaternion(q_xyzw, order="xyzw") - R_ref).abs().max() < 1e-12
    # both orders round-trip, each in its own layout
    R = so3.rand(16, generator=_gen(4), **F64)
    for order in ("wxyz", "xyzw"):
        q = so3.to_quaternion(R, order=order)
        assert (so3.from_quaternion(q, order=order) - R).abs().max() < 1e-12
        assert (so3.to_quaternion(so3.from_quaternion(q, order=order), order=order) - q).abs().max() < 1e-12


def test_objects_and_layer_take_order():
    R = so3.rand(5, generator=_gen(5), **F64)
    q = so3.to_quaternion(R, order="xyzw")
    obj = tl.SO3(R)
    assert torch.equal(obj.to_quaternion(order="xyzw"), q)
    assert torch.equal(obj.to_quaternion(), so3.to_quaternion(R))
    assert torch.equal(tl.SO3.from_quaternion(q, order="xyzw").matrix, so3.from_quaternion(q, order="xyzw"))
    t = torch.randn(5, 3, generator=_gen(6), **F64)
    T = tl.SE3.from_quaternion(q, t, order="xyzw")
    assert (T.matrix[..., :3, :3] - R).abs().max() < 1e-12 and torch.equal(T.matrix[..., :3, 3], t)
    assert torch.equal(T.to_quaternion(order="xyzw"), so3.to_quaternion(T.matrix[..., :3, :3], order="xyzw"))
    layer = tnn.SO3FromQuaternion(order="xyzw")
    assert torch.equal(layer(q), so3.from_quaternion(q, order="xyzw")) and "xyzw" in repr(layer)
    assert torch.equal(tnn.SO3FromQuaternion()(q), so3.from_quaternion(q))


def test_unknown_order_raises_naming_the_function_and_both_orders():
    R, q = so3.rand(2, **F64), _quats(2, 7)
    T, x7 = se3.rand(2, **F64), torch.randn(2, 7, **F64)
    calls = {
        "so3.to_quaternion": lambda o: so3.to_quaternion(R, order=o),
        "so3.from_quaternion": lambda o: so3.from_quaternion(q, order=o),
        "so3.quaternion_multiply": lambda o: so3.quaternion_multiply(q, q, order=o),
        "so3.quaternion_conjugate": lambda o: so3.quaternion_conjugate(q, order=o),
        "so3.quaternion_slerp": lambda o: so3.quaternion_slerp(q, q, 0.5, order=o),
        "se3.to_pose7": lambda o: se3.to_pose7(T, order=o),
        "se3.from_pose7": lambda o: se3.from_pose7(x7, order=o),
        "so3.": lambda o: tl.SO3(R).to_quaternion(order=o),
        "nn.SO3FromQuaternion": lambda o: tnn.SO3FromQuaternion(order=o),
    }
    for fn, call in calls.items():
        for bad in ("xyz", "WXYZ", "ijkw", None):
            with pytest.raises(ValueError, match=f"torchlie.{fn}.*'wxyz' or 'xyzw'"):
                call(bad)


# ------------------------------------------------------------------------------------------------
# product, conjugate
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ["wxyz", "xyzw"])
def test_product_is_the_matrix_product_and_conjugate_the_inverse(order):
    perm = WXYZ_TO_XYZW if order == "xyzw" else [0, 1, 2, 3]
    q1, q2 = _quats(32, 8)[:, perm], _quats(32, 9)[:, perm]
    R1, R2 = so3.from_quaternion(q1, order=order), so3.from_quaternion(q2, order=order)
    p = so3.quaternion_multiply(q1, q2, order=order)
    assert (so3.from_quaternion(p, order=order) - R1 @ R2).abs().max() < 1e-12
    # unnormalised: the norms multiply
    assert (p.norm(dim=-1) - q1.norm(dim=-1) * q2.norm(dim=-1)).abs().max() < 1e-12
    c = so3.quaternion_conjugate(q1, order=order)
    assert (so3.from_quaternion(c, order=order) - R1.mT).abs().max() < 1e-12
    ident = so3.quaternion_multiply(_unit(q1), so3.quaternion_conjugate(_unit(q1), order=order), order=order)
    e = torch.tensor([1.0, 0, 0, 0], **F64)[perm]
    assert (ident - e).abs().max() < 1e-12
    # the wxyz maths and the xyzw layout agree entry for entry
    if order == "xyzw":
        w1, w2 = q1[:, XYZW_TO_WXYZ], q2[:, XYZW_TO_WXYZ]
        assert torch.equal(p, so3.quaternion_multiply(w1, w2)[:, WXYZ_TO_XYZW])


def test_product_broadcasts_and_keeps_dtype():
    q1, q2 = _quats(3, 10).reshape(3, 1, 4), _quats(5, 11)
    p = so3.quaternion_multiply(q1, q2)
    assert p.shape == (3, 5, 4)
    ref = so3.from_quaternion(q1) @ so3.from_quaternion(q2)
    assert (so3.from_quaternion(p) - ref).abs().max() < 1e-12
    for dt in (torch.float32, torch.float16, torch.bfloat16):
        assert so3.quaternion_multiply(q1.to(dt), q2.to(dt)).dtype == dt
        assert so3.quaternion_slerp(q1.to(dt), q2.to(dt), 0.5).dtype == dt
    assert so3.quaternion_conjugate(torch.randn(4, **F64)).shape == (4,)
    assert gradcheck(so3.quaternion_multiply, (q1.clone().requires_grad_(), q2.clone().requires_grad_()))


# ------------------------------------------------------------------------------------------------
# slerp
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ["wxyz", "xyzw"])
def test_slerp_is_so3_interpolate(order):
    perm = WXYZ_TO_XYZW if order == "xyzw" else [0, 1, 2, 3]
    q1, q2 = _quats(40, 12), _quats(40, 13)
    R1, R2 = so3.from_quaternion(q1), so3.from_quaternion(q2)
    a, b = q1[:, perm], q2[:, perm]
    worst = 0.0
    for t in (0.0, 0.25, 0.5, 1.0, -0.7, 1.6, 3.0):
        s = so3.quaternion_slerp(a, b, t, order=order)
        err = (so3.from_quaternion(s, order=order) - so3.interpolate(R1, R2, t)).abs().max().item()
        worst = max(worst, err)
        assert (s.norm(dim=-1) - 1).abs().max() < 1e-12
    assert worst < 1e-12, worst
    # endpoints: q1 itself (normalised) at t = 0
    assert (so3.quaternion_slerp(a, b, 0.0, order=order) - _unit(a)).abs().max() < 1e-15
    # a tensor t broadcasting like interpolate's: (T, 1) against a batch (N,) gives T points per arc
    t = torch.linspace(-0.5, 1.5, 7, **F64)[:, None]
    s = so3.quaternion_slerp(a, b, t, order=order)
    assert s.shape == (7, 40, 4)
    assert (so3.from_quaternion(s, order=order) - so3.interpolate(R1, R2, t)).abs().max() < 1e-12
    t = torch.rand(40, generator=_gen(14), **F64)
    ref = so3.interpolate(R1, R2, t)
    assert (so3.from_quaternion(so3.quaternion_slerp(a, b, t, order=order), order=order) - ref).abs().max() < 1e-12


def test_slerp_takes_the_shorter_arc():
    q1, q2 = _unit(_quats(30, 15)), _unit(_quats(30, 16))
    t = torch.rand(30, generator=_gen(17), **F64)
    s = so3.quaternion_slerp(q1, q2, t)
    assert torch.allclose(s, so3.quaternion_slerp(q1, -q2, t), atol=1e-14, rtol=0)  # −q2: the same result
    # the interpolated rotation is t of the way along the relative angle, which is ≤ π
    def angle(a, b):  # the rotation angle between the rotations of a and b
        return so3.log(so3.compose(so3.inverse(so3.from_quaternion(a)), so3.from_quaternion(b))).norm(dim=-1)

    total = angle(q1, q2)
    assert (total <= math.pi + 1e-12).all()
    assert (angle(q1, s) - t * total).abs().max() < 1e-12
    assert (angle(s, q2) - (1 - t) * total).abs().max() < 1e-12
    # with q1·q2 < 0 the naive formula would sweep the longer way (more than π of rotation)
    far = torch.where(((q1 * q2).sum(-1) < 0)[:, None], q2, -q2)  # q1·far ≤ 0 for every element
    assert ((q1 * far).sum(-1) <= 0).all()
    assert (angle(q1, so3.quaternion_slerp(q1, far, 0.5)) - 0.5 * angle(q1, far)).abs().max() < 1e-12


def test_slerp_gradients_finite_at_equal_and_opposite_quaternions():
    q = _unit(_quats(6, 18))
    t = torch.rand(6, generator=_gen(19), **F64)
    for sign in (1.0, -1.0):
        # one leaf for both arguments: the derivative through q1 and through q2 at q2 = ±q1
        x = q.clone().requires_grad_()
        tt = t.clone().requires_grad_()
        out = so3.quaternion_slerp(x, sign * x, tt)
        assert torch.isfinite(out).all() and (out - q).abs().max() < 1e-15
        gx, gt = torch.autograd.grad((out * torch.arange(1.0, 5.0, **F64)).sum(), (x, tt))
        assert torch.isfinite(gx).all() and torch.isfinite(gt).all()
        # and correct: gradcheck with q2 = ±q1 held, at the degenerate point
        a, b = q.clone().requires_grad_(), (sign * q).clone().requires_grad_()
        assert gradcheck(lambda a, b, tt: so3.quaternion_slerp(a, b, tt), (a, b, t.clone().requires_grad_()))
    # and at generic points
    a, b = _quats(4, 20).requires_grad_(), _quats(4, 21).requires_grad_()
    assert gradcheck(lambda a, b, tt: so3.quaternion_slerp(a, b, tt, order="xyzw"),
                     (a, b, torch.randn(4, **F64).requires_grad_()))


# ------------------------------------------------------------------------------------------------
# pose formats
# ------------------------------------------------------------------------------------------------
def test_pose7_round_trips_in_both_orders():
    T = se3.rand(20, generator=_gen(22), **F64)
    for order in ("wxyz", "xyzw"):
        x = se3.to_pose7(T, order=order)
        assert x.shape == (20, 7) and torch.equal(x[:, :3], T[:, :3, 3])
        assert torch.equal(x[:, 3:], so3.to_quaternion(T[:, :3, :3], order=order))
        assert (se3.from_pose7(x, order=order) - T).abs().max() < 1e-12
        # any norm of q
        y = torch.cat([x[:, :3], 3.0 * x[:, 3:]], -1)
        assert (se3.from_pose7(y, order=order) - T).abs().max() < 1e-12
    x = torch.randn(2, 3, 7, generator=_gen(23), **F64)
    T2 = se3.from_pose7(x)
    assert T2.shape == (2, 3, 4, 4) and se3.check(T2).all()
    assert gradcheck(se3.from_pose7, (x.clone().requires_grad_(),))
    assert gradcheck(se3.to_pose7, (T2.clone().requires_grad_(),))


def test_pose7_xyzw_is_the_pypose_ros_layout():
    # PyPose's SE3 and ROS geometry_msgs/Pose store [tx, ty, tz, qx, qy, qz, qw]
    gen = _gen(24)
    t = torch.randn(10, 3, generator=gen, **F64)
    q_xyzw = _unit(torch.randn(10, 4, generator=gen, **F64))
    pose = torch.cat([t, q_xyzw], -1)
    T = se3.from_pose7(pose, order="xyzw")
    assert (T[:, :3, :3] - _scipy_matrix(q_xyzw)).abs().max() < 1e-12 and torch.equal(T[:, :3, 3], t)
    p = torch.randn(10, 3, generator=gen, **F64)
    ref = torch.from_numpy(Rotation.from_quat(q_xyzw.numpy()).apply(p.numpy())) + t
    assert (se3.act(T, p) - ref).abs().max() < 1e-12
    ok, err = _close_up_to_sign(se3.to_pose7(T, order="xyzw")[:, 3:], q_xyzw, 1e-12)
    assert ok, err


def test_xytheta_round_trips():
    gen = _gen(25)
    x = torch.randn(30, 3, generator=gen, **F64)
    x[:, 2] = (torch.rand(30, generator=gen, **F64) * 2 - 1) * math.pi
    T = se2.from_xytheta(x)
    assert T.shape == (30, 3, 3) and se2.check(T).all()
    assert torch.equal(T[:, :2, 2], x[:, :2])
    assert (T[:, :2, :2] - tl.so2.exp(x[:, 2:])).abs().max() < 1e-15
    assert (se2.to_xytheta(T) - x).abs().max() < 1e-12
    # θ wraps into [−π, π]; the matrix round-trips for any θ
    y = x.clone()
    y[:, 2] += 2 * math.pi * torch.randint(-3, 4, (30,), generator=gen).double()
    back = se2.to_xytheta(se2.from_xytheta(y))
    assert (back[:, 2].abs() <= math.pi).all() and (back - x).abs().max() < 1e-12
    T = se2.rand(4, 5, generator=gen, **F64)
    assert (se2.from_xytheta(se2.to_xytheta(T)) - T).abs().max() < 1e-12
    assert gradcheck(se2.to_xytheta, (T[0].clone().requires_grad_(),))
    assert gradcheck(se2.from_xytheta, (x[:5].clone().requires_grad_(),))


# ------------------------------------------------------------------------------------------------
# torch.compile, bad input
# ------------------------------------------------------------------------------------------------
class _Counter:
    # "eager" runs the captured graph as it is (aot_eager, which traces the backward too, takes ~15 s here; the
    # group functions' backward under aot_eager is tests/test_compile.py's)
    def __init__(self):
        self.inner, self.graphs = lookup_backend("eager"), 0

    def __call__(self, gm, example_inputs):
        self.graphs += 1
        return self.inner(gm, example_inputs)


def test_compile_fullgraph_dynamic_one_graph_product_and_slerp(torchlie_backend):
    if torchlie_backend == "cpp":
        pytest.skip("plain torch compositions, no C++ op: one backend is enough")

    def f(q1, q2, t):
        p = so3.quaternion_multiply(q1, so3.quaternion_conjugate(q2, order="xyzw"), order="xyzw")
        s = so3.quaternion_slerp(q1, q2, t, order="xyzw")
        return (p ** 2).sum() + (s ** 3).sum()

    torch._dynamo.reset()
    counter = _Counter()
    compiled = torch.compile(f, fullgraph=True, dynamic=True, backend=counter)
    try:
        with torch._dynamo.config.patch(error_on_recompile=True):
            for n in (3, 5):
                q1 = _quats(n, 30 + n).requires_grad_()
                q2 = _quats(n, 40 + n)
                q2[0] = q1[0].detach()  # a degenerate pair in the batch
                t = torch.rand(n, generator=_gen(n), **F64).requires_grad_()
                out = compiled(q1, q2, t)
                grads = torch.autograd.grad(out, (q1, t))
                ref = f(q1, q2, t)
                ref_grads = torch.autograd.grad(ref, (q1, t))
                assert torch.allclose(out, ref, atol=1e-10)
                for g, r in zip(grads, ref_grads):
                    assert torch.isfinite(g).all() and torch.allclose(g, r, atol=1e-10)
        assert counter.graphs == 1
    finally:
        torch._dynamo.reset()


def test_bad_input_errors():
    q = _quats(2, 50)
    with pytest.raises(ValueError, match=r"quaternion_multiply: q2 must have shape \(\.\.\., 4\)"):
        so3.quaternion_multiply(q, torch.randn(2, 3, **F64))
    with pytest.raises(ValueError, match=r"quaternion_conjugate: q must have shape"):
        so3.quaternion_conjugate(torch.randn(5, **F64))
    with pytest.raises(ValueError, match=r"quaternion_slerp: q1 must have shape"):
        so3.quaternion_slerp(torch.randn(2, 3, **F64), q, 0.5)
    with pytest.raises(TypeError, match="quaternion_multiply: inputs must have one dtype"):
        so3.quaternion_multiply(q, q.float())
    with pytest.raises(TypeError, match="quaternion_slerp: inputs must have one dtype"):
        so3.quaternion_slerp(q.float(), q, 0.5)
    with pytest.raises(TypeError, match="quaternion_conjugate"):
        so3.quaternion_conjugate(torch.ones(4, dtype=torch.int64))
    with pytest.raises(ValueError, match="quaternion_multiply: batch shapes"):
        so3.quaternion_multiply(q, _quats(3, 51))
    with pytest.raises(ValueError, match="quaternion_slerp: batch shapes"):
        so3.quaternion_slerp(q, q, torch.rand(3, **F64))
    with pytest.raises(TypeError, match="quaternion_slerp: t must be"):
        so3.quaternion_slerp(q, q, "half")
    with pytest.raises(TypeError, match="quaternion_slerp: t must be real"):
        so3.quaternion_slerp(q, q, torch.ones(2, dtype=torch.complex128))
    with pytest.raises(ValueError, match=r"se3.from_pose7: x must have shape \(\.\.\., 7\)"):
        se3.from_pose7(torch.randn(2, 6, **F64))
    with pytest.raises(ValueError, match=r"se3.to_pose7: T must have shape \(\.\.\., 4, 4\)"):
        se3.to_pose7(torch.randn(2, 3, 3, **F64))
    with pytest.raises(ValueError, match=r"se2.from_xytheta: x must have shape \(\.\.\., 3\)"):
        se2.from_xytheta(torch.randn(2, 4, **F64))
    with pytest.raises(ValueError, match=r"se2.to_xytheta: T must have shape \(\.\.\., 3, 3\)"):
        se2.to_xytheta(torch.randn(2, 4, 4, **F64))
    with pytest.raises(TypeError, match="se3.from_pose7"):
        se3.from_pose7(torch.ones(7, dtype=torch.int32))
