"""DistributedDataParallel training of the rotation regression on 2 CPU processes (gloo).

    torchrun --nproc-per-node 2 examples/distributed.py [--quick] [--steps N]

Each process trains the 6D-representation network of rotation_regression.py on its half of every global
batch; DDP averages the gradients. Rank 0 also keeps a single-process copy of the model that it trains on
the whole global batch, and checks at every step that the DDP gradients equal the single-process ones.
"""

import os

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel as DDP

from torchlie import nn as tnn

from _common import parser, progress, pyplot, savefig
from rotation_regression import make_cloud, model, sample


def main(argv=None):
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--batch", type=int, default=128, help="global batch (split across processes)")
    args = ap.parse_args(argv)
    steps = args.steps or (5 if args.quick else 100)
    dist.init_process_group("gloo")
    rank, world = dist.get_rank(), dist.get_world_size()
    torch.set_num_threads(1)
    cloud = make_cloud(torch.Generator().manual_seed(0))
    torch.manual_seed(0)
    net = model(6, tnn.SO3FromSixD).double()
    ref = model(6, tnn.SO3FromSixD).double()
    ref.load_state_dict(net.state_dict())
    ddp = DDP(net)
    opt = torch.optim.SGD(ddp.parameters(), lr=0.05)
    opt_ref = torch.optim.SGD(ref.parameters(), lr=0.05)
    gen = torch.Generator().manual_seed(1)  # the same global batches on every rank
    worst, per_step = 0.0, []
    for _ in progress(range(steps), desc=f"rank {rank}", disable=rank != 0):
        x, R = sample(cloud, args.batch, gen)
        x, R = x.double(), R.double()
        shard = slice(rank * args.batch // world, (rank + 1) * args.batch // world)
        loss = tnn.geodesic_loss(ddp(x[shard]), R[shard])
        opt.zero_grad()
        loss.backward()
        if rank == 0:
            loss_ref = tnn.geodesic_loss(ref(x), R)
            opt_ref.zero_grad()
            loss_ref.backward()
            diff = max((p.grad - q.grad).abs().max().item() for p, q in zip(net.parameters(), ref.parameters()))
            per_step.append(diff)
            worst = max(worst, diff)
            opt_ref.step()
        opt.step()
    dist.barrier()
    dist.destroy_process_group()  # before rank 0's reporting, so no process waits on another's plotting
    if rank == 0:
        params = max((p - q).abs().max().item() for p, q in zip(net.parameters(), ref.parameters()))
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.semilogy([max(d, 1e-18) for d in per_step], marker=".")
        ax.axhline(1e-6, color="gray", linestyle="--", label="bar: 1e-6")
        ax.set_xlabel("step")
        ax.set_ylabel("max |DDP grad − single-process grad|")
        ax.legend()
        fig.tight_layout()
        png = savefig(fig, args.out, "distributed_gradient_difference.png")
        print(f"\nplot: {png}")
        print(f"{world} processes, {steps} steps, global batch {args.batch}")
        print(f"max |DDP gradient - single-process gradient| over all steps: {worst:.1e}")
        print(f"max |DDP parameters - single-process parameters| at the end: {params:.1e}")
        print(f"gradients match single-process training to 1e-6: {worst < 1e-6}")


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
