"""Algorithm 1 of the paper: co-imitation of morphology and behaviour.

Repeat: run ``N_ξ`` episodes on the current morphology ξ, one learning step per environment step
with rewards from the current rewarder computed when the batch is sampled; then score ξ by
``y(ξ)`` — the mean over those episodes of the exact Wasserstein distance between the episode's
marker positions and all demonstration frames — and ask the morphology optimiser for the next ξ.

Phases (the schedule of the authors' code; every boundary is a configuration value):

- acting: **random actions** for the first ``random_action_steps``, then the policy;
- learning: **rewarder warm-up** (the rewarder trains from the first full batch, SAC does not)
  until ``rewarder_warmup_steps``, then **imitation** (rewarder, auxiliary and SAC updates);
- bodies: **random morphologies** drawn uniformly from the bounds until
  ``morphology_warmup_steps`` (scored, they are BO's initial design), then the **optimiser**.
  Methods without adaptation keep one body throughout: the default, or the one ``morphology``
  pins.

What BO learns from: a block with an episode on **random actions**, or run before the policy had
trained at all (no prior, no SAC update yet), says nothing about the body: its y(ξ) is logged
(``morphologies.csv``, ``measured`` 0) but kept out of the optimiser's history and of the
reported body.

Probe episodes (off unless ``probe.bodies`` or the method, ``coil-probe``, turns them
on): after a block, deterministic episodes of the current policy on candidate bodies the
optimiser names, with no learning and nothing stored; their distances join the optimiser's
history as probe observations before it proposes the next body (:mod:`coil.train.probes`).

One loop serves every method: the rewarder and the optimiser come from registries and get what
they need through context objects (:class:`~coil.imitation.base.RewarderContext`,
:class:`~coil.morpho.base.OptimizerContext`); logs, checkpoints and the progress bar are
callbacks (:mod:`coil.train.callbacks`). Checkpoints are written at episode ends only
(atomically), so a resumed run continues exactly where the checkpoint left it; on CPU with a fixed
seed it produces the same metrics as an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import count
from pathlib import Path
from typing import Any

import numpy as np
import torch

import coil.version
from coil.config import RunConfig, replay_size, run_threads
from coil.config.device import apply_threads
from coil.demos.format import Demonstrations
from coil.envs.rollout import EVAL_SEED, rollout
from coil.errors import CoilError, IntegrityError, RunDirectoryError, one_line
from coil.imitation import REWARDERS, PretrainContext, RewarderContext
from coil.io import (
    json_bytes,
    load_npz,
    load_torch,
    npz_bytes,
    strict,
    torch_bytes,
    write_bytes_atomic,
)
from coil.metrics.background import BackgroundScores, EpisodeDistances
from coil.morpho import OptimizerContext, make_optimizer
from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC
from coil.runs.checkpoint import has_checkpoint, open_checkpoint, state_bytes, write_checkpoint
from coil.runs.identity import (
    check_checkpoint,
    checkpoint_record,
    config_bytes,
    new_identity,
    read_identity,
    settings_digest,
)
from coil.runs.lock import RunLock
from coil.runs.manifest import (
    RUN_NAMES,
    check_demonstrations,
    check_run_entries,
    clear_run_files,
    record_run_files,
    record_run_start,
    remove_stale_temporaries,
    start_cut_short,
)
from coil.runs.rundir import RunDir, merged_history
from coil.tasks import BODY_TASK_SEPARATOR, Method, get_method
from coil.train.callbacks import (
    Callback,
    Callbacks,
    Checkpoints,
    ProgressBar,
    RunFiles,
    SectionClock,
)
from coil.train.compiled_step import make_learning_step
from coil.train.probes import probe_round, probes_due
from coil.train.problem import Problem, deterministic

# Phases of Algorithm 1 (what :meth:`CoImitation.phases` reports).
RANDOM_ACTIONS, POLICY = "random actions", "policy"
REWARDER_WARMUP, IMITATION = "rewarder warm-up", "imitation"
RANDOM_MORPHOLOGIES, OPTIMISER, FIXED_BODY = "random morphologies", "optimiser", "fixed body"
COMMITTED = "committed body"  # the search stopped: the recommended body to the end (commit.*)


@dataclass
class LoopState:
    """Everything about the run's progress that is not a network or the replay."""

    steps: int = 0
    episodes: int = 0
    xi: list[float] = field(default_factory=list)
    # [[xi, y, measured], ...]; measured False: the block acted randomly or on an untrained
    # policy, so y is logged but not the optimiser's (entries of older checkpoints lack it)
    history: list[list] = field(default_factory=list)
    block_measures_body: bool = True  # every episode of the current block ran a trained policy
    policy_pretrained: bool = False  # the rewarder's pre-training fitted the policy (SAIL)
    block_distances: list[float] = field(default_factory=list)  # episodes on the current ξ
    initial_states: list[list[float]] = field(default_factory=list)
    diverged_episodes: int = 0
    best_eval: float | None = None
    wall_s: float = 0.0
    # wall seconds per section of the loop's clock (``act``, ``learn``, ``probe``, …) over every
    # leg of the run, resumes included (older checkpoints lack it: counted from their resume)
    section_s: dict[str, float] = field(default_factory=dict)
    # evaluations whose distances were still being computed at the checkpoint: {episode, steps,
    # xi}; a resumed run replays their episodes (same policy, same body) and scores them again
    pending_evaluations: list[dict] = field(default_factory=list)
    # probe observations in the optimiser's history (coil/train/probes.py): [[xi, y, after],
    # ...], after = blocks in ``history`` before them; empty without probes
    probes: list[list] = field(default_factory=list)
    # the body the search committed to (commit.*) and the step it did; None: still searching
    committed: list[float] | None = None
    committed_at: int | None = None


class CoImitation:
    """One run of a method on a task, in a run directory.

    ``callbacks`` come after the built-in ones (run files, checkpoints, progress bar).
    """

    def __init__(
        self,
        config: RunConfig,
        run_dir: str | os.PathLike,
        demos: Demonstrations | None = None,
        progress: bool = True,
        callbacks: Sequence[Callback] = (),
    ) -> None:
        self.config = config
        self.dir = Path(run_dir)
        self.run_dir = RunDir(run_dir)
        self.method: Method = get_method(config.method)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.problem = Problem(config, demos)
        self.env = self.problem.make_env()
        self.agent, self.replay = self._build_learner()
        demo_feat, demo_next = self.problem.demo_transitions
        self.demo_feat = torch.as_tensor(demo_feat, dtype=torch.float32, device=config.device)
        self.demo_next = torch.as_tensor(demo_next, dtype=torch.float32, device=config.device)
        self.rewarder = REWARDERS[self.method.rewarder].build(
            self._rewarder_context(demo_feat, demo_next), **config.rewarder_options()
        )
        self.optimizer = make_optimizer(
            self.method.optimizer, self.space, seed=config.seed, **config.optimizer_options()
        )
        self.state = LoopState(xi=self.problem.start_body.tolist())
        self.clock = SectionClock()
        self.callbacks = Callbacks([RunFiles(), Checkpoints(), ProgressBar(progress), *callbacks])
        self.resumed = False
        self._last_losses: dict[str, float] = {}
        self._step = make_learning_step(
            config, self.agent, self.rewarder, self.demo_feat, self.demo_next
        )

    # ------------------------------------------------------------------ building
    def _build_learner(self) -> tuple[SAC, ReplayBuffer]:
        cfg, p = self.config, self.problem
        obs_dim = self.env.observation_space.shape[0]
        act_dim = self.env.action_space.shape[0]
        sac = dataclasses.replace(cfg.sac, absorbing=p.absorbing, device=cfg.device, seed=cfg.seed)
        agent = SAC(obs_dim, act_dim, p.space.dim, sac)
        capacity = replay_size(cfg)
        replay = ReplayBuffer(capacity, obs_dim, act_dim, p.space.dim, p.feat_dim, seed=cfg.seed)
        return agent, replay

    def _rewarder_context(self, demo_feat: np.ndarray, demo_next: np.ndarray) -> RewarderContext:
        cfg = self.config
        return RewarderContext(
            feat_dim=self.problem.feat_dim,
            act_dim=self.env.action_space.shape[0],
            xi_dim=self.space.dim,
            demo_feat=demo_feat,
            demo_next=demo_next,
            device=cfg.device,
            seed=cfg.seed,
            vae_scaler=cfg.prior.vae_scaler,
        )

    def _optimizer_context(self) -> OptimizerContext:
        st = self.state
        return OptimizerContext(
            env_steps=st.steps,
            initial_states=np.asarray(st.initial_states) if st.initial_states else None,
            q_function=self.agent.q_value,
            device=self.config.device,
        )

    # The problem's pieces, as the loop's own attributes (callers and tests read them).
    space = property(lambda self: self.problem.space)
    task = property(lambda self: self.problem.task)
    demos = property(lambda self: self.problem.demos)
    demo_positions = property(lambda self: self.problem.demo_positions)
    baseline = property(lambda self: self.problem.baseline)
    phi_names = property(lambda self: self.problem.phi_names)
    pos_cols = property(lambda self: self.problem.pos_cols)
    eval_env = property(lambda self: self.problem.eval_env)

    # ------------------------------------------------------------------ phases
    def phases(self, steps: int | None = None) -> dict[str, str]:
        """Which phase of Algorithm 1 acting, learning and the body are in at ``steps``."""
        steps = self.state.steps if steps is None else steps
        return {
            "acting": self._acting_phase(steps),
            "learning": self._learning_phase(steps),
            "body": self._body_phase(steps),
        }

    def _acting_phase(self, steps: int) -> str:
        return RANDOM_ACTIONS if steps < self.config.schedule.random_action_steps else POLICY

    def _learning_phase(self, steps: int) -> str:
        warmup = self.config.schedule.rewarder_warmup_steps
        return REWARDER_WARMUP if steps < warmup else IMITATION

    def _body_phase(self, steps: int) -> str:
        if not self.method.adapts_morphology:
            return FIXED_BODY
        st = self.state
        if st.committed is not None and st.committed_at is not None and steps >= st.committed_at:
            return COMMITTED
        warmup = self.config.schedule.morphology_warmup_steps
        return RANDOM_MORPHOLOGIES if steps < warmup else OPTIMISER

    # ------------------------------------------------------------------ pre-training
    def pretrain(self) -> None:
        """What the rewarder trains before the loop (SAIL: its policy prior); most: nothing."""
        d = self.demos
        before = self._agent_bytes()
        self.rewarder.pretrain(
            PretrainContext(
                demos=Demonstrations(
                    list(d.episodes), d.feature_names, d.dt, d.provenance, d.terminated
                ),
                demo_transitions=self.problem.demo_transitions,
                random_transitions=self._random_transitions,
                agent=self.agent,
                settings=self.config.prior,
                seed=self.config.seed,
                absorbing=self.problem.absorbing,
                body=self.env.unwrapped.robot.name,
                cache_dir=str(self.dir.parent / ".cache"),  # shared by the runs beside this one
            )
        )
        self.state.policy_pretrained = self._agent_bytes() != before

    def _random_transitions(self, steps: int) -> tuple[np.ndarray, ...]:
        """``steps`` random-action transitions ``(obs, φ(s), φ(s'), ξ, a)`` for pre-training, on
        random bodies when the method adapts the morphology (float32 arrays)."""
        rows: list[tuple[np.ndarray, ...]] = []
        rng = np.random.default_rng(self.config.seed + 7919)
        act_dim = self.env.action_space.shape[0]
        for episode in count():
            adapts = self.method.adapts_morphology
            xi = self.space.sample(rng) if adapts else self.problem.start_body
            walk = rollout(
                self.eval_env,
                lambda obs: rng.uniform(-1.0, 1.0, act_dim),
                1,
                10_000_019 + episode,
                morphology=xi,
            )
            prev = next(walk)
            for step in walk:
                if step.diverged:
                    break
                rows.append(
                    (
                        prev.obs,
                        self.problem.phi(prev.info["features"]),
                        self.problem.phi(step.info["features"]),
                        xi,
                        step.action,
                    )
                )
                if len(rows) == steps:
                    return tuple(
                        np.asarray(col, dtype=np.float32) for col in zip(*rows, strict=True)
                    )
                prev = step
        raise AssertionError("unreachable")

    # ------------------------------------------------------------------ acting
    def _act(self, obs: np.ndarray, xi: np.ndarray) -> np.ndarray:
        with self.clock.section("act"):
            if self._acting_phase(self.state.steps) == RANDOM_ACTIONS:
                return self.rng.uniform(-1.0, 1.0, self.env.action_space.shape[0])
            return self.agent.act(obs, xi)

    def _run_episode(self, xi: np.ndarray) -> dict[str, Any]:
        """One training episode on ``xi``: act, store, one learning step per environment step."""
        st, clock, phi = self.state, self.clock, self.problem.phi
        self.rewarder.start_episode()
        walk = rollout(
            self.env,
            lambda obs: self._act(obs, xi),
            1,
            self.config.seed * 1_000_003 + st.episodes,
            morphology=xi,
        )
        prev = next(walk)
        st.initial_states = (st.initial_states + [prev.obs.tolist()])[-50:]
        prev_phi = phi(prev.info["features"])
        positions = [self.problem.positions(prev.info["features"])]
        ep_return, diverged, cut = 0.0, False, False
        while True:
            t0, acting = time.perf_counter(), clock.seconds.get("act", 0.0)
            step = next(walk)
            clock.add("env", time.perf_counter() - t0 - (clock.seconds["act"] - acting))
            if step.diverged:
                diverged = True
                break
            with clock.section("store"):
                next_phi = self._store(prev, step, prev_phi, xi)
                positions.append(self.problem.positions(step.info["features"]))
            prev, prev_phi = step, next_phi
            ep_return += step.reward
            st.steps += 1
            with clock.section("learn"):
                self.learn_step()
            self.callbacks.on_step(self)
            if step.done:
                break
            if st.steps >= self.config.schedule.total_steps:
                cut = True  # the budget ends the episode here, as a time limit does
                break
        length = len(positions) - 1
        return {
            "positions": np.asarray(positions),
            "return": ep_return,
            "length": length,
            "diverged": diverged,
            "cut": cut,
        }

    def _store(self, prev: Any, step: Any, prev_phi: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Store ``prev → step`` (a terminal step the DAC way); returns φ(s')."""
        phi = self.problem.phi
        next_phi = phi(step.info["features"])
        reward = self.rewarder.step_reward(next_phi)
        if self.problem.absorbing and step.terminated:
            absorb = phi(step.info["features"], absorbing=True)
            self.replay.add_terminal(
                prev.obs,
                step.action,
                xi,
                step.reward,
                prev_phi,
                absorb,
                0.0,
                reward,
                self.rewarder.step_reward(absorb),
            )
        else:
            self.replay.add(
                prev.obs,
                step.action,
                step.obs,
                xi,
                step.terminated,
                step.reward,
                prev_phi,
                next_phi,
                step_reward=reward,
            )
        return next_phi

    # ------------------------------------------------------------------ learning
    def learn_step(self) -> None:
        """One learning step: rewarder update(s), auxiliary update(s), then SAC update(s) with
        rewards from the updated rewarder. One replay draw serves the rewarder (its first
        ``rewarder batch`` rows) and the first SAC update (its first ``sac.batch_size`` rows).
        The compiled step (``compile``) does the same in one call."""
        batch_size = self.config.sac.batch_size
        rewarder_batch = self.rewarder.config.batch_size
        if len(self.replay) < max(batch_size, rewarder_batch):
            return
        sac_on = self._learning_phase(self.state.steps) == IMITATION
        rewarder_on = self.rewarder.rewards_at_sampling_time
        if not (sac_on or rewarder_on):
            return
        drawn = self.replay.sample(max(batch_size, rewarder_batch), device=self.agent.device)
        fused = self._step(drawn) if self._step is not None and sac_on else None
        if fused is not None:  # None: the compiled step failed once and fell back to eager
            r_info, info, reward = fused
            self._keep_losses(r_info or {}, info, reward)
            return
        parts = self._rewarder_updates(drawn) if rewarder_on else []
        if not sac_on:
            self._last_losses = {f"rewarder/{k}": v for part in parts for k, v in part.items()}
            return
        info, reward = self._sac_updates(drawn)
        self._keep_losses({k: v for part in parts for k, v in part.items()}, info, reward)

    def _rewarder_updates(self, drawn: dict[str, torch.Tensor]) -> list[Mapping[str, float]]:
        """The rewarder's ``updates_per_step`` updates (each on a fresh imitator batch after the
        first) and the auxiliary ones. What is logged is the mean per key over the updates of
        each kind (one update's statistics as they are), so no update goes unreported; the
        statistics stay lazy mappings (read = device sync)."""
        cfg, device = self.config, self.agent.device
        rewarder_batch = self.rewarder.config.batch_size
        updates = []
        for k in range(cfg.rewarder.updates_per_step):
            agent = drawn if k == 0 else self.replay.sample(rewarder_batch, device=device)
            idx = torch.randint(0, len(self.demo_feat), (rewarder_batch,), device=device)
            updates.append(
                self.rewarder.update(
                    self.demo_feat[idx],
                    self.demo_next[idx],
                    agent["feat"][:rewarder_batch],
                    agent["next_feat"][:rewarder_batch],
                )
            )
        auxiliary = [
            self.rewarder.update_auxiliary(drawn) for _ in range(cfg.prior.inverse_updates_per_step)
        ]
        return [_mean_statistics(part) for part in (updates, auxiliary) if part]

    def _sac_updates(self, drawn: dict[str, torch.Tensor]) -> tuple[Any, torch.Tensor]:
        """SAC's ``updates_per_step`` updates with the rewarder's batch rewards and its extra
        actor loss (SAIL's prior); the first uses the step's draw."""
        batch_size = self.config.sac.batch_size
        extra_loss = self.rewarder.actor_extra_loss()
        for k in range(self.config.sac.updates_per_step):
            source = drawn if k == 0 else self.replay.sample(batch_size, device=self.agent.device)
            batch = {name: value[:batch_size] for name, value in source.items()}
            batch["reward"] = self.rewarder.batch_reward(batch)
            info = self.agent.update(batch, actor_extra_loss=extra_loss)
        return info, batch["reward"]

    def _keep_losses(self, rewarder_info: Any, sac_info: Any, reward: torch.Tensor) -> None:
        """Keep the step's losses every 100 steps (reading them syncs devices)."""
        if self.state.steps % 100 == 0:
            self._last_losses = {
                **{f"rewarder/{k}": v for k, v in dict(rewarder_info).items()},
                **{f"sac/{k}": v for k, v in dict(sac_info).items()},
                "sac/reward_mean": float(reward.mean()),
            }

    # ------------------------------------------------------------------ morphology
    def _history(self) -> list[tuple]:
        """The optimiser's history: the blocks that measured their body (see the module doc),
        ``(ξ, y)``, and after each block the probes that followed it, ``(ξ, y, "probe")``: in
        the order :func:`~coil.runs.rundir.merged_history` makes, as a refit from the run's
        files does."""
        blocks = [(x, y, not m or bool(m[0])) for x, y, *m in self.state.history]
        return merged_history(blocks, self.state.probes)

    # What the probe rounds (coil/train/probes.py) ask of the loop.
    optimizer_history = _history
    optimizer_context = _optimizer_context

    def next_body_from_optimizer(self) -> bool:
        """Whether the body after a block that ends now is the optimiser's proposal."""
        return self._body_phase(self.state.steps) == OPTIMISER

    def episode_measures_body(self) -> bool:
        """Whether an episode starting now runs a trained policy all the way (no random
        actions, and a pre-trained prior or SAC updates behind it)."""
        steps, sched = self.state.steps, self.config.schedule
        trained = self.state.policy_pretrained or steps >= sched.rewarder_warmup_steps
        return steps >= sched.random_action_steps and trained

    def _next_morphology(self) -> np.ndarray:
        body = self._body_phase(self.state.steps)
        if body == FIXED_BODY:
            return self.problem.start_body
        if body == RANDOM_MORPHOLOGIES:
            return self.space.sample(self.rng)
        if body == COMMITTED:
            return np.asarray(self.state.committed, dtype=np.float64)
        return self.optimizer.propose(self._history(), self._optimizer_context())

    def best_morphology(self) -> np.ndarray:
        """The body the run reports: the optimiser's recommendation from the history."""
        if self.state.committed is not None:
            return np.asarray(self.state.committed, dtype=np.float64)
        history = self._history()
        if not history or not self.method.adapts_morphology:
            return self.problem.start_body
        return self.optimizer.best(history, self._optimizer_context())

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, xi: np.ndarray, episodes: int, seed: int = EVAL_SEED) -> dict[str, Any]:
        """Deterministic episodes on ``xi``: distance of each, and of all frames stacked."""
        return self.problem.evaluate(deterministic(self.agent), xi, episodes, seed)

    # ------------------------------------------------------------------ the loop
    def run(self, resume: bool = False) -> dict[str, Any]:
        """Algorithm 1 up to ``schedule.total_steps``: episodes on the current body ξ, its score
        y(ξ) when its block ends, the next body from the optimiser; evaluations and checkpoints
        on schedule; a final evaluation of the best body. Episode distances are computed on a
        worker beside the learner and collected before anything needs them. The run directory's
        lock (:mod:`coil.runs.lock`) is held from the first write to the last. The settings'
        torch threads (``threads``, ``sac.num_threads``) are applied here, the run's entry point
        from Python; the ``coil`` commands apply them before building the loop."""
        apply_threads(run_threads(self.config))
        try:
            return self._run(resume)
        finally:
            if self._lock is not None:
                self._lock.release()

    _lock: RunLock | None = None  # held while the run writes its directory
    _identity: dict[str, Any] | None = None  # config.json's "run": id, demonstrations
    _digest: str | None = None  # of the settings in config.json (checkpoints record it)

    def _run(self, resume: bool) -> dict[str, Any]:
        """The run itself; :meth:`run` releases the lock that :meth:`_prepare` takes."""
        self._prepare(resume)
        st, sched = self.state, self.config.schedule
        self._started = time.perf_counter() - st.wall_s
        self._section_base = dict(st.section_s)  # the clock counts this leg only
        distances = EpisodeDistances(
            self.demo_positions, self.config.metric.ground, early_end=self.problem.early_end()
        )
        self._scores = BackgroundScores()
        try:
            self.callbacks.on_run_start(self)
            for record in list(st.pending_evaluations):  # left pending by the checkpoint
                self._evaluate_best(record)
            while st.steps < sched.total_steps:
                self._train_episode(distances)
            self._collect(distances, wait=True)
            if st.episodes % sched.eval_every_episodes != 0:
                self._evaluate_best()  # every run ends with an evaluation of its best ξ
            self._collect_evaluations(wait=True)
            self._record_wall()
        finally:
            distances.close()
            self._scores.close()
            self.callbacks.on_close(self)
        return self.finish()

    def _train_episode(self, distances: EpisodeDistances) -> None:
        """An episode on the current body, then what its end triggers: the block's score and
        the next body, an evaluation, a checkpoint."""
        st, sched = self.state, self.config.schedule
        xi = np.asarray(st.xi)
        st.block_measures_body = st.block_measures_body and self.episode_measures_body()
        t0 = time.perf_counter()
        result = self._run_episode(xi)
        st.episodes += 1
        self._queue_episode(result, xi, time.perf_counter() - t0, distances)
        if any(k.startswith("sac/") for k in self._last_losses):
            self.callbacks.on_losses(self, self._last_losses)
            self._last_losses = {}  # a row per reading: none repeated into later episodes
        if self._block_complete(distances):
            self._collect(distances, wait=True)
            self._end_block(xi, distances)
        if st.episodes % sched.eval_every_episodes == 0:
            self._evaluate_best()
        self._record_wall()
        due = self.checkpoint_due()
        self._collect(distances, wait=due)  # a checkpoint holds every episode's distance
        # ... and every evaluation's but this episode end's, which it records as pending
        self._collect_evaluations(wait=(lambda r: r["episode"] < st.episodes) if due else False)
        self.callbacks.on_episode_end(self)

    def _record_wall(self) -> None:
        """The run's wall time and its time per section, over every leg so far."""
        st, legs = self.state, self.clock.seconds
        st.wall_s = time.perf_counter() - self._started
        st.section_s = {
            name: self._section_base.get(name, 0.0) + legs.get(name, 0.0)
            for name in sorted(set(self._section_base) | set(legs))
        }

    def checkpoint_due(self) -> bool:
        """At every ``checkpoint_every_episodes``-th episode end and at the run's last."""
        st, sched = self.state, self.config.schedule
        return st.episodes % sched.checkpoint_every_episodes == 0 or st.steps >= sched.total_steps

    # What the callbacks read besides the state (coil.train.callbacks.Loop).
    @property
    def title(self) -> str:
        """What the progress bar calls the run: the method and the task, a robot given by files
        by its name (its task, ``MJCF::BODY.toml``, holds paths too long for a bar's line)."""
        task = self.config.task
        if BODY_TASK_SEPARATOR in task or task.endswith(".toml"):
            task = self.env.unwrapped.robot.name
        return f"{self.config.method} {task}"

    total_steps = property(lambda self: self.config.schedule.total_steps)

    def episode_note(self, row: dict[str, Any]) -> str:
        """The progress bar's note: the training episode's distance first, then the episode and
        the body it ran (last: the bar cuts ξ, not the distance, to fit a narrow terminal)."""
        xi = " ".join(f"{v:.2g}" for v in self.state.xi)
        return f"train dist {row['distance']:.3f} ep {row['episode']} ξ[{xi}]"

    def progress_phase(self) -> tuple[str, int | None]:
        """The phase whose rate the progress bar's ETA is measured in, and the step it ends at
        (``None``: at the run's end): random actions, the rewarder's warm-up (no SAC update) and
        imitation (a SAC update a step) cost differently per step."""
        sched, steps = self.config.schedule, self.state.steps
        random, warmup = sched.random_action_steps, sched.rewarder_warmup_steps
        name = RANDOM_ACTIONS if steps < random else self._learning_phase(steps)
        ends = [b for b in (random, warmup) if b > steps]
        return name, min(ends) if ends else None

    def rows_to_redo(self) -> dict[str, set[int]]:
        """The evaluations this run scores again: those the checkpoint left pending, and, off
        the evaluation schedule, one at the checkpoint's episode (it can only be the final one,
        made after the last checkpoint by a run killed while finishing)."""
        st = self.state
        redo = {r["episode"] for r in st.pending_evaluations}
        if self.resumed and st.episodes % self.config.schedule.eval_every_episodes != 0:
            redo.add(st.episodes)
        return {"evaluations": redo}

    def _prepare(self, resume: bool) -> None:
        """Validate, take the run directory's lock, then load the checkpoint or start the run
        directory and pre-train. What can refuse is decided before a file is written: settings
        and sizes (checked by the :class:`Problem` already), another live writer, links among
        the run's files, a run already there."""
        self.config.validate()  # before anything is written
        self.resumed = resume
        if resume:
            check_demonstrations(self.dir, self.demos)
        self._lock = RunLock(self.dir).acquire()  # creates the directory; one writer at a time
        check_run_entries(self.dir, "resume the run" if resume else "start a run there")
        remove_stale_temporaries(self.dir)  # of writes a kill cut short
        if resume and not has_checkpoint(self.dir) and not (self.dir / "summary.json").exists():
            print(
                f"coil: {self.dir} has no checkpoint yet (it stopped before its first); "
                "starting it again from scratch in place, with its settings",
                file=sys.stderr,
            )
            clear_run_files(self.dir)
            resume = self.resumed = False
        if resume:
            self.load_checkpoint()
            return
        if start_cut_short(self.dir):  # only a manifest: a start cut short before config.json
            print(
                f"coil: {self.dir} holds a start cut short before its config.json; starting again",
                file=sys.stderr,
            )
            clear_run_files(self.dir)
        held = [m for m in RUN_NAMES if (self.dir / m).exists()]  # a fresh run: none of them
        if held:
            raise RunDirectoryError(
                f"{self.dir} already holds a run ({held[0]}); use --resume to continue "
                "it or choose another --out"
            )
        self._identity = new_identity(self.demos, self.dir)  # the run's id: see runs/identity
        config = config_bytes(self.config.to_dict(), self._identity)  # as RunConfig.save, + id
        self._digest = settings_digest(json.loads(config))
        record_run_start(self.dir, self.demos, config, self._identity["id"])  # manifest first
        write_bytes_atomic(self.dir / "config.json", config)
        self.pretrain()

    def _queue_episode(
        self, result: dict[str, Any], xi: np.ndarray, elapsed: float, distances: EpisodeDistances
    ) -> None:
        """Queue a finished episode's distance; its log row waits for it."""
        st = self.state
        measured = not (result["diverged"] or len(result["positions"]) < 2)
        if not measured:
            st.diverged_episodes += 1
        row = {
            "episode": st.episodes,
            "steps": st.steps,
            "morphology": len(st.history),
            "env_return": result["return"],
            "length": result["length"],
            "diverged": int(result["diverged"]),
            "steps_per_s": result["length"] / max(elapsed, 1e-9),
            **{f"xi_{n}": v for n, v in zip(self.space.names, xi, strict=True)},
        }
        # an episode the step budget cut is scored as a time limit's: not padded as a fall
        distances.submit(row, result["positions"] if measured else None, early=not result["cut"])

    def _collect(self, distances: EpisodeDistances, wait: bool) -> None:
        """Log the episodes whose distances are ready (all of them with ``wait``), in order;
        their distances join the block's."""
        with self.clock.section("distances"):
            ready = distances.collect(wait=wait)
        for row, distance in ready:
            if math.isfinite(distance):
                self.state.block_distances.append(distance)
            self.callbacks.on_episode(self, {**row, "distance": distance})

    def _block_complete(self, distances: EpisodeDistances) -> bool:
        """``N_ξ`` measured episodes on this body, or ``N_ξ`` episodes with at least one measured
        (diverged episodes do not count toward y)."""
        st, n_block = self.state, self.config.schedule.episodes_per_morphology
        measured = len(st.block_distances) + distances.measured
        return measured >= n_block or (st.episodes % n_block == 0 and measured > 0)

    def _end_block(self, xi: np.ndarray, distances: EpisodeDistances) -> None:
        """The block's score, a probe round when one is due, then the next body."""
        with self.clock.section("morphology"):
            self._score_morphology(xi)
        if probes_due(self):
            with self.clock.section("probe"):
                rows = probe_round(self, distances)
            for row in rows:
                self.callbacks.on_probe(self, row)
        with self.clock.section("morphology"):
            commit = self.config.commit
            sched = self.config.schedule
            searching = self.next_body_from_optimizer() and commit.enabled
            steps_due = searching and commit.step_due(self.state.steps, sched.total_steps)
            xi = None if steps_due else self._next_morphology()
            spread = self.optimizer.spread() if searching and commit.spread is not None else None
            if steps_due or (spread is not None and spread <= commit.spread):
                xi = self._commit()
            self.state.xi = list(map(float, xi))

    def _commit(self) -> np.ndarray:
        """Stop searching: the optimiser's recommendation now is the body to the end."""
        xi = self.best_morphology()
        self.state.committed = list(map(float, xi))
        self.state.committed_at = self.state.steps
        return xi

    def _score_morphology(self, xi: np.ndarray) -> None:
        """y(ξ) = mean distance of the block's episodes into the history (marked unmeasured when
        the block did not run a trained policy throughout)."""
        st = self.state
        y = float(np.mean(st.block_distances))
        st.history.append([list(map(float, xi)), y, st.block_measures_body])
        self.callbacks.on_morphology(self, list(map(float, xi)), y)
        st.block_distances = []
        st.block_measures_body = True

    def _evaluate_best(self, pending: dict[str, Any] | None = None) -> None:
        """Evaluation episodes of the policy on the best body now (or on a ``pending`` one's
        body, after a resume); their distances are computed beside the learner and logged, in
        order, when ready (:meth:`_collect_evaluations`)."""
        st = self.state
        with self.clock.section("evaluate"):
            if pending is None:
                xi = list(map(float, self.best_morphology()))
                pending = {"episode": st.episodes, "steps": st.steps, "xi": xi}
                st.pending_evaluations.append(pending)
            episodes = self.problem.evaluation_episodes(
                deterministic(self.agent),
                np.asarray(pending["xi"]),
                self.config.schedule.eval_episodes,
            )
        self._scores.submit(pending, self.problem.score, *episodes)

    def _collect_evaluations(self, wait: Any) -> None:
        """Log the evaluations whose distances are ready, in order (``wait``: see
        :meth:`BackgroundScores.collect`)."""
        st = self.state
        with self.clock.section("evaluate"):
            ready = self._scores.collect(wait)
        for record, ev in ready:
            st.pending_evaluations.remove(record)
            stacked = ev["distance_stacked"]
            st.best_eval = stacked if st.best_eval is None else min(st.best_eval, stacked)
            self.callbacks.on_evaluation(self, {**ev, **record})

    def finish(self) -> dict[str, Any]:
        """Write ``policy.pt`` and ``final_morphology.json``, record them and ``summary.json``
        in the manifest, then write ``summary.json`` (strict JSON: a missing number is null):
        a run with a summary.json is finished and verifies; one killed before it resumes."""
        st = self.state
        xi_best = self.best_morphology()
        evals = self.run_dir.table("evaluations")
        summary = {
            "task": self.config.task,
            "method": self.config.method,
            "seed": self.config.seed,
            "steps": st.steps,
            "episodes": st.episodes,
            "morphologies": len(st.history),
            "diverged_episodes": st.diverged_episodes,
            "best_morphology": dict(zip(self.space.names, map(float, xi_best), strict=True)),
            "final_distance": float(evals[-1]["distance_stacked"]) if evals else None,
            "best_distance": st.best_eval,
            "demonstrations_baseline": self.baseline,
            "ground": self.config.metric.ground,
            "position_features": self.config.metric.positions,
            **({"committed_at_steps": st.committed_at} if self.config.commit.enabled else {}),
            "distance_rule": self.problem.distance_rule(),
            "wall_s": round(st.wall_s, 1),
            "section_s": {name: round(s, 1) for name, s in st.section_s.items()},
            "tool_version": coil.version.__version__,
            "versions": coil.version.versions(),  # coil, torch, mujoco, gymnasium, numpy, POT, …
        }
        files = {
            "policy.pt": self._agent_bytes(),
            "final_morphology.json": json_bytes(summary["best_morphology"]),
            "summary.json": json_bytes(summary),
        }
        for name in ("policy.pt", "final_morphology.json"):
            write_bytes_atomic(self.dir / name, files[name])
        record_run_files(self.dir, files)
        write_bytes_atomic(self.dir / "summary.json", files["summary.json"])  # last: finished
        return strict(summary)

    def _agent_bytes(self) -> bytes:
        """The agent's checkpoint (what ``SAC.save`` writes), in memory."""
        return torch_bytes(self.agent.state_dict())

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self) -> None:
        """Write ``checkpoint/`` atomically (see :mod:`coil.runs.checkpoint`)."""
        with self.clock.section("checkpoint"):
            rng = {"loop": self.rng.bit_generator.state, "torch": torch.get_rng_state().tolist()}
            if self._digest is None:  # a resumed run: who it is, from its config.json
                self._identity, self._digest = read_identity(self.dir)
            writer = checkpoint_record(self._identity, self._digest)
            state = {
                "loop": self.state.__dict__,
                "optimizer": self.optimizer.state_dict(),
                "rng": rng,
                "env_np_random": None,
                "run": writer,
            }
            write_checkpoint(
                self.dir,
                {
                    "agent.pt": self._agent_bytes(),
                    "rewarder.pt": torch_bytes(self.rewarder.state_dict()),
                    "replay.npz": npz_bytes(self.replay.state_dict()),
                    "state.json": state_bytes(state),
                },
                writer,
            )
        self.callbacks.on_checkpoint(self)

    def load_checkpoint(self) -> None:
        """Restore the newest checkpoint, every file verified against its manifest first."""
        self._identity, self._digest = read_identity(self.dir)
        source, state = open_checkpoint(  # another run's checkpoint is refused by name
            self.dir, lambda src, rec: check_checkpoint(src, rec, self._identity, self._digest)
        )
        for name, restore in (
            ("agent.pt", lambda p: self.agent.load_state_dict(load_torch(p, self.agent.device))),
            (
                "rewarder.pt",
                lambda p: self.rewarder.load_state_dict(load_torch(p, self.config.device)),
            ),
            ("replay.npz", lambda p: self.replay.load_state_dict(load_npz(p))),
        ):
            try:
                restore(source / name)
            except (KeyError, TypeError, ValueError, RuntimeError) as exc:
                if isinstance(exc, CoilError):
                    raise
                raise IntegrityError(
                    f"{source / name}: does not fit this run ({one_line(exc, 200)})"
                ) from exc
        try:
            self.state = LoopState(**state["loop"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.rng.bit_generator.state = state["rng"]["loop"]
            torch.set_rng_state(torch.tensor(state["rng"]["torch"], dtype=torch.uint8))
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            where = source / "state.json"
            raise IntegrityError(f"{where}: not a checkpoint state ({one_line(exc, 200)})") from exc


def _mean_statistics(updates: Sequence[Mapping[str, float]]) -> Mapping[str, float]:
    """Several updates' statistics as one mapping: the mean per key, read lazily (one update's
    own mapping is returned as it is, so a step of single updates logs exactly what it did)."""
    return updates[0] if len(updates) == 1 else _MeanStatistics(updates)


class _MeanStatistics(Mapping[str, float]):
    """The mean per key of several updates' statistics, computed on first read: a step whose
    statistics nobody reads costs no device sync, as with each update's own mapping."""

    def __init__(self, updates: Sequence[Mapping[str, float]]) -> None:
        self._updates = updates
        self._means: dict[str, float] | None = None

    def _keys(self) -> list[str]:
        return list(dict.fromkeys(k for update in self._updates for k in update))

    def _resolve(self) -> dict[str, float]:
        if self._means is None:
            self._means = {}
            for key in self._keys():
                values = [float(update[key]) for update in self._updates if key in update]
                self._means[key] = sum(values) / len(values)
        return self._means

    def __getitem__(self, key: str) -> float:
        return self._resolve()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())
