"""One training step of the rotation regression (example 2), eager against torch.compile.

    python examples/compile_workflow.py [--quick] [--steps N]

Builds the 6D-representation network of rotation_regression.py, runs the same training step (forward,
geodesic loss, backward) eagerly and under ``torch.compile(fullgraph=True)``, checks that both give the
same loss and the same gradients, and prints the median time per step of each.
"""

import statistics
import time

import torch

from torchlie import nn as tnn

from _common import parser, progress, pyplot, savefig
from rotation_regression import make_cloud, model, sample


def step_fn(net):
    def step(x, R):
        loss = tnn.geodesic_loss(net(x), R)
        grads = torch.autograd.grad(loss, list(net.parameters()))
        return loss, grads

    return step


def median_time(fn, x, R, n):
    times = []
    for _ in progress(range(n), desc="timing", leave=False):
        t0 = time.perf_counter()
        fn(x, R)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="timed steps")
    ap.add_argument("--batch", type=int, default=256)
    args = ap.parse_args(argv)
    n = args.steps or (5 if args.quick else 50)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(1)
    cloud = make_cloud(torch.Generator().manual_seed(0))
    net = model(6, tnn.SO3FromSixD)
    x, R = sample(cloud, args.batch, gen)

    eager = step_fn(net)

    def compiled_step(x, R):  # compile the forward and loss; autograd.grad stays outside the graph
        return tnn.geodesic_loss(net(x), R)

    compiled_loss = torch.compile(compiled_step, fullgraph=True)

    def compiled(x, R):
        loss = compiled_loss(x, R)
        return loss, torch.autograd.grad(loss, list(net.parameters()))

    t0 = time.perf_counter()
    loss_c, grads_c = compiled(x, R)
    compile_time = time.perf_counter() - t0
    loss_e, grads_e = eager(x, R)
    max_diff = max((a - b).abs().max().item() for a, b in zip(grads_e, grads_c))
    same = torch.allclose(loss_e, loss_c, atol=1e-6) and all(
        torch.allclose(a, b, atol=1e-5, rtol=1e-4) for a, b in zip(grads_e, grads_c))
    t_e = median_time(eager, x, R, n)
    t_c = median_time(compiled, x, R, n)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.bar(["eager", "torch.compile"], [t_e * 1e3, t_c * 1e3], color=["tab:blue", "tab:orange"])
    ax.set_ylabel("median time per training step [ms]")
    ax.set_title(f"6D rotation regression step, batch {args.batch}")
    fig.tight_layout()
    png = savefig(fig, args.out, "compile_workflow_step_time.png")
    print(f"\nplot: {png}")
    print(f"loss eager {loss_e.item():.6f}, compiled {loss_c.item():.6f}; max gradient difference {max_diff:.1e}")
    print(f"same loss and gradients: {same}")
    print(f"median step time over {n} steps (batch {args.batch}): eager {t_e * 1e3:.2f} ms, compiled {t_c * 1e3:.2f} ms"
          f" ({t_e / t_c:.2f}x); first compiled call {compile_time:.1f} s")
    return same, max_diff


if __name__ == "__main__":
    main()
