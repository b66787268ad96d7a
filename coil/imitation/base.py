"""The rewarder interface shared by GAIL, SAIL and PWIL, and the small pieces they all use.

A rewarder turns marker features into an imitation reward. The paper's Algorithm 1 recomputes
rewards from the *current* rewarder whenever a replay batch is sampled (the rewarder keeps
learning), so the interface separates a training step (:meth:`Rewarder.update`, one batch of
demonstration and one batch of imitator transitions) from a gradient-free scoring call
(:meth:`Rewarder.reward`) that the replay's ``reward_fn`` hook can call at sampling time.

Rewarders that cannot score a transition on its own (PWIL's reward depends on the episode so far)
set ``rewards_at_sampling_time = False``; see :mod:`coil.imitation.pwil` for their contract.

Typical loop (GAIL/SAIL)::

    rewarder = make_rewarder("sail", feat_dim, act_dim=A, xi_dim=X, device=dev)
    rewarder.set_demonstrations(demo_feat, demo_next)   # also fit_normalizer(...) if enabled
    batch = replay.sample(1024, reward_fn=rewarder.as_reward_fn())
    stats = dict(rewarder.update(e_feat, e_next, batch["feat"], batch["next_feat"]))
    stats |= rewarder.update_auxiliary(batch)           # SAIL: inverse-dynamics step
    sac.update(batch, actor_extra_loss=rewarder.actor_extra_loss())
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import numpy as np
import torch
from torch import Tensor, nn

from coil.registry import Registry
from coil.rl.sac import UpdateInfo

ArrayLike = Tensor | np.ndarray
RewardFn = Callable[[Tensor, Tensor, Mapping[str, Tensor]], Tensor]
ActorExtraLoss = Callable[[Mapping[str, Tensor], Tensor], Tensor]


@dataclass
class RewarderConfig:
    """Options every rewarder understands (paper appendix table defaults).

    - ``use_transitions``: score ``(φ(s), φ(s'))`` instead of ``φ(s')`` alone (paper: False).
    - ``normalize_features``: standardise inputs with demonstration mean/std, set by
      :meth:`Rewarder.fit_normalizer` (paper's "normalize obs": False).
    - ``reward_scale``: a constant multiplier applied to every reward.
    - ``batch_size``: the batch the training loop should feed :meth:`Rewarder.update`; the
      rewarder itself accepts any size (paper: 1024; the authors' GAIL used 64).
    - ``seed``: seeds network initialisation and the rewarder's own random draws; None = fresh.
    """

    use_transitions: bool = False
    normalize_features: bool = False
    reward_scale: float = 1.0
    batch_size: int = 1024
    seed: int | None = None

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be ≥ 1, got {self.batch_size}")


@dataclass(frozen=True)
class RewarderContext:
    """What the loop knows that a rewarder may need to build itself (:meth:`Rewarder.build`).

    ``demo_feat``/``demo_next``: the demonstration transitions ``(φ(s), φ(s'))``;
    ``vae_scaler``: the policy prior's VAE scaler, read by rewarders that have a prior.
    """

    feat_dim: int
    act_dim: int
    xi_dim: int
    demo_feat: np.ndarray
    demo_next: np.ndarray
    device: str = "cpu"
    seed: int | None = None
    vae_scaler: float = 1.0


@dataclass(frozen=True)
class PretrainContext:
    """What a rewarder that pre-trains (SAIL's policy prior) may use before the loop starts.

    ``random_transitions(steps)`` collects ``(obs, φ(s), φ(s'), ξ, a)`` float32 arrays with
    random actions (on random bodies when the method adapts the morphology); ``agent`` is the
    policy (``fit_mean`` pulls its mean toward target actions); ``settings`` the run's
    ``prior`` section; ``cache_dir`` a directory shared by runs beside this one.
    """

    demos: Any
    demo_transitions: tuple[np.ndarray, np.ndarray]
    random_transitions: Callable[[int], tuple[np.ndarray, ...]]
    agent: Any
    settings: Any
    seed: int
    absorbing: bool
    body: str
    cache_dir: str | None = None


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, dropout: float = 0.0) -> nn.Sequential:
    """A ReLU MLP with a linear output; optional dropout after every hidden activation."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.ReLU()]
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


def cuda_fused(device: torch.device | str) -> dict[str, Any]:
    """``{"fused": True}`` on CUDA (step counts on the device, so the compiled learning step can
    run as a CUDA graph), else ``{}``: CPU keeps torch's default Adam, whose results earlier
    runs and checkpoints were made with."""
    return {"fused": True} if torch.device(device).type == "cuda" else {}


def as_float_tensor(x: ArrayLike, device: torch.device | str) -> Tensor:
    """``x`` as float32 on ``device``; a no-op for tensors already there (the hot path)."""
    return torch.as_tensor(x, dtype=torch.float32, device=device)


def check_features(x: Tensor, feat_dim: int, name: str) -> None:
    """Fail early with a named message instead of an opaque matmul shape error."""
    if x.ndim != 2 or x.shape[1] != feat_dim:
        raise ValueError(f"{name} has shape {tuple(x.shape)}, expected (B, {feat_dim})")


@contextlib.contextmanager
def seeded(seed: int | None, device: torch.device | str = "cpu") -> Iterator[None]:
    """Run a block under ``seed`` without disturbing the caller's global RNG state."""
    if seed is None:
        yield
        return
    device = torch.device(device)
    cuda = [device.index or 0] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=cuda):
        torch.manual_seed(seed)
        yield


def standardizer_stats(x: Tensor, min_std: float = 1e-6) -> tuple[Tensor, Tensor]:
    """Column mean and std; constant columns get std 1 so they map to 0, not to inf."""
    mean = x.mean(0)
    std = x.std(0, correction=0) if len(x) > 1 else torch.ones_like(mean)
    std = torch.where(std < min_std, torch.ones_like(std), std)
    return mean, std


class FeatureNormalizer(nn.Module):
    """``(x − μ) / σ`` with μ, σ from demonstration features, stored as buffers."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def fit(self, x: Tensor) -> None:
        mean, std = standardizer_stats(x)
        self.mean.copy_(mean)
        self.std.copy_(std)
        self.fitted.fill_(True)

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std


#: Every rewarder class by its ``name``: a subclass that sets ``name`` registers itself (see
#: :mod:`coil.registry`), and :mod:`coil.imitation` imports each of its modules, so a new
#: rewarder is one new file there.
REWARDERS: Registry[type[Rewarder]] = Registry("rewarder")


def rewarder_names() -> tuple[str, ...]:
    return tuple(sorted(REWARDERS))


def make_rewarder(name: str, feat_dim: int, **kw: Any) -> Rewarder:
    """Build a rewarder by name.

    Keyword arguments that are fields of the rewarder's config dataclass go into the config
    (``make_rewarder("gail", 12, dropout=0.0)``); ``config=`` passes a whole config instead;
    ``device=`` and anything else (e.g. SAIL's ``act_dim``, ``xi_dim``) go to the constructor.
    """
    key = name.lower()
    if key not in REWARDERS:
        raise ValueError(f"unknown rewarder {name!r}; valid names: {', '.join(rewarder_names())}")
    cls = REWARDERS[key]
    names = {f.name for f in fields(cls.config_cls)}
    overrides = {k: kw.pop(k) for k in list(kw) if k in names}
    config = kw.pop("config", None)
    if config is None:
        config = cls.config_cls(**overrides)
    elif overrides:
        config = type(config)(**{**asdict(config), **overrides})
    return cls(feat_dim, config=config, **kw)


class Rewarder(ABC):
    """An imitation reward on marker features, trained on demonstration vs imitator batches.

    Subclasses build their networks in :meth:`_build` (called under the config's seed), train
    in :meth:`_update` and score in :meth:`_reward`; both receive *inputs*, i.e. features after
    optional normalisation and, with ``use_transitions``, ``[φ(s), φ(s')]`` concatenated.
    """

    name: ClassVar[str] = "rewarder"
    config_cls: ClassVar[type[RewarderConfig]] = RewarderConfig
    #: True: :meth:`reward` can score any sampled batch. False: the loop must store per-step
    #: rewards when the transition is collected (PWIL).
    rewards_at_sampling_time: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            REWARDERS.register(cls)

    def __init__(
        self,
        feat_dim: int,
        config: RewarderConfig | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        if feat_dim < 1:
            raise ValueError(f"feat_dim must be ≥ 1, got {feat_dim}")
        self.feat_dim = int(feat_dim)
        self.config = config if config is not None else self.config_cls()
        if not isinstance(self.config, self.config_cls):
            raise TypeError(
                f"{type(self).__name__} needs a {self.config_cls.__name__}, "
                f"got {type(self.config).__name__}"
            )
        self.device = torch.device(device)
        self.input_dim = self.feat_dim * (2 if self.config.use_transitions else 1)
        self.generator = torch.Generator(device=self.device)
        if self.config.seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(self.config.seed)
        self.normalizer = FeatureNormalizer(self.feat_dim).to(self.device)
        self._normalizer_fitted = False  # mirrors the buffer without a device sync per call
        with seeded(self.config.seed, self.device):
            self._build()

    # ----- to implement ------------------------------------------------------------------
    @abstractmethod
    def _build(self) -> None:
        """Create networks (on ``self.device``) and optimisers."""

    @abstractmethod
    def _update(self, expert_in: Tensor, agent_in: Tensor) -> Mapping[str, float]:
        """One training step on rewarder inputs."""

    @abstractmethod
    def _reward(self, inputs: Tensor) -> Tensor:
        """Unscaled reward ``(B,)`` for rewarder inputs; called under ``no_grad``."""

    def _modules(self) -> dict[str, nn.Module]:
        """Modules whose weights make up the state (the normaliser is added by the base)."""
        return {}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {}

    def _init_kwargs(self) -> dict[str, Any]:
        """Constructor arguments beyond ``feat_dim``/``config`` (for :meth:`from_state_dict`)."""
        return {}

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        del state

    # ----- built by the loop -------------------------------------------------------------
    @classmethod
    def build(cls, ctx: RewarderContext, **options: Any) -> Rewarder:
        """A rewarder for the loop: constructed from ``ctx`` and ``options`` (config fields),
        its normaliser fitted when it normalises, given the demonstrations."""
        kwargs = {"device": ctx.device, "seed": ctx.seed, **cls._context_kwargs(ctx), **options}
        rewarder = make_rewarder(cls.name, ctx.feat_dim, **kwargs)
        if rewarder.config.normalize_features:
            rewarder.fit_normalizer(ctx.demo_feat)
        rewarder.set_demonstrations(ctx.demo_feat, ctx.demo_next)
        return rewarder

    @classmethod
    def _context_kwargs(cls, ctx: RewarderContext) -> dict[str, Any]:
        """Constructor arguments a rewarder takes from the context beyond ``feat_dim``."""
        del ctx
        return {}

    def pretrain(self, ctx: PretrainContext) -> None:
        """Train what must exist before the loop starts (SAIL: its policy prior). Default: none."""
        del ctx

    def start_episode(self) -> None:
        """A training episode starts (rewarders that score an episode as a whole reset here)."""
        return None

    def step_reward(self, next_feat: ArrayLike) -> float:
        """The reward to store with a step as it is collected, for rewarders that cannot score a
        sampled batch (``rewards_at_sampling_time = False``); others store 0 and score at
        sampling time."""
        del next_feat
        return 0.0

    def batch_reward(self, batch: Mapping[str, Tensor]) -> Tensor:
        """Rewards ``(B,)`` for a replay batch: scored now from its features, or (PWIL) the
        ``step_reward`` stored with each transition."""
        return self.reward(batch["feat"], batch["next_feat"]).reshape(-1)

    # ----- public API --------------------------------------------------------------------
    def fit_normalizer(self, demo_feats: ArrayLike) -> None:
        """Set the input standardisation from demonstration features ``(N, F)``.

        Only used when ``config.normalize_features``; the statistics are the demonstrations'
        so that the same transform applies to demonstrator and imitator inputs.
        """
        x = as_float_tensor(demo_feats, self.device)
        check_features(x, self.feat_dim, "demo_feats")
        self.normalizer.fit(x)
        self._normalizer_fitted = True

    def set_demonstrations(self, demo_feat: ArrayLike, demo_next: ArrayLike) -> None:
        """Give the rewarder the whole demonstration set ``(φ(s), φ(s'))`` if it needs it.

        The default does nothing; SAIL keeps a reference subset, PWIL its transport atoms.
        """
        del demo_feat, demo_next

    def inputs(self, feat: ArrayLike | None, next_feat: ArrayLike) -> Tensor:
        """What the networks see: normalised ``φ(s')`` or ``[φ(s), φ(s')]``.

        ``feat`` is only read with ``use_transitions`` (it may be None otherwise).
        """
        nxt = as_float_tensor(next_feat, self.device)
        check_features(nxt, self.feat_dim, "next_feat")
        if not self.config.use_transitions:
            return self._normalize(nxt)
        if feat is None:
            raise ValueError("use_transitions=True needs feat = φ(s), got None")
        cur = as_float_tensor(feat, self.device)
        check_features(cur, self.feat_dim, "feat")
        return torch.cat([self._normalize(cur), self._normalize(nxt)], dim=-1)

    def update(
        self,
        expert_feat: ArrayLike,
        expert_next: ArrayLike,
        agent_feat: ArrayLike,
        agent_next: ArrayLike,
    ) -> Mapping[str, float]:
        """One training step; batches of demonstration and imitator transitions ``(B, F)``.

        The statistics are read lazily (see :meth:`_metrics`)."""
        return self._update(
            self.inputs(expert_feat, expert_next), self.inputs(agent_feat, agent_next)
        )

    def reward(self, feat: ArrayLike | None, next_feat: ArrayLike) -> Tensor:
        """Reward ``(B,)`` for transitions ``φ(s) → φ(s')``, without gradients."""
        with torch.no_grad():
            return self._reward(self.inputs(feat, next_feat)) * self.config.reward_scale

    def as_reward_fn(self) -> RewardFn:
        """The replay's ``reward_fn(feat, next_feat, batch)`` hook."""

        def reward_fn(feat: Tensor, next_feat: Tensor, batch: Mapping[str, Tensor]) -> Tensor:
            del batch
            return self.reward(feat, next_feat)

        return reward_fn

    def update_auxiliary(self, batch: Mapping[str, Tensor]) -> Mapping[str, float]:
        """Train anything that learns from the imitator's own replay batch (SAIL's g_inv)."""
        del batch
        return {}

    def actor_extra_loss(self) -> ActorExtraLoss | None:
        """A term for SAC's actor loss (SAIL's policy prior), or None."""
        return None

    # ----- state -------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Tensors and plain values only: loadable with ``torch.load(weights_only=True)``."""
        modules = {"normalizer": self.normalizer, **self._modules()}
        return {
            "name": self.name,
            "feat_dim": self.feat_dim,
            "config": asdict(self.config),
            "init_kwargs": self._init_kwargs(),
            "modules": {k: m.state_dict() for k, m in modules.items()},
            "optimizers": {k: o.state_dict() for k, o in self._optimizers().items()},
            "generator": self.generator.get_state(),
            "extra": self._extra_state(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore weights, optimiser moments, RNG and extra state written by :meth:`state_dict`."""
        if state.get("name") != self.name or state.get("feat_dim") != self.feat_dim:
            raise ValueError(
                f"state is for {state.get('name')!r} with feat_dim {state.get('feat_dim')}, "
                f"this is {self.name!r} with feat_dim {self.feat_dim}"
            )
        modules = {"normalizer": self.normalizer, **self._modules()}
        for k, m in modules.items():
            m.load_state_dict(state["modules"][k])
        for k, o in self._optimizers().items():
            o.load_state_dict(state["optimizers"][k])
        self._normalizer_fitted = bool(self.normalizer.fitted)
        self.generator.set_state(state["generator"].cpu())
        self._load_extra_state(state.get("extra", {}))

    @classmethod
    def from_state_dict(
        cls, state: Mapping[str, Any], device: torch.device | str = "cpu"
    ) -> Rewarder:
        """Rebuild a rewarder (any registered kind) from its saved config and weights."""
        target = REWARDERS[state["name"]] if cls is Rewarder else cls
        config = target.config_cls(**state["config"])
        obj = target(state["feat_dim"], config=config, device=device, **state["init_kwargs"])
        obj.load_state_dict(state)
        return obj

    # ----- helpers -----------------------------------------------------------------------
    def _normalize(self, x: Tensor) -> Tensor:
        if not self.config.normalize_features:
            return x
        if not self._normalizer_fitted:
            raise RuntimeError(
                "normalize_features=True but fit_normalizer(demo_feats) was never called"
            )
        return self.normalizer(x)

    def _metrics(self, **values: Tensor | float) -> Mapping[str, float]:
        """Scalar metrics as a lazy mapping: floats on first read, in one device transfer, so a
        step whose metrics nobody reads costs no host sync."""
        return UpdateInfo(
            {
                k: v.detach().reshape(())
                if isinstance(v, Tensor)
                else torch.tensor(float(v), device=self.device)
                for k, v in values.items()
            }
        )
