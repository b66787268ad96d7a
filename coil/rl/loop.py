"""A plain SAC training loop for any Gymnasium environment, built from reusable pieces.

The co-imitation loop drives the same two pieces with its own schedule:
:func:`env_step` (act, step the environment, store the transition) and :func:`sac_update`
(sample a batch, rescore it, take one gradient step). :func:`train_sac` is just those two in a loop.

Conventions: the agent acts in [-1, 1]^act_dim and :func:`to_env_action` rescales to the action
space's box; the replay stores the agent's [-1, 1] action. ``terminated`` is stored as ``done``
(no bootstrap); ``truncated`` only ends the episode (the critic bootstraps through it).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from coil.envs.rollout import rescale_action
from coil.rl.replay import ReplayBuffer, RewardFn
from coil.rl.sac import SAC, ActorExtraLoss, UpdateInfo

XiFn = Callable[[gym.Env], np.ndarray]
FeatureFn = Callable[[np.ndarray, dict[str, Any]], np.ndarray]


@dataclass
class EpisodeState:
    """What the loop carries between steps of one episode."""

    obs: np.ndarray
    feat: np.ndarray
    xi: np.ndarray
    episode_return: float = 0.0
    episode_length: int = 0


@dataclass
class EpisodeEnd:
    """Passed to the callback when an episode finishes."""

    index: int
    episode_return: float
    length: int
    terminated: bool
    truncated: bool
    total_steps: int
    xi: np.ndarray
    last_update: UpdateInfo | None = None


@dataclass
class TrainStats:
    """Summary of a :func:`train_sac` run."""

    steps: int = 0
    updates: int = 0
    episodes: int = 0
    episode_returns: list[float] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)
    last_update: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_time_s if self.wall_time_s > 0 else 0.0

    def mean_return(self, last: int = 10) -> float:
        """Mean return of the last ``last`` finished episodes (nan if none finished)."""
        tail = self.episode_returns[-last:]
        return float(np.mean(tail)) if tail else float("nan")


def default_xi(env: gym.Env) -> np.ndarray:
    """``env.unwrapped.morphology`` as float32, or an empty vector if the env has none."""
    xi = getattr(env.unwrapped, "morphology", None)
    return np.zeros(0, np.float32) if xi is None else np.asarray(xi, dtype=np.float32).ravel()


def default_features(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """``info["features"]`` as float32, or an empty vector if the env provides none."""
    feat = info.get("features")
    return np.zeros(0, np.float32) if feat is None else np.asarray(feat, np.float32).ravel()


def to_env_action(action: np.ndarray, space: gym.spaces.Box) -> np.ndarray:
    """Map an action in [-1, 1] onto the box ``[space.low, space.high]`` (in its dtype)."""
    return rescale_action(action, space.low, space.high).astype(space.dtype)


def reset_episode(
    env: gym.Env,
    seed: int | None = None,
    xi_fn: XiFn | None = None,
    feature_fn: FeatureFn | None = None,
) -> EpisodeState:
    """Reset the env and read ξ (after the reset, so a new body is picked up) and φ(s₀)."""
    obs, info = env.reset(seed=seed)
    xi = (xi_fn or default_xi)(env)
    feat = (feature_fn or default_features)(obs, info)
    return EpisodeState(np.asarray(obs, np.float32), feat, np.asarray(xi, np.float32))


def env_step(
    env: gym.Env,
    agent: SAC,
    buffer: ReplayBuffer,
    state: EpisodeState,
    rng: np.random.Generator,
    random_action: bool = False,
    feature_fn: FeatureFn | None = None,
) -> tuple[EpisodeState, bool, bool]:
    """Take one step with the policy (or a uniform random action) and store the transition.

    Returns ``(state, terminated, truncated)``; the state is updated in place. The caller resets
    the env when either flag is set.
    """
    if random_action:
        action = rng.uniform(-1.0, 1.0, size=agent.act_dim).astype(np.float32)
    else:
        action = agent.act(state.obs, state.xi)
    env_action = to_env_action(action, env.action_space)
    next_obs, reward, terminated, truncated, info = env.step(env_action)
    next_obs = np.asarray(next_obs, np.float32)
    next_feat = (feature_fn or default_features)(next_obs, info)
    buffer.add(
        obs=state.obs,
        action=action,
        next_obs=next_obs,
        xi=state.xi,
        done=bool(terminated),
        env_reward=float(reward),
        feat=state.feat,
        next_feat=next_feat,
    )
    state.obs, state.feat = next_obs, next_feat
    state.episode_return += float(reward)
    state.episode_length += 1
    return state, bool(terminated), bool(truncated)


def sac_update(
    agent: SAC,
    buffer: ReplayBuffer,
    batch_size: int | None = None,
    reward_fn: RewardFn | None = None,
    actor_extra_loss: ActorExtraLoss | None = None,
) -> UpdateInfo:
    """Sample a batch (rewards rescored by ``reward_fn`` if given) and take one SAC step."""
    batch = buffer.sample(
        batch_size or agent.config.batch_size, reward_fn=reward_fn, device=agent.device
    )
    return agent.update(batch, actor_extra_loss=actor_extra_loss)


def train_sac(
    env: gym.Env,
    agent: SAC,
    buffer: ReplayBuffer,
    total_steps: int,
    start_steps: int = 10_000,
    update_after: int = 1_000,
    reward_fn: RewardFn | None = None,
    xi_fn: XiFn | None = None,
    feature_fn: FeatureFn | None = None,
    callback: Callable[[EpisodeEnd], bool | None] | None = None,
    progress: bool = True,
    rng: np.random.Generator | int | None = None,
) -> TrainStats:
    """Train ``agent`` on ``env`` for ``total_steps`` environment steps.

    Uniform random actions for the first ``start_steps`` steps, then the stochastic policy;
    ``agent.config.updates_per_step`` updates per step once the buffer holds ``update_after``
    transitions. ``callback(EpisodeEnd)`` runs after every episode; returning ``False`` stops
    training early. ``rng`` (or a seed) drives random actions and the first env reset.
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    stats = TrainStats()
    started = time.perf_counter()
    show = progress and sys.stderr.isatty()
    bar = tqdm(total=total_steps, disable=not show, unit="step", dynamic_ncols=True)
    state = reset_episode(env, int(rng.integers(2**31)), xi_fn, feature_fn)
    last_update: UpdateInfo | None = None
    try:
        for step in range(total_steps):
            state, terminated, truncated = env_step(
                env, agent, buffer, state, rng, step < start_steps, feature_fn
            )
            stats.steps += 1
            if len(buffer) >= update_after:
                for _ in range(agent.config.updates_per_step):
                    last_update = sac_update(agent, buffer, reward_fn=reward_fn)
                    stats.updates += 1
            bar.update(1)
            if not (terminated or truncated):
                continue
            stats.episodes += 1
            stats.episode_returns.append(state.episode_return)
            stats.episode_lengths.append(state.episode_length)
            if show:
                bar.set_postfix(ret=f"{state.episode_return:.1f}", refresh=False)
            end = EpisodeEnd(
                index=stats.episodes - 1,
                episode_return=state.episode_return,
                length=state.episode_length,
                terminated=terminated,
                truncated=truncated,
                total_steps=stats.steps,
                xi=state.xi,
                last_update=last_update,
            )
            if callback is not None and callback(end) is False:
                break
            state = reset_episode(env, None, xi_fn, feature_fn)
    finally:
        bar.close()
    stats.wall_time_s = time.perf_counter() - started
    if last_update is not None:
        stats.last_update = dict(last_update)
    return stats
