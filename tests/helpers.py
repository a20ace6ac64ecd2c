"""The one parametrising helper of the test suite: every group, batch shape and sample kind."""

import contextlib
import functools
import math

import pytest
import torch

import torchlie as tl

GROUPS = [tl.so2, tl.so3, tl.se2, tl.se3, tl.sim3]
GROUP_IDS = ["so2", "so3", "se2", "se3", "sim3"]
BATCHES = [(), (1,), (5,), (2, 3, 1)]
KINDS = ["random", "near_identity", "near_pi"]

# The angle sweep: dense on both sides of every branch switch. The Taylor branch of every coefficient is
# θ² < 1 (torchlie._common.THRESHOLDS "small"): points through (0.1, 1) and just below and above θ = 1;
# the SO(3) log takes its axis from the symmetric part for cos θ < −0.5 ("pi_cos"), θ > 2π/3: points just
# on either side; then up to π, where the log ends.
_TAYLOR_EDGE = [1.0 - 1e-3, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 1.0 + 1e-3]
_PI_SWITCH = [2 * math.pi / 3 + d for d in (-1e-3, -1e-9, 0.0, 1e-9, 1e-3)]
THETAS = sorted(
    [0.0, 1e-12, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.99]
    + _TAYLOR_EDGE + [1.5, 2.0] + _PI_SWITCH + [2.5, 3.0, math.pi - 1e-6, math.pi - 1e-9, math.pi]
)


@contextlib.contextmanager
def torch_threads(n):
    """torch's intra-op thread count set to n inside the block, and restored after it"""
    threads = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def name(g):
    return g.__name__.split(".")[-1]


# ------------------------------------------------------------------------------------------------
# What a group is, by its properties (never by its name): the tests branch on these
# ------------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def is_homogeneous(g):
    """Whether the elements are homogeneous matrices [[A, t], [0, 1]] (SE(2), SE(3), Sim(3)): the algebra's
    last row is zero, so the group's last row is constant, read by ``check`` only, never by the maps."""
    return not bool(g.hat(torch.ones(g.DOF, dtype=torch.float64))[..., -1, :].any())


def point_dim(g):
    """The size of the points the group acts on: n for n × n rotations, n − 1 for homogeneous matrices."""
    return g.MATRIX_SHAPE[0] - (1 if is_homogeneous(g) else 0)


def rot_dim(g):
    """The size of the rotation part of a tangent: that of so(point_dim), k(k − 1)/2."""
    k = point_dim(g)
    return k * (k - 1) // 2


def _parts(g):
    """The tangent layout [ρ (translation), φ (rotation), σ (log-scale)]: the sizes (ρ, φ, σ), 0 where absent."""
    t = point_dim(g) if is_homogeneous(g) else 0
    s = g.DOF - t - rot_dim(g)
    assert s in (0, 1), (name(g), g.DOF)
    return t, rot_dim(g), s


def has_scale(g):
    """Whether the tangent ends with a log-scale σ (Sim(3): the block is e^σ·R)."""
    return _parts(g)[2] == 1


def rotation_part(g, xi):
    """The rotation part φ of a tangent (all of it for SO(n); after the translation, before any scale)."""
    t, r, _ = _parts(g)
    return xi[..., t:t + r]


def split(g, xi):
    """(translation part or None, rotation part, log-scale part or None) of a tangent; ``join`` inverts it."""
    t, r, s = _parts(g)
    return (xi[..., :t] if t else None), xi[..., t:t + r], (xi[..., t + r:] if s else None)


def join(g, rho, phi, sigma=None):
    return torch.cat([p for p in (rho, phi, sigma) if p is not None], -1)


def unit(shape, k, gen, dtype):
    v = torch.randn(*shape, k, generator=gen, dtype=dtype)
    return v / v.norm(dim=-1, keepdim=True)


SMALL_SCALE = 1e-6  # the bound on |σ| of "near_identity" samples (as on the angle)


def tangent_with_angle(g, shape, angle, gen, dtype=torch.float64, scale="random"):
    """Random tangent whose rotation part has norm ``angle`` (a float or a tensor of shape ``shape``); the
    translation part, where there is one, standard normal; the log-scale σ, where there is one, uniform in
    [−1, 1] (``scale="random"``), in [−SMALL_SCALE, SMALL_SCALE] (``"small"``), or the value given (a float or
    a tensor of shape ``shape``). Drawn in that order (axis, ρ, σ): the groups without σ draw what they did."""
    angle = torch.as_tensor(angle, dtype=dtype).expand(shape)
    t, r, s = _parts(g)
    phi = unit(shape, r, gen, dtype) * angle[..., None]
    rho = torch.randn(*shape, t, generator=gen, dtype=dtype) if t else None
    sigma = None
    if s:
        if isinstance(scale, str):
            bound = {"random": 1.0, "small": SMALL_SCALE}[scale]
            sigma = (2.0 * torch.rand(*shape, 1, generator=gen, dtype=dtype) - 1.0) * bound
        else:
            sigma = torch.as_tensor(scale, dtype=dtype).expand(shape)[..., None]
    return join(g, rho, phi, sigma)


def sample_tangent(g, shape, kind, seed=0, dtype=torch.float64):
    """A tangent of batch ``shape``: "random" (θ uniform in [0, 3), σ in [−1, 1]), "near_identity" (θ and |σ|
    below 1e-6) or "near_pi" (π − θ below 1e-6, σ in [−1, 1]); translations standard normal."""
    gen = torch.Generator().manual_seed(seed)
    if kind == "random":
        angle = torch.rand(shape, generator=gen, dtype=dtype) * 3.0
    elif kind == "near_identity":
        angle = torch.rand(shape, generator=gen, dtype=dtype) * 1e-6
    else:
        angle = math.pi - torch.rand(shape, generator=gen, dtype=dtype) * 1e-6
    return tangent_with_angle(g, shape, angle, gen, dtype, scale="small" if kind == "near_identity" else "random")


def block_scale(g, X):
    """The scale s of each element's block s·R, ``(...)``: ‖block‖_F/√(point_dim), computed here (1 to rounding
    for the groups without a scale)."""
    k = point_dim(g)
    return torch.linalg.matrix_norm(X[..., :k, :k]) / math.sqrt(k)


def has_cpp_kernels(g):
    """Whether csrc/ has exp and log kernels for the group (the C++ backend runs them; else it runs Python)."""
    return tl._group.GROUPS[name(g)].cpp


def group_params(batches=BATCHES, kinds=KINDS):
    return pytest.mark.parametrize(
        "g,shape,kind",
        [pytest.param(g, b, k, id=f"{gid}-{b}-{k}") for g, gid in zip(GROUPS, GROUP_IDS) for b in batches for k in kinds],
    )


def each_group():
    return pytest.mark.parametrize("g", GROUPS, ids=GROUP_IDS)


def algebra_basis(g, dtype=torch.float64):
    return g.hat(torch.eye(g.DOF, dtype=dtype))


def ad_matrix(g, xi):
    """Independent ad(ξ): columns vee([hat ξ, hat e_k])."""
    X = g.hat(xi)[..., None, :, :]
    E = algebra_basis(g, xi.dtype)
    cols = g.vee(X @ E - E @ X)  # (..., DOF(k), DOF)
    return cols.mT


def jac_right_reference(g, xi):
    """Jr(ξ) = ∫₀¹ exp(−s·ad ξ) ds, the upper-right block of expm([[−ad ξ, I], [0, 0]])."""
    n = g.DOF
    A = -ad_matrix(g, xi)
    Z = torch.zeros_like(A)
    I = torch.eye(n, dtype=xi.dtype).expand_as(A)
    big = torch.cat([torch.cat([A, I], -1), torch.cat([Z, Z], -1)], -2)
    return torch.linalg.matrix_exp(big)[..., :n, n:]


def rel_err(a, b):
    return ((a - b).abs() / b.abs().clamp_min(1.0)).max().item() if a.numel() else 0.0


def nearest_rotation_reference(M):
    """Nearest rotation to each ``(..., n, n)`` matrix in the Frobenius norm, by numpy's SVD with the
    determinant fix on the smallest singular value: U·diag(1, …, 1, det(U·Vᵀ))·Vᵀ (float64, a tensor)."""
    import numpy as np

    A = M.detach().cpu().double().numpy()
    U, _, Vt = np.linalg.svd(A)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(A.shape[:-1])
    D[..., -1] = d
    return torch.from_numpy((U * D[..., None, :]) @ Vt)


# A small branched chain (prismatic, revolute, continuous and fixed joints), shared by the kinematics tests
TREE_URDF = """<?xml version="1.0"?>
<robot name="tree">
  <link name="base"/> <link name="slider"/> <link name="arm"/> <link name="tool"/>
  <link name="left"/> <link name="right"/> <link name="camera"/>
  <joint name="j_slide" type="prismatic">
    <parent link="base"/> <child link="slider"/> <origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/>
    <axis xyz="1 1 0"/> <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="j_spin" type="continuous">
    <parent link="slider"/> <child link="arm"/> <origin xyz="0 0.3 0" rpy="0 0 0.5"/> <axis xyz="0 0 1"/>
  </joint>
  <joint name="j_tool" type="fixed">
    <parent link="arm"/> <child link="tool"/> <origin xyz="0.4 0 0" rpy="1.0 0 0"/>
  </joint>
  <joint name="j_left" type="revolute">
    <parent link="tool"/> <child link="left"/> <origin xyz="0 0.05 0.1" rpy="0 0.3 0"/> <axis xyz="0 -1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j_right" type="prismatic">
    <parent link="tool"/> <child link="right"/> <origin xyz="0 -0.05 0.1" rpy="0 0 0"/> <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.2" effort="1" velocity="1"/>
  </joint>
  <joint name="j_cam" type="fixed">
    <parent link="slider"/> <child link="camera"/> <origin xyz="0 0 0.5" rpy="0 1.57 0"/>
  </joint>
</robot>
"""


# opcheck's (batch, requires_grad) cases: every batch shape without gradients; with gradients (its autograd
# registration check, which does not depend on the batch) at batch (4,) only
OPCHECK_CASES = [((4,), False), ((4,), True), ((), False), ((2, 0), False)]
