"""torchlie in 30 lines: exp, log, compose, act and a gradient through them."""

import math

import torch

import torchlie as tl

# A batch of 4 rigid motions from twists [ρ, φ] (translation first), float64.
xi = torch.tensor([[0.1, 0.2, 0.3, 0.0, 0.0, math.pi / 2]] * 4, dtype=torch.float64)
xi[1, 3:] = 0.0               # exactly the identity rotation: no NaN anywhere
xi[2, 3:] = torch.tensor([math.pi, 0, 0])  # exactly 180 degrees: log is still exact
T = tl.se3.exp(xi)            # (4, 4, 4) homogeneous matrices
print("log(exp(xi)) == xi:", torch.allclose(tl.se3.log(T)[:2], xi[:2], atol=1e-12))

T_ab = tl.se3.compose(T, tl.se3.inverse(T.roll(1, 0)))    # T·T'⁻¹, batched
print("relative twists:", tl.se3.log(T_ab).shape)         # (4, 6)
p = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
print("T acting on p:\n", tl.se3.act(T, p))              # (4, 3), p broadcasts

# Gradients are ordinary gradients of the inputs' entries, finite at 0 and at π.
omega = torch.zeros(3, dtype=torch.float64, requires_grad=True)
R_target = tl.so3.exp(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
for step in range(50):                                    # fit a rotation by gradient descent
    loss = tl.so3.minus(tl.so3.exp(omega), R_target).pow(2).sum()
    (g,) = torch.autograd.grad(loss, omega)
    with torch.no_grad():
        omega -= 0.25 * g
print(f"fitted omega = {[round(w, 6) for w in omega.tolist()]} (target [0, 0, 1]), loss = {loss.item():.2e}")
