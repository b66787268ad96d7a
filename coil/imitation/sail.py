"""SAIL (Liu et al. 2019, "State Alignment-based Imitation Learning") on a SAC backbone.

Two parts, as in the paper's appendix A:

1. **Reward** from a Wasserstein critic ``c`` (an MLP) trained with WGAN-GP: loss
   ``mean c(x_agent) − mean c(x_demo) + λ · GP`` with λ = 10 (:mod:`coil.imitation.penalty`),
   Adam lr 3e-4, betas (0.5, 0.9). ``x`` is ``φ(s')`` (or ``[φ(s), φ(s')]`` with
   ``use_transitions``), optionally standardised by demonstration statistics.

   The reward of a sampled batch ``{x_i}``, i = 1..B, follows the authors' code::

       r̃_i = c(x_i) − m_E,        m_E = mean of c over a fixed demonstration reference set
       r_i = (r̃_i − mean_j r̃_j) / (std_j r̃_j + 1e-8) + 1          (reward_standardize="batch")

   then ``r_i · reward_scale``. ``std`` is the unbiased batch standard deviation (0 for B = 1).
   Note that after centring over the batch ``m_E`` *cancels exactly*: the default reward is the
   batch z-score of the critic plus one, whatever the demonstrations score. Two alternatives keep
   the demonstration reference: ``"demo"``: ``r_i = r̃_i / (std_j c_j + 1e-8) + 1`` (a state that
   scores like the demonstrations gets 1), and ``"none"``: ``r_i = r̃_i`` (SAIL's potential
   difference, unscaled). ``m_E`` is the mean critic value on a fixed random subset of
   ``demo_ref_size`` demonstration transitions given by :meth:`SAIL.set_demonstrations`
   (without it: the latest demonstration batch passed to :meth:`update`), recomputed lazily
   after every critic update.

2. **Policy prior**: SAC's actor loss gets ``vae_scaler · mean_B ‖μ_π(s, ξ) − g_inv(φ(s),
   f(φ(s)), ξ)‖²`` (Eq. ``sail_sac_loss``; targets detached), where ``f`` is the β-VAE of
   :mod:`coil.imitation.vae` trained on the demonstrations and ``g_inv`` the inverse dynamics of
   :mod:`coil.imitation.inverse_dynamics` trained on the imitator's own transitions
   (pre-trained on random actions, then one step per :meth:`update_auxiliary` call).
   The squared error is averaged over batch *and* action dimensions (``prior_reduction="mean"``,
   the authors' code and the setting ``vae_scaler = 1`` was tuned with); ``"sum"`` sums over
   action dimensions (17× the weight on the humanoid, 6× on the cheetah).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from coil.imitation.base import (
    ActorExtraLoss,
    ArrayLike,
    PretrainContext,
    Rewarder,
    RewarderConfig,
    RewarderContext,
    as_float_tensor,
    check_features,
    cuda_fused,
    mlp,
    seeded,
)
from coil.imitation.cache import load_or_train_module, pretrain_key_parts
from coil.imitation.inverse_dynamics import InverseDynamics
from coil.imitation.penalty import gradient_penalty
from coil.imitation.vae import NextStateVAE, pretrain_vae

REWARD_STANDARDIZE = ("batch", "demo", "none")
_STD_EPS = 1e-8


@dataclass
class SAILConfig(RewarderConfig):
    """SAIL options (paper appendix; authors' code for the critic and the prior networks)."""

    hidden: tuple[int, ...] = (200, 200, 200)
    lr: float = 3e-4
    betas: tuple[float, float] = (0.5, 0.9)
    weight_decay: float = 1e-5
    gp_weight: float = 10.0
    reward_standardize: str = "batch"
    demo_ref_size: int = 2048
    vae_latent: int = 64
    vae_hidden: tuple[int, ...] = (128, 128)
    vae_beta: float = 0.2
    vae_lr: float = 3e-4
    inv_hidden: tuple[int, ...] = (200, 200, 200)
    inv_lr: float = 3e-4
    inv_betas: tuple[float, float] = (0.5, 0.9)
    inv_weight_decay: float = 1e-5
    vae_scaler: float = 1.0
    prior_reduction: str = "mean"
    online_inverse_dynamics: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("hidden", "betas", "vae_hidden", "inv_hidden", "inv_betas"):
            setattr(self, name, tuple(getattr(self, name)))
        if self.reward_standardize not in REWARD_STANDARDIZE:
            raise ValueError(
                f"reward_standardize={self.reward_standardize!r}; valid: {REWARD_STANDARDIZE}"
            )
        if self.prior_reduction not in ("sum", "mean"):
            raise ValueError(f"prior_reduction={self.prior_reduction!r}; valid: 'sum', 'mean'")


def prior_actions(
    vae: NextStateVAE, g_inv: InverseDynamics, feat: Tensor, xi: Tensor | None
) -> Tensor:
    """The prior's action ``g_inv(φ(s), f(φ(s)), ξ)``: what reaches the demonstrator's next
    state from ``φ(s)`` (no gradient)."""
    with torch.no_grad():
        return g_inv(feat, vae.predict(feat), xi if g_inv.xi_dim else None)


def policy_prior_loss(
    vae: NextStateVAE,
    g_inv: InverseDynamics,
    batch: Mapping[str, Tensor],
    mean_action: Tensor,
    scaler: float = 1.0,
    reduction: str = "mean",
) -> Tensor:
    """``scaler · mean_B ‖mean_action − g_inv(φ(s), f(φ(s)), ξ)‖²`` with the target detached.

    ``reduction="mean"`` (default, the authors') averages the squared error over action
    dimensions too; ``"sum"`` sums it (``act_dim`` times the weight). Only ``mean_action``
    carries gradient, so the term moves the policy, never the prior.
    """
    feat = as_float_tensor(batch["feat"], mean_action.device)
    target = prior_actions(vae, g_inv, feat, batch.get("xi"))
    sq = (mean_action - target).square()
    per_sample = sq.sum(-1) if reduction == "sum" else sq.mean(-1)
    return scaler * per_sample.mean()


class SAIL(Rewarder):
    """Wasserstein-critic reward plus the VAE/inverse-dynamics policy prior.

    ``act_dim`` and ``xi_dim`` size the inverse-dynamics model; with ``act_dim=None`` only the
    reward is available (no policy prior).
    """

    name = "sail"
    config_cls = SAILConfig
    config: SAILConfig

    def __init__(
        self,
        feat_dim: int,
        config: SAILConfig | None = None,
        device: torch.device | str = "cpu",
        act_dim: int | None = None,
        xi_dim: int = 0,
    ) -> None:
        self.act_dim = None if act_dim is None else int(act_dim)
        self.xi_dim = int(xi_dim)
        super().__init__(feat_dim, config, device)

    def _build(self) -> None:
        c = self.config
        self.critic: nn.Module = mlp(self.input_dim, c.hidden, 1).to(self.device)
        self.optimizer = torch.optim.Adam(
            self.critic.parameters(),
            lr=c.lr,
            betas=c.betas,
            weight_decay=c.weight_decay,
            **cuda_fused(self.device),
        )
        self.vae = NextStateVAE(
            self.feat_dim, c.vae_latent, c.vae_hidden, c.vae_beta, c.vae_lr, self.device
        )
        self.g_inv: InverseDynamics | None = None
        if self.act_dim is not None:
            self.g_inv = InverseDynamics(
                self.feat_dim,
                self.act_dim,
                self.xi_dim,
                c.inv_hidden,
                c.inv_lr,
                c.inv_betas,
                c.inv_weight_decay,
                self.device,
            )
        self._ref_feat: Tensor | None = None
        self._ref_next: Tensor | None = None
        self._last_expert_in: Tensor | None = None
        self._demo_mean = torch.zeros((), device=self.device)
        self._demo_mean_stale = True

    # ----- critic and reward -------------------------------------------------------------
    def critic_values(self, inputs: Tensor) -> Tensor:
        """Critic score ``c(x)`` ``(B,)``: high for demonstration-like inputs."""
        return self.critic(inputs).squeeze(-1)

    def set_demonstrations(self, demo_feat: ArrayLike, demo_next: ArrayLike) -> None:
        """Fix the demonstration reference subset used for ``m_E``."""
        f = as_float_tensor(demo_feat, self.device)
        n = as_float_tensor(demo_next, self.device)
        check_features(f, self.feat_dim, "demo_feat")
        check_features(n, self.feat_dim, "demo_next")
        size = min(len(f), self.config.demo_ref_size)
        idx = torch.randperm(len(f), generator=self.generator, device=self.device)[:size]
        self._ref_feat, self._ref_next = f[idx], n[idx]
        self._demo_mean_stale = True

    @property
    def demo_critic_mean(self) -> Tensor:
        """``m_E``: the mean critic value on the demonstration reference (0-d tensor)."""
        if self._demo_mean_stale:
            with torch.no_grad():
                if self._ref_feat is not None:
                    ref = self.inputs(self._ref_feat, self._ref_next)
                else:
                    ref = self._last_expert_in
                if ref is not None:
                    self._demo_mean = self.critic_values(ref).mean()
            self._demo_mean_stale = False
        return self._demo_mean

    def critic_stepped(self, expert_in: Tensor) -> None:
        """Note that the critic took a step on ``expert_in`` (here, or in the compiled learning
        step, which updates its weights in place): ``m_E`` is recomputed when next read."""
        self._last_expert_in = expert_in.detach()
        self._demo_mean_stale = True

    def _update(self, expert_in: Tensor, agent_in: Tensor) -> Mapping[str, float]:
        c = self.config
        se, sa = self.critic_values(expert_in), self.critic_values(agent_in)
        gp = gradient_penalty(self.critic, expert_in, agent_in, 1.0, self.generator)
        loss = sa.mean() - se.mean() + c.gp_weight * gp
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.critic_stepped(expert_in)
        return self._metrics(
            critic_loss=loss,
            critic_gp=gp,
            critic_w_estimate=se.detach().mean() - sa.detach().mean(),
            critic_expert_mean=se.detach().mean(),
            critic_agent_mean=sa.detach().mean(),
        )

    def _reward(self, inputs: Tensor) -> Tensor:
        values = self.critic_values(inputs)
        mode = self.config.reward_standardize
        if mode == "batch":  # m_E would cancel: skip computing it
            centred = values - values.mean()
            return centred / (self._batch_std(values) + _STD_EPS) + 1.0
        shifted = values - self.demo_critic_mean
        if mode == "demo":
            return shifted / (self._batch_std(values) + _STD_EPS) + 1.0
        return shifted

    @staticmethod
    def _batch_std(x: Tensor) -> Tensor:
        return x.std(correction=1) if len(x) > 1 else torch.zeros((), device=x.device)

    # ----- policy prior ------------------------------------------------------------------
    def policy_prior_loss(self, batch: Mapping[str, Tensor], mean_action: Tensor) -> Tensor:
        """SAC ``actor_extra_loss``: ``vae_scaler · mean ‖μ − g_inv(φ(s), f(φ(s)), ξ)‖²``."""
        if self.g_inv is None:
            raise RuntimeError("SAIL was built without act_dim, so it has no policy prior")
        c = self.config
        return policy_prior_loss(
            self.vae, self.g_inv, batch, mean_action, c.vae_scaler, c.prior_reduction
        )

    def prior_actions(self, feat: ArrayLike, xi: ArrayLike | None = None) -> Tensor:
        """The prior's actions for features ``φ(s)`` (and bodies ``ξ``), ``(B, act_dim)``."""
        if self.g_inv is None:
            raise RuntimeError("SAIL was built without act_dim, so it has no policy prior")
        f = as_float_tensor(feat, self.device)
        x = None if xi is None else as_float_tensor(xi, self.device)
        return prior_actions(self.vae, self.g_inv, f, x)

    def actor_extra_loss(self) -> ActorExtraLoss | None:
        return self.policy_prior_loss if self.g_inv is not None else None

    def update_auxiliary(self, batch: Mapping[str, Tensor]) -> Mapping[str, float]:
        """One online inverse-dynamics step on the imitator's replay batch."""
        if self.g_inv is None or not self.config.online_inverse_dynamics:
            return {}
        return self.g_inv.update(batch)

    @classmethod
    def _context_kwargs(cls, ctx: RewarderContext) -> dict[str, Any]:
        return {"act_dim": ctx.act_dim, "xi_dim": ctx.xi_dim, "vae_scaler": ctx.vae_scaler}

    def pretrain(self, ctx: PretrainContext) -> None:
        """The policy prior before the loop: the VAE on the demonstrations (cached beside the
        run when the task has no absorbing states), ``g_inv`` on random-action transitions, then
        the policy's mean pulled toward the prior's actions on those states."""
        prior, seed = ctx.settings, ctx.seed
        if ctx.absorbing:
            self.pretrain_vae(ctx.demo_transitions, epochs=prior.vae_epochs, seed=seed)
        else:
            self.pretrain_vae(
                ctx.demos,
                epochs=prior.vae_epochs,
                seed=seed,
                cache_dir=ctx.cache_dir,
                body=ctx.body,
            )
        if prior.pretrain_steps <= 0:
            return
        obs, feats, nexts, xis, actions = ctx.random_transitions(prior.pretrain_steps)
        self.pretrain_inverse_dynamics(
            feats, nexts, xis, actions, epochs=prior.inverse_epochs, seed=seed
        )
        if prior.policy_epochs > 0:
            device = ctx.agent.device
            xi_t = torch.as_tensor(xis, device=device)
            ctx.agent.fit_mean(
                torch.as_tensor(obs, device=device),
                xi_t,
                self.prior_actions(feats, xi_t),
                epochs=prior.policy_epochs,
                batch_size=prior.policy_batch_size,
            )

    def pretrain_vae(
        self,
        demos: Any,
        epochs: int = 100,
        batch: int = 256,
        *,
        holdout: float = 0.1,
        patience: int = 20,
        seed: int | None = None,
        cache_dir: str | None = None,
        body: str | None = None,
    ) -> bool:
        """Pre-train ``f`` on ``demos`` (a ``Demonstrations``, or a ``(φ(s), φ(s'))`` pair when
        not caching), optionally through the cache.

        With ``cache_dir`` the key holds the demonstrations' content hash, ``body``, the feature
        names, every training setting and ``seed``. Returns True when loaded from the cache.
        """
        options = {"epochs": epochs, "batch": batch, "holdout": holdout, "patience": patience}

        def fit() -> Any:
            with seeded(seed, self.device):
                return pretrain_vae(self.vae, demos, **options)

        if cache_dir is None:
            fit()
            return False
        if body is None:
            raise ValueError("caching needs the body name")
        parts = pretrain_key_parts(
            "sail-vae", demos, body, {**self.vae.settings(), **options}, seed
        )
        hit = load_or_train_module(self.vae, parts, fit, cache_dir)
        self.vae.eval()
        return hit

    def pretrain_inverse_dynamics(
        self, *transitions: ArrayLike | None, seed: int | None = None, **fit_options: Any
    ) -> dict[str, Any]:
        """Pre-train ``g_inv`` under ``seed`` on random-action ``transitions`` (``feats,
        next_feats, xis, actions``), with ``fit_options`` as :meth:`InverseDynamics.fit` takes
        them; returns its summary."""
        if self.g_inv is None:
            raise RuntimeError("SAIL was built without act_dim, so it has no inverse dynamics")
        with seeded(seed, self.device):
            return self.g_inv.fit(*transitions, **fit_options)

    # ----- state -------------------------------------------------------------------------
    def _modules(self) -> dict[str, nn.Module]:
        mods: dict[str, nn.Module] = {"critic": self.critic, "vae": self.vae}
        if self.g_inv is not None:
            mods["g_inv"] = self.g_inv
        return mods

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        opts = {"critic": self.optimizer, "vae": self.vae.optimizer}
        if self.g_inv is not None:
            opts["g_inv"] = self.g_inv.optimizer
        return opts

    def _init_kwargs(self) -> dict[str, Any]:
        return {"act_dim": self.act_dim, "xi_dim": self.xi_dim}

    def _extra_state(self) -> dict[str, Any]:
        extra: dict[str, Any] = {}
        if self._ref_feat is not None:
            extra["ref_feat"], extra["ref_next"] = self._ref_feat, self._ref_next
        if self._last_expert_in is not None:
            extra["last_expert_in"] = self._last_expert_in
        return extra

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        if "ref_feat" in state:
            self._ref_feat = state["ref_feat"].to(self.device)
            self._ref_next = state["ref_next"].to(self.device)
        if "last_expert_in" in state:
            self._last_expert_in = state["last_expert_in"].to(self.device)
        self._demo_mean_stale = True
