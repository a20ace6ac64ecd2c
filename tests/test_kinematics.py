"""torchlie.kinematics against pytorch-kinematics on real robot models (pybullet_data) and inline URDFs."""

import math
import os
import re

import pytest
import torch
from torch import func

pk = pytest.importorskip("pytorch_kinematics", reason="pytorch-kinematics is a test extra")
pybullet_data = pytest.importorskip("pybullet_data", reason="pybullet is a test extra")

import torchlie as tl  # noqa: E402
from torchlie import kinematics as kin  # noqa: E402
from helpers import TREE_URDF  # noqa: E402

D = pybullet_data.getDataPath()
MODELS = {
    "iiwa": ("kuka_iiwa/model.urdf", "lbr_iiwa_link_7"),
    "panda": ("franka_panda/panda.urdf", "panda_hand"),
    "xarm6": ("xarm/xarm6_robot.urdf", "link6"),
}



def urdf_bytes(model):
    text = open(os.path.join(D, MODELS[model][0])).read()
    # pk's URDF parser fails on xarm6's <transmission> blocks; FK does not need them
    return re.sub(r"<transmission.*?</transmission>", "", text, flags=re.S).encode()


def chain(model, dtype=torch.float64):
    data = TREE_URDF.encode() if model == "tree" else urdf_bytes(model)
    return pk.build_chain_from_urdf(data).to(dtype=dtype)


def serial(model, dtype=torch.float64):
    return pk.build_serial_chain_from_urdf(urdf_bytes(model), MODELS[model][1]).to(dtype=dtype)


def random_q(fk, *batch, seed=0):
    gen = torch.Generator().manual_seed(seed)
    lo = torch.where(torch.isfinite(fk.lower), fk.lower, torch.full_like(fk.lower, -math.pi))
    hi = torch.where(torch.isfinite(fk.upper), fk.upper, torch.full_like(fk.upper, math.pi))
    return lo + torch.rand(*batch, fk.n_joints, generator=gen, dtype=fk.screws.dtype) * (hi - lo)


ALL = ["iiwa", "panda", "xarm6", "tree"]


@pytest.mark.parametrize("model", ALL)
def test_fk_matches_pk_on_every_frame_float64(model):
    c = chain(model)
    fk = kin.ForwardKinematics(c)
    q = random_q(fk, 6)
    ours = fk(q)
    ref = c.forward_kinematics(q)
    assert set(fk.frame_names) == set(ref)
    for i, name in enumerate(fk.frame_names):
        assert torch.allclose(ours[:, i], ref[name].get_matrix(), atol=1e-12, rtol=0), name


@pytest.mark.parametrize("model", ["iiwa", "panda", "tree"])
def test_fk_float32_and_batch_dims(model):
    c32, c64 = chain(model, torch.float32), chain(model)
    fk32, fk64 = kin.ForwardKinematics(c32), kin.ForwardKinematics(c64)
    q = random_q(fk64, 2, 3, seed=1)
    out32 = fk32(q.float())
    assert out32.shape == (2, 3, len(fk32.frame_names), 4, 4) and out32.dtype == torch.float32
    assert (out32.double() - fk64(q)).abs().max() < 1e-5
    assert fk64(q[0, 0]).shape == (len(fk64.frame_names), 4, 4)


def test_joint_types_of_the_tree():
    fk = kin.ForwardKinematics(chain("tree"))
    assert fk.joint_types == ["prismatic", "revolute", "revolute", "prismatic"]  # continuous → revolute
    assert fk.joint_names == ["j_slide", "j_spin", "j_left", "j_right"]


@pytest.mark.parametrize("model", ["iiwa", "panda", "xarm6"])
def test_jacobian_pk_layout_matches_pk(model):
    sc = serial(model)
    fk = kin.ForwardKinematics(sc)
    q = random_q(fk, 5, seed=2)
    assert torch.allclose(fk.jacobian(q, kind="pk"), sc.jacobian(q), atol=1e-12)


@pytest.mark.parametrize("model", ["panda", "tree"])
def test_space_and_body_jacobians_against_finite_differences(model):
    fk = kin.ForwardKinematics(chain(model))
    q = random_q(fk, seed=3)
    frame = fk.frame_names[-1]
    T = fk(q, frames=[frame])[0]
    Js, Jb = fk.jacobian(q, frame, "space"), fk.jacobian(q, frame, "body")
    eps = 1e-6
    for j in range(fk.n_joints):
        dq = torch.zeros_like(q)
        dq[j] = eps
        T2 = fk(q + dq, frames=[frame])[0]
        # torch.linalg.inv, not se3.inverse: pk parses offsets in float32, so even a float64 chain's
        # rotations are orthogonal only to ~1e-8, and Rᵀ would put that error into the difference quotient
        body = tl.se3.log(torch.linalg.inv(T) @ T2) / eps
        space = tl.se3.log(T2 @ torch.linalg.inv(T)) / eps
        assert torch.allclose(Jb[:, j], body, atol=1e-6)
        assert torch.allclose(Js[:, j], space, atol=1e-6)


@pytest.mark.parametrize("model", ["iiwa", "tree"])
def test_gradients_match_autograd_through_pk_and_double_backward(model):
    c = chain(model)
    fk = kin.ForwardKinematics(c)
    q = random_q(fk, 3, seed=4).requires_grad_()
    W = torch.randn(3, len(fk.frame_names), 4, 4, dtype=torch.float64)
    (g_ours,) = torch.autograd.grad((fk(q) * W).sum(), q, create_graph=True)
    ref_all = c.forward_kinematics_tensor(q, analytical_grad=False)  # (frames, B, 4, 4), pk's order
    order = [c.frame_to_idx[n] for n in fk.frame_names]
    (g_ref,) = torch.autograd.grad((ref_all[order].transpose(0, 1) * W).sum(), q, create_graph=True)
    assert torch.allclose(g_ours, g_ref, atol=1e-12)
    (h_ours,) = torch.autograd.grad(g_ours.pow(2).sum(), q)
    (h_ref,) = torch.autograd.grad(g_ref.pow(2).sum(), q)
    assert torch.allclose(h_ours, h_ref, atol=1e-10)
    qq = random_q(fk, 2, seed=5).requires_grad_()
    assert torch.autograd.gradcheck(lambda x: fk(x, frames=[fk.frame_names[-1]]), (qq,))


def test_vmap_jacrev_jacfwd_compile():
    fk = kin.ForwardKinematics(chain("panda"))
    q = random_q(fk, 4, seed=6)
    ee = "panda_hand"
    f = lambda x: fk(x, frames=[ee])[..., 0, :3, 3]
    assert torch.allclose(func.vmap(f)(q), f(q), atol=1e-14)
    Jr = func.jacrev(f)(q[0])
    Jf = func.jacfwd(f)(q[0])
    assert torch.allclose(Jr, Jf, atol=1e-12)
    assert torch.allclose(Jr, fk.jacobian(q[0], ee, "pk")[:3], atol=1e-12)
    torch._dynamo.reset()
    loss = lambda x: fk(x).pow(2).sum()
    compiled = torch.compile(loss, fullgraph=True, backend="aot_eager")
    x = q.clone().requires_grad_()
    out = compiled(x)
    (g,) = torch.autograd.grad(out, x)
    ref = loss(x)
    (g_ref,) = torch.autograd.grad(ref, x)
    assert torch.allclose(out, ref, atol=1e-10) and torch.allclose(g, g_ref, atol=1e-10)
    torch._dynamo.reset()


@pytest.mark.parametrize("frame", ["world", "body"])
def test_pose_error_gradient_at_zero_error_and_near_pi(frame):
    # pk's own quaternion route gives NaN here: the error is exactly zero
    T = tl.se3.rand(4, dtype=torch.float64).requires_grad_()
    e = kin.pose_error(T, T.detach(), frame)
    assert torch.equal(e.detach(), torch.zeros_like(e))
    (g,) = torch.autograd.grad(e.pow(2).sum() + e.sum(), T)
    assert torch.isfinite(g).all()
    xi = torch.zeros(4, 6, dtype=torch.float64, requires_grad=True)
    T0 = T.detach()
    assert torch.autograd.gradcheck(lambda x: kin.pose_error(tl.se3.plus(T0, x), T0, frame), (xi,))
    near_pi = tl.se3.exp(torch.tensor([0.1, 0.2, 0.3, 0.0, 0.0, math.pi - 1e-3], dtype=torch.float64))
    z = torch.zeros(1, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: kin.pose_error(tl.se3.plus(T0[:1], 1e-2 * x), tl.se3.compose(T0[:1], near_pi), frame), (z,))


def test_calibration_recovers_base_correction():
    c = chain("iiwa")
    fk = kin.ForwardKinematics(c, learnable=True)
    xi_true = torch.tensor([0.02, -0.01, 0.03, 0.01, -0.02, 0.015], dtype=torch.float64)
    q = random_q(fk, 20, seed=7)
    with torch.no_grad():
        fk.xi_base.copy_(xi_true)
        obs = fk(q)
        fk.xi_base.zero_()
    # Gauss-Newton on the base correction with jacrev through the learnable FK
    params = torch.zeros(6, dtype=torch.float64)
    for _ in range(10):
        def resid(p):
            return (func.functional_call(fk, {"xi_base": p, "xi_offsets": fk.xi_offsets}, (q,)) - obs)[..., :3, :].reshape(-1)
        r = resid(params)
        J = func.jacrev(resid)(params)
        params = params - torch.linalg.lstsq(J, r[:, None]).solution[:, 0]
    assert (params - xi_true).abs().max() < 1e-8


@pytest.mark.parametrize("model", ["iiwa", "panda"])
def test_ik_success_rate_on_1000_reachable_goals(model):
    sc = serial(model)
    fk = kin.ForwardKinematics(sc)
    q_true = random_q(fk, 1000, seed=8)
    T_goal = fk(q_true, frames=[MODELS[model][1]])[:, 0]
    res = kin.solve_ik(fk, T_goal, num_retries=10, generator=torch.Generator().manual_seed(0))
    assert res.converged.float().mean() >= 0.995
    assert ((res.q >= fk.lower) & (res.q <= fk.upper)).all()
    T = fk(res.q, frames=[MODELS[model][1]])[:, 0]
    e = kin.pose_error(T, T_goal)
    ok = res.converged
    assert (e[ok, :3].norm(dim=-1) < 1e-4).all() and (e[ok, 3:].norm(dim=-1) < 1e-3).all()
    assert torch.allclose(e[:, :3].norm(dim=-1), res.pos_err, atol=1e-12)


def test_ik_accepts_a_chain_batch_dims_and_q0():
    sc = serial("iiwa")
    fk = kin.ForwardKinematics(sc)
    q_true = random_q(fk, 2, 3, seed=9)
    T_goal = fk(q_true, frames=[MODELS["iiwa"][1]])[..., 0, :, :]
    res = kin.solve_ik(sc, T_goal, q0=q_true + 0.01, num_retries=2, generator=torch.Generator().manual_seed(1))
    assert res.q.shape == (2, 3, 7) and res.converged.shape == (2, 3)
    assert res.converged.all()


def test_interop_and_bad_input():
    c = chain("iiwa")
    fk = kin.ForwardKinematics(c)
    T = fk(random_q(fk, 3, seed=10))
    tf = kin.to_transform3d(T)
    assert isinstance(tf, pk.Transform3d)
    assert torch.equal(kin.from_transform3d(tf).reshape(T.shape), T)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 7\) for the joints \['lbr_iiwa_joint_1'"):
        fk(torch.zeros(3, 6, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"no frame\(s\) \['nope'\]; the chain's frames are \["):
        fk(torch.zeros(7, dtype=torch.float64), frames=["nope"])
    with pytest.raises(ValueError, match="kind must be"):
        fk.jacobian(torch.zeros(7, dtype=torch.float64), kind="hybrid")
    c.find_frame("lbr_iiwa_link_3").joint.joint_type = "planar"
    with pytest.raises(ValueError, match=r"joint 'lbr_iiwa_joint_3' has type 'planar'; supported types are fixed, revolute, prismatic"):
        kin.ForwardKinematics(c)


def test_solve_ik_bad_arguments_name_the_function_and_the_expected_form():
    fk = kin.ForwardKinematics(serial("iiwa"))
    T_goal = fk(random_q(fk, 2, seed=3), frames=[MODELS["iiwa"][1]])[..., 0, :, :]
    with pytest.raises(ValueError, match=r"solve_ik: num_retries must be an int ≥ 1, got 0"):
        kin.solve_ik(fk, T_goal, num_retries=0)
    with pytest.raises(ValueError, match=r"solve_ik: the target of frame 'lbr_iiwa_link_7' must be a pose \(\.\.\., 4, 4\)"
                                         r" or a position \(\.\.\., 3\), got \(2, 16\)"):
        kin.solve_ik(fk, T_goal.reshape(2, 16))
    with pytest.raises(ValueError, match=r"solve_ik: q0 must have shape \(\.\.\., 7\), got \(2, 6\)"):
        kin.solve_ik(fk, T_goal, q0=torch.zeros(2, 6, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"solve_ik: q0 must have shape \(n_joints,\) = \(7,\) or the targets' batch"):
        kin.solve_ik(fk, T_goal, q0=torch.zeros(3, 7, dtype=torch.float64))


def test_pose_error_unknown_frame_and_bad_shapes():
    T = tl.se3.rand(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"torchlie\.kinematics\.pose_error: frame must be 'world' or 'body', got 'tool'"):
        kin.pose_error(T, T, frame="tool")
    with pytest.raises(ValueError, match=r"pose_error: T_target must have shape \(\.\.\., 4, 4\)"):
        kin.pose_error(T, T[..., :3, :])
    with pytest.raises(ValueError, match=r"pose_error: inputs must be on one device"):
        kin.pose_error(T, T.to("meta"))
