"""The C++ kinematics ops (csrc/kinematics.h) against the Python formulas of torchlie/kinematics.py: values,
first and second derivatives and every Jacobian layout to 1e-12 in float64, opcheck, dispatch (which path
runs when), threads, odd batches, and bad input."""

import math

import pytest
import torch
from torch.library import opcheck

import torchlie as tl
from torchlie import kinematics as kin
from helpers import torch_threads
from test_kinematics import ALL, chain, random_q

pytestmark = pytest.mark.skipif(not tl.cpp_available(), reason=f"C++ backend: {tl.cpp_status()}")
OPS = torch.ops.torchlie


def _fk_args(fk, q):
    return q, fk.local_terms, fk.screws, list(fk._fk_tree)


def _both(fn, *args):
    with tl.use_backend("python"):
        ref = fn(*args)
    with tl.use_backend("cpp"):
        got = fn(*args)
    return ref, got


@pytest.mark.parametrize("model", ALL)
def test_fk_values_gradients_and_second_derivatives_equal_python(model):
    fk = kin.ForwardKinematics(chain(model))
    q = random_q(fk, 5, seed=1)
    W = torch.randn(5, len(fk.frame_names), 4, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(2))

    def run(q):
        x = q.clone().requires_grad_()
        T = fk(x)
        (g,) = torch.autograd.grad((T * W).sum(), x, create_graph=True)
        (h,) = torch.autograd.grad((g * g).sum(), x)  # through fk_backward's derivative (the Python formula)
        return T, g, h

    (T_ref, g_ref, h_ref), (T, g, h) = _both(run, q)
    assert (T - T_ref).abs().max() <= 1e-12
    assert (g - g_ref).abs().max() <= 1e-12
    assert (h - h_ref).abs().max() <= 1e-10 * max(1.0, h_ref.abs().max().item())


@pytest.mark.parametrize("model", ALL)
@pytest.mark.parametrize("kind", ["space", "body", "pk"])
def test_jacobian_op_equals_python_in_every_layout(model, kind):
    fk = kin.ForwardKinematics(chain(model))
    q = random_q(fk, 2, 3, seed=3)
    for frame in (fk.frame_names[-1], fk.frame_names[len(fk.frame_names) // 2], fk.frame_names[0]):
        ref, got = _both(fk.jacobian, q, frame, kind)
        assert got.shape == (2, 3, 6, fk.n_joints)
        assert (got - ref).abs().max() <= 1e-12, frame


def test_the_cpp_ops_run_and_the_python_path_where_they_cannot():
    fk = kin.ForwardKinematics(chain("panda"))
    q = random_q(fk, 3, seed=4)

    def ops_called(fn):
        with torch.profiler.profile() as prof:
            fn()
        return {e.name for e in prof.events() if e.name.startswith("torchlie::fk")}

    with tl.use_backend("cpp"):
        x = q.clone().requires_grad_()
        assert ops_called(lambda: fk(x).sum().backward()) == {"torchlie::fk", "torchlie::fk_backward"}
        assert ops_called(lambda: fk.jacobian(q)) == {"torchlie::fk_jacobian"}
        # with a gradient to record the Jacobian is differentiated through fk, and equals the op's
        J = fk.jacobian(x, kind="body")
        assert J.requires_grad and torch.allclose(J, fk.jacobian(q, kind="body"), atol=1e-13)
        assert ops_called(lambda: torch.func.vmap(fk)(q)) == set()  # torch.func: the Python Function
        learnable = kin.ForwardKinematics(chain("panda"), learnable=True)
        assert ops_called(lambda: learnable(q)) == set()
    with tl.use_backend("python"):
        assert ops_called(lambda: fk(q)) == set()


def test_jacobian_of_the_jacobian_matches_the_python_path():
    fk = kin.ForwardKinematics(chain("iiwa"))
    q = random_q(fk, 2, seed=5)

    def run(q):
        x = q.clone().requires_grad_()
        (g,) = torch.autograd.grad(fk.jacobian(x, kind="pk").pow(2).sum(), x)
        return g

    ref, got = _both(run, q)
    assert (got - ref).abs().max() <= 1e-12


@pytest.mark.parametrize("batch", [(), (0,), (4,), (2, 3)])
def test_opcheck_fk_ops(batch):
    fk = kin.ForwardKinematics(chain("tree"))
    q = random_q(fk, *batch, seed=6)
    args = _fk_args(fk, q)
    opcheck(OPS.fk.default, args)
    T = OPS.fk(*args)
    G = torch.randn_like(T)
    opcheck(OPS.fk_backward.default, (G, T, fk.screws, list(fk._fk_tree)))
    opcheck(OPS.fk.default, (q.clone().requires_grad_(), *args[1:]))
    for kind in range(3):
        opcheck(OPS.fk_jacobian.default, (*args, len(fk.frame_names) - 1, kind))
    if batch == (4,):  # the Python-implemented derivative op, once (tracing it is slow)
        opcheck(OPS.fk_backward_vjp.default, (torch.randn_like(q), G, T, fk.screws, list(fk._fk_tree)))


def test_float32_threads_and_strided_input():
    fk = kin.ForwardKinematics(chain("panda", torch.float32))
    q = random_q(fk, 20000, seed=7)
    q_strided = torch.stack([q, q], -1)[..., 0]  # not contiguous
    assert not q_strided.is_contiguous()
    with torch_threads(1):
        one = fk(q_strided), fk.jacobian(q_strided)
    with torch_threads(max(torch.get_num_threads(), 2)):
        many = fk(q), fk.jacobian(q)
    assert all(torch.equal(a, b) for a, b in zip(one, many))  # per element: no reduction across threads
    with tl.use_backend("python"):
        ref = fk(q[:64].double())
    assert (one[0][:64].double() - ref).abs().max() < 1e-5


def test_cpp_ops_reject_a_bad_tree_and_bad_shapes():
    fk = kin.ForwardKinematics(chain("tree"))
    q, terms, screws, tree = _fk_args(fk, random_q(fk, 2))
    F = len(tree) // 3
    bad_parent = list(tree)
    bad_parent[3 * (F - 1)] = F - 1  # a frame its own parent
    bad_joint = list(tree)
    k = next(f for f in range(F) if tree[3 * f + 1] >= 0)
    bad_joint[3 * k + 1] = fk.n_joints
    bad_type = list(tree)
    bad_type[3 * k + 2] = 7
    for t, what in ((bad_parent, "parent"), (bad_joint, "joint index"), (bad_type, "joint type"), (tree[:-1], "tree")):
        with pytest.raises(RuntimeError, match=what):
            OPS.fk(q, terms, screws, t)
    with pytest.raises(RuntimeError, match=r"q must have shape"):
        OPS.fk(q[..., :-1], terms, screws, tree)
    with pytest.raises(RuntimeError, match="terms must be"):
        OPS.fk(q, terms.float(), screws, tree)
    T = OPS.fk(q, terms, screws, tree)
    with pytest.raises(RuntimeError, match="grad must have shape"):
        OPS.fk_backward(T[:1], T, screws, tree)
    with pytest.raises(RuntimeError, match="frame must be"):
        OPS.fk_jacobian(q, terms, screws, tree, F, 0)
    with pytest.raises(RuntimeError, match="kind must be"):
        OPS.fk_jacobian(q, terms, screws, tree, 0, 3)
    with pytest.raises(RuntimeError, match="not differentiable"):
        OPS.fk_jacobian(q.clone().requires_grad_(), terms, screws, tree, 0, 0)
    with pytest.raises(RuntimeError, match="differentiable in q only"):
        OPS.fk(q, terms.clone().requires_grad_(), screws, tree)
    # the public API keeps its ValueErrors, which name the function and the expected form
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., "):
        fk.jacobian(q[..., :-1])


def test_fk_backward_reads_expanded_and_strided_gradients():
    fk = kin.ForwardKinematics(chain("tree"))
    q, terms, screws, tree = _fk_args(fk, random_q(fk, 3, seed=8))
    T = OPS.fk(q, terms, screws, tree)
    G = torch.randn_like(T)
    for grad in (torch.ones((), dtype=T.dtype).expand_as(T),  # a sum's gradient: read in place, stride 0
                 G.mT.contiguous().mT,  # transposed matrices
                 torch.randn(T.shape[:-3] + (1, 4, 4), dtype=T.dtype).expand_as(T)):
        assert not grad.is_contiguous()
        assert torch.equal(OPS.fk_backward(grad, T, screws, tree), OPS.fk_backward(grad.contiguous(), T, screws, tree))


@pytest.mark.parametrize("model", ALL)
def test_ik_terms_equal_python(model):
    fk = kin.ForwardKinematics(chain(model))
    q = random_q(fk, 2, 3, seed=9)
    target = fk(random_q(fk, 2, 3, seed=10))
    args = _fk_args(fk, q)
    for frame in (len(fk.frame_names) - 1, len(fk.frame_names) // 2):
        for w_pos, w_rot in ((1.0, 1.0), (2.0, 0.0), (0.0, 0.5)):
            got = OPS.ik_terms(*args, target[..., frame, :, :], frame, w_pos, w_rot)
            ref = kin._ik_terms(q, fk.local_terms, fk.screws, fk._fk_tree, target[..., frame, :, :], frame, w_pos, w_rot)
            for a, b in zip(got, ref):
                assert a.shape == b.shape and (a - b).abs().max() <= 1e-12 * max(1.0, b.abs().max().item())


@pytest.mark.parametrize("batch", [(), (0,), (4,)])
def test_opcheck_ik_terms_and_its_errors(batch):
    fk = kin.ForwardKinematics(chain("tree"))
    q, terms, screws, tree = _fk_args(fk, random_q(fk, *batch, seed=11))
    target = tl.se3.rand(*batch, dtype=torch.float64)
    opcheck(OPS.ik_terms.default, (q, terms, screws, tree, target, len(fk.frame_names) - 1, 1.0, 0.5))
    if batch != (4,):
        return
    with pytest.raises(RuntimeError, match=r"T_target must have shape \[4\] \+ \(4, 4\)"):
        OPS.ik_terms(q, terms, screws, tree, target[:2], 0, 1.0, 1.0)
    with pytest.raises(RuntimeError, match="frame must be"):
        OPS.ik_terms(q, terms, screws, tree, target, len(fk.frame_names), 1.0, 1.0)
    with pytest.raises(RuntimeError, match="not differentiable"):
        OPS.ik_terms(q.clone().requires_grad_(), terms, screws, tree, target, 0, 1.0, 1.0)
