"""β-VAE forward model ``f(φ(s)) ≈ φ(s')`` trained on the demonstrations (SAIL's policy prior).

SAIL (Liu et al. 2019) asks "where would the demonstrator go from here?": a β-VAE encodes the
current feature state and decodes the demonstrator's next one. The policy prior then asks the
inverse-dynamics model which action reaches that state (see :mod:`coil.imitation.sail`).

Design choices and why:

- Inputs and targets are standardised internally with statistics of the training split:
  marker positions and velocities differ by an order of magnitude, and unscaled errors would be
  dominated by velocities.
- The decoder predicts the standardised *change* ``φ(s') − φ(s)``, added back to ``φ(s)``: for
  smooth motion the change is small and far easier to learn than the next state itself.
- Loss per sample: squared error summed over features + β · KL(q(z | φ(s)) ‖ N(0, I)) summed
  over latents, β = 0.2 (paper table); latent 64, hidden 128 (authors' code).
- Early stopping on a held-out *clip* — the last ``holdout`` fraction of the transitions, kept
  contiguous so that neighbouring, nearly identical frames do not leak across the split; the
  weights of the best held-out epoch are restored.
- :meth:`NextStateVAE.predict` decodes the posterior mean (no sampling), so the prior is
  deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn

from coil.imitation.base import ArrayLike, as_float_tensor, check_features, mlp, standardizer_stats

_LOGVAR_MIN, _LOGVAR_MAX = -10.0, 5.0


class NextStateVAE(nn.Module):
    """Encoder ``q(z | φ(s))``, decoder ``z ↦ φ(s') − φ(s)`` (both in standardised units)."""

    def __init__(
        self,
        feat_dim: int,
        latent_dim: int = 64,
        hidden: Sequence[int] = (128, 128),
        beta: float = 0.2,
        lr: float = 3e-4,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        self.feat_dim, self.latent_dim, self.beta = int(feat_dim), int(latent_dim), float(beta)
        self.hidden, self.lr = tuple(hidden), float(lr)
        self.encoder = mlp(self.feat_dim, self.hidden, 2 * self.latent_dim)
        self.decoder = mlp(self.latent_dim, self.hidden, self.feat_dim)
        for name in ("in_mean", "delta_mean"):
            self.register_buffer(name, torch.zeros(self.feat_dim))
        for name in ("in_std", "delta_std"):
            self.register_buffer(name, torch.ones(self.feat_dim))
        self.to(device)
        self.optimizer = torch.optim.Adam(self.parameters(), lr=self.lr)

    @property
    def device(self) -> torch.device:
        return self.in_mean.device

    def settings(self) -> dict[str, Any]:
        """Everything about the model that changes what training produces (for cache keys)."""
        return {
            "latent_dim": self.latent_dim,
            "hidden": list(self.hidden),
            "beta": self.beta,
            "lr": self.lr,
        }

    def encode(self, feat: Tensor) -> tuple[Tensor, Tensor]:
        """Posterior mean and log-variance of ``z`` for raw features ``(B, F)``."""
        mu, logvar = self.encoder((feat - self.in_mean) / self.in_std).chunk(2, dim=-1)
        return mu, logvar.clamp(_LOGVAR_MIN, _LOGVAR_MAX)

    def predict(self, feat: ArrayLike) -> Tensor:
        """``f(φ(s))``: the predicted next feature state, decoded at the posterior mean."""
        feat = as_float_tensor(feat, self.device)
        mu, _ = self.encode(feat)
        return feat + self.delta_mean + self.delta_std * self.decoder(mu)

    def loss(self, feat: Tensor, next_feat: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(β-ELBO loss, reconstruction term, KL term)``, each a batch mean."""
        mu, logvar = self.encode(feat)
        z = mu + (0.5 * logvar).exp() * torch.randn_like(mu)
        target = (next_feat - feat - self.delta_mean) / self.delta_std
        recon = (self.decoder(z) - target).square().sum(-1).mean()
        kl = 0.5 * (mu.square() + logvar.exp() - logvar - 1.0).sum(-1).mean()
        return recon + self.beta * kl, recon, kl

    @torch.no_grad()
    def _standardised_mse(self, feat: Tensor, next_feat: Tensor) -> Tensor:
        err = (self.predict(feat) - next_feat) / self.delta_std
        return err.square().mean()

    def fit(
        self,
        demo_feat: ArrayLike,
        demo_next: ArrayLike,
        epochs: int = 100,
        batch: int = 256,
        holdout: float = 0.1,
        patience: int = 20,
    ) -> dict[str, Any]:
        """Train on demonstration transitions ``(N, F)``; early-stop on the last ``holdout``.

        Returns a summary: epochs run, best epoch, and the best held-out MSE in standardised
        units (1.0 ≈ no better than predicting the average change).
        """
        feat = as_float_tensor(demo_feat, self.device)
        nxt = as_float_tensor(demo_next, self.device)
        check_features(feat, self.feat_dim, "demo_feat")
        check_features(nxt, self.feat_dim, "demo_next")
        if len(feat) != len(nxt):
            raise ValueError(f"{len(feat)} states but {len(nxt)} next states")
        n_val = int(round(holdout * len(feat))) if holdout > 0 else 0
        if n_val and len(feat) - n_val < 1:
            raise ValueError(f"{len(feat)} transitions are too few for holdout={holdout}")
        n_train = len(feat) - n_val
        tr_f, tr_n, va_f, va_n = feat[:n_train], nxt[:n_train], feat[n_train:], nxt[n_train:]
        self._fit_standardizers(tr_f, tr_n)
        best, best_epoch, best_state, history = float("inf"), -1, None, []
        epoch = -1
        for epoch in range(epochs):
            self._train_epoch(tr_f, tr_n, batch)
            if not n_val:
                continue
            self.eval()
            val = float(self._standardised_mse(va_f, va_n))
            history.append(val)
            if val < best:
                best, best_epoch = val, epoch
                best_state = {k: v.detach().clone() for k, v in self.state_dict().items()}
            elif epoch - best_epoch >= patience:
                break
        if best_state is not None:
            self.load_state_dict(best_state)
        self.eval()
        return {
            "epochs_run": epoch + 1,
            "best_epoch": best_epoch,
            "best_val_mse": best if n_val else float("nan"),
            "val_mse": history,
        }

    @torch.no_grad()
    def _fit_standardizers(self, feat: Tensor, next_feat: Tensor) -> None:
        """Input and change statistics of the training split (frozen while training)."""
        for (m, s), (mb, sb) in (
            (standardizer_stats(feat), (self.in_mean, self.in_std)),
            (standardizer_stats(next_feat - feat), (self.delta_mean, self.delta_std)),
        ):
            mb.copy_(m)
            sb.copy_(s)

    def _train_epoch(self, feat: Tensor, next_feat: Tensor, batch: int) -> None:
        """One pass over the training split in a random order, ``batch`` transitions a step."""
        self.train()
        perm = torch.randperm(len(feat), device=self.device)
        for start in range(0, len(feat), batch):
            idx = perm[start : start + batch]
            loss, _, _ = self.loss(feat[idx], next_feat[idx])
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()


def pretrain_vae(model: NextStateVAE, demos: Any, **fit_options: Any) -> dict[str, Any]:
    """Pre-train ``model`` on demonstrations: a ``Demonstrations`` or a ``(φ(s), φ(s'))`` pair;
    ``fit_options`` are those of :meth:`NextStateVAE.fit`.

    Transitions never cross an episode boundary (``Demonstrations.transitions`` pairs frames
    within each episode).
    """
    feat, nxt = demos.transitions() if hasattr(demos, "transitions") else demos
    return model.fit(feat, nxt, **fit_options)
