"""The Q-function baseline (Luck et al. 2020, as adapted in the paper's appendix).

Instead of measuring the distance, ask the SAC critic: the best ξ maximises the mean, over recent
initial states s₀, of Q(s₀, π(s₀, ξ), ξ). That value is searched with PSO (250 particles × 250
iterations). Exploration is ε-greedy, ε decaying linearly from 1 to 0 over 1 M environment steps;
an exploring proposal is uniform in the bounds.

Wiring: the loop's :class:`~coil.morpho.base.OptimizerContext` carries the critic
``q_function(obs, xi) -> values`` (the policy's own action is chosen inside it), the step count
and recent initial observations; every optimiser receives it, this one reads it. Used on its own,
:meth:`set_q_function` and :meth:`set_initial_states` do the same. ξ reaches ``q_fn`` in real
units (as the policy sees it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from coil.morpho.base import MorphologyOptimizer, OptimizerContext, at_least
from coil.morpho.pso import pso
from coil.robots.morphology import MorphologySpace

QFunction = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class QFunctionOptimizer(MorphologyOptimizer):
    """ε-greedy critic maximisation with batched PSO.

    Args:
        q_fn: ``q_fn(obs[N, o], xi[N, d]) -> [N]``; may also be set later with
            :meth:`set_q_function` (it is not part of the checkpoint state).
        n_particles, n_iters: PSO budget (paper: 250 × 250).
        epsilon_steps: environment steps over which ε falls linearly from 1 to 0 (paper: 1 M).
        dtype, device: how observations and ξ are handed to ``q_fn``.
    """

    name = "qfunction"

    def __init__(
        self,
        space: MorphologySpace,
        seed: int = 0,
        q_fn: QFunction | None = None,
        n_particles: int = 250,
        n_iters: int = 250,
        epsilon_steps: int = 1_000_000,
        dtype: torch.dtype = torch.float32,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(space, seed)
        self.epsilon_steps = at_least("epsilon_steps", epsilon_steps, 1)
        self.q_fn = q_fn
        self.n_particles = int(n_particles)
        self.n_iters = int(n_iters)
        self.dtype = dtype
        self.device = torch.device(device)
        self.initial_states: np.ndarray | None = None

    def _use_context(self, ctx: OptimizerContext | None) -> None:
        super()._use_context(ctx)
        if ctx is None:
            return
        if ctx.q_function is not None:
            self.q_fn = ctx.q_function
        if ctx.initial_states is not None and len(ctx.initial_states):
            self.set_initial_states(ctx.initial_states)
        self.device = torch.device(ctx.device)

    def set_q_function(self, q_fn: QFunction) -> None:
        self.q_fn = q_fn

    def set_initial_states(self, obs: np.ndarray) -> None:
        """Observations s₀ the critic is averaged over (shape ``(S, o)``, e.g. recent resets)."""
        arr = np.asarray(obs, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[0] == 0:
            raise ValueError(f"initial states must have shape (S, o) with S >= 1, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("initial states contain non-finite values")
        self.initial_states = arr

    @property
    def epsilon(self) -> float:
        """Exploration probability now: 1 at step 0, falling linearly to 0 at ``epsilon_steps``."""
        return max(0.0, 1.0 - self.env_steps / self.epsilon_steps)

    def mean_q(self, xi: torch.Tensor) -> torch.Tensor:
        """Mean critic value over the initial states for each row of ``xi (P, d)``: one batch."""
        if self.q_fn is None:
            raise RuntimeError("QFunctionOptimizer has no q_fn: call set_q_function first")
        if self.initial_states is None:
            raise RuntimeError("QFunctionOptimizer has no initial states: call set_initial_states")
        obs = torch.as_tensor(self.initial_states, dtype=self.dtype, device=self.device)
        p, s = xi.shape[0], obs.shape[0]
        xi_rows = xi.to(dtype=self.dtype, device=self.device).repeat_interleave(s, dim=0)
        obs_rows = obs.repeat(p, 1)
        with torch.no_grad():
            q = torch.as_tensor(self.q_fn(obs_rows, xi_rows))
        if q.numel() != p * s:
            raise ValueError(f"q_fn returned {tuple(q.shape)} for a batch of {p * s} rows")
        return q.reshape(p, s).to(torch.float64).mean(dim=1).cpu()

    def exploit(self, seed: int) -> np.ndarray:
        """argmax over the bounds of the mean critic value, by PSO."""
        lo, hi = self.space.bounds
        result = pso(self.mean_q, lo, hi, self.n_particles, self.n_iters, seed=seed, maximize=True)
        return result.x

    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.rng.random() < self.epsilon:
            return self.space.sample(self.rng)
        return self.exploit(seed=int(self.rng.integers(2**31 - 1)))

    def _best(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        # A fixed seed: asking for the best must not shift the proposal sequence.
        return self.exploit(seed=self.seed)

    def _extra_state(self) -> dict[str, Any]:
        return {
            "n_particles": self.n_particles,
            "n_iters": self.n_iters,
            "epsilon_steps": self.epsilon_steps,
            "initial_states": None if self.initial_states is None else self.initial_states.copy(),
        }

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.n_particles = int(state["n_particles"])
        self.n_iters = int(state["n_iters"])
        self.epsilon_steps = int(state["epsilon_steps"])
        states = state["initial_states"]
        self.initial_states = None if states is None else np.asarray(states, dtype=np.float64)
