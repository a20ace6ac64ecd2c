"""torch.func: vmap, grad, jacrev, jacfwd and hessian on every public function."""

import pytest
import torch
from torch import func

import torchlie as tl
from helpers import GROUPS, GROUP_IDS, point_dim, sample_tangent

pytestmark = pytest.mark.both_backends


def cases():
    """(group, function name, f(*tensors) -> tensor, example tensors (one batch of 3))."""
    out = []
    for g, gid in zip(GROUPS, GROUP_IDS):
        xi = sample_tangent(g, (3,), "random", seed=0)
        X = g.exp(xi)
        Y = g.exp(sample_tangent(g, (3,), "random", seed=1))
        p = torch.randn(3, point_dim(g), dtype=torch.float64)
        t = torch.rand(3, dtype=torch.float64)
        fns = {
            "exp": (g.exp, (xi,)),
            "log": (g.log, (X,)),
            "hat": (g.hat, (xi,)),
            "vee": (g.vee, (g.hat(xi),)),
            "compose": (g.compose, (X, Y)),
            "inverse": (g.inverse, (X,)),
            "act": (g.act, (X, p)),
            "adjoint": (g.adjoint, (X,)),
            "plus": (g.plus, (X, xi)),
            "minus": (g.minus, (Y, X)),
            "interpolate": (g.interpolate, (X, Y, t)),
            "project": (g.project, (X + 0.01,)),
            "jac_right": (g.jac_right, (xi,)),
            "jac_left": (g.jac_left, (xi,)),
            "jac_right_inv": (g.jac_right_inv, (xi,)),
            "jac_left_inv": (g.jac_left_inv, (xi,)),
        }
        if gid == "so3":
            fns["to_quaternion"] = (g.to_quaternion, (X,))
            fns["from_quaternion"] = (g.from_quaternion, (torch.randn(3, 4, dtype=torch.float64),))
        for k, (f, args) in fns.items():
            on_group = tuple(a is X or a is Y for a in args)  # group elements: differentiated along the group
            out.append(pytest.param(g, f, args, on_group, id=f"{gid}.{k}"))
    return out


CASES = cases()


@pytest.mark.parametrize("g,f,args,on_group", CASES)
def test_vmap(g, f, args, on_group):
    expected = f(*args)
    got = func.vmap(f)(*args)
    assert torch.allclose(got, expected, atol=1e-12)
    # nested vmap over a (3, 1) batch
    got2 = func.vmap(func.vmap(f))(*[a[:, None] for a in args])
    assert torch.allclose(got2[:, 0], expected, atol=1e-12)


def _scalar(f):
    return lambda *a: (f(*a) ** 2).sum()


def _directions(g, a, on_group):
    """(directions D_k in a's ambient space, the perturbation a(ε) along each): along the group for a
    group element X (D_k = X·hat(e_k), X(ε) = X·expm(ε·hat(e_k)), the only directions in which log's
    gradient, tangent to the group, is defined), else along the coordinate axes."""
    if on_group:
        E = g.hat(torch.eye(g.DOF, dtype=a.dtype))
        return [a @ e for e in E], [lambda eps, e=e: a @ torch.linalg.matrix_exp(eps * e) for e in E]
    basis = torch.eye(a.numel(), dtype=a.dtype).reshape(-1, *a.shape)
    return list(basis), [lambda eps, d=d: a + eps * d for d in basis]


def _check_grad_against_finite_differences(g, f, one, on_group, grads):
    # an independent check: central differences of the forward alone, in float64
    h = 1e-6
    for i, (a, grad) in enumerate(zip(one, grads)):
        dirs, moves = _directions(g, a, on_group[i])
        for d, move in zip(dirs, moves):
            args_p = [move(h) if j == i else b for j, b in enumerate(one)]
            args_m = [move(-h) if j == i else b for j, b in enumerate(one)]
            fd = (_scalar(f)(*args_p) - _scalar(f)(*args_m)) / (2 * h)
            assert abs(float((grad * d).sum()) - float(fd)) <= 1e-6 * max(1.0, abs(float(fd))), (i, d)


@pytest.mark.parametrize("g,f,args,on_group", CASES)
def test_grad_jacrev_jacfwd_hessian(g, f, args, on_group):
    one = [a[0] for a in args]
    argnums = tuple(range(len(one)))
    grads = func.grad(_scalar(f), argnums=argnums)(*one)
    rev = func.jacrev(f, argnums=argnums)(*one)
    fwd = func.jacfwd(f, argnums=argnums)(*one)
    _check_grad_against_finite_differences(g, f, one, on_group, grads)
    for a, b in zip(rev, fwd):
        assert torch.allclose(a, b, atol=1e-9)
    H = func.hessian(_scalar(f), argnums=0)(*one)
    assert torch.isfinite(H).all()
    H_rev = func.jacrev(func.jacrev(_scalar(f), argnums=0), argnums=0)(*one)
    assert torch.allclose(H, H_rev, atol=1e-8)
    # vmap of grad: per-sample gradients
    per = func.vmap(func.grad(_scalar(f), argnums=0))(*args)
    assert torch.allclose(per[0], grads[0], atol=1e-10)


@pytest.mark.parametrize("g,f,args,on_group", CASES)
def test_jacfwd_and_jacrev_in_float32(g, f, args, on_group):
    # float32 inputs give float32 Jacobians that agree with float64's (a float64 tangent leaking into a float32
    # computation makes forward mode raise: "expected scalar type Float but found Double")
    one = [a[0] for a in args]
    argnums = tuple(range(len(one)))
    ref = func.jacfwd(f, argnums=argnums)(*one)
    for jac in (func.jacrev, func.jacfwd):
        ok = _SIM3_FLOAT32_JACFWD_OK | (_SIM3_FLOAT32_JACFWD_OK_CPP if tl.get_backend() == "cpp" else set())
        if jac is func.jacfwd and g is tl.sim3 and f.__name__ not in ok:
            # torch 2.13: under jacfwd a 0-dim float32 tensor times (or plus) a Python float gets a float64 tangent
            # (jacfwd(lambda v: (v * v).sum() * 2.0) is float64); Sim(3)'s formulas have such per-element scalars
            pytest.xfail("torch: float64 tangent of a 0-dim float32 tensor and a Python float under jacfwd")
        got = jac(f, argnums=argnums)(*[a.float() for a in one])
        for a, b in zip(got, ref):
            assert a.dtype == torch.float32
            assert torch.allclose(a.double(), b, rtol=1e-3, atol=1e-3), (jac.__name__, (a.double() - b).abs().max())


_SIM3_FLOAT32_JACFWD_OK = {"exp", "log", "hat", "vee", "compose", "act", "plus"}
_SIM3_FLOAT32_JACFWD_OK_CPP = {"jac_right", "jac_left", "jac_right_inv", "jac_left_inv", "adjoint", "inverse"}  # C++ jvp ops
