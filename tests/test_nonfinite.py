"""The rule for non-finite input (README "Non-finite input"), for every function of every group, under both
backends (conftest): a batch element with a NaN or ±Inf in the part of an input the function reads gets NaN in
every output entry (False from ``check``) and NaN in every entry of the gradient with respect to that part; the
other batch elements are untouched, bit for bit."""

import functools
import math

import pytest
import torch

import torchlie as tl
from helpers import GROUP_IDS, GROUPS, is_homogeneous, name, point_dim

pytestmark = pytest.mark.both_backends

BAD_VALUES = [math.nan, math.inf, -math.inf]
BATCH = 3
BAD = 1  # the batch element that gets the non-finite entry


def _read_mask(g, kind):
    """Bool mask of the entries a function reads, for one batch element of an argument of this kind."""
    if kind == "tangent":
        return torch.ones(g.DOF, dtype=torch.bool)
    if kind == "point":
        return torch.ones(point_dim(g), dtype=torch.bool)
    if kind == "quaternion":
        return torch.ones(4, dtype=torch.bool)
    if kind in ("euler", "xytheta"):
        return torch.ones(3, dtype=torch.bool)
    if kind == "pose7":
        return torch.ones(7, dtype=torch.bool)
    if kind == "t":
        return torch.ones((), dtype=torch.bool)
    mask = torch.ones(g.MATRIX_SHAPE, dtype=torch.bool)
    if is_homogeneous(g) and kind in ("group", "matrix", "algebra"):
        mask[-1] = False  # the last row of a homogeneous matrix is never read (check reads it)
    return mask


def _sample(g, kind, seed):
    gen = torch.Generator().manual_seed(seed)
    n = g.MATRIX_SHAPE[0]
    if kind == "tangent":
        return torch.randn(BATCH, g.DOF, generator=gen, dtype=torch.float64)
    if kind == "group":
        return g.exp(torch.randn(BATCH, g.DOF, generator=gen, dtype=torch.float64))
    if kind == "matrix":  # a general matrix with a group-like last row
        M = g.exp(torch.randn(BATCH, g.DOF, generator=gen, dtype=torch.float64))
        return M + 0.1 * torch.randn(BATCH, n, n, generator=gen, dtype=torch.float64) * _read_mask(g, "matrix")
    if kind == "algebra":
        return g.hat(torch.randn(BATCH, g.DOF, generator=gen, dtype=torch.float64))
    if kind == "point":
        return torch.randn(BATCH, _read_mask(g, "point").numel(), generator=gen, dtype=torch.float64)
    if kind == "quaternion":
        return torch.randn(BATCH, 4, generator=gen, dtype=torch.float64)
    if kind in ("euler", "xytheta", "pose7"):
        return torch.randn(BATCH, _read_mask(g, kind).numel(), generator=gen, dtype=torch.float64)
    if kind == "t":
        return torch.rand(BATCH, generator=gen, dtype=torch.float64)
    raise AssertionError(kind)


# function name -> argument kinds; every public function of every group that takes a tensor
SIGNATURES = {
    "exp": ("tangent",), "log": ("group",), "hat": ("tangent",), "vee": ("algebra",),
    "compose": ("group", "group"), "inverse": ("group",), "act": ("group", "point"), "adjoint": ("group",),
    "jac_right": ("tangent",), "jac_left": ("tangent",), "jac_right_inv": ("tangent",),
    "jac_left_inv": ("tangent",), "plus": ("group", "tangent"), "minus": ("group", "group"),
    "interpolate": ("group", "group", "t"), "project": ("matrix",), "check": ("group",),
    "to_quaternion": ("group",), "from_quaternion": ("quaternion",),
    "compose_jacobians": ("group", "group"), "inverse_jacobian": ("group",), "act_jacobians": ("group", "point"),
    "minus_jacobians": ("group", "group"),
    "quaternion_multiply": ("quaternion", "quaternion"), "quaternion_conjugate": ("quaternion",),
    "quaternion_slerp": ("quaternion", "quaternion", "t"), "from_euler": ("euler",), "to_euler": ("group",),
    "to_pose7": ("group",), "from_pose7": ("pose7",), "to_xytheta": ("group",), "from_xytheta": ("xytheta",),
}
# the functions with a non-tensor argument the rule does not depend on, called with one value of it
CALLS = {
    "from_euler": lambda g: functools.partial(g.from_euler, seq="xyz"),
    "to_euler": lambda g: functools.partial(g.to_euler, seq="ZYX"),
}
# reductions over a batch dim mix the batch elements, so the rule is theirs: a NaN anywhere in the reduced dim
# makes that mean NaN (tested with the means)
REDUCTIONS = {"mean"}
CASES = [(g, f) for g in GROUPS for f in SIGNATURES if f in g.__all__]


def test_every_public_function_with_tensor_input_is_covered():
    for g in GROUPS:
        missing = set(g.__all__) - set(SIGNATURES) - {"identity", "rand"} - REDUCTIONS
        assert not missing, f"{name(g)}: {missing} not in SIGNATURES"


def _evaluate(fn, args, differentiable):
    """The outputs (a tuple: the Jacobian functions return two) and the gradients of a weighted sum of them."""
    args = [a.detach().clone().requires_grad_(differentiable) for a in args]
    out = fn(*args)
    outs = out if isinstance(out, tuple) else (out,)
    if not differentiable:
        return outs, None
    loss = 0
    for o in outs:
        loss = loss + (o * torch.linspace(0.5, 1.5, o[0].numel(), dtype=o.dtype).reshape(o.shape[1:])).sum()
    grads = torch.autograd.grad(loss, args, allow_unused=True)
    return outs, [torch.zeros_like(a) if gr is None else gr for a, gr in zip(args, grads)]


@pytest.mark.parametrize("g,fn_name", CASES, ids=[f"{name(g)}.{f}" for g, f in CASES])
def test_non_finite_entry_poisons_its_batch_element_only(g, fn_name):
    fn = CALLS[fn_name](g) if fn_name in CALLS else getattr(g, fn_name)
    kinds = SIGNATURES[fn_name]
    clean = [_sample(g, kind, seed=10 + i) for i, kind in enumerate(kinds)]
    differentiable = fn_name != "check"
    ref_outs, ref_grads = _evaluate(fn, clean, differentiable)
    assert all(torch.isfinite(o.float()).all() for o in ref_outs)
    good = [b for b in range(BATCH) if b != BAD]
    for i, kind in enumerate(kinds):
        mask = _read_mask(g, kind)
        for pos in torch.nonzero(mask.reshape(-1)).flatten().tolist():
            for value in BAD_VALUES:
                args = [a.clone() for a in clean]
                args[i][BAD].view(-1)[pos] = value
                where = f"{name(g)}.{fn_name}: argument {i} entry {pos} = {value}"
                outs, grads = _evaluate(fn, args, differentiable)
                for out, ref_out in zip(outs, ref_outs):
                    if fn_name == "check":
                        assert not bool(out[BAD]), where
                    else:
                        assert torch.isnan(out[BAD]).all(), f"{where}: output {out[BAD]}"
                    assert torch.equal(out[good], ref_out[good]), where
                if not differentiable:
                    continue
                for j, (gr, ref) in enumerate(zip(grads, ref_grads)):
                    read = _read_mask(g, kinds[j])
                    assert torch.isnan(gr[BAD][read]).all(), f"{where}: gradient {j} {gr[BAD]}"
                    assert torch.equal(gr[good], ref[good]), f"{where}: gradient {j} of the other elements"


HOMOGENEOUS = [(g, gid) for g, gid in zip(GROUPS, GROUP_IDS) if is_homogeneous(g)]


@pytest.mark.parametrize("g", [g for g, _ in HOMOGENEOUS], ids=[gid for _, gid in HOMOGENEOUS])
def test_unread_last_row_does_not_poison(g):
    # homogeneous matrices only: the SO(n) functions read every entry
    X = _sample(g, "group", seed=3)
    ref = g.log(X)
    X[BAD, -1, 0] = math.nan
    assert torch.equal(g.log(X), ref)
    assert not bool(g.check(X)[BAD])  # check reads the whole matrix


# regression: se3.check tested the rotation block and the bottom row only, so a NaN translation passed
def test_se3_check_regression_nan_translation_accepted():
    T = tl.se3.rand(2, dtype=torch.float64)
    T[0, 0, 3] = float("nan")
    assert tl.se3.check(T).tolist() == [False, True]


# regression: so3.project called the SVD on the whole batch, which raises on a non-finite entry, instead of
# giving NaN for that batch element only
def test_so3_project_regression_svd_raised_on_nan_input():
    M = torch.randn(3, 3, 3, dtype=torch.float64)
    M[1, 0, 0] = float("nan")
    P = tl.so3.project(M)
    assert torch.isnan(P[1]).all() and tl.so3.check(P[[0, 2]]).all()
