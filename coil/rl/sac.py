"""Soft Actor-Critic (Haarnoja et al. 2018) with automatic entropy tuning, conditioned on ξ.

Actor and critics see ``[obs, ξ]`` (plus an absorbing-state flag when ``config.absorbing``), so one
agent can act for every morphology the co-imitation loop tries.

One update computes the critic, actor and temperature losses from the same parameters and runs a
single backward pass (the simultaneous update of the original softlearning code). The actor loss
evaluates the critics through *detached* weights, so its gradient reaches the actions but never
the critics, and no critic weight-gradients are computed for it. The returned statistics stay
tensors until read (:class:`UpdateInfo`), so an update costs no host-device synchronisation.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

import numpy as np
import torch
from torch import Tensor

from coil.rl.networks import EnsembleMLP, SquashedGaussianActor

Batch = Mapping[str, Tensor]
ActorExtraLoss = Callable[[Batch, Tensor], Tensor]

CHECKPOINT_FORMAT = "coil.rl.SAC"
CHECKPOINT_VERSION = 1


@dataclass
class SACConfig:
    """SAC hyper-parameters; defaults are the paper's appendix table (shared by all tasks).

    Attributes:
        batch_size: transitions per update (paper: 1024); used by the training loop.
        gamma: discount factor (paper: 0.97).
        hidden_sizes: hidden widths of every MLP (paper: 3 × 200, ReLU).
        lr: Adam learning rate of actor, critics and temperature (paper: 3e-4).
        tau: Polyak coefficient of the target critics (paper: 0.005).
        critic_weight_decay: L2 penalty on the critics via Adam's ``weight_decay`` (paper: 1e-5).
        updates_per_step: gradient updates per environment step (paper: 1).
        target_entropy: entropy the temperature tunes toward; ``None`` means ``-act_dim``.
        init_alpha: initial temperature α (``log α`` is the learned parameter).
        learn_alpha: automatic entropy tuning (paper: on); off keeps α fixed at ``init_alpha``.
        absorbing: append a DAC absorbing-state flag to the actor and critic inputs.
        n_critics: size of the critic ensemble; the target is its minimum (2 = clipped double Q).
        hidden_dtype: ``"float32"`` (default, the paper's setting) or ``"bfloat16"``: run the
            hidden layers in bfloat16 (output layers, weights, optimiser stay float32). About
            2x faster at batch 1024 on CPUs with AMX/AVX512-BF16 and on GPUs; an opt-in
            speed/precision trade.
        seed: seed of the agent's own random generator (action noise); ``None`` draws one.
        num_threads: torch threads for the process that trains the agent, applied by the entry
            point that runs it (:func:`coil.config.device.apply_threads`), not by ``SAC``.
        device: torch device for every tensor of the agent.
    """

    batch_size: int = 1024
    gamma: float = 0.97
    hidden_sizes: tuple[int, ...] = (200, 200, 200)
    lr: float = 3e-4
    tau: float = 0.005
    critic_weight_decay: float = 1e-5
    updates_per_step: int = 1
    target_entropy: float | None = None
    init_alpha: float = 1.0
    learn_alpha: bool = True
    absorbing: bool = False
    n_critics: int = 2
    hidden_dtype: str = "float32"
    seed: int | None = 0
    num_threads: int | None = None
    device: str = "cpu"

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists, not tuples) that ``torch.load(weights_only=True)`` accepts."""
        d = dataclasses.asdict(self)
        d["hidden_sizes"] = list(self.hidden_sizes)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SACConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: v for k, v in d.items() if k in known}
        if "hidden_sizes" in kwargs:
            kwargs["hidden_sizes"] = tuple(int(h) for h in kwargs["hidden_sizes"])
        return cls(**kwargs)


class UpdateInfo(Mapping[str, float]):
    """Statistics of one update, held as tensors and converted to floats on first access.

    Reading any key moves all values to the host in one transfer; never reading them costs
    nothing, which keeps a CUDA update free of synchronisation. Use ``dict(info)`` for logging.
    """

    def __init__(self, tensors: dict[str, Tensor]) -> None:
        self._tensors = tensors
        self._floats: dict[str, float] | None = None

    def _resolve(self) -> dict[str, float]:
        if self._floats is None:
            keys = list(self._tensors)
            values = torch.stack([self._tensors[k].detach().float() for k in keys]).tolist()
            self._floats = dict(zip(keys, values, strict=True))
        return self._floats

    def __getitem__(self, key: str) -> float:
        return self._resolve()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._tensors)

    def __len__(self) -> int:
        return len(self._tensors)

    def __repr__(self) -> str:
        return f"UpdateInfo({self._resolve()!r})"


@dataclass
class _Shapes:
    obs_dim: int
    act_dim: int
    morph_dim: int
    absorbing: bool
    hidden_sizes: list[int] = field(default_factory=list)
    n_critics: int = 2

    def describe(self) -> str:
        return (
            f"obs_dim={self.obs_dim}, act_dim={self.act_dim}, morph_dim={self.morph_dim}, "
            f"absorbing={self.absorbing}, hidden_sizes={self.hidden_sizes}, "
            f"n_critics={self.n_critics}"
        )


class SAC:
    """A SAC agent over ``[obs, ξ]``; actions are in [-1, 1] (rescale to the env's bounds)."""

    def __init__(
        self, obs_dim: int, act_dim: int, morph_dim: int = 0, config: SACConfig | None = None
    ) -> None:
        self.config = config = config if config is not None else SACConfig()
        if min(obs_dim, act_dim) < 1 or morph_dim < 0:
            raise ValueError(
                f"need obs_dim >= 1, act_dim >= 1, morph_dim >= 0; got obs_dim={obs_dim}, "
                f"act_dim={act_dim}, morph_dim={morph_dim}"
            )
        self.obs_dim, self.act_dim, self.morph_dim = int(obs_dim), int(act_dim), int(morph_dim)
        self.device = torch.device(config.device)
        self.in_dim = self.obs_dim + self.morph_dim + int(config.absorbing)
        hidden = list(config.hidden_sizes)
        if config.hidden_dtype not in ("float32", "bfloat16"):
            raise ValueError(
                f"hidden_dtype must be 'float32' or 'bfloat16', not {config.hidden_dtype!r}"
            )
        low = torch.bfloat16 if config.hidden_dtype == "bfloat16" else None
        self.target_entropy = (
            float(-act_dim) if config.target_entropy is None else float(config.target_entropy)
        )

        seed = _fresh_seed() if config.seed is None else int(config.seed)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        # Initialise weights from the agent's seed without touching the global RNG stream.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actor = SquashedGaussianActor(self.in_dim, act_dim, hidden, low)
            self.actor = self.actor.to(self.device)
            self.critic = EnsembleMLP(self.in_dim + act_dim, hidden, 1, config.n_critics, low)
            self.critic = self.critic.to(self.device)
        self.critic_target = copy.deepcopy(self.critic)
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor(
            float(np.log(config.init_alpha)), device=self.device, requires_grad=True
        )

        adam = _adam_kwargs(self.device)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=config.lr, **adam)
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=config.lr, weight_decay=config.critic_weight_decay, **adam
        )
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=config.lr, **adam)
        self.num_updates = 0

    # ------------------------------------------------------------------ acting

    def seed(self, seed: int | None) -> None:
        """Reseed the agent's generator (action noise in :meth:`act` and :meth:`update`)."""
        self.generator.manual_seed(_fresh_seed() if seed is None else int(seed))

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def act(
        self,
        obs: np.ndarray,
        xi: np.ndarray | None = None,
        deterministic: bool = False,
        absorbing: np.ndarray | float | None = None,
    ) -> np.ndarray:
        """Actions in [-1, 1] for one observation ``[obs_dim]`` or a batch ``[N, obs_dim]``.

        ``xi`` is ``[morph_dim]`` (shared by the batch) or ``[N, morph_dim]``; it may be omitted
        when ``morph_dim == 0``. Deterministic actions are ``tanh(μ)``.
        """
        x, single = self._input_from_numpy(obs, xi, absorbing)
        with torch.no_grad():
            action, _, mean = self.actor(
                x, deterministic=deterministic, with_log_prob=False, generator=self.generator
            )
        out = (mean if deterministic else action).cpu().numpy()
        return out[0] if single else out

    def q_value(
        self,
        obs: Tensor | np.ndarray,
        xi: Tensor | np.ndarray | None = None,
        absorbing: Tensor | np.ndarray | None = None,
    ) -> Tensor:
        """``min_i Q_i(s, ξ, tanh μ(s, ξ))`` for a batch, shape ``[N]``, without gradients.

        This is the value the Q-function morphology optimiser maximises over ξ.
        """
        obs_t = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        if obs_t.ndim == 1:
            obs_t = obs_t.unsqueeze(0)
        n = obs_t.shape[0]
        xi_t = self._xi_tensor(xi, n)
        flag = None
        if self.config.absorbing:
            flag = (
                torch.zeros(n, device=self.device)
                if absorbing is None
                else torch.as_tensor(absorbing, dtype=torch.float32, device=self.device)
            )
        x = self._input(obs_t, xi_t, flag)
        with torch.no_grad():
            _, _, mean = self.actor(x, deterministic=True, with_log_prob=False)
            if flag is not None:
                mean = mean * (1.0 - flag.reshape(-1, 1))
            q = self.critic(torch.cat([x, mean], dim=-1))
        return q.squeeze(-1).min(dim=0).values

    # ------------------------------------------------------------------ learning

    def update(self, batch: Batch, actor_extra_loss: ActorExtraLoss | None = None) -> UpdateInfo:
        """One gradient step on a batch of ``obs, xi, action, reward, next_obs, done`` tensors.

        ``done`` is 1 only for *terminal* transitions (never for time-limit truncation). With
        ``config.absorbing`` the batch may carry ``absorbing`` / ``next_absorbing`` flags (zeros
        if absent). ``actor_extra_loss(batch, mean_action)`` is added to the actor loss, e.g.
        SAIL's policy prior on the tanh-mean action.
        """
        self._check_batch(batch)
        x, next_x, flag, next_flag = self._batch_inputs(batch)
        alpha = self.log_alpha.detach().exp()
        target_q = self._soft_target(batch, next_x, next_flag, alpha)

        q = self.critic(torch.cat([x, batch["action"]], dim=-1)).squeeze(-1)  # [n_critics, n]
        critic_loss = (q - target_q).square().mean(dim=1).sum()
        actor_loss, log_prob, keep, extra = self._actor_loss(
            batch, x, flag, alpha, actor_extra_loss
        )
        loss = critic_loss + actor_loss
        alpha_loss = None
        if self.config.learn_alpha:
            alpha_loss = -_masked_mean(
                self.log_alpha * (log_prob.detach() + self.target_entropy), keep
            )
            loss = loss + alpha_loss
        self._step(loss)

        stats = {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha": alpha,
            "entropy": -log_prob.detach().mean(),
            "q_mean": q.detach().mean(),
        }
        if alpha_loss is not None:
            stats["alpha_loss"] = alpha_loss.detach()
        if extra is not None:
            stats["actor_extra_loss"] = extra.detach()
        return UpdateInfo(stats)

    def _batch_inputs(self, batch: Batch) -> tuple[Tensor, Tensor, Tensor | None, Tensor | None]:
        """Inputs ``[obs, ξ(, absorbing)]`` of s and s', and the absorbing flags of both."""
        obs, next_obs = batch["obs"], batch["next_obs"]
        n = obs.shape[0]
        xi = batch["xi"] if self.morph_dim else obs.new_zeros(n, 0)
        flag = next_flag = None
        if self.config.absorbing:
            zeros = obs.new_zeros(n)
            flag = batch.get("absorbing", zeros)
            next_flag = batch.get("next_absorbing", zeros)
        return self._input(obs, xi, flag), self._input(next_obs, xi, next_flag), flag, next_flag

    def _soft_target(
        self, batch: Batch, next_x: Tensor, next_flag: Tensor | None, alpha: Tensor
    ) -> Tensor:
        """``r + γ (1 − done) (min Q_target(s', a') − α log π(a'|s'))``, without gradients."""
        n = next_x.shape[0]
        reward = batch["reward"].reshape(n)
        not_done = 1.0 - batch["done"].reshape(n).to(batch["obs"].dtype)
        with torch.no_grad():
            next_action, next_log_prob, _ = self.actor(next_x, generator=self.generator)
            if next_flag is not None:  # no choice in s_abs: the null action, no entropy bonus
                next_action = next_action * (1.0 - next_flag).unsqueeze(-1)
                next_log_prob = next_log_prob * (1.0 - next_flag)
            next_q = self.critic_target(torch.cat([next_x, next_action], dim=-1)).squeeze(-1)
            soft_next_v = next_q.min(dim=0).values - alpha * next_log_prob
            return reward + self.config.gamma * not_done * soft_next_v

    def _actor_loss(
        self,
        batch: Batch,
        x: Tensor,
        flag: Tensor | None,
        alpha: Tensor,
        actor_extra_loss: ActorExtraLoss | None,
    ) -> tuple[Tensor, Tensor, Tensor | None, Tensor | None]:
        """``α log π(a|s) − min Q(s, a)`` through detached critic weights (plus the extra loss);
        returns it, ``log π``, the mask of non-absorbing rows and the extra term."""
        pi_action, log_prob, mean_action = self.actor(x, generator=self.generator)
        assert log_prob is not None
        keep = None if flag is None else 1.0 - flag  # the actor learns nothing in s_abs
        q_pi = self.critic(
            torch.cat([x, pi_action if keep is None else pi_action * keep.unsqueeze(-1)], dim=-1),
            params=self.critic.flat_params(detach=True),
        )
        q_pi = q_pi.squeeze(-1).min(dim=0).values
        actor_loss = _masked_mean(alpha * log_prob - q_pi, keep)
        extra = None
        if actor_extra_loss is not None:
            extra = actor_extra_loss(batch, mean_action)
            actor_loss = actor_loss + extra
        return actor_loss, log_prob, keep, extra

    def _step(self, loss: Tensor) -> None:
        """One backward pass, then the critics', the actor's and the temperature's Adam steps
        and the target update."""
        self.actor_optimizer.zero_grad(set_to_none=True)
        self.critic_optimizer.zero_grad(set_to_none=True)
        self.alpha_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()
        self.actor_optimizer.step()
        if self.config.learn_alpha:
            self.alpha_optimizer.step()
        self._soft_update_targets()
        self.num_updates += 1

    def fit_mean(
        self,
        obs: Tensor,
        xi: Tensor,
        targets: Tensor,
        epochs: int,
        batch_size: int = 1024,
        absorbing: Tensor | None = None,
    ) -> list[float]:
        """Pull the policy's mean action ``tanh μ(s, ξ)`` toward ``targets`` by mean squared error.

        SAIL's pre-training (authors: 300 epochs at batch 1024 toward the prior's actions) so that
        the loop starts from a policy that already follows the prior. Uses the actor's own Adam;
        returns the mean loss of each epoch.
        """
        n = len(obs)
        if not (len(xi) == len(targets) == n):
            raise ValueError(
                f"obs, xi and targets need one row each; got {n}, {len(xi)}, {len(targets)}"
            )
        flag = obs.new_zeros(n) if self.config.absorbing and absorbing is None else absorbing
        x = self._input(obs, xi if self.morph_dim else obs.new_zeros(n, 0), flag)
        history = []
        for _ in range(epochs):
            perm = torch.randperm(n, generator=self.generator, device=self.device)
            total = torch.zeros((), device=self.device)
            for start in range(0, n, batch_size):
                idx = perm[start : start + batch_size]
                _, _, mean = self.actor(x[idx], deterministic=True, with_log_prob=False)
                loss = (mean - targets[idx]).square().mean()
                self.actor_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.actor_optimizer.step()
                total = total + loss.detach() * len(idx)
            history.append(total / n)
        return torch.stack(history).tolist() if history else []

    def _check_batch(self, batch: Batch) -> None:
        widths = {"obs": self.obs_dim, "next_obs": self.obs_dim, "action": self.act_dim}
        if self.morph_dim:
            widths["xi"] = self.morph_dim
        for key, width in widths.items():
            if key not in batch:
                raise ValueError(f"batch has no {key!r}; keys: {sorted(batch)}")
            shape = tuple(batch[key].shape)
            if len(shape) != 2 or shape[1] != width:
                raise ValueError(f"batch[{key!r}] has shape {shape}, expected (N, {width})")

    def _soft_update_targets(self) -> None:
        with torch.no_grad():
            torch._foreach_lerp_(
                list(self.critic_target.parameters()),
                list(self.critic.parameters()),
                self.config.tau,
            )

    # ------------------------------------------------------------------ checkpoints

    def _shapes(self) -> _Shapes:
        return _Shapes(
            self.obs_dim,
            self.act_dim,
            self.morph_dim,
            bool(self.config.absorbing),
            list(self.config.hidden_sizes),
            int(self.config.n_critics),
        )

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: networks, targets, optimisers, log α, RNG, shapes."""
        return {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "shapes": dataclasses.asdict(self._shapes()),
            "config": self.config.to_dict(),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "generator_state": self.generator.get_state(),
            "generator_device": self.device.type,
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output; refuses a checkpoint for other shapes."""
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"not a SAC checkpoint (format={state.get('format')!r})")
        theirs = _Shapes(**state["shapes"])
        mine = self._shapes()
        if theirs != mine:
            raise ValueError(
                f"checkpoint has {theirs.describe()}; this agent expects {mine.describe()}"
            )
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        # Generator states are device-specific; a CPU<->CUDA move keeps the fresh seed instead.
        if state.get("generator_device") == self.device.type:
            self.generator.set_state(state["generator_state"].cpu())
        self.num_updates = int(state.get("num_updates", 0))

    def save(self, path: str | PathLike[str]) -> None:
        """Write a checkpoint readable by ``torch.load(..., weights_only=True)``."""
        torch.save(self.state_dict(), path)

    @classmethod
    def load(cls, path: str | PathLike[str], device: str | None = None) -> SAC:
        """Build an agent from a checkpoint, optionally on another device."""
        state = torch.load(path, map_location=device or "cpu", weights_only=True)
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path} is not a SAC checkpoint")
        return cls.from_state_dict(state, device)

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any], device: str | None = None) -> SAC:
        """Build an agent from :meth:`state_dict` output (its config, shapes and weights),
        optionally on another device."""
        config = SACConfig.from_dict(state["config"])
        if device is not None:
            config.device = device
        shapes = state["shapes"]
        agent = cls(shapes["obs_dim"], shapes["act_dim"], shapes["morph_dim"], config)
        agent.load_state_dict(state)
        return agent

    # ------------------------------------------------------------------ input handling

    def _input(self, obs: Tensor, xi: Tensor, flag: Tensor | None) -> Tensor:
        parts = [obs, xi]
        if flag is not None:
            parts.append(flag.reshape(-1, 1).to(obs.dtype))
        return torch.cat(parts, dim=-1)

    def _xi_tensor(self, xi: Tensor | np.ndarray | None, n: int) -> Tensor:
        if xi is None:
            if self.morph_dim:
                raise ValueError(f"xi is required: this agent has morph_dim={self.morph_dim}")
            return torch.zeros(n, 0, device=self.device)
        xi_t = torch.as_tensor(xi, dtype=torch.float32, device=self.device)
        if xi_t.ndim == 1:
            xi_t = xi_t.unsqueeze(0)
        if xi_t.ndim != 2 or xi_t.shape[-1] != self.morph_dim:
            raise ValueError(
                f"xi has shape {tuple(xi_t.shape)}; expected ({self.morph_dim},) or "
                f"(N, {self.morph_dim}) for morph_dim={self.morph_dim}"
            )
        if xi_t.shape[0] == 1 and n != 1:
            xi_t = xi_t.expand(n, -1)
        elif xi_t.shape[0] != n:
            raise ValueError(f"xi has {xi_t.shape[0]} rows but obs has {n}")
        return xi_t

    def _input_from_numpy(
        self, obs: np.ndarray, xi: np.ndarray | None, absorbing: np.ndarray | float | None
    ) -> tuple[Tensor, bool]:
        obs_a = np.asarray(obs, dtype=np.float32)
        single = obs_a.ndim == 1
        if obs_a.ndim not in (1, 2) or obs_a.shape[-1] != self.obs_dim:
            raise ValueError(
                f"obs has shape {obs_a.shape}; expected ({self.obs_dim},) or "
                f"(N, {self.obs_dim}) for obs_dim={self.obs_dim}"
            )
        obs_t = torch.from_numpy(np.atleast_2d(obs_a)).to(self.device)
        n = obs_t.shape[0]
        xi_t = self._xi_tensor(None if xi is None else np.asarray(xi, dtype=np.float32), n)
        flag = None
        if self.config.absorbing:
            flag_a = np.zeros(n, np.float32) if absorbing is None else absorbing
            flag = torch.as_tensor(np.broadcast_to(flag_a, (n,)).copy(), device=self.device)
        return self._input(obs_t, xi_t, flag), single


def _masked_mean(values: Tensor, keep: Tensor | None) -> Tensor:
    """Mean of ``values`` over the rows ``keep`` marks (all rows when ``keep`` is None)."""
    if keep is None:
        return values.mean()
    return (values * keep).sum() / keep.sum().clamp(min=1.0)


def _adam_kwargs(device: torch.device) -> dict[str, Any]:
    """Fused Adam where this torch build has it for the device, else the foreach kernels."""
    probe = torch.zeros(1, device=device, requires_grad=True)
    try:
        torch.optim.Adam([probe], fused=True)
    except (RuntimeError, ValueError):
        return {"foreach": True}
    return {"fused": True}


def _fresh_seed() -> int:
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] >> 2)
