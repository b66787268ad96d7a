"""PWIL (Dadashi et al. 2021, "Primal Wasserstein Imitation Learning"): a non-adversarial reward.

Nothing is learned. Each demonstration state is an atom of mass ``1/N``; each imitator step of
an episode of length ``T`` carries mass ``1/T`` and is greedily coupled, in order, with the
nearest atoms that still have mass (Euclidean distance, on demonstration-standardised features
by default as in the paper) until its mass is used up. With ``c_t`` the transport cost of step
``t`` (mass-weighted distance), the reward is::

    r_t = α · exp(−β · T / √d · c_t)          α = 5, β = 5 (paper), d = feature dimension

then ``· reward_scale``. ``T · c_t`` is the mean distance to the atoms the step consumed, so the
exponent is ``−β · (mean distance) / √d``. The greedy coupling upper-bounds the episode's W₁
distance to the demonstrations, so maximising the return tightens the coupling.

Integration contract (``rewards_at_sampling_time = False``): a step's reward depends on which
atoms earlier steps of the episode consumed, so it cannot be recomputed for a replay sample.
The loop must

1. call :meth:`PWIL.set_demonstrations` once (fits the normaliser from the demonstrations when
   ``normalize_features`` is on and it was not fitted yet);
2. call :meth:`PWIL.reset_episode` at every episode start;
3. call :meth:`PWIL.step_reward` with ``φ(s')`` after every environment step and store the value
   with the transition (the replay's ``step_reward`` column);
4. score a sampled batch with :meth:`PWIL.batch_reward` (or ``reward_fn=pwil.as_reward_fn()``),
   which returns the stored ``batch[config.stored_reward_key]`` (default ``"step_reward"``).

The co-imitation loop does all of this through the interface every rewarder has
(:meth:`~coil.imitation.base.Rewarder.start_episode`, ``step_reward``, ``batch_reward``).

:meth:`PWIL.reward` raises, and :meth:`PWIL.update` is a no-op. ``episode_length`` is the
maximum episode length ``T``; an episode longer than ``T`` has used up the demonstration mass
and gets reward 0 from then on.

Masses are kept as integers in units of ``1/(N·T)`` (an atom holds ``T``, a step needs ``N``),
so the bookkeeping is exact however long the episode.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from coil.imitation.base import (
    ArrayLike,
    Rewarder,
    RewarderConfig,
    RewardFn,
    as_float_tensor,
    check_features,
)


@dataclass
class PWILConfig(RewarderConfig):
    """PWIL options; ``subsample`` keeps every k-th demonstration state as an atom."""

    normalize_features: bool = True
    alpha: float = 5.0
    beta: float = 5.0
    episode_length: int = 1000
    subsample: int = 1
    stored_reward_key: str = "step_reward"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.use_transitions:
            raise ValueError("PWIL here is state-only: use_transitions must be False")
        if self.episode_length < 1 or self.subsample < 1:
            raise ValueError("episode_length and subsample must be ≥ 1")


class PWIL(Rewarder):
    """Greedy primal-Wasserstein coupling reward, stateful within an episode."""

    name = "pwil"
    config_cls = PWILConfig
    config: PWILConfig
    rewards_at_sampling_time = False

    def _build(self) -> None:
        self._atoms: Tensor | None = None  # raw demonstration states (N, F)
        self._atoms_in: Tensor | None = None  # what distances are measured on
        self._mass: Tensor | None = None  # int64 (N,), units of 1/(N·T)
        self._warned_exhausted = False

    @property
    def num_atoms(self) -> int:
        return 0 if self._atoms is None else len(self._atoms)

    def set_demonstrations(self, demo_feat: ArrayLike | None, demo_next: ArrayLike) -> None:
        """Use the demonstrations' next states ``φ(s')`` as atoms (``demo_feat`` is unused)."""
        del demo_feat
        atoms = as_float_tensor(demo_next, self.device)
        check_features(atoms, self.feat_dim, "demo_next")
        atoms = atoms[:: self.config.subsample].contiguous()
        if self.config.normalize_features and not self._normalizer_fitted:
            self.fit_normalizer(atoms)
        self._atoms = atoms
        self._atoms_in = self._normalize(atoms)
        self.reset_episode()

    def reset_episode(self) -> None:
        """Give every atom its full mass back: call at the start of each episode."""
        if self._atoms is None:
            raise RuntimeError("call set_demonstrations(...) before using PWIL")
        self._mass = torch.full(
            (len(self._atoms),), self.config.episode_length, dtype=torch.int64, device=self.device
        )

    def step_reward_tensor(self, next_feat: ArrayLike) -> Tensor:
        """:meth:`step_reward` as a 0-d tensor on the device (no host sync)."""
        if self._mass is None or self._atoms_in is None:
            raise RuntimeError("call set_demonstrations(...) before using PWIL")
        x = self._normalize(as_float_tensor(next_feat, self.device).reshape(1, self.feat_dim))
        n, horizon = len(self._atoms_in), self.config.episode_length
        dist = (self._atoms_in - x).norm(dim=1)
        alive = self._mass > 0
        order = torch.argsort(torch.where(alive, dist, torch.full_like(dist, math.inf)))
        mass = self._mass[order]
        before = torch.cumsum(mass, 0) - mass
        take = (n - before).clamp(min=0).minimum(mass)
        self._mass[order] = mass - take
        cost = (take.to(dist.dtype) * dist[order]).sum() / (n * horizon)
        reward = self.config.alpha * torch.exp(
            -self.config.beta * horizon / math.sqrt(self.feat_dim) * cost
        )
        covered = take.sum() == n
        return torch.where(covered, reward, torch.zeros_like(reward)) * self.config.reward_scale

    def step_reward(self, next_feat: ArrayLike) -> float:
        """Reward of the step that reached ``φ(s')`` (shape ``(F,)`` or ``(1, F)``)."""
        value = float(self.step_reward_tensor(next_feat))
        exhausted = value == 0.0 and not bool((self._mass > 0).any())
        if exhausted and not self._warned_exhausted:
            warnings.warn(
                f"PWIL episode longer than episode_length={self.config.episode_length}: "
                "the demonstration mass is used up, rewards are 0",
                stacklevel=2,
            )
            self._warned_exhausted = True
        return value

    def episode_rewards(self, next_feats: ArrayLike) -> Tensor:
        """Rewards ``(T',)`` of a whole episode of ``φ(s')`` rows, from a fresh episode."""
        feats = as_float_tensor(next_feats, self.device)
        check_features(feats, self.feat_dim, "next_feats")
        self.reset_episode()
        return torch.stack([self.step_reward_tensor(row) for row in feats])

    def start_episode(self) -> None:
        self.reset_episode()

    def batch_reward(self, batch: Mapping[str, Tensor]) -> Tensor:
        """The rewards stored with the batch's transitions when they were collected."""
        return batch[self.config.stored_reward_key].reshape(-1)

    # ----- the sampling-time interface ---------------------------------------------------
    def reward(self, feat: ArrayLike | None, next_feat: ArrayLike) -> Tensor:
        raise NotImplementedError(
            "PWIL rewards depend on the episode so far and cannot be recomputed at sampling "
            "time (rewards_at_sampling_time=False): store step_reward(next_feat) with each "
            "transition and sample with reward_fn=pwil.as_reward_fn()"
        )

    def as_reward_fn(self) -> RewardFn:
        """Returns the stored per-step reward ``batch[config.stored_reward_key]``."""
        key = self.config.stored_reward_key

        def reward_fn(feat: Tensor, next_feat: Tensor, batch: Mapping[str, Tensor]) -> Tensor:
            del feat, next_feat
            return batch[key].reshape(-1)

        return reward_fn

    def _update(self, expert_in: Tensor, agent_in: Tensor) -> dict[str, float]:
        del expert_in, agent_in
        return {}

    def _reward(self, inputs: Tensor) -> Tensor:  # pragma: no cover - reward() raises first
        raise NotImplementedError

    # ----- state -------------------------------------------------------------------------
    def _extra_state(self) -> dict[str, Any]:
        if self._atoms is None:
            return {}
        return {"atoms": self._atoms, "mass": self._mass}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        if "atoms" in state:
            self._atoms = state["atoms"].to(self.device)
            self._atoms_in = self._normalize(self._atoms)
            self._mass = state["mass"].to(self.device)
