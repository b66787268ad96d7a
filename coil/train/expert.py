"""Expert demonstrators: SAC on a body's running reward, then deterministic recordings.

The cheetah tasks imitate a demonstrator of another body; its demonstrations come from an expert
trained here with the usual HalfCheetah reward at the body's default morphology. Any robot a body
file describes (``walker.toml``) trains and records the same way, on its body file's task reward,
at its default morphology or at a body ξ of its own (``coil expert train --body walker.toml
--morphology thigh_right=0.6``): demonstrations on any body, no Python.

Why this shape: expert training is coil's one plain-SAC trainer (there is no other).
:class:`ExpertTraining` runs episodes of the package's one rollout
(:func:`~coil.envs.rollout.rollout`), uniform random actions for ``start_steps`` steps and one
SAC update per step after them, and writes its run the way the co-imitation loop writes its own:
through the same callbacks (:class:`~coil.train.callbacks.RunFiles` for ``episodes.csv`` and
TensorBoard, :class:`~coil.train.callbacks.Checkpoints`,
:class:`~coil.train.callbacks.ProgressBar`), which see it as a
:class:`~coil.train.callbacks.Loop`, every file written atomically (:mod:`coil.io`) under the
run directory's lock. It is a loop of its own rather than
:class:`~coil.train.loop.CoImitation` with imitation switched off because an expert has none of
what that loop is made of (demonstrations, a rewarder, bodies to score, ξ in the policy's input)
and learns from what it leaves out (the environment's own reward); and because the shipped
experts stay reproducible: it takes the same steps, random draws and updates, in the same order,
as the trainer that made them.

A run checkpoints at episode ends (``agent.pt``, ``replay.npz``, then ``state.json`` with the
counters and the action RNG, which names only complete files), so a run resumed with
``resume=True`` continues exactly where its last checkpoint left it; the rows that a killed run
wrote after it are dropped.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import coil.version
from coil.config.device import apply_threads
from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import make
from coil.envs.rollout import rollout, unit_actions
from coil.errors import IntegrityError, one_line
from coil.io import (
    json_bytes,
    load_npz,
    load_torch,
    npz_bytes,
    read_json_object,
    torch_bytes,
    write_bytes_atomic,
)
from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC, SACConfig
from coil.robots import expert_bodies, is_body_file
from coil.runs.lock import RunLock
from coil.train.callbacks import Callbacks, Checkpoints, ProgressBar, RunFiles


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
    morphology: list[float] | None = None  # ξ the expert trains on (None: a run before coil
    # recorded it, or an environment without a body)


class ExpertTraining:
    """SAC on ``env``'s own reward (actions in [-1, 1]) in the run directory ``out``, for
    exactly ``total_steps`` steps (the episode under way at the budget ends there, as a time limit
    ends one); ``checkpoint_every`` is in episodes.

    ``body`` names the run (its files and progress bar); ``config`` defaults to
    :func:`expert_sac_config`. A resumed run keeps its checkpoint's SAC settings and seed.
    """

    def __init__(
        self,
        env: gym.Env,
        body: str,
        out: str | os.PathLike,
        total_steps: int,
        seed: int = 0,
        device: str = "cpu",
        config: SACConfig | None = None,
        start_steps: int = 10_000,
        checkpoint_every: int = 10,
        progress: bool = True,
    ) -> None:
        self.env, self.body, self.dir, self.device = env, body, Path(out), device
        self.config = config or expert_sac_config(device, seed)
        xi = getattr(env.unwrapped, "morphology", None)
        self.state = ExpertRun(
            body,
            total_steps,
            seed,
            sac=self.config.to_dict(),
            start_steps=start_steps,
            morphology=None if xi is None else xi.tolist(),
        )
        self.checkpoint_every = checkpoint_every
        bar = ProgressBar(progress, headline="return")
        self.callbacks = Callbacks([RunFiles(), Checkpoints(), bar])
        self.resumed = False
        self.obs_dim, self.act_dim = env.observation_space.shape[0], env.action_space.shape[0]

    # What the callbacks read besides the state (coil.train.callbacks.Loop).
    title = property(lambda self: f"expert {self.body}")
    total_steps = property(lambda self: self.state.total_steps)

    def episode_note(self, row: dict[str, Any]) -> str:
        return f"ret {float(row['return']):.0f} best {max(self.state.returns):.0f}"

    def rows_to_redo(self) -> dict[str, set[int]]:
        return {}  # an expert redoes nothing but the episodes after its checkpoint

    def progress_phase(self) -> tuple[str, int | None]:
        """Random actions (no update, fast) up to ``start_steps``, then SAC updates: the phase
        whose rate the progress bar's ETA is measured in, and the step it ends at."""
        st = self.state
        if st.steps < st.start_steps:
            return "random actions", st.start_steps
        return "SAC updates", None

    # ------------------------------------------------------------------ the run
    def run(self, resume: bool = False) -> ExpertRun:
        """Train (or, with ``resume``, continue the run in the directory), then write the
        policy ``expert_BODY.pt``; returns the run's counters."""
        with RunLock(self.dir, "coil expert train"):
            self._resume() if resume else self._start()
            self.resumed = resume
            self._started = time.perf_counter()
            try:
                self.callbacks.on_run_start(self)
                while self.state.steps < self.state.total_steps:
                    self._train_episode()
            finally:
                self.callbacks.on_close(self)
            policy = torch_bytes(self.agent.state_dict())
            write_bytes_atomic(self.dir / f"expert_{self.body}.pt", policy)
        return self.state

    def _start(self) -> None:
        st = self.state
        self.agent = SAC(self.obs_dim, self.act_dim, 0, self.config)
        self.replay = ReplayBuffer(st.total_steps, self.obs_dim, self.act_dim, seed=st.seed)
        self.rng = np.random.default_rng(st.seed)
        settings = {
            "body": st.body,
            "total_steps": st.total_steps,
            "seed": st.seed,
            "start_steps": st.start_steps,
            "sac": st.sac,
            "morphology": st.morphology,
            "body_file": getattr(self.env.unwrapped, "body_file", None),
            "tool_version": coil.version.__version__,
        }
        write_bytes_atomic(self.dir / "config.json", json_bytes(settings))

    def _resume(self) -> None:
        """The counters, agent, replay and action RNG of the last checkpoint; the run may go on
        to a larger ``total_steps`` than it was started with."""
        path = self.dir / "state.json"
        if not path.exists():
            raise FileNotFoundError(f"{self.dir} has no state.json to resume from")
        saved = read_json_object(path, "an expert run's state")
        try:
            rng_state = saved.pop("rng")
            run = ExpertRun(**saved)
        except (KeyError, TypeError) as exc:
            raise IntegrityError(f"{path}: not an expert run's state ({one_line(exc)})") from exc
        if run.body != self.body:
            raise ValueError(f"{self.dir} trains body {run.body!r}, not {self.body!r}")
        if run.morphology is not None and run.morphology != self.state.morphology:
            raise ValueError(
                f"{self.dir} trains {run.body} at morphology {run.morphology}, not at "
                f"{self.state.morphology}; resume with the run's --morphology"
            )
        run.total_steps = max(run.total_steps, self.state.total_steps)
        self.agent = SAC.from_state_dict(
            load_torch(self.dir / "agent.pt", self.device), self.device
        )
        self.config = self.agent.config
        self.replay = ReplayBuffer(max(run.total_steps, 1), self.obs_dim, self.act_dim)
        self.replay.load_state_dict(load_npz(self.dir / "replay.npz"))
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = rng_state
        self.state = run

    def _act(self, obs: np.ndarray) -> np.ndarray:
        """Uniform random actions for the first ``start_steps``, then the stochastic policy."""
        if self.state.steps < self.state.start_steps:
            return self.rng.uniform(-1.0, 1.0, self.act_dim)
        return self.agent.act(obs)

    def _train_episode(self) -> None:
        """One episode: store each transition, then one update from ``start_steps`` on."""
        st, agent, replay = self.state, self.agent, self.replay
        walk = rollout(self.env, self._act, 1, st.seed * 1_000_003 + st.episodes)
        prev, episode_return, length = next(walk), 0.0, 0
        for step in walk:
            if step.diverged:
                break  # drop the transition into a non-finite state and end the episode
            replay.add(prev.obs, step.action, step.obs, None, step.terminated, step.reward)
            prev = step
            episode_return += step.reward
            length += 1
            st.steps += 1
            if st.steps >= st.start_steps:
                agent.update(replay.sample(self.config.batch_size, device=agent.device))
            self.callbacks.on_step(self)
            if st.steps >= st.total_steps:
                break  # the budget ends the episode here, as a time limit does
        st.episodes += 1
        st.returns.append(float(episode_return))
        wall = time.perf_counter() - self._started
        row = {
            "episode": st.episodes,
            "steps": st.steps,
            "return": f"{episode_return:.2f}",
            "length": length,
            "wall_s": f"{wall:.1f}",
        }
        self.callbacks.on_episode(self, row)
        self.callbacks.on_episode_end(self)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_due(self) -> bool:
        """At every ``checkpoint_every``-th episode end and at the run's last."""
        st = self.state
        return st.episodes % self.checkpoint_every == 0 or st.steps >= st.total_steps

    def save_checkpoint(self) -> None:
        """Agent and replay, then ``state.json`` (last: it names only complete files)."""
        write_bytes_atomic(self.dir / "agent.pt", torch_bytes(self.agent.state_dict()))
        write_bytes_atomic(self.dir / "replay.npz", npz_bytes(self.replay.state_dict()))
        state = {**dataclasses.asdict(self.state), "rng": self.rng.bit_generator.state}
        write_bytes_atomic(self.dir / "state.json", json_bytes(state))
        self.callbacks.on_checkpoint(self)


def expert_env(
    body: str | os.PathLike, morphology: np.ndarray | None = None, feature_frame: str = "world"
) -> gym.Env:
    """The environment of ``body`` (an expert robot's name or a body file, ``.toml``) at
    ``morphology`` (``None``: its default), acting in [-1, 1] (SAC's range; the cheetahs' and
    the walker's own box), its features in ``feature_frame`` (:mod:`coil.markers`)."""
    if not is_body_file(body) and body not in expert_bodies():
        raise ValueError(
            f"unknown expert body {os.fspath(body)!r}; expected one of {expert_bodies()} or a "
            "body file (.toml)"
        )
    options: dict[str, Any] = {} if morphology is None else {"morphology": morphology}
    if feature_frame != "world":  # the world frame: the environment's default
        options["feature_frame"] = feature_frame
    return unit_actions(make(body, **options))


def expert_name(env: gym.Env) -> str:
    """The name a run of ``env``'s expert goes by (its files ``expert_NAME.pt``): the robot's."""
    return env.unwrapped.robot.name


def train_expert(
    body: str | os.PathLike,
    out: str | os.PathLike,
    total_steps: int = 300_000,
    seed: int = 0,
    device: str = "cpu",
    resume: bool = False,
    checkpoint_every: int = 10,
    start_steps: int = 10_000,
    config: SACConfig | None = None,
    progress: bool = True,
    morphology: np.ndarray | None = None,
) -> ExpertRun:
    """Train SAC on ``body``'s running reward (an expert robot or a body file) at its default
    morphology or at ``morphology`` (the policy: ``OUT/expert_ROBOT.pt``); returns the run's
    counters. See :class:`ExpertTraining`. ``config.num_threads``, where set, is applied here
    (an entry point), not by the agent."""
    apply_threads(config.num_threads if config is not None else None)
    env = expert_env(body, morphology)
    training = ExpertTraining(
        env,
        expert_name(env),
        out,
        total_steps,
        seed,
        device,
        config,
        start_steps,
        checkpoint_every,
        progress,
    )
    return training.run(resume)


def record_expert(
    body: str | os.PathLike,
    policy_path: str | os.PathLike,
    *,
    episodes: int = 10,
    seed: int = 0,
    device: str = "cpu",
    progress: bool = True,
    morphology: np.ndarray | None = None,
    feature_frame: str = "world",
) -> Demonstrations:
    """Roll the expert out deterministically on ``body`` (an expert robot or a body file) at its
    default morphology or at ``morphology``, its features in ``feature_frame``; the provenance
    names the robot and its body."""
    env = expert_env(body, morphology, feature_frame)
    agent = SAC.load(policy_path, device=device)
    if (
        agent.obs_dim != env.observation_space.shape[0]
        or agent.act_dim != env.action_space.shape[0]
    ):
        raise ValueError(
            f"{policy_path} is a policy for obs_dim={agent.obs_dim}, act_dim={agent.act_dim}; "
            f"{expert_name(env)} has obs_dim={env.observation_space.shape[0]}, "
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
