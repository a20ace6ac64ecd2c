"""Calibrate a real robot model: learn SE(3) corrections of the KUKA iiwa's base and tool offsets.

    python examples/kinematics_training.py [--quick] [--samples N] [--out DIR]

The true robot differs from its URDF (pybullet_data's kuka_iiwa/model.urdf) by an unknown base pose error
exp(ξ_base) and an unknown flange offset error exp(ξ_tool)·S_tool. We observe noisy end-effector poses at
random joint configurations and fit both corrections as parameters of
``torchlie.kinematics.ForwardKinematics(chain, learnable=True)``: Gauss–Newton on the se3 log residuals,
with the Jacobian from torch.func.jacfwd through the learnable FK (12 parameters, 6 residuals per pose:
forward mode takes 12 passes where reverse mode, jacrev, takes one per residual, ~100× slower here). Prints
the recovered corrections against the truth and plots the residual per iteration.
"""

import os
import re

import torch
from torch import func

import torchlie as tl
from torchlie.kinematics import ForwardKinematics

from _common import parser, progress, pyplot, savefig

EE = "lbr_iiwa_link_7"


def iiwa_chain():
    import pybullet_data
    import pytorch_kinematics as pk

    path = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
    text = re.sub(r"<transmission.*?</transmission>", "", open(path).read(), flags=re.S)
    return pk.build_serial_chain_from_urdf(text.encode(), EE).to(dtype=torch.float64)


def main(argv=None):
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--noise", type=float, default=1e-4, help="measurement noise (m and rad)")
    ap.add_argument("--iters", type=int, default=15)
    args = ap.parse_args(argv)
    n = args.samples or (100 if args.quick else 400)
    gen = torch.Generator().manual_seed(0)

    fk = ForwardKinematics(iiwa_chain(), learnable=True)
    tool = fk.frame_names.index(EE)
    xi_base_true = torch.tensor([0.010, -0.020, 0.005, 0.010, -0.015, 0.020], dtype=torch.float64)
    xi_tool_true = torch.tensor([-0.004, 0.003, 0.006, 0.020, 0.010, -0.010], dtype=torch.float64)
    q = fk.lower + torch.rand(n, fk.n_joints, generator=gen, dtype=torch.float64) * (fk.upper - fk.lower)

    def predict(xi_base, xi_tool):
        offsets = torch.zeros_like(fk.xi_offsets).index_copy(0, torch.tensor([tool]), xi_tool[None])
        return func.functional_call(fk, {"xi_base": xi_base, "xi_offsets": offsets}, (q,), {"frames": [EE]})[:, 0]

    with torch.no_grad():
        noise = args.noise * torch.randn(n, 6, generator=gen, dtype=torch.float64)
        T_meas = tl.se3.plus(predict(xi_base_true, xi_tool_true), noise)

    def residual(params):
        return tl.se3.minus(T_meas, predict(params[:6], params[6:])).reshape(-1)

    params = torch.zeros(12, dtype=torch.float64)
    history = [residual(params).pow(2).mean().sqrt().item()]
    for _ in progress(range(args.iters), desc="Gauss-Newton"):
        r = residual(params)
        J = func.jacfwd(residual)(params)
        params = params - torch.linalg.lstsq(J, r[:, None]).solution[:, 0]
        history.append(residual(params).pow(2).mean().sqrt().item())
        if history[-2] - history[-1] < 1e-12:
            break

    err_base = (params[:6] - xi_base_true).abs().max().item()
    err_tool = (params[6:] - xi_tool_true).abs().max().item()
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(history, marker="o")
    ax.axhline(args.noise, color="gray", linestyle="--", label="measurement noise")
    ax.set_xlabel("Gauss-Newton iteration")
    ax.set_ylabel("RMS se3 log residual")
    ax.set_title("KUKA iiwa calibration: base + tool corrections")
    ax.legend()
    fig.tight_layout()
    png = savefig(fig, args.out, "kinematics_calibration_residual.png")
    fmt = lambda v: "[" + ", ".join(f"{x:+.5f}" for x in v.tolist()) + "]"
    print(f"\n{n} noisy end-effector poses (noise {args.noise:g}), {len(history) - 1} Gauss-Newton iterations; plot: {png}")
    print(f"xi_base true      {fmt(xi_base_true)}\nxi_base recovered {fmt(params[:6])}")
    print(f"xi_tool true      {fmt(xi_tool_true)}\nxi_tool recovered {fmt(params[6:])}")
    print(f"max |recovered - true|: base {err_base:.1e}, tool {err_tool:.1e}")
    return err_base, err_tool


if __name__ == "__main__":
    main()
