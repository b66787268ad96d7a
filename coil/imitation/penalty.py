"""Gradient penalty on interpolates (Gulrajani et al. 2017, "Improved Training of WGANs").

A Wasserstein critic must be 1-Lipschitz for its score gap to estimate W₁. Weight clipping
enforces that crudely; WGAN-GP instead penalises ``(‖∇ₓ D(x̂)‖₂ − 1)²`` at random points
``x̂ = ε x_expert + (1 − ε) x_agent``, ``ε ~ U[0, 1]`` per pair, i.e. on the segments between the
two distributions, where the optimal critic has unit gradient norm. SAIL uses it with λ = 10;
GAIL can use it (off by default) as a discriminator regulariser.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

# Keeps the norm's gradient finite at ∇ = 0 (the exact norm has an undefined gradient there);
# its effect on the penalty is below 1e-12.
_NORM_EPS = 1e-12


def gradient_penalty(
    critic: Callable[[Tensor], Tensor],
    expert_in: Tensor,
    agent_in: Tensor,
    target_norm: float = 1.0,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Mean ``(‖∇ₓ critic(x̂)‖₂ − target_norm)²`` over interpolates of the two batches.

    Batches of different sizes are paired on their first ``min(len)`` rows. The result keeps
    its graph (``create_graph=True``) so it can be added to the critic's loss.
    """
    n = min(len(expert_in), len(agent_in))
    if n == 0:
        raise ValueError("gradient_penalty needs non-empty batches")
    real = expert_in[:n].detach()
    fake = agent_in[:n].detach()
    eps = torch.rand(n, 1, device=real.device, dtype=real.dtype, generator=generator)
    x = (eps * real + (1.0 - eps) * fake).requires_grad_(True)
    out = critic(x)
    (grad,) = torch.autograd.grad(out.sum(), x, create_graph=True)
    norm = (grad.square().sum(dim=1) + _NORM_EPS).sqrt()
    return (norm - target_norm).square().mean()
