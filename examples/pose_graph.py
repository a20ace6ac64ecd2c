"""Pose-graph optimisation of a synthetic SE(3) trajectory with loop closures, by Levenberg–Marquardt.

    python examples/pose_graph.py [--quick] [--poses N] [--out DIR]

Ground truth: N poses on a rising spiral. Measurements: noisy relative poses between consecutive poses
(odometry) and between poses that revisit the same place (loop closures). The initial estimate chains
the noisy odometry and drifts. The residual of an edge i→j with measurement Z is r = log(Z⁻¹·T_i⁻¹·T_j);
with right perturbations T ← T·exp(δ) its Jacobians come from the chain rule through torchlie's group
Jacobians (``se3.minus_jacobians``, ``compose_jacobians``, ``inverse_jacobian``): ∂r/∂δ_j = Jr(r)⁻¹ and
∂r/∂δ_i = −Jr(r)⁻¹·Ad(T_j⁻¹·T_i). The first pose is fixed.
Prints the cost and the trajectory error before and after, and plots both trajectories.
"""

import math

import torch

import torchlie as tl
from torchlie import se3

from _common import parser, progress, pyplot, savefig


def spiral(n):
    t = torch.linspace(0, 4 * math.pi, n, dtype=torch.float64)
    p = torch.stack([3 * torch.cos(t), 3 * torch.sin(t), 0.1 * t], -1)
    yaw = t + math.pi / 2
    phi = torch.stack([0.2 * torch.sin(3 * t), torch.zeros_like(t), yaw], -1)
    return _poses(p, phi)


def _poses(p, phi):
    R = tl.so3.exp(phi)
    T = torch.eye(4, dtype=torch.float64).repeat(p.shape[0], 1, 1)
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    return T


def make_problem(n, gen, sigma_t=0.02, sigma_r=0.01):
    T_true = spiral(n)
    edges = [(i, i + 1) for i in range(n - 1)]
    per_turn = n // 2
    edges += [(i, i + per_turn) for i in range(0, n - per_turn, 3)]  # the second turn passes over the first
    I = torch.tensor([e[0] for e in edges])
    J = torch.tensor([e[1] for e in edges])
    Z_true = se3.compose(se3.inverse(T_true[I]), T_true[J])
    noise = torch.cat([sigma_t * torch.randn(len(edges), 3, generator=gen, dtype=torch.float64),
                       sigma_r * torch.randn(len(edges), 3, generator=gen, dtype=torch.float64)], -1)
    Z = se3.plus(Z_true, noise)
    T0 = [T_true[0]]
    for k in range(n - 1):  # dead reckoning from the noisy odometry
        T0.append(se3.compose(T0[-1], Z[k]))
    return T_true, torch.stack(T0), I, J, Z


def residuals(T, I, J, Z):
    return se3.log(se3.compose(se3.inverse(Z), se3.compose(se3.inverse(T[I]), T[J])))


def residuals_and_jacobians(T, I, J, Z):
    """r = minus(T_i⁻¹·T_j, Z) per edge, and its Jacobians with respect to T_i and T_j (right perturbations),
    by the chain rule through the group Jacobians of minus, compose and inverse."""
    T_i_inv = se3.inverse(T[I])
    T_ij = se3.compose(T_i_inv, T[J])
    r = se3.minus(T_ij, Z)
    J_r_Tij, _ = se3.minus_jacobians(T_ij, Z)
    J_Tij_Tiinv, J_Tij_Tj = se3.compose_jacobians(T_i_inv, T[J])
    J_Tiinv_Ti = se3.inverse_jacobian(T[I])
    return r, J_r_Tij @ J_Tij_Tiinv @ J_Tiinv_Ti, J_r_Tij @ J_Tij_Tj


def optimise(T, I, J, Z, iters, lam=1e-4):
    n = T.shape[0]
    costs = [residuals(T, I, J, Z).pow(2).sum().item()]
    for _ in progress(range(iters), desc="Levenberg-Marquardt"):
        r, Ji, Jj = residuals_and_jacobians(T, I, J, Z)
        # normal equations, assembled block by block: H[a, b] += J_aᵀ·J_b over the edges touching a and b
        blocks = torch.zeros(n * n, 6, 6, dtype=T.dtype)
        g = torch.zeros(n, 6, dtype=T.dtype)
        for a, Ja in ((I, Ji), (J, Jj)):
            g.index_add_(0, a, (Ja.mT @ r[..., None])[..., 0])
            for b, Jb in ((I, Ji), (J, Jj)):
                blocks.index_add_(0, a * n + b, Ja.mT @ Jb)
        H = blocks.reshape(n, n, 6, 6).permute(0, 2, 1, 3).reshape(6 * n, 6 * n)[6:, 6:]  # first pose fixed
        g = g.reshape(-1)[6:]
        while True:
            step = torch.linalg.solve(H + lam * torch.diag(torch.diagonal(H) + 1.0), -g)
            delta = torch.cat([torch.zeros(6, dtype=T.dtype), step]).reshape(n, 6)
            T_new = se3.plus(T, delta)
            c_new = residuals(T_new, I, J, Z).pow(2).sum().item()
            if c_new < costs[-1] or lam > 1e8:
                break
            lam *= 10
        if c_new < costs[-1]:
            T, lam = T_new, lam / 10
        costs.append(min(c_new, costs[-1]))
        if costs[-2] - costs[-1] < 1e-12 * costs[-2]:
            break
    return T, costs


def trajectory_error(T, T_true):
    return (T[:, :3, 3] - T_true[:, :3, 3]).norm(dim=-1).mean().item()


def main(argv=None):
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=None)
    ap.add_argument("--iters", type=int, default=30)
    args = ap.parse_args(argv)
    n = args.poses or (60 if args.quick else 200)
    gen = torch.Generator().manual_seed(0)
    T_true, T0, I, J, Z = make_problem(n, gen)
    T, costs = optimise(T0, I, J, Z, args.iters)
    ate0, ate = trajectory_error(T0, T_true), trajectory_error(T, T_true)

    plt = pyplot()
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    for traj, label in ((T_true, "ground truth"), (T0, "odometry (initial)"), (T, "optimised")):
        p = traj[:, :3, 3].numpy()
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=label)
    ax.legend()
    ax.set_title(f"pose graph: {n} poses, {len(I)} edges")
    png = savefig(fig, args.out, "pose_graph_trajectories.png")
    print(f"\n{n} poses, {len(I)} edges ({len(I) - (n - 1)} loop closures), {len(costs) - 1} LM iterations; plot: {png}")
    print(f"cost (sum of squared residuals): {costs[0]:.3e} -> {costs[-1]:.3e}  ({costs[0] / costs[-1]:.0f}x lower)")
    print(f"mean position error vs ground truth: {ate0:.3f} m -> {ate:.4f} m")
    return costs, ate0, ate


if __name__ == "__main__":
    main()
