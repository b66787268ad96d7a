"""Inverse dynamics ``g_inv(φ(s), φ(s'), ξ) → a`` for SAIL's policy prior.

Trained on the *imitator's* transitions (its own body, its own actions): first on random-action
data (the paper: 50 000 steps, a random morphology per episode when co-adapting), then online on
replay batches. Conditioning on ξ lets one model serve every morphology the optimiser tries.

Why the input is ``[φ(s), φ(s') − φ(s), ξ]``, standardised: the action is read mostly from the
change of state, which is small next to the state itself; giving the change explicitly, at unit
scale, makes it visible to the network. The standardisation is fitted on the pre-training data
and then frozen, so online updates do not move the input coordinates under the network.
The output is ``tanh``-squashed because actions live in ``[−1, 1]``.

Optimiser settings follow the authors' code: Adam lr 3e-4, betas (0.5, 0.9), weight decay 1e-5.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor, nn

from coil.imitation.base import (
    ArrayLike,
    as_float_tensor,
    check_features,
    cuda_fused,
    mlp,
    standardizer_stats,
)
from coil.rl.sac import UpdateInfo


class InverseDynamics(nn.Module):
    """MLP with tanh output predicting the action that led from ``φ(s)`` to ``φ(s')`` under ξ."""

    def __init__(
        self,
        feat_dim: int,
        act_dim: int,
        xi_dim: int = 0,
        hidden: Sequence[int] = (200, 200, 200),
        lr: float = 3e-4,
        betas: tuple[float, float] = (0.5, 0.9),
        weight_decay: float = 1e-5,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        self.feat_dim, self.act_dim, self.xi_dim = int(feat_dim), int(act_dim), int(xi_dim)
        self.hidden, self.lr = tuple(hidden), float(lr)
        self.betas, self.weight_decay = tuple(betas), float(weight_decay)
        in_dim = 2 * self.feat_dim + self.xi_dim
        self.net = mlp(in_dim, self.hidden, self.act_dim)
        self.register_buffer("in_mean", torch.zeros(in_dim))
        self.register_buffer("in_std", torch.ones(in_dim))
        self.to(device)
        self.optimizer = torch.optim.Adam(
            self.parameters(),
            lr=self.lr,
            betas=self.betas,
            weight_decay=self.weight_decay,
            **cuda_fused(self.device),
        )

    @property
    def device(self) -> torch.device:
        return self.in_mean.device

    def _raw_inputs(self, feat: Tensor, next_feat: Tensor, xi: Tensor | None) -> Tensor:
        parts = [feat, next_feat - feat]
        if self.xi_dim:
            if xi is None:
                raise ValueError(f"this model needs ξ of dimension {self.xi_dim}")
            parts.append(xi.reshape(len(feat), self.xi_dim))
        return torch.cat(parts, dim=-1)

    def forward(self, feat: Tensor, next_feat: Tensor, xi: Tensor | None = None) -> Tensor:
        """Predicted action ``(B, act_dim)`` in ``[−1, 1]``."""
        x = self._raw_inputs(feat, next_feat, xi)
        return torch.tanh(self.net((x - self.in_mean) / self.in_std))

    def _step(self, feat: Tensor, next_feat: Tensor, xi: Tensor | None, action: Tensor) -> Tensor:
        loss = (self(feat, next_feat, xi) - action).square().mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return loss.detach()

    def update(self, batch: Mapping[str, Tensor]) -> Mapping[str, float]:
        """One online MSE step on a replay batch (keys ``feat, next_feat, action`` and ``xi``).

        The loss stays a tensor until read (no host sync per step; the loop reads every 100)."""
        self.train()
        xi = batch.get("xi") if self.xi_dim else None
        loss = self._step(
            as_float_tensor(batch["feat"], self.device),
            as_float_tensor(batch["next_feat"], self.device),
            None if xi is None else as_float_tensor(xi, self.device),
            as_float_tensor(batch["action"], self.device),
        )
        return UpdateInfo({"inv_dyn_loss": loss})

    def fit(
        self,
        feats: ArrayLike,
        next_feats: ArrayLike,
        xis: ArrayLike | None,
        actions: ArrayLike,
        epochs: int = 300,
        batch: int = 1024,
        refit_normalizer: bool = True,
    ) -> dict[str, Any]:
        """Pre-train on ``(N, ·)`` arrays of imitator transitions; returns per-epoch mean loss.

        SAIL pre-trains on random-action transitions (paper: 50 K steps, a random morphology
        per episode when co-adapting; authors: 300 epochs)."""
        f = as_float_tensor(feats, self.device)
        n = as_float_tensor(next_feats, self.device)
        a = as_float_tensor(actions, self.device)
        x = None if xis is None or not self.xi_dim else as_float_tensor(xis, self.device)
        check_features(f, self.feat_dim, "feats")
        check_features(n, self.feat_dim, "next_feats")
        check_features(a, self.act_dim, "actions")
        if x is not None:
            check_features(x.reshape(len(x), -1), self.xi_dim, "xis")
        if not len(f) == len(n) == len(a) or (x is not None and len(x) != len(f)):
            raise ValueError("feats, next_feats, xis and actions need the same length")
        if refit_normalizer:
            with torch.no_grad():
                mean, std = standardizer_stats(self._raw_inputs(f, n, x))
                self.in_mean.copy_(mean)
                self.in_std.copy_(std)
        self.train()
        losses: list[Tensor] = []
        for _ in range(epochs):
            perm = torch.randperm(len(f), device=self.device)
            total = torch.zeros((), device=self.device)
            for start in range(0, len(f), batch):
                idx = perm[start : start + batch]
                xb = None if x is None else x[idx]
                total = total + self._step(f[idx], n[idx], xb, a[idx]) * len(idx)
            losses.append(total / len(f))
        history = torch.stack(losses).tolist() if losses else []
        return {"loss": history, "final_loss": history[-1] if history else float("nan")}
