"""The bodies a finished run is judged on, and their distances (``recommendation.json``).

Each finished run gets 10 deterministic evaluation episodes of its final policy on the bodies a
recommendation rule picks (BO's box and tried minimisers for runs that adapt the body, the
default body always), in W₁ and W₂². That file is computed once and committed, so regenerating
the figures and tables needs no policy and takes seconds; it belongs to the run's current
``summary.json`` (its sha256), so a run done again is evaluated again.

BO's bodies are refitted on the run's history as its optimiser saw it
(:meth:`~coil.runs.rundir.RunDir.morphology_history`, probe observations of a ``coil-probe`` run
included, with their flag, where the loop placed them): exact from the checkpoint's
``state.json`` where the run (or the folder a collected run came from) still has one, else
from ``morphologies.csv`` and ``probes.csv`` (6 significant digits: committed runs carry no
checkpoint). ``recommendation.json`` names which (``history``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coil.config import RunConfig
from coil.config.device import apply_threads
from coil.envs.rollout import EVAL_SEED
from coil.errors import RunDirectoryError
from coil.io import read_json_object, sha256_file, write_bytes_atomic
from coil.metrics.wasserstein import PLAIN_RULE, demonstrations_baseline
from coil.morpho import OPTIMIZERS
from coil.morpho.bo import BayesianOptimizer
from coil.reproduce.spec import EVAL_EPISODES, GROUNDS
from coil.rl.sac import SAC
from coil.robots.morphology import MorphologySpace
from coil.runs.manifest import check_demonstrations, run_demonstrations
from coil.runs.rundir import RunDir
from coil.tasks import get_method, task_space
from coil.train.problem import Problem, deterministic

RECOMMENDATION = "recommendation.json"
#: ``(ξ, y)`` of a block, ``(ξ, y, "probe")`` of a probe (:mod:`coil.morpho.base`).
History = list[tuple]


# ------------------------------------------------------------------------------- the bodies
def read_history(run_dir: str | Path, source: str | Path | None = None) -> tuple[History, str]:
    """The run's (ξ, y) history as its optimiser saw it and the file it was read from: the
    record of ``source`` (the folder a collected run was copied from, whose checkpoint the copy
    leaves out) where that is the same finished run, else the run's own."""
    run = RunDir(run_dir)
    names = task_space(run.config().task).names
    if source is not None and _same_run(run, RunDir(source)):
        return RunDir(source).morphology_history(names)
    return run.morphology_history(names)


def _same_run(a: RunDir, b: RunDir) -> bool:
    """Whether two directories hold the same finished run (the same ``summary.json``)."""
    if not (a.finished and b.finished):
        return False
    return sha256_file(a / "summary.json") == sha256_file(b / "summary.json")


def _recommendation_case(
    run_dir: Path, source: str | Path | None = None
) -> tuple[str, RunConfig, History, str]:
    """Which bodies a run is evaluated on: ``"fixed"`` (no adaptation), ``"best"`` (an
    optimiser other than BO, or no history) or ``"bo"``; with the run's config and history
    (:func:`read_history`)."""
    config = RunDir(run_dir).config()
    method = get_method(config.method)
    if not method.adapts_morphology:
        return "fixed", config, [], ""
    history, where = read_history(run_dir, source)
    if not issubclass(OPTIMIZERS[method.optimizer], BayesianOptimizer) or not history:
        return "best", config, history, where
    return "bo", config, history, where


BODY_LABELS = {
    "fixed": ("default",),
    "best": ("reported", "default"),
    "bo": ("box", "tried", "best_y", "default"),
}


def body_labels(run_dir: Path) -> tuple[str, ...]:
    """The labels :func:`recommended_bodies` gives, without fitting a GP: all a cache check
    needs (the refits cost ~2 s per BO run, most of a regeneration's time)."""
    return BODY_LABELS[_recommendation_case(run_dir)[0]]


def recommended_bodies(
    run_dir: Path, source: str | Path | None = None
) -> dict[str, dict[str, Any]]:
    """The bodies to evaluate: for a BO run, ``box`` (BO's GP-mean minimiser over the box) and
    ``tried`` (the tried body with the lowest GP mean); the one the run reported (its rule: the
    ``bo.recommend`` of its config.json, ``box`` for runs from before the option) is its
    summary.json body, exact; the other is refitted on its history (:func:`read_history`).
    Every run also gets ``default``, the body the no-adaptation baselines train on: for an
    adaptive run it tells the cost of its body search (its policy on the baselines' body) from
    that of its body."""
    case, config, history, _ = _recommendation_case(run_dir, source)
    run = RunDir(run_dir)
    space = task_space(config.task)
    reported = np.array([run.summary()["best_morphology"][n] for n in space.names])
    if case == "fixed":
        # the body it trained on: the task's default, or the one --morphology pinned
        return {"default": {"xi": reported, "rule": "the run's own body (no adaptation)"}}
    default = {
        "xi": np.asarray(space.defaults, dtype=float),
        "rule": "the default body (the baselines'), for reference",
        "reported": False,
    }
    if case == "best":
        optimizer = get_method(config.method).optimizer
        return {
            "reported": {"xi": reported, "rule": f"{optimizer}'s best body", "reported": True},
            "default": default,
        }
    options = {
        **config.optimizer_options(),
        "recommend": (run.config_json().get("bo") or {}).get("recommend", "box"),
    }
    return {**_bo_bodies(space, config.seed, options, history, reported), "default": default}


def _bo_bodies(
    space: MorphologySpace,
    seed: int,
    options: dict[str, Any],
    history: History,
    reported: np.ndarray,
) -> dict[str, dict[str, Any]]:
    """BO's ``box`` and ``tried`` bodies (the rule's one is the ``reported`` body, its refit
    beside it) and ``best_y``, the tried body with the lowest observed y."""
    rule = BayesianOptimizer(space, seed=seed, **options).rule(len(history))
    x = np.stack([h[0] for h in history])
    y = np.array([h[1] for h in history])
    probe = np.array([len(h) == 3 for h in history])
    bodies: dict[str, dict[str, Any]] = {}
    for name, text in (
        ("box", "GP-mean minimiser over the box"),
        ("tried", "tried body with the lowest GP mean"),
    ):
        refit = BayesianOptimizer(space, seed=seed, **{**options, "recommend": name})
        xi = refit.best(history)
        body = {"xi": reported if rule == name else xi, "rule": text, "reported": rule == name}
        if rule == name:
            body["refit_xi"] = xi
        if name == "tried":
            k = int(np.argmin(np.abs(x - xi).sum(axis=1)))
            body.update(index=k + 1, y=float(y[k]), **({"probe": True} if probe[k] else {}))
        bodies[name] = body
    blocks = np.flatnonzero(~probe) if (~probe).any() else np.arange(len(y))
    # (a probe's y is another quantity than a block's: the lowest among blocks)
    k = int(blocks[np.argmin(y[blocks])])
    bodies["best_y"] = {
        "xi": x[k],
        "rule": "tried body with the lowest observed y (not evaluated, for reference)",
        "index": k + 1,
        "y": float(y[k]),
    }
    return bodies


def unevaluated_bodies(bodies: Iterable[str], cached: dict[str, Any] | None) -> list[str]:
    """The labels of ``bodies`` (:func:`recommended_bodies` or :func:`body_labels`) that
    ``cached`` (a ``recommendation.json``) has no distances for; all of them without a cache."""
    have = (cached or {}).get("bodies", {})
    return [
        label
        for label in bodies
        if label != "best_y" and not all(key in have.get(label, {}) for key in GROUNDS)
    ]


# ------------------------------------------------------------------------------- the scores
def scores_in_grounds(
    problem: Any,
    act: Callable[[np.ndarray, np.ndarray], np.ndarray],
    xi: np.ndarray,
    episodes: int,
    seed: int,
) -> dict[str, dict[str, Any]]:
    """``problem``'s scores of one set of ``act`` episodes on ``xi`` in each ground cost of
    ``GROUNDS`` (the rollouts do not depend on it, so they are run once).

    The grounds are scored in parallel threads: almost all of the time is POT's exact solve of
    the stacked 10 000 × 10 000 problem, which releases the GIL, so two grounds take the time of
    one on two cores."""
    runs, returns = problem.evaluation_episodes(act, xi, episodes, seed)
    with ThreadPoolExecutor(max_workers=len(GROUNDS)) as pool:
        scores = {
            key: pool.submit(problem.score, runs, returns, ground)
            for key, ground in GROUNDS.items()
        }
        return {key: future.result() for key, future in scores.items()}


@dataclass
class PolicyOnProblem:
    """A run's final policy on its imitation problem (no learners built)."""

    config: RunConfig
    problem: Problem
    agent: SAC

    @classmethod
    def load(cls, run_dir: Path, policy: Path) -> PolicyOnProblem:
        """The run's policy ``policy`` (its own ``policy.pt`` or a copy kept elsewhere, checked
        against the run's manifest) on its problem, with the demonstrations it trained on."""
        run = RunDir(run_dir)
        config = run.config().validate()
        run.verified_copy("policy.pt", policy)
        problem = Problem(config, run_demonstrations(run_dir))
        check_demonstrations(run_dir, problem.demos)
        return cls(config, problem, SAC.load(policy, device=config.device))

    @property
    def space(self) -> MorphologySpace:
        return self.problem.space

    @property
    def demo_positions(self) -> list[np.ndarray]:
        return self.problem.demo_positions

    def evaluate(self, xi: np.ndarray, episodes: int, seed: int) -> dict[str, dict[str, Any]]:
        """Deterministic episodes on ``xi`` in each ground cost (:func:`scores_in_grounds`)."""
        return scores_in_grounds(self.problem, deterministic(self.agent), xi, episodes, seed)


# ------------------------------------------------------------------------ recommendation.json
def evaluate_recommendations(
    run_dir: str | Path,
    source: str | Path | None = None,
    episodes: int = EVAL_EPISODES,
    cached: dict[str, Any] | None = None,
    bodies: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """``episodes`` deterministic episodes of the run's final policy (``policy.pt`` of
    ``source``, the folder the run was collected from, else its own) on each recommended body
    (``bodies``, default :func:`recommended_bodies`), distance in W₁ and W₂²; written to
    ``recommendation.json``. Bodies ``cached`` (an earlier result for the same policy and
    episodes) already has distances for are kept, not evaluated again."""
    run_dir = Path(run_dir)
    policy = Path(source or run_dir) / "policy.pt"
    if not policy.is_file():
        raise RunDirectoryError(f"{run_dir}: no policy to evaluate ({policy} is missing)")
    started = time.perf_counter()
    bodies = bodies if bodies is not None else recommended_bodies(run_dir, source)
    apply_threads(1)  # the policy's small networks run fastest on one thread
    run = PolicyOnProblem.load(run_dir, policy)
    history, where = read_history(run_dir, source)
    rule = {key: run.problem.distance_rule(ground) for key, ground in GROUNDS.items()}
    result: dict[str, Any] = {
        "format": "coil-recommendation",
        "format_version": 1,
        "task": run.config.task,
        "method": run.config.method,
        "seed": run.config.seed,
        "policy": "final policy (policy.pt)",
        "observations": len(history),
        "history": where,
        "episodes": episodes,
        "eval_seed": EVAL_SEED,
        "distance_rule": rule,
        "summary_sha256": sha256_file(run_dir / "summary.json"),
        "baseline": {
            key: float(demonstrations_baseline(run.demo_positions, ground))
            for key, ground in GROUNDS.items()
        },
        "policy_sha256": sha256_file(policy),
        "reported": next(
            (k for k, b in bodies.items() if b.get("reported")),
            "default" if "default" in bodies else "reported",
        ),
        "bodies": {},
    }
    same = cached is not None and all(
        cached.get(k) == result[k] for k in ("policy_sha256", "episodes", "eval_seed")
    )
    if same:  # a file from before the rule was recorded was made by the plain rule
        same = cached.get("distance_rule", dict.fromkeys(GROUNDS, PLAIN_RULE)) == rule
    kept = cached["bodies"] if same else {}
    for label, body in bodies.items():
        result["bodies"][label] = _body_entry(label, body, run, episodes, kept.get(label))
    earlier = cached.get("wall_s", 0) if same else 0  # the time of the bodies kept
    result["wall_s"] = round(time.perf_counter() - started + earlier, 1)
    write_bytes_atomic(run_dir / RECOMMENDATION, json.dumps(result, indent=1).encode())
    return result


def _body_entry(
    label: str,
    body: dict[str, Any],
    run: PolicyOnProblem,
    episodes: int,
    cached: dict[str, Any] | None,
) -> dict[str, Any]:
    """One body of ``recommendation.json``: how it was chosen, ξ, and its distances, taken from
    ``cached`` (the same body's earlier entry) where that has them, else evaluated."""
    names = run.space.names
    entry = {k: v for k, v in body.items() if k not in ("xi", "refit_xi")}
    entry["xi"] = dict(zip(names, map(float, body["xi"]), strict=True))
    if "refit_xi" in body:
        entry["refit_xi"] = dict(zip(names, map(float, body["refit_xi"]), strict=True))
    cached = cached or {}
    if label == "best_y":
        pass  # for reference, not evaluated
    elif cached.get("xi") == entry["xi"] and all(key in cached for key in GROUNDS):
        entry.update({key: cached[key] for key in GROUNDS})
    else:
        entry.update(run.evaluate(np.asarray(body["xi"]), episodes, seed=EVAL_SEED))
    return entry


def read_recommendation(run_dir: str | Path) -> dict[str, Any] | None:
    """``recommendation.json`` if it belongs to the run's current (verified) summary, else
    None."""
    run = RunDir(run_dir)
    path = run / RECOMMENDATION
    if not path.exists() or run.summary() is None:
        return None
    data = read_json_object(path, "recommendation")
    if data.get("summary_sha256") != sha256_file(run / "summary.json"):
        return None  # the run was redone since
    return data


def ensure_recommendation(
    run_dir: Path, source: str | Path | None = None, log: Callable[[str], None] = print
) -> dict[str, Any] | None:
    """The run's cached recommendation evaluation, completed (the bodies it lacks) where its
    policy exists (in ``source``, the folder it was collected from, else in the run); the
    cache as it is without one."""
    cached = read_recommendation(run_dir)
    if cached is not None and not unevaluated_bodies(body_labels(run_dir), cached):
        return cached  # complete: no GP refit needed to know it
    bodies = recommended_bodies(run_dir, source)
    todo = unevaluated_bodies(bodies, cached)
    if not todo:
        return cached
    if not (Path(source or run_dir) / "policy.pt").is_file():
        log(f"{run_dir}: no policy.pt to evaluate the {', '.join(todo)} body on")
        return cached
    log(f"evaluating bodies {', '.join(todo)} of {run_dir} ({EVAL_EPISODES} episodes each)")
    result = evaluate_recommendations(
        run_dir, source, episodes=EVAL_EPISODES, cached=cached, bodies=bodies
    )
    log(f"  done in {result['wall_s']:.0f} s")
    return result
