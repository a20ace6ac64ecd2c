"""The public surface as batch-polymorphic cases, for the dynamic-shape compile and export tests.

Each :class:`Case` is a function of tensors that all share one leading batch dimension and calls a family
of public functions (a group's ``__all__``, ``torchlie.linalg``, ``torchlie.nn``, a ForwardKinematics
module and ``pose_error``), with ``make(n)`` giving its inputs at batch size ``n`` (float64).
"""

from dataclasses import dataclass
from typing import Callable, List, Tuple

import pytest
import torch

import torchlie as tl
from torchlie import kinematics as kin
from torchlie import linalg
from torchlie import nn as tnn
from helpers import GROUP_IDS, GROUPS, TREE_URDF, name, point_dim, sample_tangent

# Batch sizes for the "one graph" checks. Dynamo specialises sizes 0 and 1, and under dynamic=True it gives
# equal input sizes one symbol ("duck sizing"), so a batch equal to a trailing size (2, 3, 4, 6, 9 here)
# is specialised along with it; every other size ≥ 2 shares one graph.
BATCH_SIZES = (5, 7, 8, 10, 11, 12, 13, 14, 15, 16)


@dataclass
class Case:
    id: str
    fn: Callable[..., List[torch.Tensor]]  # batch-n tensors -> list of outputs
    make: Callable[[int], Tuple[torch.Tensor, ...]]
    grad_args: Tuple[int, ...] = ()  # inputs the compile test differentiates with respect to


def _gen(n: int, salt: int) -> torch.Generator:
    return torch.Generator().manual_seed(1000 * salt + n)


# ------------------------------------------------------------------------------------------------
# groups: every function of __all__
# ------------------------------------------------------------------------------------------------
def _group_fn(g):
    gid = name(g)

    def everything(xi, X, Y, p, t):
        batch = X.shape[:-2]
        out = [
            g.exp(xi), g.log(X), g.hat(xi), g.vee(g.hat(xi)), g.compose(X, Y), g.inverse(X), g.act(X, p),
            g.adjoint(X), g.plus(X, xi), g.minus(Y, X), g.interpolate(X, Y, t), g.interpolate(X, Y, 0.25),
            g.project(X + 0.01), g.jac_right(xi), g.jac_left(xi), g.jac_right_inv(xi), g.jac_left_inv(xi),
            g.identity(batch, dtype=xi.dtype), g.identity(*batch, dtype=xi.dtype),
            g.check(g.rand(batch, dtype=xi.dtype)), g.check(X),
        ]
        if gid == "so3":
            q = g.to_quaternion(X)
            out += [q, g.from_quaternion(q), g.to_quaternion(Y)]
        return out

    return everything


def _maps_fn(g):
    """The functions of a group whose code differs by backend: exp and log (the C++ ops under "cpp"), the
    element ops (torchlie/_elementwise.py: the products, the action, the Jacobians, the adjoint, so3's
    projection and quaternion maps) and the ones that call them; every other function is the same Python code
    under both backends."""
    gid = name(g)

    def maps(xi, X, Y, p, t):
        batch = X.shape[:-2]
        out = [g.exp(xi), g.log(X), g.plus(X, xi), g.minus(Y, X), g.interpolate(X, Y, t), g.project(X + 0.01),
               g.check(g.rand(batch, dtype=xi.dtype)), g.compose(X, Y), g.inverse(X), g.act(X, p), g.adjoint(X),
               g.jac_right(xi), g.jac_left(xi), g.jac_right_inv(xi), g.jac_left_inv(xi)]
        if gid == "so3":
            out.append(g.from_quaternion(g.to_quaternion(X)))
        return out

    return maps


def _group_make(g, salt):
    k = point_dim(g)

    def make(n):
        gen = _gen(n, salt)
        xi = sample_tangent(g, (n,), "random", seed=n)
        # half the elements near π (the SO(3) log's and to_quaternion's other branch), half near identity
        near_pi = sample_tangent(g, (n,), "near_pi", seed=n + 1)
        near_id = sample_tangent(g, (n,), "near_identity", seed=n + 2)
        X = g.exp(torch.where(torch.arange(n)[:, None] % 2 == 0, near_pi, near_id))
        Y = g.exp(sample_tangent(g, (n,), "random", seed=n + 3))
        p = torch.randn(n, k, generator=gen, dtype=torch.float64)
        t = torch.rand(n, generator=gen, dtype=torch.float64)
        return xi, X, Y, p, t

    return make


def group_cases(maps_only: bool = False) -> List[Case]:
    fn, wrt = (_maps_fn, (0, 1, 2, 3, 4)) if maps_only else (_group_fn, (0, 1, 2, 3, 4))
    return [Case(gid, fn(g), _group_make(g, i), wrt) for i, (g, gid) in enumerate(zip(GROUPS, GROUP_IDS))]


# ------------------------------------------------------------------------------------------------
# linalg
# ------------------------------------------------------------------------------------------------
def _linalg_fn(A, B):
    return [linalg.expm(A), linalg.logm(A), linalg.logm_series(B, terms=20)]


def _linalg_make(n):
    gen = _gen(n, 10)
    A = torch.linalg.matrix_exp(0.5 * torch.randn(n, 3, 3, generator=gen, dtype=torch.float64))
    B = torch.eye(3, dtype=torch.float64) + 0.1 * torch.randn(n, 3, 3, generator=gen, dtype=torch.float64)
    return A, B


# ------------------------------------------------------------------------------------------------
# nn: every layer and loss
# ------------------------------------------------------------------------------------------------
_LAYERS = [tnn.SO2Exp(), tnn.SO3Exp(), tnn.SE2Exp(), tnn.SE3Exp()]
_FROM_Q, _FROM_6D, _FROM_M = tnn.SO3FromQuaternion(), tnn.SO3FromSixD(), tnn.SO3FromMatrix()


def _nn_fn(x6, q, M, R1, R2, T1, T2, w):
    out = [layer(x6[..., : layer.group.DOF]) for layer in _LAYERS]
    out += [_FROM_Q(q), _FROM_6D(x6), tnn.sixd_to_matrix(x6), _FROM_M(M), _FROM_M(M.flatten(-2)),
            tnn.rotation_angle(R1)]
    out += [tnn.chordal_loss(R1, R2, reduction) for reduction in ("mean", "sum", "none")]
    out += [tnn.geodesic_loss(R1, R2), tnn.geodesic_loss(R1, R2, "none"), tnn.se3_loss(T1, T2, reduction="sum"),
            tnn.se3_loss(T1, T2, w, "none")]
    return out


def _nn_make(n):
    gen = _gen(n, 11)
    x6 = torch.randn(n, 6, generator=gen, dtype=torch.float64)
    q = torch.randn(n, 4, generator=gen, dtype=torch.float64)
    M = torch.randn(n, 3, 3, generator=gen, dtype=torch.float64)
    R1 = tl.so3.exp(sample_tangent(tl.so3, (n,), "near_pi", seed=n))
    R2 = tl.so3.exp(sample_tangent(tl.so3, (n,), "random", seed=n + 1))
    T1 = tl.se3.exp(sample_tangent(tl.se3, (n,), "near_pi", seed=n + 2))
    T2 = tl.se3.exp(sample_tangent(tl.se3, (n,), "random", seed=n + 3))
    w = torch.rand(n, 6, generator=gen, dtype=torch.float64)
    return x6, q, M, R1, R2, T1, T2, w


# ------------------------------------------------------------------------------------------------
# kinematics: the small branched chain of helpers.TREE_URDF
# ------------------------------------------------------------------------------------------------
def _kinematics_case(learnable: bool) -> Case:
    pk = pytest.importorskip("pytorch_kinematics", reason="pytorch-kinematics is a test extra")
    fk = kin.ForwardKinematics(pk.build_chain_from_urdf(TREE_URDF.encode()).to(dtype=torch.float64), learnable)
    if learnable:  # away from zero, so the corrections are exercised
        with torch.no_grad():
            fk.xi_base.copy_(torch.linspace(-0.3, 0.3, 6, dtype=torch.float64))
            fk.xi_offsets.copy_(torch.linspace(-0.2, 0.2, fk.xi_offsets.numel(), dtype=torch.float64).reshape(-1, 6))

    def fn(q, T):
        if learnable:  # the learnable path of _all_frames (two se3.exp per call, so two calls only)
            return [fk(q), fk.jacobian(q, kind="body")]
        out = [fk(q), fk(q, frames=["left", "arm"]), *fk.world_transforms(q)]
        out += [fk.jacobian(q, kind=kind) for kind in ("space", "body", "pk")]
        T_left = fk(q, frames="left")[..., 0, :, :]
        out += [fk.jacobian(q, "arm"), kin.pose_error(T_left, T), kin.pose_error(T_left, T, "body")]
        return out

    def make(n):
        gen = _gen(n, 12 + learnable)
        q = (torch.rand(n, fk.n_joints, generator=gen, dtype=torch.float64) - 0.5) * 2.0
        T = tl.se3.exp(sample_tangent(tl.se3, (n,), "random", seed=n))
        return q, T

    return Case("kinematics-learnable" if learnable else "kinematics", fn, make, (0,) if learnable else (0, 1))


CASE_IDS = GROUP_IDS + ["linalg", "nn", "kinematics", "kinematics-learnable"]


def case(case_id: str, backend: str = "python") -> Case:
    """The case named ``case_id`` (built on demand: the kinematics ones need pytorch-kinematics), for ``backend``
    (a group's case under "cpp" is cut to the functions that differ by backend, _maps_fn: the others run the
    same Python code under both, and tracing them twice doubled the suite's longest tests)."""
    if case_id in GROUP_IDS:
        return group_cases(backend == "cpp")[GROUP_IDS.index(case_id)]
    if case_id == "linalg":
        return Case("linalg", _linalg_fn, _linalg_make, (0, 1))
    if case_id == "nn":
        return Case("nn", _nn_fn, _nn_make, tuple(range(8)))
    return _kinematics_case(case_id == "kinematics-learnable")


def floating(outputs):
    return [o for o in outputs if o.is_floating_point()]


def assert_same(outs, refs, tol=1e-10):
    assert len(outs) == len(refs)
    for i, (o, r) in enumerate(zip(outs, refs)):
        assert o.shape == r.shape and o.dtype == r.dtype, (i, o.shape, r.shape)
        if o.is_floating_point():
            assert torch.allclose(o, r, atol=tol, rtol=0, equal_nan=True), (i, (o - r).abs().max())
        else:
            assert torch.equal(o, r), i

