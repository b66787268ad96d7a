"""GAIL with the AIRL reward (paper Eq. 1): ``r = log ψ − log(1 − ψ)``.

ψ is a classifier of demonstrator (label 1) vs imitator (label 0) features. Since
``ψ = σ(ℓ)`` for the classifier's logit ℓ, the reward is exactly ``ℓ``: we return the logit
itself rather than ``log σ(ℓ) − log(1 − σ(ℓ))``, which loses precision (and overflows to ±inf)
once ψ saturates. Maximising it minimises KL(imitator ‖ demonstrator) (Ghasemipour et al. 2020).

Settings follow the paper's appendix and the authors' published code: MLP 3 × 200 ReLU,
dropout 0.5, Adam lr 3e-4 with weight decay 1e-5 ("disc decay"), batch 64, and smoothed labels
0.8 (demonstrator) / 0.2 (imitator) so that the logits stay bounded (at the optimum on separable
data ℓ = ±log 4 ≈ ±1.39) instead of growing without limit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from coil.imitation.base import Rewarder, RewarderConfig, mlp
from coil.imitation.penalty import gradient_penalty


@dataclass
class GAILConfig(RewarderConfig):
    """GAIL options; ``grad_penalty = 0`` disables the (Gulrajani-style) gradient penalty."""

    batch_size: int = 64
    hidden: tuple[int, ...] = (200, 200, 200)
    dropout: float = 0.5
    lr: float = 3e-4
    weight_decay: float = 1e-5
    expert_label: float = 0.8
    agent_label: float = 0.2
    grad_penalty: float = 0.0
    grad_penalty_target: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.hidden = tuple(self.hidden)
        if not (0.0 <= self.agent_label < self.expert_label <= 1.0):
            raise ValueError(
                f"need 0 ≤ agent_label < expert_label ≤ 1, got {self.agent_label}, "
                f"{self.expert_label}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")


class GAIL(Rewarder):
    """Logistic discriminator; reward = its logit (the AIRL reward)."""

    name = "gail"
    config_cls = GAILConfig
    config: GAILConfig

    def _build(self) -> None:
        c = self.config
        self.disc: nn.Module = mlp(self.input_dim, c.hidden, 1, dropout=c.dropout).to(self.device)
        self.optimizer = torch.optim.Adam(
            self.disc.parameters(), lr=c.lr, weight_decay=c.weight_decay
        )

    def logits(self, inputs: Tensor) -> Tensor:
        """Discriminator logit ℓ ``(B,)``; ψ = σ(ℓ) is P(demonstrator)."""
        return self.disc(inputs).squeeze(-1)

    def _update(self, expert_in: Tensor, agent_in: Tensor) -> Mapping[str, float]:
        c = self.config
        self.disc.train()
        le, la = self.logits(expert_in), self.logits(agent_in)
        bce = F.binary_cross_entropy_with_logits
        loss = bce(le, torch.full_like(le, c.expert_label)) + bce(
            la, torch.full_like(la, c.agent_label)
        )
        gp = torch.zeros((), device=self.device)
        if c.grad_penalty > 0:
            gp = gradient_penalty(
                self.logits, expert_in, agent_in, c.grad_penalty_target, self.generator
            )
            loss = loss + c.grad_penalty * gp
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        le, la = le.detach(), la.detach()
        return self._metrics(
            disc_loss=loss,
            disc_gp=gp,
            disc_expert_prob=torch.sigmoid(le).mean(),
            disc_agent_prob=torch.sigmoid(la).mean(),
            disc_accuracy=0.5 * ((le > 0).float().mean() + (la < 0).float().mean()),
        )

    def _reward(self, inputs: Tensor) -> Tensor:
        was_training = self.disc.training
        self.disc.eval()  # no dropout when scoring: the reward must be deterministic
        try:
            return self.logits(inputs)
        finally:
            self.disc.train(was_training)

    def _modules(self) -> dict[str, nn.Module]:
        return {"disc": self.disc}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"disc": self.optimizer}
