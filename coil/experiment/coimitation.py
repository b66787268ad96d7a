"""Algorithm 1 of the paper: co-imitation of morphology and behaviour.

Repeat: run ``N_ξ`` episodes on the current morphology ξ, one SAC update per environment step with
rewards from the current rewarder computed when the batch is sampled; then score ξ by
``y(ξ)`` — the mean over those episodes of the exact Wasserstein distance between the episode's
marker positions and all demonstration frames — and ask the morphology optimiser for the next ξ.

Schedule (the authors' code, DESIGN §4b; every number is a configuration value): random actions
for the first ``random_action_steps``; the rewarder trains from the first full batch, SAC updates
start at ``rewarder_warmup_steps``; while ``morphology_warmup_steps`` have not passed, the next ξ
is drawn uniformly from the bounds (these warm-up morphologies are scored and enter the history,
giving BO its initial design). Methods without adaptation keep the default body throughout.

One loop serves every method: the rewarder and the optimiser come from registries.
Checkpoints are written at episode ends only (atomically: a new directory swapped in), so a
resumed run continues exactly where the checkpoint left it; on CPU with a fixed seed it produces
the same metrics as an uninterrupted run.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

import coil
from coil.demos.format import Demonstrations
from coil.envs.rollout import rescale_action
from coil.errors import CoilError, IntegrityError, RunDirectoryError
from coil.experiment.config import RunConfig
from coil.experiment.learner import make_learning_step
from coil.experiment.logger import RunLogger
from coil.experiment.manifest import (
    CHECKPOINT_FORMAT,
    Manifest,
    check_demonstrations,
    load_npz,
    load_torch,
    npz_bytes,
    read_json_object,
    record_run_files,
    record_run_start,
    torch_bytes,
    verify_run,
    write_bytes_atomic,
)
from coil.experiment.tasks import Method, Task, get_method, get_task
from coil.imitation import make_rewarder
from coil.markers import column_indices, is_position
from coil.metrics.background import EpisodeDistances
from coil.metrics.wasserstein import demonstrations_baseline, episode_distances, wasserstein
from coil.morpho import make_optimizer
from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC

ABSORBING = "absorbing"


# --------------------------------------------------------------------------------- helpers
def _encode(value: Any) -> Any:
    """JSON with numpy arrays tagged (optimiser and RNG states hold them)."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _encode(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_encode(v) for v in value]
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.asarray(value["__ndarray__"], dtype=value["dtype"])
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    return value


@dataclass
class LoopState:
    """Everything about the run's progress that is not a network or the replay."""

    steps: int = 0
    episodes: int = 0
    xi: list[float] = field(default_factory=list)
    history: list[list] = field(default_factory=list)  # [[xi, y], ...]
    block_distances: list[float] = field(default_factory=list)  # episodes on the current ξ
    initial_states: list[list[float]] = field(default_factory=list)
    diverged_episodes: int = 0
    best_eval: float | None = None
    wall_s: float = 0.0


class CoImitation:
    """One run of a method on a task, in a run directory."""

    def __init__(
        self,
        config: RunConfig,
        run_dir: str | os.PathLike,
        demos: Demonstrations | None = None,
        progress: bool = True,
    ) -> None:
        self.config = config
        self.dir = Path(run_dir)
        self.progress = progress
        self.task: Task = get_task(config.task)
        self.method: Method = get_method(config.method)
        if config.metric.ground not in ("euclidean", "sqeuclidean"):
            raise ValueError(
                f"metric.ground is {config.metric.ground!r}; expected 'euclidean' or 'sqeuclidean'"
            )
        if config.threads and config.device == "cpu":
            torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        sched = config.schedule
        make_kw = {}
        if sched.max_episode_steps is not None:
            make_kw["max_episode_steps"] = sched.max_episode_steps
        self.env = self.task.make_env(**make_kw)
        self.eval_env = self.task.make_env(**make_kw)
        self.space = self.env.unwrapped.robot.space

        # Features: φ for the rewarder, its position columns for the distance.
        selection = self.task.selection(config.metric.positions, config.metric.velocities)
        self.phi_names = selection.names(self.env.unwrapped.robot.layout)
        self.phi_idx = column_indices(self.env.unwrapped.feature_names, self.phi_names)
        self.pos_cols = np.array([i for i, n in enumerate(self.phi_names) if is_position(n)])
        self.absorbing = self.task.absorbing
        self.demos = (demos if demos is not None else self.task.demos()).select(self.phi_names)
        self.demo_positions = [e[:, self.pos_cols] for e in self.demos.episodes]
        feat_dim = len(self.phi_names) + int(self.absorbing)
        demo_feat, demo_next = self._demo_transitions()
        self.demo_feat = torch.as_tensor(demo_feat, dtype=torch.float32, device=config.device)
        self.demo_next = torch.as_tensor(demo_next, dtype=torch.float32, device=config.device)

        obs_dim = self.env.observation_space.shape[0]
        act_dim = self.env.action_space.shape[0]
        self.act_low, self.act_high = self.env.action_space.low, self.env.action_space.high
        config.sac.absorbing = self.absorbing
        config.sac.device = config.device
        config.sac.seed = config.seed
        self.agent = SAC(obs_dim, act_dim, self.space.dim, config.sac)
        self.replay = ReplayBuffer(
            min(config.replay_capacity, sched.total_steps + 10_000),
            obs_dim,
            act_dim,
            self.space.dim,
            feat_dim,
            seed=config.seed,
        )
        rkw: dict[str, Any] = {
            "device": config.device,
            "use_transitions": config.rewarder.use_transitions,
            "normalize_features": config.rewarder.normalize_features,
            "reward_scale": config.rewarder.reward_scale,
            "seed": config.seed,
            **config.rewarder.extra,
        }
        if self.method.rewarder == "sail":
            rkw.update(act_dim=act_dim, xi_dim=self.space.dim, vae_scaler=config.prior.vae_scaler)
        if config.rewarder.batch_size is not None:  # None: the rewarder's own (GAIL 64)
            rkw["batch_size"] = config.rewarder.batch_size
        self.rewarder = make_rewarder(self.method.rewarder, feat_dim, **rkw)
        if config.rewarder.normalize_features or self.method.rewarder == "pwil":
            self.rewarder.fit_normalizer(demo_feat)
        self.rewarder.set_demonstrations(demo_feat, demo_next)
        okw = dict(config.optimizer)
        if self.method.optimizer == "qfunction":
            okw.setdefault("device", config.device)
        self.optimizer = make_optimizer(self.method.optimizer, self.space, seed=config.seed, **okw)
        if self.method.optimizer == "qfunction":
            self.optimizer.set_q_function(lambda obs, xi: self.agent.q_value(obs, xi))
        self.state = LoopState(xi=self.space.default.tolist())
        self.baseline = (
            demonstrations_baseline(self.demo_positions, config.metric.ground)
            if len(self.demo_positions) > 1
            else float("nan")
        )
        self._last_losses: dict[str, float] = {}
        self._step = make_learning_step(config, self.agent, self.rewarder, self.demo_feat,
                                        self.demo_next)  # fmt: skip

    # ------------------------------------------------------------------ features
    def _phi(self, full: np.ndarray, absorbing: bool = False) -> np.ndarray:
        phi = full[self.phi_idx]
        if self.absorbing:
            phi = np.append(phi, 0.0)
            if absorbing:
                phi[:] = 0.0
                phi[-1] = 1.0
        return phi

    def _demo_transitions(self) -> tuple[np.ndarray, np.ndarray]:
        """Demonstration ``(φ(s), φ(s'))``; with absorbing states, episodes flagged *terminated*
        end in an absorbing self-loop as in DAC.

        A motion-capture clip that ends is a truncation (the subject did not fall), so the CMU sets
        are stored with ``terminated = False`` and never show ``s_abs``: the rewarder learns that
        the absorbing state is unlike the demonstrations, which is what makes falling costly.
        """
        feats, nexts = [], []
        for ep, term in zip(self.demos.episodes, self.demos.terminated, strict=True):
            if self.absorbing:
                ep = np.hstack([ep, np.zeros((len(ep), 1))])
                if term:
                    absorb = np.zeros(ep.shape[1])
                    absorb[-1] = 1.0
                    ep = np.vstack([ep, absorb, absorb])
            feats.append(ep[:-1])
            nexts.append(ep[1:])
        return np.concatenate(feats), np.concatenate(nexts)

    # ------------------------------------------------------------------ pre-training
    def pretrain(self) -> None:
        """SAIL's prior: the VAE on the demonstrations, g_inv on random-action transitions."""
        if self.method.rewarder != "sail":
            return
        prior = self.config.prior
        cache = str(self.dir.parent / ".cache")  # shared by the runs beside this one
        demos = Demonstrations(
            [e for e in self.demos.episodes],
            self.demos.feature_names,
            self.demos.dt,
            self.demos.provenance,
            self.demos.terminated,
        )
        if self.absorbing:
            demo_pair = self._demo_transitions()
            self.rewarder.pretrain_vae(demo_pair, epochs=prior.vae_epochs, seed=self.config.seed)
        else:
            self.rewarder.pretrain_vae(
                demos,
                epochs=prior.vae_epochs,
                seed=self.config.seed,
                cache_dir=cache,
                body=self.env.unwrapped.robot.name,
            )
        if prior.pretrain_steps <= 0:
            return
        obs, feats, nexts, xis, actions = self._random_transitions(prior.pretrain_steps)
        self.rewarder.pretrain_inverse_dynamics(
            feats, nexts, xis, actions, epochs=prior.inverse_epochs, seed=self.config.seed
        )
        if prior.policy_epochs > 0:
            device = self.agent.device
            xi_t = torch.as_tensor(xis, device=device)
            targets = self.rewarder.prior_actions(feats, xi_t)
            self.agent.fit_mean(
                torch.as_tensor(obs, device=device),
                xi_t,
                targets,
                epochs=prior.policy_epochs,
                batch_size=prior.policy_batch_size,
            )

    def _random_transitions(self, steps: int) -> tuple[np.ndarray, ...]:
        """``steps`` random-action transitions ``(obs, φ(s), φ(s'), ξ, a)`` for pre-training, on
        random bodies when the method adapts the morphology (float32 arrays)."""
        obs, feats, nexts, xis, actions = [], [], [], [], []
        rng = np.random.default_rng(self.config.seed + 7919)
        env = self.eval_env
        episode = 0
        while len(actions) < steps:
            xi = self.space.sample(rng) if self.method.adapts_morphology else self.space.default
            env.unwrapped.set_morphology(xi)
            ob, info = env.reset(seed=10_000_019 + episode)
            episode += 1
            phi = self._phi(info["features"])
            done = False
            while not done and len(actions) < steps:
                a = rng.uniform(-1.0, 1.0, len(self.act_low))
                next_ob, _, term, trunc, info = env.step(self._scale_action(a))
                if info.get("diverged"):
                    break
                nxt = self._phi(info["features"])
                obs.append(ob)
                feats.append(phi)
                nexts.append(nxt)
                xis.append(xi)
                actions.append(a)
                ob, phi = next_ob, nxt
                done = term or trunc
        return tuple(np.asarray(v, dtype=np.float32) for v in (obs, feats, nexts, xis, actions))

    # ------------------------------------------------------------------ acting
    def _scale_action(self, a: np.ndarray) -> np.ndarray:
        """SAC acts in [-1, 1]; the env's bounds may differ (the humanoid's are ±0.4)."""
        return rescale_action(a, self.act_low, self.act_high)

    def _run_episode(self, xi: np.ndarray) -> dict[str, Any]:
        """One training episode on ``xi``: act, store, update every step."""
        cfg, sched, st = self.config, self.config.schedule, self.state
        env = self.env
        env.unwrapped.set_morphology(xi)
        obs, info = env.reset(seed=cfg.seed * 1_000_003 + st.episodes)
        st.initial_states = (st.initial_states + [obs.tolist()])[-50:]
        phi = self._phi(info["features"])
        positions = [info["features"][self.phi_idx][self.pos_cols]]
        pwil = not self.rewarder.rewards_at_sampling_time
        if pwil:
            self.rewarder.reset_episode()
        ep_return, length, diverged, done = 0.0, 0, False, False
        while not done:
            if st.steps < sched.random_action_steps:
                a = self.rng.uniform(-1.0, 1.0, len(self.act_low))
            else:
                a = self.agent.act(obs, xi)
            next_obs, env_reward, term, trunc, info = env.step(self._scale_action(a))
            if info.get("diverged"):
                diverged = True
                break
            nphi = self._phi(info["features"])
            stored = self.rewarder.step_reward(nphi) if pwil else env_reward
            if self.absorbing and term:
                absorb = self._phi(info["features"], absorbing=True)
                absorb_stored = self.rewarder.step_reward(absorb) if pwil else 0.0
                self.replay.add_terminal(obs, a, xi, stored, phi, absorb, absorb_stored)
            else:
                self.replay.add(obs, a, next_obs, xi, term, stored, phi, nphi)
            positions.append(info["features"][self.phi_idx][self.pos_cols])
            obs, phi = next_obs, nphi
            ep_return += env_reward
            length += 1
            st.steps += 1
            done = term or trunc
            self._learn()
            if self._bar is not None:
                self._bar.update(1)
        self.optimizer.set_env_steps(st.steps)
        return {
            "positions": np.asarray(positions),
            "return": ep_return,
            "length": length,
            "diverged": diverged,
        }

    def _learn(self) -> None:
        """Rewarder step(s), auxiliary step(s), then SAC update(s) with rewards from the updated
        rewarder. One replay draw serves the rewarder (its first ``rewarder batch`` rows) and the
        first SAC update (its first ``sac.batch_size`` rows)."""
        cfg, st = self.config, self.state
        batch_size = cfg.sac.batch_size
        rewarder_batch = self.rewarder.config.batch_size
        if len(self.replay) < max(batch_size, rewarder_batch):
            return
        sac_on = st.steps >= cfg.schedule.rewarder_warmup_steps
        rewarder_on = self.rewarder.rewards_at_sampling_time
        if not (sac_on or rewarder_on):
            return
        device = self.agent.device
        drawn = self.replay.sample(max(batch_size, rewarder_batch), device=device)
        fused = self._step(drawn) if self._step is not None and sac_on else None
        if fused is not None:  # the whole step in one (compiled) call: coil/experiment/learner
            r_info, info, reward = fused
            if st.steps % 100 == 0:
                self._last_losses = {
                    **{f"rewarder/{k}": v for k, v in dict(r_info or {}).items()},
                    **{f"sac/{k}": v for k, v in dict(info).items()},
                    "sac/reward_mean": float(reward.mean()),
                }
            return
        parts = []  # the rewarder's statistics: lazy mappings, read (synced) only when logged
        if rewarder_on:
            for k in range(cfg.rewarder.updates_per_step):
                agent = drawn if k == 0 else self.replay.sample(rewarder_batch, device=device)
                idx = torch.randint(0, len(self.demo_feat), (rewarder_batch,), device=device)
                parts = [
                    self.rewarder.update(
                        self.demo_feat[idx],
                        self.demo_next[idx],
                        agent["feat"][:rewarder_batch],
                        agent["next_feat"][:rewarder_batch],
                    )
                ]
            for _ in range(cfg.prior.inverse_updates_per_step):
                parts.append(self.rewarder.update_auxiliary(drawn))
        losses = {k: v for part in parts for k, v in part.items()} if not sac_on else None
        if losses is not None:
            self._last_losses = {f"rewarder/{k}": v for k, v in losses.items()}
            return
        extra_loss = self.rewarder.actor_extra_loss()
        for k in range(cfg.sac.updates_per_step):
            source = drawn if k == 0 else self.replay.sample(batch_size, device=device)
            batch = {name: value[:batch_size] for name, value in source.items()}
            if rewarder_on:
                batch["reward"] = self.rewarder.reward(batch["feat"], batch["next_feat"]).reshape(
                    -1
                )
            else:
                batch["reward"] = batch["env_reward"]
            info = self.agent.update(batch, actor_extra_loss=extra_loss)
        if st.steps % 100 == 0:  # reading losses syncs devices: do it sparingly
            self._last_losses = {
                **{f"rewarder/{k}": v for part in parts for k, v in part.items()},
                **{f"sac/{k}": v for k, v in dict(info).items()},
                "sac/reward_mean": float(batch["reward"].mean()),
            }

    # ------------------------------------------------------------------ morphology
    def _next_morphology(self) -> np.ndarray:
        st, sched = self.state, self.config.schedule
        history = [(np.asarray(x), float(y)) for x, y in st.history]
        if not self.method.adapts_morphology:
            return self.space.default
        if st.steps < sched.morphology_warmup_steps:
            return self.space.sample(self.rng)
        if self.method.optimizer == "qfunction" and st.initial_states:
            self.optimizer.set_initial_states(np.asarray(st.initial_states))
        return self.optimizer.propose(history)

    def best_morphology(self) -> np.ndarray:
        history = [(np.asarray(x), float(y)) for x, y in self.state.history]
        if not history or not self.method.adapts_morphology:
            return self.space.default
        if self.method.optimizer == "qfunction" and self.state.initial_states:
            self.optimizer.set_initial_states(np.asarray(self.state.initial_states))
        return self.optimizer.best(history)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, xi: np.ndarray, episodes: int, seed: int = 2_000_003) -> dict[str, Any]:
        """Deterministic episodes on ``xi``: distance of each, and of all frames stacked."""
        env = self.eval_env
        env.unwrapped.set_morphology(xi)
        runs, returns = [], []
        for i in range(episodes):
            obs, info = env.reset(seed=seed + i)
            frames = [info["features"][self.phi_idx][self.pos_cols]]
            done, ret = False, 0.0
            while not done:
                a = self.agent.act(obs, xi, deterministic=True)
                obs, r, term, trunc, info = env.step(self._scale_action(a))
                if info.get("diverged"):
                    break
                frames.append(info["features"][self.phi_idx][self.pos_cols])
                ret += r
                done = term or trunc
            runs.append(np.asarray(frames))
            returns.append(ret)
        ground = self.config.metric.ground
        per_episode = episode_distances(runs, self.demo_positions, ground)
        stacked = wasserstein(np.concatenate(runs), np.concatenate(self.demo_positions), ground)
        return {
            "distance_mean": float(per_episode.mean()),
            "distance_std": float(per_episode.std()),
            "distance_stacked": float(stacked),
            "return_mean": float(np.mean(returns)),
            "length_mean": float(np.mean([len(r) - 1 for r in runs])),
        }

    # ------------------------------------------------------------------ the loop
    def run(self, resume: bool = False) -> dict[str, Any]:
        """Algorithm 1 up to ``schedule.total_steps``: episodes on the current body ξ, its score
        y(ξ) when its block ends, the next body from the optimiser; evaluations and checkpoints
        on schedule; a final evaluation of the best body. Episode distances are computed on a
        worker beside the learner and collected before anything needs them."""
        self._prepare(resume)
        st, sched = self.state, self.config.schedule
        started = time.perf_counter() - st.wall_s
        distances = EpisodeDistances(self.demo_positions, self.config.metric.ground)
        try:
            while st.steps < sched.total_steps:
                xi = np.asarray(st.xi)
                t0 = time.perf_counter()
                result = self._run_episode(xi)
                st.episodes += 1
                self._queue_episode(result, xi, time.perf_counter() - t0, distances)
                self._log_losses()
                if self._block_complete(distances):
                    self._log_distances(distances.collect())
                    self._score_morphology(xi)
                if st.episodes % sched.eval_every_episodes == 0:
                    self._evaluate_and_log()
                st.wall_s = time.perf_counter() - started
                checkpoint = st.episodes % sched.checkpoint_every_episodes == 0
                if checkpoint or st.steps >= sched.total_steps:
                    self._log_distances(distances.collect())  # a checkpoint holds them all
                    self.save_checkpoint()
                else:
                    self._log_distances(distances.collect(wait=False))
            self._log_distances(distances.collect())
            if st.episodes % sched.eval_every_episodes != 0:
                self._evaluate_and_log()  # every run ends with an evaluation of its best ξ
        finally:
            distances.close()
            self._bar.close()
            self.logger.close()
        return self.finish()

    def _prepare(self, resume: bool) -> None:
        """Validate, then load the checkpoint or start the run directory and pre-train; open the
        logs and the progress bar."""
        cfg, sched = self.config, self.config.schedule
        cfg.validate()  # before anything is written
        if resume:
            check_demonstrations(self.dir, self.demos)
            self.load_checkpoint()
        else:
            if (self.dir / "checkpoint").exists():
                raise RunDirectoryError(
                    f"{self.dir} already holds a run; use --resume to continue "
                    "it or choose another --out"
                )
            self.dir.mkdir(parents=True, exist_ok=True)
            cfg.save(self.dir / "config.json")
            record_run_start(self.dir, self.demos)
            self.pretrain()
        st = self.state  # bound after a resume replaced it
        # purge what the killed run logged after its checkpoint (steps > st.steps), keep the rest
        self.logger = RunLogger(self.dir, purge_step=st.steps + 1 if resume else None)
        self.logger.truncate_after(st.episodes)
        self._bar = tqdm(
            total=sched.total_steps,
            initial=st.steps,
            unit="step",
            desc=f"{cfg.method} {cfg.task}",
            disable=not self.progress,
            smoothing=0.05,
            dynamic_ncols=True,
        )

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
        distances.submit(row, result["positions"] if measured else None)

    def _log_distances(self, ready: list[tuple[dict[str, Any], float]]) -> None:
        """Log collected episodes (in order); their distances join the block's."""
        for row, distance in ready:
            if math.isfinite(distance):
                self.state.block_distances.append(distance)
            self.logger.row("episodes", **{**row, "distance": distance})
            self.logger.scalars(
                row["steps"],
                "episode",
                {
                    "distance": distance,
                    "env_return": row["env_return"],
                    "steps_per_s": row["steps_per_s"],
                },
            )
            xi = " ".join(f"{v:.2g}" for v in self.state.xi)
            self._bar.set_postfix_str(
                f"ep {row['episode']} ξ[{xi}] dist {distance:.3f}", refresh=False
            )

    def _log_losses(self) -> None:
        st = self.state
        if any(k.startswith("sac/") for k in self._last_losses):
            self.logger.row(
                "losses",
                lenient=True,
                episode=st.episodes,
                steps=st.steps,
                **{k.replace("/", "_"): v for k, v in sorted(self._last_losses.items())},
            )
            self.logger.scalars(st.steps, "train", self._last_losses)

    def _block_complete(self, distances: EpisodeDistances) -> bool:
        """``N_ξ`` measured episodes on this body, or ``N_ξ`` episodes with at least one measured
        (diverged episodes do not count toward y)."""
        st, n_block = self.state, self.config.schedule.episodes_per_morphology
        measured = len(st.block_distances) + distances.measured
        return measured >= n_block or (st.episodes % n_block == 0 and measured > 0)

    def _score_morphology(self, xi: np.ndarray) -> None:
        """y(ξ) = mean distance of the block's episodes into the history; propose the next ξ."""
        st = self.state
        y = float(np.mean(st.block_distances))
        st.history.append([list(map(float, xi)), y])
        names = self.space.names
        self.logger.row(
            "morphologies",
            episode=st.episodes,
            steps=st.steps,
            index=len(st.history),
            y=y,
            **{f"xi_{n}": v for n, v in zip(names, xi, strict=True)},
        )
        self.logger.scalars(
            st.steps, "morphology", {"y": y, **dict(zip(names, map(float, xi), strict=True))}
        )
        st.block_distances = []
        st.xi = list(map(float, self._next_morphology()))

    def _evaluate_and_log(self) -> dict[str, Any]:
        st, sched = self.state, self.config.schedule
        xi_best = self.best_morphology()
        ev = self.evaluate(xi_best, sched.eval_episodes)
        st.best_eval = (
            ev["distance_stacked"]
            if st.best_eval is None
            else min(st.best_eval, ev["distance_stacked"])
        )
        self.logger.row(
            "evaluations",
            episode=st.episodes,
            steps=st.steps,
            **ev,
            baseline=self.baseline,
            **{f"xi_{n}": v for n, v in zip(self.space.names, xi_best, strict=True)},
        )
        self.logger.scalars(st.steps, "eval", {**ev, "baseline": self.baseline})
        return ev

    def finish(self) -> dict[str, Any]:
        st = self.state
        xi_best = self.best_morphology()
        hashes = {"policy.pt": write_bytes_atomic(self.dir / "policy.pt", self._agent_bytes())}
        evals = []
        path = self.logger.path("evaluations")
        if path.exists():
            from coil.experiment.logger import read_table

            evals = read_table(path)
        final = float(evals[-1]["distance_stacked"]) if evals else None
        summary = {
            "task": self.config.task,
            "method": self.config.method,
            "seed": self.config.seed,
            "steps": st.steps,
            "episodes": st.episodes,
            "morphologies": len(st.history),
            "diverged_episodes": st.diverged_episodes,
            "best_morphology": dict(zip(self.space.names, map(float, xi_best), strict=True)),
            "final_distance": final,
            "best_distance": st.best_eval,
            "demonstrations_baseline": self.baseline,
            "ground": self.config.metric.ground,
            "position_features": self.config.metric.positions,
            "wall_s": round(st.wall_s, 1),
            "tool_version": coil.__version__,
        }
        for name, value in (
            ("final_morphology.json", summary["best_morphology"]),
            ("summary.json", summary),
        ):
            hashes[name] = write_bytes_atomic(self.dir / name, json.dumps(value, indent=1).encode())
        record_run_files(self.dir, hashes)
        return summary

    def _agent_bytes(self) -> bytes:
        """The agent's checkpoint (what ``SAC.save`` writes), in memory."""
        return torch_bytes(self.agent.state_dict())

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self) -> None:
        """Write ``checkpoint/`` atomically: build ``checkpoint.tmp`` then swap it in."""
        tmp, final, old = (
            self.dir / "checkpoint.tmp",
            self.dir / "checkpoint",
            self.dir / "checkpoint.old",
        )
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        rng = {"loop": self.rng.bit_generator.state, "torch": torch.get_rng_state().tolist()}
        state = {
            "loop": self.state.__dict__,
            "optimizer": self.optimizer.state_dict(),
            "rng": rng,
            "env_np_random": None,
        }
        manifest = Manifest(tmp, CHECKPOINT_FORMAT)
        for name, data in (
            ("agent.pt", self._agent_bytes()),
            ("rewarder.pt", torch_bytes(self.rewarder.state_dict())),
            ("replay.npz", npz_bytes(self.replay.state_dict())),
            ("state.json", json.dumps(_encode(state)).encode()),
        ):
            manifest.record(name, write_bytes_atomic(tmp / name, data))
        manifest.write()  # last: a checkpoint directory with a manifest is complete
        if final.exists():
            shutil.rmtree(old, ignore_errors=True)
            os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)

    def load_checkpoint(self) -> None:
        """Restore the newest checkpoint, every file verified against its manifest first."""
        final, old = self.dir / "checkpoint", self.dir / "checkpoint.old"
        source = final if (final / "state.json").exists() else old
        if not (source / "state.json").exists():
            raise RunDirectoryError(f"{self.dir} has no checkpoint to resume from")
        files = ("agent.pt", "rewarder.pt", "replay.npz", "state.json")
        manifest = Manifest.read(source, CHECKPOINT_FORMAT)
        if manifest.exists:
            manifest.verify_all(files)
        else:
            print(
                f"coil: warning: {source} has no {manifest.path.name} (written by an older coil); "
                "its files are not verified",
                file=sys.stderr,
            )
        where = source / "state.json"
        state = _decode(read_json_object(where, "checkpoint state"))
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
                    f"{source / name}: does not fit this run ({_one_line(exc)})"
                ) from exc
        try:
            self.state = LoopState(**state["loop"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.rng.bit_generator.state = state["rng"]["loop"]
            torch.set_rng_state(torch.tensor(state["rng"]["torch"], dtype=torch.uint8))
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise IntegrityError(f"{where}: not a checkpoint state ({_one_line(exc)})") from exc


def load_run_config(run_dir: str | os.PathLike) -> RunConfig:
    """A run's ``config.json``, verified against the run's manifest."""
    path = Path(run_dir) / "config.json"
    if not Path(run_dir).is_dir():
        raise RunDirectoryError(f"{run_dir} is not a run directory (no such directory)")
    if not path.exists():
        raise RunDirectoryError(f"{run_dir} is not a run directory (no config.json)")
    verify_run(run_dir, ["config.json"])
    return RunConfig.load(path)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())[:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def is_finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)
