"""The compiled learning step: a second implementation of SAC's and SAIL's updates, written so
that ``torch.compile`` takes one environment step's learning whole.

Why a second implementation: the co-imitation loop trains three things per environment step
(SAIL's WGAN-GP critic, the inverse dynamics ``g_inv`` and SAC with the policy-prior term).
Eagerly that is several hundred small kernels, three optimiser steps and an autograd-engine walk
per network, and at these sizes (3 × 200 MLPs, batch 256-1024) per-op overhead, not arithmetic,
sets the pace on a CPU. Measured (``benchmarks/sac_update.py``, ``benchmarks/coil_loop.py``): the
step alone 1.24-1.45x the eager one at batch 256 on CPU, the whole loop 1.05x; where it was not
measured faster, ``compile: auto`` leaves it off (:func:`make_learning_step`).

How: :class:`LearningStep` is a pure tensor function of

- the live parameters of every trained network (the modules' own ``nn.Parameter`` objects,
  updated in place under ``no_grad``, as ``torch.optim`` does),
- the Adam moments and step counts, read from and written to the modules' own
  ``torch.optim.Adam`` state (created as Adam would create it), so checkpoints, the eager path
  and the compiled path are interchangeable at any step,
- the replay batch and random numbers drawn *outside* from the same generators, in the same
  order and shapes, as the eager path draws them (so RNG streams and resume stay aligned),

with gradients from ``torch.func.grad_and_value`` (no ``.backward()``, no graph break) and a
functional Adam identical in arithmetic to ``torch.optim.Adam`` (up to float rounding order).
WGAN-GP's penalty needs ``∇ₓ c(x̂)``; eagerly that is a ``create_graph`` double backward, which
AOTAutograd does not compile. For the ReLU MLP critic the input gradient has a closed form
(``W_L · diag(1[z_{L-1} > 0]) · W_{L-1} ⋯``), the same expression autograd builds, so here it is
written out and the whole step stays one graph.

The eager methods (:meth:`Rewarder.update`, :meth:`SAC.update`, …) remain the reference: with
``compile: off`` the loop runs them exactly as before. Compiled and eager steps agree to float
tolerance on the same batch (``tests/test_compiled_step.py``); they are not bit-identical.

Covered: SAC with or without absorbing flags, learnt or fixed α, any ``n_critics``; rewarder
SAIL (``reward_standardize="batch"``, the default) with its policy prior and online ``g_inv``,
or no sampling-time rewarder (PWIL: stored rewards). Not covered (the loop stays eager, and says
so once): GAIL (dropout masks), SAIL's ``demo``/``none`` reward standardisation, bfloat16 hidden
layers, ``updates_per_step`` > 1 of any part, and the rewarder-only warm-up steps.
"""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from coil.errors import one_line
from coil.imitation.base import Rewarder
from coil.imitation.sail import SAIL
from coil.rl.networks import HALF_LOG_2PI, LOG_2, LOG_STD_MAX, LOG_STD_MIN
from coil.rl.sac import SAC, UpdateInfo

COMPILE_CHOICES = ("auto", "on", "off")
#: ``compile: auto`` compiles only runs with at least this many SAC steps: compilation costs
#: about 30-60 s on this 2-core CPU (about 3 000 eager steps), the compiled step saves about a
#: third of each step, so shorter runs (tests, smoke runs) would not win it back.
AUTO_MIN_SAC_STEPS = 20_000
#: On CPU ``auto`` compiles only up to this SAC batch: at 256 the compiled loop measured 1.05x the
#: eager one (the step alone 1.24-1.45x); at 1024 the matrix products dominate and it measured
#: 1.01x (benchmarks/coil_loop.py, one thread), not worth the compile time and the break with
#: earlier eager figures.
AUTO_MAX_CPU_BATCH = 256


# ------------------------------------------------------------------------------ functional nets
def _linear_params(net: nn.Sequential) -> list[Tensor]:
    """``[w0, b0, w1, b1, ...]`` of a Linear/ReLU ``nn.Sequential`` (weights ``[out, in]``)."""
    out: list[Tensor] = []
    for layer in net:
        if isinstance(layer, nn.Linear):
            out += [layer.weight, layer.bias]
        elif not isinstance(layer, nn.ReLU):
            raise TypeError(f"the compiled step supports Linear/ReLU MLPs, found {layer}")
    return out


def _mlp(params: Sequence[Tensor], x: Tensor) -> Tensor:
    n = len(params) // 2
    for i in range(n):
        x = nn.functional.linear(x, params[2 * i], params[2 * i + 1])
        if i < n - 1:
            x = torch.relu(x)
    return x


def _mlp_input_grad(params: Sequence[Tensor], x: Tensor) -> Tensor:
    """``∇ₓ Σ mlp(x)`` per row for a scalar-output ReLU MLP, in closed form.

    Equal to ``autograd.grad(mlp(x).sum(), x, create_graph=True)``: ReLU's derivative is the
    mask ``1[z > 0]`` (its own derivative is zero), so the gradient is a product of weights and
    masks, differentiable in the weights like any other expression.
    """
    n = len(params) // 2
    masks = []
    h = x
    for i in range(n - 1):
        z = nn.functional.linear(h, params[2 * i], params[2 * i + 1])
        masks.append(z > 0)
        h = torch.relu(z)
    g = params[2 * (n - 1)].expand(len(x), -1)  # [B, hidden] (output width 1)
    for i in range(n - 2, -1, -1):
        g = (g * masks[i]) @ params[2 * i]
    return g


def _ensemble(params: Sequence[Tensor], x: Tensor) -> Tensor:
    """:meth:`coil.rl.networks.EnsembleMLP.forward` on explicit ``[w0, b0, ...]``."""
    n_members = params[0].shape[0]
    h = x.unsqueeze(0).expand(n_members, *x.shape)
    n = len(params) // 2
    for i in range(n):
        h = torch.baddbmm(params[2 * i + 1], h, params[2 * i])
        if i < n - 1:
            h = torch.relu(h)
    return h


def _actor(params: Sequence[Tensor], x: Tensor, eps: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """:class:`coil.rl.networks.SquashedGaussianActor` with the noise ``eps`` given."""
    mu, log_std = _mlp(params, x).chunk(2, dim=-1)
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(log_std) + 1.0)
    u = mu + log_std.exp() * eps
    correction = 2.0 * (LOG_2 - u - nn.functional.softplus(-2.0 * u))
    log_prob = (-0.5 * eps.square() - log_std - HALF_LOG_2PI - correction).sum(-1)
    return torch.tanh(u), log_prob, torch.tanh(mu)


def _masked_mean(values: Tensor, keep: Tensor | None) -> Tensor:
    if keep is None:
        return values.mean()
    return (values * keep).sum() / keep.sum().clamp(min=1.0)


#: The order of SAC's statistics as :meth:`coil.rl.sac.SAC.update` logs them.
SAC_STATS_ORDER = (
    "critic_loss",
    "actor_loss",
    "alpha",
    "entropy",
    "q_mean",
    "alpha_loss",
    "actor_extra_loss",
)


# ------------------------------------------------------------------------------ functional Adam
@dataclass(frozen=True)
class _AdamSettings:
    lr: float
    beta1: float
    beta2: float
    eps: float
    weight_decay: float


class _Adam:
    """The parameters and live state of one ``torch.optim.Adam`` (one group, plain Adam)."""

    def __init__(self, optimizer: torch.optim.Optimizer, params: Sequence[Tensor]) -> None:
        if not isinstance(optimizer, torch.optim.Adam) or len(optimizer.param_groups) != 1:
            raise TypeError("the compiled step needs a torch.optim.Adam with one param group")
        g = optimizer.param_groups[0]
        if g.get("amsgrad") or g.get("maximize") or g.get("decoupled_weight_decay"):
            raise TypeError("the compiled step supports plain Adam (no amsgrad/maximize/AdamW)")
        group_ids = {id(p) for p in g["params"]}
        if {id(p) for p in params} != group_ids:
            raise ValueError("the optimiser does not hold exactly the network's parameters")
        self.optimizer = optimizer
        self.params = list(params)
        lr = g["lr"]
        self.settings = _AdamSettings(
            float(lr),
            float(g["betas"][0]),
            float(g["betas"][1]),
            float(g["eps"]),
            float(g["weight_decay"]),
        )
        self.fused = bool(g.get("fused")) or bool(g.get("capturable"))

    def state(self) -> tuple[list[Tensor], list[Tensor], list[Tensor]]:
        """``(steps, exp_avg, exp_avg_sq)``, created as ``torch.optim.Adam`` creates them."""
        steps, m, v = [], [], []
        for p in self.params:
            st = self.optimizer.state[p]
            if not st:
                st["step"] = (
                    torch.zeros((), dtype=torch.float32, device=p.device)
                    if self.fused
                    else torch.tensor(0.0, dtype=torch.float32)
                )
                st["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                st["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            steps.append(st["step"])
            m.append(st["exp_avg"])
            v.append(st["exp_avg_sq"])
        if self.params and self.params[0].device.type == "cuda":  # CUDA graphs: fixed addresses
            for t in (*steps, *m, *v):
                if t.device.type == "cuda":
                    torch._dynamo.mark_static_address(t)
        return steps, m, v


def _adam_step(
    s: _AdamSettings,
    params: Sequence[Tensor],
    grads: Sequence[Tensor],
    state: tuple[list[Tensor], list[Tensor], list[Tensor]],
) -> None:
    """``torch.optim.Adam.step`` (L2 ``weight_decay``, bias-corrected), in place."""
    for p, g, step, m, v in zip(params, grads, *state, strict=True):
        if s.weight_decay:
            g = g + s.weight_decay * p
        step.add_(1.0)
        m.lerp_(g, 1.0 - s.beta1)
        v.mul_(s.beta2).addcmul_(g, g, value=1.0 - s.beta2)
        t = step.to(p.device)
        bias1 = 1.0 - torch.pow(s.beta1, t)
        bias2 = 1.0 - torch.pow(s.beta2, t)
        denom = v.sqrt() / bias2.sqrt() + s.eps
        p.sub_(m / denom * (s.lr / bias1))


# ------------------------------------------------------------------------------ the step
def unsupported_reason(agent: SAC, rewarder: Rewarder | None, counts: Mapping[str, int]) -> str:
    """Why the compiled step cannot serve this configuration ('' if it can)."""
    if agent.config.hidden_dtype != "float32":
        return f"sac.hidden_dtype={agent.config.hidden_dtype!r} (the compiled step is float32)"
    for name, n in counts.items():
        if n != 1:
            return f"{name}={n} (the compiled step does one of each)"
    if rewarder is not None and rewarder.rewards_at_sampling_time:
        if not isinstance(rewarder, SAIL):
            return f"rewarder {rewarder.name!r} (only SAIL's update is written out)"
        if rewarder.config.reward_standardize != "batch":
            return f"SAIL reward_standardize={rewarder.config.reward_standardize!r}"
    return ""


class LearningStep:
    """Rewarder update, ``g_inv`` update, batch rewards and SAC update as one function.

    ``rewarder`` is SAIL (trained and scoring the batch) or ``None`` (the batch's stored
    ``step_reward`` is used, as for PWIL). Call it with the replay draw of the step; it returns
    ``(rewarder_stats, sac_info, rewards)`` with every statistic still a tensor.
    ``mode``: ``None`` (eager execution of the functional step, for tests), or a
    ``torch.compile`` mode (``"default"``, ``"max-autotune-no-cudagraphs"``,
    ``"reduce-overhead"`` for CUDA graphs). ``fallback``: if the first (compiling) call
    fails, say so in one line and return None from then on (``compile: auto``).
    """

    def __init__(
        self,
        agent: SAC,
        rewarder: Rewarder | None,
        demo_feat: Tensor | None,
        demo_next: Tensor | None,
        sac_batch: int,
        rewarder_batch: int,
        mode: str | None = "default",
        fallback: bool = False,
    ) -> None:
        reason = unsupported_reason(agent, rewarder, {})
        if reason:
            raise ValueError(f"the fused learning step does not support {reason}")
        self.agent, self.device = agent, agent.device
        self.sac_batch, self.rewarder_batch = int(sac_batch), int(rewarder_batch)
        self.sail = rewarder if rewarder is not None and rewarder.rewards_at_sampling_time else None
        self.demo_feat, self.demo_next = demo_feat, demo_next
        cfg = agent.config
        self.gamma, self.absorbing = float(cfg.gamma), bool(cfg.absorbing)
        self.learn_alpha, self.tau = bool(cfg.learn_alpha), float(cfg.tau)
        self.target_entropy = float(agent.target_entropy)
        self.morph_dim, self.act_dim = agent.morph_dim, agent.act_dim
        self._actor_adam = _Adam(agent.actor_optimizer, _linear_params(agent.actor.net))
        self._critic_adam = _Adam(agent.critic_optimizer, agent.critic.flat_params())
        self._alpha_adam = _Adam(agent.alpha_optimizer, [agent.log_alpha])
        self.g_inv = None
        if self.sail is not None:
            s = self.sail
            if self.demo_feat is None or self.demo_next is None:
                raise ValueError("SAIL's step needs the demonstration transitions")
            self._critic_r_adam = _Adam(s.optimizer, _linear_params(s.critic))
            self.g_inv = getattr(s, "g_inv", None)
            self.train_g_inv = self.g_inv is not None and s.config.online_inverse_dynamics
            if self.g_inv is not None:
                self._ginv_adam = _Adam(self.g_inv.optimizer, _linear_params(self.g_inv.net))
        self.mode = mode
        self._fn: Callable[..., Any] = self._step
        if mode is not None:
            kwargs: dict[str, Any] = {"fullgraph": True, "dynamic": False}
            if mode != "default":
                kwargs["mode"] = mode
            self._fn = torch.compile(self._step, **kwargs)
        self.compiled_calls = 0
        self.fallback = fallback
        self.failed = False

    def _generators(self) -> list[torch.Generator]:
        gens = [self.agent.generator]
        if self.sail is not None:
            gens.append(self.sail.generator)
        return gens

    def _rng_states(self) -> tuple[Tensor, list[Tensor], Tensor | None]:
        cuda = torch.cuda.get_rng_state(self.device) if self.device.type == "cuda" else None
        return torch.get_rng_state(), [g.get_state() for g in self._generators()], cuda

    def _restore_rng(self, saved: tuple[Tensor, list[Tensor], Tensor | None]) -> None:
        torch.set_rng_state(saved[0])
        for g, state in zip(self._generators(), saved[1], strict=True):
            g.set_state(state)
        if saved[2] is not None:
            torch.cuda.set_rng_state(saved[2], self.device)

    # ----- inputs gathered per call (optimiser states may be replaced by a checkpoint load) ---
    def _state(self) -> dict[str, Any]:
        a = self.agent
        st: dict[str, Any] = {
            "actor": self._actor_adam.params,
            "actor_opt": self._actor_adam.state(),
            "critic": self._critic_adam.params,
            "critic_opt": self._critic_adam.state(),
            "target": a.critic_target.flat_params(),
            "log_alpha": [a.log_alpha],
            "alpha_opt": self._alpha_adam.state(),
        }
        if self.sail is not None:
            s = self.sail
            st["r_critic"] = self._critic_r_adam.params
            st["r_opt"] = self._critic_r_adam.state()
            st["norm"] = [s.normalizer.mean, s.normalizer.std]
            st["vae_enc"] = _linear_params(s.vae.encoder)
            st["vae_dec"] = _linear_params(s.vae.decoder)
            st["vae_buf"] = [s.vae.in_mean, s.vae.in_std, s.vae.delta_mean, s.vae.delta_std]
            if self.g_inv is not None:
                st["ginv"] = self._ginv_adam.params
                st["ginv_opt"] = self._ginv_adam.state()
                st["ginv_buf"] = [self.g_inv.in_mean, self.g_inv.in_std]
        return st

    def draw_noise(self) -> dict[str, Tensor]:
        """The step's random numbers, from the eager path's generators in its order."""
        dev, noise = self.device, {}
        if self.sail is not None:
            assert self.demo_feat is not None
            rb = self.rewarder_batch
            noise["demo_idx"] = torch.randint(0, len(self.demo_feat), (rb,), device=dev)
            noise["gp_eps"] = torch.rand(
                rb, 1, device=dev, dtype=torch.float32, generator=self.sail.generator
            )
        shape = (self.sac_batch, self.act_dim)
        gen = self.agent.generator
        noise["eps_next"] = torch.randn(shape, generator=gen, device=dev, dtype=torch.float32)
        noise["eps_pi"] = torch.randn(shape, generator=gen, device=dev, dtype=torch.float32)
        return noise

    def __call__(
        self, drawn: Mapping[str, Tensor]
    ) -> tuple[UpdateInfo | None, UpdateInfo, Tensor] | None:
        """One learning step on the replay draw ``drawn`` (at least both batch sizes long).

        Returns None, having consumed nothing, if the first (compiling) call failed and
        ``fallback`` is set: the caller then runs the eager step, and keeps doing so.
        """
        if self.failed:
            return None
        first = self.compiled_calls == 0 and self.mode is not None
        if first:  # a failed compile must leave the RNG streams as the eager step expects
            saved = self._rng_states()
        noise = self.draw_noise()
        batch = {k: v for k, v in drawn.items() if k != "reward"}
        try:
            r_stats, sac_stats, reward, expert_in = self._fn(self._state(), batch, noise)
        except Exception as exc:
            if not (first and self.fallback):
                raise
            self._restore_rng(saved)
            self.failed = True
            print(
                f"coil: compile: auto: torch.compile failed ({one_line(exc, 200)}); "
                "the learning step runs eagerly",
                file=sys.stderr,
            )
            return None
        self.compiled_calls += 1
        self.agent.num_updates += 1
        r_info = None
        if self.sail is not None:
            self.sail.critic_stepped(expert_in)  # as SAIL's eager update leaves it
            r_info = UpdateInfo(r_stats)
        return r_info, UpdateInfo(sac_stats), reward

    # ----- the traced function -----------------------------------------------------------
    def _inputs(self, norm: list[Tensor], feat: Tensor, nxt: Tensor) -> Tensor:
        c = self.sail.config  # type: ignore[union-attr]

        def normalize(x: Tensor) -> Tensor:
            return (x - norm[0]) / norm[1] if c.normalize_features else x

        if not c.use_transitions:
            return normalize(nxt)
        return torch.cat([normalize(feat), normalize(nxt)], dim=-1)

    def _ginv_forward(
        self, params: list[Tensor], buf: list[Tensor], feat: Tensor, nxt: Tensor, xi: Tensor
    ) -> Tensor:
        assert self.g_inv is not None
        parts = [feat, nxt - feat]
        if self.g_inv.xi_dim:
            parts.append(xi.reshape(len(feat), self.g_inv.xi_dim))
        x = torch.cat(parts, dim=-1)
        return torch.tanh(_mlp(params, (x - buf[0]) / buf[1]))

    @torch.no_grad()
    def _step(
        self, st: dict[str, Any], batch: dict[str, Tensor], noise: dict[str, Tensor]
    ) -> tuple[dict[str, Tensor], dict[str, Tensor], Tensor, Tensor]:
        sb = self.sac_batch
        r_stats: dict[str, Tensor] = {}
        expert_in = batch["feat"].new_zeros(0)
        sac = {k: v[:sb] for k, v in batch.items()}
        prior_target = None
        if self.sail is not None:
            r_stats, expert_in = self._critic_update(st, batch, noise)
            if self.g_inv is not None and self.train_g_inv:
                r_stats = {**r_stats, "inv_dyn_loss": self._ginv_update(st, batch)}
            reward = self._sail_reward(st, sac)
            if self.g_inv is not None:
                prior_target = self._prior_target(st, sac)
        else:
            reward = sac["step_reward"].reshape(sb)  # stored when collected (PWIL)
        sac_stats = self._sac_update(st, sac, reward, noise, prior_target)
        return r_stats, sac_stats, reward, expert_in

    def _critic_update(
        self, st: dict[str, Any], batch: dict[str, Tensor], noise: dict[str, Tensor]
    ) -> tuple[dict[str, Tensor], Tensor]:
        """SAIL's WGAN-GP critic step (:meth:`SAIL._update`), penalty gradient written out."""
        c, rb, idx = self.sail.config, self.rewarder_batch, noise["demo_idx"]
        expert_in = self._inputs(st["norm"], self.demo_feat[idx], self.demo_next[idx])
        agent_in = self._inputs(st["norm"], batch["feat"][:rb], batch["next_feat"][:rb])
        x_hat = noise["gp_eps"] * expert_in + (1.0 - noise["gp_eps"]) * agent_in

        def critic_loss(params: list[Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
            se = _mlp(params, expert_in).squeeze(-1)
            sa = _mlp(params, agent_in).squeeze(-1)
            grad = _mlp_input_grad(params, x_hat)
            gp = ((grad.square().sum(dim=1) + 1e-12).sqrt() - 1.0).square().mean()
            loss = sa.mean() - se.mean() + c.gp_weight * gp
            se_m, sa_m = se.detach().mean(), sa.detach().mean()
            return loss, {
                "critic_loss": loss.detach(),
                "critic_gp": gp.detach(),
                "critic_w_estimate": se_m - sa_m,
                "critic_expert_mean": se_m,
                "critic_agent_mean": sa_m,
            }

        grads, (_, r_stats) = torch.func.grad_and_value(critic_loss, has_aux=True)(st["r_critic"])
        _adam_step(self._critic_r_adam.settings, st["r_critic"], grads, st["r_opt"])
        return r_stats, expert_in

    def _ginv_update(self, st: dict[str, Any], batch: dict[str, Tensor]) -> Tensor:
        """One online ``g_inv`` step on the whole draw; returns its loss."""
        xi_all = batch["xi"] if self.g_inv.xi_dim else batch["feat"]

        def ginv_loss(params: list[Tensor]) -> Tensor:
            pred = self._ginv_forward(
                params, st["ginv_buf"], batch["feat"], batch["next_feat"], xi_all
            )
            return (pred - batch["action"]).square().mean()

        g_grads, g_loss = torch.func.grad_and_value(ginv_loss)(st["ginv"])
        _adam_step(self._ginv_adam.settings, st["ginv"], g_grads, st["ginv_opt"])
        return g_loss

    def _sail_reward(self, st: dict[str, Any], sac: dict[str, Tensor]) -> Tensor:
        """The updated critic's batch-standardised reward (``reward_standardize="batch"``)."""
        sb = self.sac_batch
        values = _mlp(st["r_critic"], self._inputs(st["norm"], sac["feat"], sac["next_feat"]))
        values = values.squeeze(-1)
        std = values.std(correction=1) if sb > 1 else values.new_zeros(())
        reward = ((values - values.mean()) / (std + 1e-8) + 1.0) * self.sail.config.reward_scale
        return reward.reshape(sb)

    def _prior_target(self, st: dict[str, Any], sac: dict[str, Tensor]) -> Tensor:
        """The policy prior's action ``g_inv(φ(s), VAE-predicted φ(s'), ξ)``."""
        feat = sac["feat"]
        enc, dec, vb = st["vae_enc"], st["vae_dec"], st["vae_buf"]
        mu = _mlp(enc, (feat - vb[0]) / vb[1]).chunk(2, dim=-1)[0]
        predicted = feat + vb[2] + vb[3] * _mlp(dec, mu)
        xi_s = sac["xi"] if self.g_inv.xi_dim else feat
        return self._ginv_forward(st["ginv"], st["ginv_buf"], feat, predicted, xi_s)

    def _sac_update(
        self,
        st: dict[str, Any],
        b: dict[str, Tensor],
        reward: Tensor,
        noise: dict[str, Tensor],
        prior_target: Tensor | None,
    ) -> dict[str, Tensor]:
        """:meth:`coil.rl.sac.SAC.update`, functionally (same losses, same order of steps)."""
        x, next_x, next_flag, keep = self._sac_inputs(b)
        alpha = st["log_alpha"][0].exp()
        target_q = self._soft_target(st, b, reward, next_x, next_flag, alpha, noise)
        x_action = torch.cat([x, b["action"]], dim=-1)
        sail = self.sail

        def loss_fn(
            actor: list[Tensor], critic: list[Tensor], log_alpha: list[Tensor]
        ) -> tuple[Tensor, dict[str, Tensor]]:
            q = _ensemble(critic, x_action).squeeze(-1)
            critic_loss = (q - target_q).square().mean(dim=1).sum()
            pi, log_prob, mean_action = _actor(actor, x, noise["eps_pi"])
            if keep is not None:
                pi = pi * keep.unsqueeze(-1)
            q_pi = _ensemble([p.detach() for p in critic], torch.cat([x, pi], dim=-1))
            q_pi = q_pi.squeeze(-1).min(dim=0).values
            actor_loss = _masked_mean(alpha * log_prob - q_pi, keep)
            stats = {}
            if prior_target is not None:
                assert sail is not None
                sq = (mean_action - prior_target).square()
                per = sq.sum(-1) if sail.config.prior_reduction == "sum" else sq.mean(-1)
                extra = sail.config.vae_scaler * per.mean()
                actor_loss = actor_loss + extra
                stats["actor_extra_loss"] = extra.detach()
            loss = critic_loss + actor_loss
            if self.learn_alpha:
                lp = log_prob.detach()
                alpha_loss = -_masked_mean(log_alpha[0] * (lp + self.target_entropy), keep)
                loss = loss + alpha_loss
                stats["alpha_loss"] = alpha_loss.detach()
            stats.update(
                critic_loss=critic_loss.detach(),
                actor_loss=actor_loss.detach(),
                entropy=-log_prob.detach().mean(),
                q_mean=q.detach().mean(),
            )
            return loss, stats

        (g_actor, g_critic, g_alpha), (_, stats) = torch.func.grad_and_value(
            loss_fn, argnums=(0, 1, 2), has_aux=True
        )(st["actor"], st["critic"], st["log_alpha"])
        _adam_step(self._critic_adam.settings, st["critic"], g_critic, st["critic_opt"])
        _adam_step(self._actor_adam.settings, st["actor"], g_actor, st["actor_opt"])
        if self.learn_alpha:
            _adam_step(self._alpha_adam.settings, st["log_alpha"], g_alpha, st["alpha_opt"])
        torch._foreach_lerp_(st["target"], st["critic"], self.tau)
        stats["alpha"] = alpha
        return {k: stats[k] for k in SAC_STATS_ORDER if k in stats}

    def _sac_inputs(
        self, b: dict[str, Tensor]
    ) -> tuple[Tensor, Tensor, Tensor | None, Tensor | None]:
        """Critic and actor inputs ``[obs, ξ(, absorbing)]`` of s and s', the next-state
        absorbing flags and the mask of states that are not absorbing."""
        obs, next_obs, n = b["obs"], b["next_obs"], self.sac_batch
        xi = b["xi"] if self.morph_dim else obs.new_zeros(n, 0)
        next_flag = keep = None
        parts, next_parts = [obs, xi], [next_obs, xi]
        if self.absorbing:
            flag, next_flag = b["absorbing"], b["next_absorbing"]
            parts.append(flag.reshape(-1, 1))
            next_parts.append(next_flag.reshape(-1, 1))
            keep = 1.0 - flag
        return torch.cat(parts, dim=-1), torch.cat(next_parts, dim=-1), next_flag, keep

    def _soft_target(
        self,
        st: dict[str, Any],
        b: dict[str, Tensor],
        reward: Tensor,
        next_x: Tensor,
        next_flag: Tensor | None,
        alpha: Tensor,
        noise: dict[str, Tensor],
    ) -> Tensor:
        """``r + γ (1 − done) (min Q_target(s', a') − α log π(a'|s'))``; in s_abs the null
        action and no entropy."""
        not_done = 1.0 - b["done"].reshape(self.sac_batch)
        next_action, next_log_prob, _ = _actor(st["actor"], next_x, noise["eps_next"])
        if next_flag is not None:
            next_action = next_action * (1.0 - next_flag).unsqueeze(-1)
            next_log_prob = next_log_prob * (1.0 - next_flag)
        next_q = _ensemble(st["target"], torch.cat([next_x, next_action], dim=-1)).squeeze(-1)
        soft_next_v = next_q.min(dim=0).values - alpha * next_log_prob
        return reward + self.gamma * not_done * soft_next_v


# ------------------------------------------------------------------------------ resolution
def compiler_missing() -> str:
    """Why ``torch.compile``'s CPU backend cannot build kernels here ('' if it can)."""
    if not hasattr(torch, "compile"):
        return "this torch has no torch.compile"
    cxx = os.environ.get("CXX") or "g++"
    if shutil.which(cxx) is None and shutil.which("c++") is None:
        return f"no C++ compiler ({cxx}) for the inductor CPU backend"
    return ""


def default_mode(device: torch.device) -> str:
    """CUDA graphs on CUDA (the whole step replays as one graph launch); default on CPU, where
    ``max-autotune-no-cudagraphs`` measured no faster (benchmarks/sac_update.py)."""
    return "reduce-overhead" if device.type == "cuda" else "default"


def make_learning_step(
    config: Any, agent: SAC, rewarder: Rewarder, demo_feat: Tensor, demo_next: Tensor
) -> LearningStep | None:
    """The loop's compiled step for ``config.compile`` (a :class:`RunConfig`), or None (eager).

    ``off``: None. ``on``: compile; a configuration the step does not cover runs eagerly with a
    one-line note, a missing compiler or a failed compile is an error. ``auto``: compile where it
    was measured faster — runs of at least :data:`AUTO_MIN_SAC_STEPS` SAC steps that the step
    covers, on CUDA, or on CPU up to a SAC batch of :data:`AUTO_MAX_CPU_BATCH` — and otherwise
    run eagerly, with a one-line note when the compiler is missing, fails or the configuration
    is not covered.
    """
    choice = getattr(config, "compile", "off")
    if choice not in COMPILE_CHOICES:
        raise ValueError(f"compile={choice!r}; valid: {', '.join(COMPILE_CHOICES)}")
    if choice == "off":
        return None
    sched = config.schedule
    sac_steps = sched.total_steps - max(sched.rewarder_warmup_steps, config.sac.batch_size)
    if choice == "auto" and sac_steps < AUTO_MIN_SAC_STEPS:
        return None  # compiling would cost more than it saves
    if (
        choice == "auto"
        and agent.device.type == "cpu"
        and config.sac.batch_size > AUTO_MAX_CPU_BATCH
    ):
        return None  # matmul-bound there: the compiled loop measured no faster (0.99-1.01x)
    sampling = rewarder.rewards_at_sampling_time
    counts = {"sac.updates_per_step": config.sac.updates_per_step}
    if sampling:
        counts["rewarder.updates_per_step"] = config.rewarder.updates_per_step
        if getattr(rewarder, "g_inv", None) is not None:
            counts["prior.inverse_updates_per_step"] = config.prior.inverse_updates_per_step
    reason = unsupported_reason(agent, rewarder if sampling else None, counts)
    if not reason:
        reason = compiler_missing()
        if reason and choice == "on":
            raise RuntimeError(f"compile: on, but {reason}")
    if reason:
        print(f"coil: compile: {choice}: eager learning step ({reason})", file=sys.stderr)
        return None
    rewarder_batch = rewarder.config.batch_size
    return LearningStep(
        agent,
        rewarder if sampling else None,
        demo_feat,
        demo_next,
        config.sac.batch_size,
        rewarder_batch,
        mode=default_mode(agent.device),
        fallback=choice == "auto",
    )
