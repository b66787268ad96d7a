"""Expert demonstrators: SAC on a body's running reward, then deterministic recordings.

The cheetah tasks imitate a demonstrator of another body; its demonstrations come from an expert
trained here with the usual HalfCheetah reward at the body's default morphology.

Training runs in episodes and checkpoints at episode ends (agent, replay, counters, RNG), so an
interrupted run resumed with ``resume=True`` loses at most the episodes since the last checkpoint.
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import make
from coil.envs.rollout import rollout, unit_actions
from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC, SACConfig
from coil.robots import expert_bodies
from coil.version import __version__


def expert_sac_config(device: str = "cpu", seed: int = 0) -> SACConfig:
    """Settings for the demonstrators: the common HalfCheetah SAC recipe, not the paper's
    imitation settings (γ 0.99, batch 256, 2 × 256 units), which learn a running gait fastest."""
    return SACConfig(
        batch_size=256,
        gamma=0.99,
        hidden_sizes=(256, 256),
        lr=3e-4,
        critic_weight_decay=0.0,
        device=device,
        seed=seed,
    )


@dataclass
class ExpertRun:
    """Counters of an expert training run (``state.json`` in its directory)."""

    body: str
    total_steps: int
    seed: int = 0
    steps: int = 0
    episodes: int = 0
    returns: list[float] = field(default_factory=list)
    sac: dict = field(default_factory=dict)
    start_steps: int = 10_000


def _env_for(body: str) -> gym.Env:
    """The body's environment, acting in [-1, 1] (SAC's range; the cheetahs' own box)."""
    if body not in expert_bodies():
        raise ValueError(f"unknown expert body {body!r}; expected one of {expert_bodies()}")
    return unit_actions(make(body))


def _atomic_json(path: Path, payload: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    os.replace(tmp, path)


def _checkpoint(
    out: Path, run: ExpertRun, agent: SAC, buffer: ReplayBuffer, rng: np.random.Generator
) -> None:
    """Write agent, replay and counters; ``state.json`` last, so it only names complete files."""
    agent.save(out / "agent.tmp.pt")
    os.replace(out / "agent.tmp.pt", out / "agent.pt")
    buffer.save(str(out / "replay.tmp.npz"))
    os.replace(out / "replay.tmp.npz", out / "replay.npz")
    _atomic_json(out / "state.json", {**run.__dict__, "rng": rng.bit_generator.state})


def train_expert(
    body: str,
    out: str | os.PathLike,
    total_steps: int = 300_000,
    seed: int = 0,
    device: str = "cpu",
    resume: bool = False,
    checkpoint_every: int = 10,
    start_steps: int = 10_000,
    config: SACConfig | None = None,
    progress: bool = True,
) -> ExpertRun:
    """Train SAC on ``body``'s running reward; returns the run's counters.

    ``checkpoint_every`` is in episodes. With ``resume`` the run continues from ``out``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = _env_for(body)
    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    state_path = out / "state.json"
    if resume:
        if not state_path.exists():
            raise FileNotFoundError(f"{out} has no state.json to resume from")
        saved = json.loads(state_path.read_text())
        rng_state = saved.pop("rng")
        run = ExpertRun(**saved)
        if run.body != body:
            raise ValueError(f"{out} trains body {run.body!r}, not {body!r}")
        run.total_steps = max(run.total_steps, total_steps)
        agent = SAC.load(out / "agent.pt", device=device)
        config = agent.config
        buffer = ReplayBuffer(max(run.total_steps, 1), obs_dim, act_dim, seed=seed)
        buffer.load(str(out / "replay.npz"))
        rng = np.random.default_rng()
        rng.bit_generator.state = rng_state
    else:
        config = config or expert_sac_config(device, seed)
        agent = SAC(obs_dim, act_dim, 0, config)
        buffer = ReplayBuffer(total_steps, obs_dim, act_dim, seed=seed)
        rng = np.random.default_rng(seed)
        run = ExpertRun(body, total_steps, seed, sac=config.to_dict(), start_steps=start_steps)
        _atomic_json(
            out / "config.json",
            {
                "body": body,
                "total_steps": total_steps,
                "seed": seed,
                "start_steps": start_steps,
                "sac": config.to_dict(),
                "tool_version": __version__,
            },
        )
    log_path = out / "episodes.csv"
    new_log = not log_path.exists() or not resume
    log = log_path.open("w" if new_log else "a", newline="")
    writer = csv.writer(log)
    if new_log:
        writer.writerow(["episode", "steps", "return", "length", "wall_s"])
    bar = tqdm(
        total=run.total_steps,
        initial=run.steps,
        desc=f"expert {body}",
        unit="step",
        disable=not progress,
        smoothing=0.05,
    )
    started = time.perf_counter()

    def act(obs: np.ndarray) -> np.ndarray:
        """Uniform random actions for the first ``start_steps``, then the stochastic policy."""
        if run.steps < run.start_steps:
            return rng.uniform(-1.0, 1.0, act_dim)
        return agent.act(obs)

    try:
        while run.steps < run.total_steps:
            walk = rollout(env, act, 1, seed * 1_000_003 + run.episodes)
            prev, episode_return, length = next(walk), 0.0, 0
            for step in walk:
                if step.diverged:
                    break  # drop the transition into a non-finite state and end the episode
                buffer.add(prev.obs, step.action, step.obs, None, step.terminated, step.reward)
                prev = step
                episode_return += step.reward
                length += 1
                run.steps += 1
                if run.steps >= run.start_steps:
                    agent.update(buffer.sample(config.batch_size, device=agent.device))
            run.episodes += 1
            run.returns.append(float(episode_return))
            writer.writerow(
                [
                    run.episodes,
                    run.steps,
                    f"{episode_return:.2f}",
                    length,
                    f"{time.perf_counter() - started:.1f}",
                ]
            )
            log.flush()
            bar.update(length)
            bar.set_postfix(ret=f"{episode_return:.0f}", best=f"{max(run.returns):.0f}")
            if run.episodes % checkpoint_every == 0 or run.steps >= run.total_steps:
                _checkpoint(out, run, agent, buffer, rng)
    finally:
        bar.close()
        log.close()
    agent.save(out / f"expert_{body}.pt")
    return run


def record_expert(
    body: str,
    policy_path: str | os.PathLike,
    episodes: int = 10,
    seed: int = 0,
    device: str = "cpu",
    progress: bool = True,
) -> Demonstrations:
    """Roll the expert out deterministically at its body's default morphology."""
    env = _env_for(body)
    agent = SAC.load(policy_path, device=device)
    if (
        agent.obs_dim != env.observation_space.shape[0]
        or agent.act_dim != env.action_space.shape[0]
    ):
        raise ValueError(
            f"{policy_path} is a policy for obs_dim={agent.obs_dim}, act_dim={agent.act_dim}; "
            f"{body} has obs_dim={env.observation_space.shape[0]}, "
            f"act_dim={env.action_space.shape[0]}"
        )

    def policy(obs: np.ndarray) -> np.ndarray:
        return agent.act(obs, deterministic=True)

    return record(
        env,
        policy,
        episodes,
        seed=seed,
        source="sac-expert",
        extra={"policy_file": os.path.basename(os.fspath(policy_path))},
        progress=progress,
    )
