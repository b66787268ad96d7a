"""Batched particle-swarm optimisation over a box (Eberhart & Kennedy 1995).

The Q-function baseline (Luck et al. 2020) searches the critic with PSO, 250 particles × 250
iterations. Evaluating particles one by one through a neural network would take 62 500 forward
passes, so ``fn`` receives the whole swarm as one ``(P, d)`` tensor per iteration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

# Clerc & Kennedy's constriction coefficients, the usual "standard PSO" setting.
INERTIA = 0.729
COGNITIVE = 1.49445
SOCIAL = 1.49445


@dataclass(frozen=True)
class PSOResult:
    """Best position found (numpy, in the box), its value and how many points were evaluated."""

    x: np.ndarray
    value: float
    n_evals: int


def pso(
    fn: Callable[[torch.Tensor], torch.Tensor],
    lower: np.ndarray | torch.Tensor,
    upper: np.ndarray | torch.Tensor,
    n_particles: int = 250,
    n_iters: int = 250,
    seed: int = 0,
    *,
    maximize: bool = False,
    inertia: float = INERTIA,
    cognitive: float = COGNITIVE,
    social: float = SOCIAL,
    max_velocity: float = 0.5,
    dtype: torch.dtype = torch.float64,
) -> PSOResult:
    """Global-best PSO; ``fn`` maps a ``(P, d)`` tensor to ``(P,)`` values in one batched call.

    Positions are clipped to ``[lower, upper]``; velocities are clamped to ``max_velocity`` times
    the box width per dimension. Non-finite values count as the worst possible.
    """
    lo, hi = _box(lower, upper, dtype)
    if n_particles < 1 or n_iters < 1:
        raise ValueError("n_particles and n_iters must be >= 1")
    d = lo.numel()
    gen = torch.Generator().manual_seed(int(seed))
    width = hi - lo
    vmax = max_velocity * width
    sign = -1.0 if maximize else 1.0  # minimise sign * fn

    pos = lo + torch.rand(n_particles, d, generator=gen, dtype=dtype) * width
    vel = (torch.rand(n_particles, d, generator=gen, dtype=dtype) * 2 - 1) * vmax
    val = _costs(fn, pos, sign, dtype)
    pbest, pbest_val = pos.clone(), val.clone()
    g = int(torch.argmin(pbest_val))
    gbest, gbest_val = pbest[g].clone(), pbest_val[g].clone()
    for _ in range(n_iters - 1):
        r1 = torch.rand(n_particles, d, generator=gen, dtype=dtype)
        r2 = torch.rand(n_particles, d, generator=gen, dtype=dtype)
        vel = inertia * vel + cognitive * r1 * (pbest - pos) + social * r2 * (gbest - pos)
        vel = torch.maximum(torch.minimum(vel, vmax), -vmax)
        pos = torch.maximum(torch.minimum(pos + vel, hi), lo)
        val = _costs(fn, pos, sign, dtype)
        better = val < pbest_val
        pbest[better], pbest_val[better] = pos[better], val[better]
        g = int(torch.argmin(pbest_val))
        if pbest_val[g] < gbest_val:
            gbest, gbest_val = pbest[g].clone(), pbest_val[g].clone()
    return PSOResult(
        x=gbest.numpy().copy(), value=float(sign * gbest_val), n_evals=n_particles * n_iters
    )


def _box(
    lower: np.ndarray | torch.Tensor, upper: np.ndarray | torch.Tensor, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor]:
    """The box's bounds as flat tensors, checked to be a box."""
    lo = torch.as_tensor(lower, dtype=dtype).reshape(-1)
    hi = torch.as_tensor(upper, dtype=dtype).reshape(-1)
    if lo.shape != hi.shape or not bool(torch.all(hi >= lo)):
        raise ValueError("lower and upper must have the same shape with upper >= lower")
    return lo, hi


def _costs(
    fn: Callable[[torch.Tensor], torch.Tensor], pos: torch.Tensor, sign: float, dtype: torch.dtype
) -> torch.Tensor:
    """``sign * fn(pos)`` per particle, non-finite values as ``+inf`` (the worst)."""
    with torch.no_grad():
        out = fn(pos)
    out = torch.as_tensor(out).to(dtype).reshape(-1)
    if out.shape[0] != pos.shape[0]:
        raise ValueError(f"fn returned {tuple(out.shape)} values for {pos.shape[0]} particles")
    out = sign * out
    return torch.where(torch.isfinite(out), out, torch.full_like(out, float("inf")))
