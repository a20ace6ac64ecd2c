"""Regress the rotation between two views of a point cloud, once per rotation representation.

    python examples/rotation_regression.py [--quick] [--steps N] [--out DIR]

A fixed synthetic cloud X of 32 points is seen twice: as X and as R·X (both with noise). A small MLP reads
both views and predicts R through one of five output layers — the exp map (``SO3Exp``), a quaternion
(``SO3FromQuaternion``), the 6D representation (``SO3FromSixD``), the SVD projection (``SO3FromMatrix``) and
the 10-parameter symmetric matrix (``SO3FromSymmetricMatrix``, Peretroukhin et al., RSS 2020) — trained with
the geodesic loss. Prints mean and median test angle errors per
representation and plots the learning curves.
"""

import time

import torch
from torch import nn

import torchlie as tl
from torchlie import nn as tnn

from _common import parser, progress, pyplot, savefig

REPRESENTATIONS = {
    "exp map (SO3Exp)": (3, tnn.SO3Exp),
    "quaternion": (4, tnn.SO3FromQuaternion),
    "6D (Gram-Schmidt)": (6, tnn.SO3FromSixD),
    "SVD (SO3FromMatrix)": (9, tnn.SO3FromMatrix),
    "symmetric 4x4 (SO3FromSymmetricMatrix)": (10, tnn.SO3FromSymmetricMatrix),
}
N_POINTS = 32
NOISE = 0.01


def make_cloud(gen):
    return torch.randn(N_POINTS, 3, generator=gen)


def sample(cloud, n, gen):
    R = tl.so3.rand(n, generator=gen)
    view1 = cloud + NOISE * torch.randn(n, N_POINTS, 3, generator=gen)
    view2 = cloud @ R.mT + NOISE * torch.randn(n, N_POINTS, 3, generator=gen)
    return torch.cat([view1.flatten(1), view2.flatten(1)], -1), R


def model(out_dim, head):
    return nn.Sequential(
        nn.Linear(2 * 3 * N_POINTS, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, out_dim), head()
    )


def train(name, cloud, steps, batch, seed=0, log_every=25):
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed + 1)
    out_dim, head = REPRESENTATIONS[name]
    net = model(out_dim, head)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    curve = []
    for step in progress(range(steps), desc=f"{name:>20}", leave=False):
        x, R = sample(cloud, batch, gen)
        loss = tnn.geodesic_loss(net(x), R)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % log_every == 0:
            curve.append((step, loss.item()))
    return net, curve


def evaluate(net, cloud, n=2000, seed=123):
    gen = torch.Generator().manual_seed(seed)
    x, R = sample(cloud, n, gen)
    with torch.no_grad():
        deg = torch.rad2deg(tnn.geodesic_loss(net(x), R, reduction="none"))
    return deg.mean().item(), deg.median().item()


def main(argv=None):
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--batch", type=int, default=128)
    args = ap.parse_args(argv)
    steps = args.steps or (300 if args.quick else 1200)
    cloud = make_cloud(torch.Generator().manual_seed(0))
    results, curves = {}, {}
    t0 = time.perf_counter()
    for name in REPRESENTATIONS:
        net, curves[name] = train(name, cloud, steps, args.batch)
        results[name] = evaluate(net, cloud)
    elapsed = time.perf_counter() - t0

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, curve in curves.items():
        s, l = zip(*curve)
        ax.semilogy(s, [torch.rad2deg(torch.tensor(v)).item() for v in l], label=name)
    ax.set_xlabel("step")
    ax.set_ylabel("training geodesic loss [deg]")
    ax.set_title("rotation regression, one network per representation")
    ax.legend()
    fig.tight_layout()
    png = savefig(fig, args.out, "rotation_regression_learning_curves.png")

    print(f"\n{steps} steps × batch {args.batch} per representation, {elapsed:.0f} s in all; plot: {png}\n")
    print("| representation | mean test error [deg] | median test error [deg] |")
    print("|---|---|---|")
    for name, (mean, med) in results.items():
        print(f"| {name} | {mean:.2f} | {med:.2f} |")
    best = min(results, key=lambda k: results[k][1])
    print(f"\nbest representation: {best}, median test error {results[best][1]:.2f} deg")
    return results


if __name__ == "__main__":
    main()
