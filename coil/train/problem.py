"""The imitation problem of a run: the imitator's environment, its features and the demonstrations.

Everything here follows from the task and the metric settings alone — no networks, no replay —
so evaluating a policy, rendering a video or measuring a baseline builds a :class:`Problem` and
nothing else. The training loop builds one too and adds the learners around it.

What the demonstrations must be is checked here, before any distance is computed: their ``dt``
must be the environment's (frames are compared one to one, so demonstrations at another rate are
refused, not resampled), they must hold the features the task compares (the error names the
file), and every exact distance the run will solve must fit :data:`MAX_COST_CELLS` (the
network simplex needs a dense cost matrix: time and memory grow with its cells). With one
demonstration episode there is no baseline (``nan`` here, ``null`` in JSON files).

On a task whose episodes end when the robot falls (absorbing states), every distance of an
imitator's episode — evaluations, ``coil evaluate``, the reproduction's scores, y(ξ), probes —
counts the frames an episode did not live as the absorbing state (:meth:`Problem.early_end`,
:class:`coil.metrics.EarlyEnd`), so falling early is never closer than staying up.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from coil.config import RunConfig
from coil.demos.format import DemonstrationFormatError, Demonstrations
from coil.envs.rollout import EVAL_SEED, UnitActions, rollout
from coil.errors import ConfigError
from coil.markers import column_indices, is_position
from coil.metrics.wasserstein import (
    PLAIN_RULE,
    EarlyEnd,
    absorbing_cost,
    demonstrations_baseline,
    episode_distances,
    wasserstein,
)
from coil.tasks import Task, get_task

#: The largest exact distance a run solves, in cost-matrix cells (rows × columns), unless the
#: environment variable ``COIL_MAX_COST_CELLS`` says otherwise. 4·10⁸ cells: about 6.4 GB for
#: the cost and transport matrices (8 bytes each per cell); the cheetah's evaluation, 10 010 ×
#: 10 010 frames (10⁸ cells), takes 2–3 minutes of network simplex.
MAX_COST_CELLS = 400_000_000
BYTES_PER_CELL = 16


def max_cost_cells() -> int:
    """:data:`MAX_COST_CELLS`, or ``COIL_MAX_COST_CELLS`` when set (a positive integer)."""
    text = os.environ.get("COIL_MAX_COST_CELLS", "").strip()
    if not text:
        return MAX_COST_CELLS
    try:
        value = int(float(text))
    except ValueError:
        value = 0
    if value < 1:
        raise ConfigError(f"COIL_MAX_COST_CELLS = {text[:40]!r}; expected a positive integer")
    return value


#: ``act(obs, xi)``: an action for an observation on body ξ.
BodyPolicy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def deterministic(agent: Any) -> BodyPolicy:
    """``act(obs, xi)``: the agent's deterministic action, what evaluations score."""
    return lambda obs, xi: agent.act(obs, xi, deterministic=True)


class Problem:
    """Task, features φ and demonstrations of a run, as its config selects them.

    ``phi(features)`` is the rewarder's input for one state (with the absorbing indicator on
    terminating tasks); ``positions(features)`` the marker positions the distance compares.
    """

    def __init__(self, config: RunConfig, demos: Demonstrations | None = None) -> None:
        self.config = config
        self.task: Task = get_task(config.task)
        if config.metric.ground not in ("euclidean", "sqeuclidean"):
            raise ValueError(
                f"metric.ground is {config.metric.ground!r}; expected 'euclidean' or 'sqeuclidean'"
            )
        self.ground = config.metric.ground
        self.eval_env = self.make_env()
        base = self.eval_env.unwrapped
        self.space = base.robot.space
        #: the body a method without adaptation trains on: the pinned one, else the default
        self.start_body = (
            self.space.default
            if config.morphology is None
            else self.space.parse(config.morphology, "morphology")
        )
        metric = config.metric
        selection = self.task.selection(metric.positions, metric.velocities, metric.frame)
        self.phi_names = selection.names(base.robot.layout)
        self.phi_idx = column_indices(base.feature_names, self.phi_names)
        self.pos_cols = np.array([i for i, n in enumerate(self.phi_names) if is_position(n)])
        self.absorbing = self.task.absorbing
        #: markers the distance compares (``limb/marker`` with a position among φ's columns)
        self.markers = len({self.phi_names[i].rsplit("/", 2)[0] for i in self.pos_cols})
        self.feat_dim = len(self.phi_names) + int(self.absorbing)
        given = demos if demos is not None else self.task.demos()
        self.check_dt(given, base.dt)
        self.demos = self._select(given)
        self.demo_positions = [e[:, self.pos_cols] for e in self.demos.episodes]
        self.check_sizes(config.schedule.eval_episodes, "schedule.eval_episodes")
        self.baseline = (  # nan: one episode has no baseline (null in summary.json)
            demonstrations_baseline(self.demo_positions, self.ground)
            if len(self.demo_positions) > 1
            else float("nan")
        )

    # ------------------------------------------------------------------ checks
    def _where(self, demos: Demonstrations) -> str:
        source = demos.source or {}
        return source.get("path") or f"the demonstrations of task {self.config.task}"

    def check_dt(self, demos: Demonstrations, env_dt: float) -> None:
        """Refuse demonstrations recorded at another rate than the environment steps: the
        distance compares frames one to one, so their speeds would not be comparable."""
        if not math.isclose(demos.dt, env_dt, rel_tol=1e-6):
            raise DemonstrationFormatError(
                f"{self._where(demos)}: dt = {demos.dt:g} s per frame, but task "
                f"{self.config.task}'s environment steps {env_dt:g} s; demonstrations must be "
                f"recorded (or resampled) at {env_dt:g} s per frame"
            )

    def _select(self, demos: Demonstrations) -> Demonstrations:
        """``demos`` restricted to the features this problem compares, or an error naming the
        file and what it lacks."""
        try:
            return demos.select(self.phi_names)
        except KeyError as exc:
            have = set(demos.feature_names)
            missing = [n for n in self.phi_names if n not in have]
            more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
            shown = ", ".join(missing[:3]) + more
            raise DemonstrationFormatError(
                f"{self._where(demos)} lacks {len(missing)} of the {len(self.phi_names)} "
                f"features task {self.config.task} compares ({shown}); recorded on another "
                "robot, or with other metric.positions / metric.velocities?"
            ) from exc

    def episode_frames(self) -> int | None:
        """Frames of the longest episode (its steps + the initial state); ``None`` when the
        environment sets no limit."""
        limit = self.config.schedule.max_episode_steps or self.eval_env.spec.max_episode_steps
        return None if limit is None else int(limit) + 1

    def check_sizes(self, eval_episodes: int, setting: str) -> None:
        """Refuse, before any work, an exact distance larger than :func:`max_cost_cells`: the
        baseline's (two longest demonstration episodes), an episode's, and an evaluation's
        (``eval_episodes`` episodes stacked; ``setting`` names where that number comes from)."""
        lengths = sorted((len(e) for e in self.demo_positions), reverse=True)
        frames, demo = self.episode_frames(), sum(lengths)
        where = self._where(self.demos)
        steps = "schedule.max_episode_steps + 1"
        checks = []
        if frames is not None:
            checks += [
                (
                    eval_episodes * frames,
                    demo,
                    f"an evaluation ({setting} = {eval_episodes} episodes × {frames} frames, "
                    f"{steps}) against the {demo:,} frames of {where}",
                ),
                (frames, demo, f"a training episode ({frames} frames) against {where}"),
            ]
        if len(lengths) > 1:
            checks.append((lengths[0], lengths[1], f"the baseline between two episodes of {where}"))
        limit = max_cost_cells()
        for rows, cols, what in checks:
            cells = rows * cols
            if cells > limit:
                raise ConfigError(
                    f"the exact distance of {what} needs a {rows:,} × {cols:,} cost matrix "
                    f"({cells:.2g} cells, about {cells * BYTES_PER_CELL / 1e9:.3g} GB); the limit "
                    f"is {limit:.2g} cells (COIL_MAX_COST_CELLS): use fewer or shorter "
                    "episodes, or raise the limit"
                )

    def make_env(self) -> gym.Env:
        """A fresh imitator environment, acting in [-1, 1]ⁿ (SAC's action box).

        Always wrapped, even where the box already is [-1, 1]ⁿ: the rescaling's rounding is part
        of every recorded run, so skipping it would change their numbers."""
        kwargs = {}
        if self.config.schedule.max_episode_steps is not None:
            kwargs["max_episode_steps"] = self.config.schedule.max_episode_steps
        if self.config.metric.frame != "world":  # the world frame: the env's own default
            kwargs["feature_frame"] = self.config.metric.frame
        return UnitActions(self.task.make_env(**kwargs))

    def early_end(self, ground: str | None = None) -> EarlyEnd | None:
        """How an episode that ends before the step limit is scored in ``ground`` (the run's by
        default): on a task whose episodes end when the robot falls, padded with the absorbing
        state (:class:`EarlyEnd`) — the distance's counterpart of the rewarder's DAC absorbing
        states; ``None`` (every frame as lived) on a task that never ends early."""
        if not self.absorbing:
            return None
        frames = self.episode_frames()
        if frames is None:
            raise ConfigError(
                f"task {self.config.task} ends an episode when the robot falls, but its "
                "environment sets no step limit to score a fall against; set "
                "schedule.max_episode_steps"
            )
        return EarlyEnd(frames, absorbing_cost(self.markers, ground or self.ground))

    def distance_rule(self, ground: str | None = None) -> str:
        """The rule that made this problem's distances, in words (results record it)."""
        early = self.early_end(ground)
        return PLAIN_RULE if early is None else early.describe()

    # ------------------------------------------------------------------ features
    def phi(self, full: np.ndarray, absorbing: bool = False) -> np.ndarray:
        """φ(s) from the env's full feature vector; ``absorbing``: the DAC state s_abs."""
        phi = full[self.phi_idx]
        if self.absorbing:
            phi = np.append(phi, 0.0)
            if absorbing:
                phi[:] = 0.0
                phi[-1] = 1.0
        return phi

    def positions(self, full: np.ndarray) -> np.ndarray:
        """The marker positions of one state that the distance compares."""
        return full[self.phi_idx][self.pos_cols]

    @functools.cached_property
    def demo_transitions(self) -> tuple[np.ndarray, np.ndarray]:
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

    # ------------------------------------------------------------------ evaluation
    def evaluate(
        self, act: BodyPolicy, xi: np.ndarray, episodes: int, seed: int = EVAL_SEED
    ) -> dict[str, Any]:
        """``episodes`` episodes of ``act(obs, xi)`` (deterministic for a fair score) on body
        ``xi``: the distance of each to the demonstrations, and of all their frames stacked."""
        return self.score(*self.evaluation_episodes(act, xi, episodes, seed))

    def evaluation_episodes(
        self, act: BodyPolicy, xi: np.ndarray, episodes: int, seed: int = EVAL_SEED
    ) -> tuple[list[np.ndarray], list[float]]:
        """The compared marker positions of each episode, and its return."""
        runs, returns, frames, ret = [], [], [], 0.0
        walk = rollout(self.eval_env, lambda obs: act(obs, xi), episodes, seed, morphology=xi)
        for step in walk:
            if not step.diverged:  # a diverged step has no features; its episode ends there
                frames.append(self.positions(step.info["features"]))
                ret += step.reward
            if step.done:
                runs.append(np.asarray(frames))
                returns.append(ret)
                frames, ret = [], 0.0
        return runs, returns

    def score(
        self, runs: list[np.ndarray], returns: list[float], ground: str | None = None
    ) -> dict[str, Any]:
        """Distances of evaluation episodes to the demonstrations: per episode, and stacked
        (an episode that ended early padded, :meth:`early_end`); in the run's ground cost
        unless ``ground`` names another."""
        ground = ground or self.ground
        early = self.early_end(ground)
        per_episode = episode_distances(runs, self.demo_positions, ground, early_end=early)
        absorbed = (
            {}
            if early is None
            else {
                "absorbed": sum(early.missing(len(r)) for r in runs),
                "absorbing_cost": early.cost,
            }
        )
        stacked = wasserstein(
            np.concatenate(runs), np.concatenate(self.demo_positions), ground, **absorbed
        )
        return {
            "distance_mean": float(per_episode.mean()),
            "distance_std": float(per_episode.std()),
            "distance_stacked": float(stacked),
            "return_mean": float(np.mean(returns)),
            "length_mean": float(np.mean([len(r) - 1 for r in runs])),
        }
