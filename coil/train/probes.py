"""Probe episodes: score candidate bodies with the current policy between blocks.

Training a body costs a block of ``N_ξ`` learning episodes, so in a 60 000-step run BO sees a
dozen bodies. The policy is conditioned on ξ, so once it has trained on a few bodies it can be
asked how it does on others: after a block whose next body the optimiser chooses, the optimiser
names ``probe.bodies`` candidates (:meth:`~coil.morpho.base.MorphologyOptimizer.probe_candidates`;
BO: the top-q of its batch LCB), the policy runs ``probe.episodes`` deterministic episodes on
each (:meth:`~coil.train.problem.Problem.evaluation_episodes`, on the evaluation env), and
each candidate's mean episode distance (the same exact distance as a training episode's, on the
distance worker) joins the optimiser's history as a probe observation ``(ξ, y, "probe")``. Then
the optimiser proposes the next training body from that enlarged history. One mechanism for
every optimiser; what each makes of probes is its own (see :mod:`coil.morpho.base`).

What a probe leaves alone: no learning step, nothing in the replay or the rewarder's data, and
none of the training's random streams (deterministic actions; reset seeds ``PROBE_SEED + i``,
the same for every candidate, so candidates are compared on the same starts, and apart from the
evaluation seeds so that the bodies are not chosen on the evaluation's own starts; the
candidates' draws from a generator seeded by the run's seed and the round). A run with probes
and the same training bodies trains bit-identical networks (``tests/test_probes.py``).

Rounds happen inside an episode end, before its checkpoint, so a run killed during one resumes
from the episode end before and redoes the round exactly. The loop keeps the probes that entered
the history in ``LoopState.probes`` (``[ξ, y, after]``: ``after`` blocks preceded them, which
places them in the history); every probe is a row of ``probes.csv``.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from coil.config import RunConfig
from coil.metrics.background import EpisodeDistances
from coil.morpho.base import MorphologyOptimizer, OptimizerContext
from coil.rl.sac import SAC
from coil.robots.morphology import MorphologySpace
from coil.tasks import Method
from coil.train.problem import Problem, deterministic

#: Reset seeds of probe episodes (episode ``i`` of every candidate uses ``PROBE_SEED + i``).
PROBE_SEED = 3_000_017
#: Mixed with the run's seed and the round into the candidates' generator.
PROBE_STREAM = 23


class ProbedState(Protocol):
    """The loop's progress as a round reads and extends it (``probes``: ``[ξ, y, after]``)."""

    steps: int
    episodes: int
    history: list[list]
    probes: list[list]


class ProbedLoop(Protocol):
    """What a probe round reads of the loop (:class:`~coil.train.loop.CoImitation`, which
    imports this module: the loop is seen through this view, never imported)."""

    config: RunConfig
    method: Method
    optimizer: MorphologyOptimizer
    agent: SAC
    problem: Problem

    @property
    def state(self) -> ProbedState: ...

    @property
    def space(self) -> MorphologySpace: ...

    def next_body_from_optimizer(self) -> bool: ...

    def episode_measures_body(self) -> bool: ...

    def optimizer_history(self) -> list[tuple]: ...

    def optimizer_context(self) -> OptimizerContext: ...


def probes_due(loop: ProbedLoop) -> bool:
    """Whether a block that ended now is followed by a probe round: probes are on, the next
    body is the optimiser's, the policy is trained (what a probe measures), a training block
    follows, and this block is an ``every``-th one."""
    st, cfg = loop.state, loop.config
    return (
        cfg.probe_bodies() > 0
        and loop.method.adapts_morphology
        and loop.next_body_from_optimizer()
        and loop.episode_measures_body()
        and st.steps < cfg.schedule.total_steps
        and len(st.history) % cfg.probe.every == 0
    )


def probe_round(loop: ProbedLoop, distances: EpisodeDistances) -> list[dict[str, Any]]:
    """One round: candidates from the optimiser, their episodes, their distances (on the
    loop's distance worker, each computed while the next candidate runs); the probes with a
    distance join ``loop.state.probes``. Returns the rows of ``probes.csv``, in order."""
    st, cfg = loop.state, loop.config
    if len(distances):
        raise RuntimeError("a probe round started with training episodes still unscored")
    seed = np.random.SeedSequence([cfg.seed, PROBE_STREAM, len(st.history)]).generate_state(1)
    candidates = loop.optimizer.probe_candidates(
        loop.optimizer_history(), cfg.probe_bodies(), loop.optimizer_context(), seed=int(seed[0])
    )
    returns, lengths = [], []
    for k, xi in enumerate(candidates):
        runs, rets = run_probe(loop, xi)
        for positions in runs:
            distances.submit(k, positions if len(positions) >= 2 else None)
        returns.append(float(np.mean(rets)))
        lengths.append(float(np.mean([len(r) - 1 for r in runs])))
    per_body: dict[int, list[float]] = {}
    for k, distance in distances.collect(wait=True):
        if math.isfinite(distance):
            per_body.setdefault(k, []).append(distance)
    rows = []
    for k, xi in enumerate(candidates):
        y = float(np.mean(per_body[k])) if k in per_body else float("nan")
        if math.isfinite(y):
            st.probes.append([list(map(float, xi)), y, len(st.history)])
        rows.append(
            {
                "episode": st.episodes,
                "steps": st.steps,
                "round": len(st.history),
                "probe": k,
                "y": y,
                "used": int(math.isfinite(y)),
                "return_mean": returns[k],
                "length_mean": lengths[k],
                **{f"xi_{n}": float(v) for n, v in zip(loop.space.names, xi, strict=True)},
            }
        )
    return rows


def run_probe(loop: ProbedLoop, xi: np.ndarray) -> tuple[list[np.ndarray], list[float]]:
    """The probe episodes of one candidate: compared marker positions and returns."""
    act = deterministic(loop.agent)
    return loop.problem.evaluation_episodes(act, xi, loop.config.probe.episodes, PROBE_SEED)
