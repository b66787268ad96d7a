"""A rewarder in one file: minus the distance to the nearest demonstration state.

Nothing is learned (``_update`` only reports a statistic), which makes it a useful sanity
baseline: a policy that maximises it stays close to *some* demonstrated state at every step,
without matching how often each is visited (what the Wasserstein-based rewarders add). Setting
``name`` registers the class; put this file in ``coil/imitation/`` (every module there is
imported) or import it before building a run; the method ``nearest+<optimiser>`` then pairs it
with any registered optimiser, e.g. ``coil train --method nearest+bo``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor

from coil.imitation.base import ArrayLike, Rewarder, RewarderConfig


@dataclass
class NearestConfig(RewarderConfig):
    """``scale``: the reward is ``-scale · min_j ‖x − d_j‖`` (before ``reward_scale``)."""

    scale: float = 1.0


class NearestDemo(Rewarder):
    name = "nearest"
    config_cls = NearestConfig
    config: NearestConfig

    def _build(self) -> None:
        self.atoms = torch.zeros(0, self.input_dim, device=self.device)

    def set_demonstrations(self, demo_feat: ArrayLike, demo_next: ArrayLike) -> None:
        self.atoms = self.inputs(demo_feat, demo_next)

    def _update(self, expert_in: Tensor, agent_in: Tensor) -> Mapping[str, float]:
        return self._metrics(agent_reward=self._reward(agent_in).mean())

    def _reward(self, inputs: Tensor) -> Tensor:
        exact = "donot_use_mm_for_euclid_dist"  # the matmul shortcut is off by ~1e-3 near 0
        distance = torch.cdist(inputs, self.atoms, compute_mode=exact).min(dim=1).values
        return -self.config.scale * distance
