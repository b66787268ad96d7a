"""The paper's cheetah claims, judged on finished runs: statistics over seeds and verdicts.

Reads what a committed run keeps (``config.json``, ``summary.json``, the CSVs and
``recommendation.json``), never a policy or checkpoint. Numbers are mean ± population std over
the *finished* seeds; a claim with fewer than 3 finished seeds per method is "not decidable
yet".

Verdict rules (W₁, each run's final evaluation, as the paper plots):
- "A ends well below B": holds when mean_A + std_A < mean_B − std_B; does not hold when
  mean_A ≥ mean_B; otherwise not decidable at this budget (the spreads overlap).
- "all methods end even": holds when the range of the means is at most the largest std; does not
  hold otherwise.
- "shin or foot toward zero": per seed and leg, min(shin, foot) of the reported body below
  ``NEAR_ZERO`` × that segment's default; holds when every seed does so in both legs (a 2-segment
  leg exactly), does not hold when some seed does it in neither leg, else not decidable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coil.morpho.bo import BayesianOptimizer
from coil.reproduce.collect import select
from coil.reproduce.recommend import read_recommendation
from coil.results.plots import RunRecord, mean_std_over_seeds
from coil.runs.rundir import RunDir
from coil.tasks import get_method, task_space

MIN_SEEDS = 3
NEAR_ZERO = 0.2  # of the segment's default length
HOLDS, FAILS, UNDECIDED = "holds", "does not hold", "not decidable"


def number(x: float | None, digits: int = 3) -> str:
    """A number in a table: ``digits`` decimals, a dash where there is none."""
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


@dataclass
class Stat:
    """Mean ± population std over seeds."""

    values: list[float]

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return float(np.mean(self.values)) if self.values else math.nan

    @property
    def std(self) -> float:
        return float(np.std(self.values)) if self.values else math.nan

    def text(self, digits: int = 3) -> str:
        if not self.values:
            return "—"
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f} (n={self.n})"


# ----------------------------------------------------------------------------------- verdicts
def below_verdict(a: Stat, b: Stat, min_seeds: int = MIN_SEEDS) -> str:
    """Whether A ends well below B (see the module text)."""
    if min(a.n, b.n) < min_seeds:
        return f"{UNDECIDED} yet (n < {min_seeds})"
    if a.mean >= b.mean:
        return FAILS
    if a.mean + a.std < b.mean - b.std:
        return HOLDS
    return f"{UNDECIDED} at this budget (spreads overlap)"


def even_verdict(stats: Sequence[Stat], min_seeds: int = MIN_SEEDS) -> str:
    """Whether every method ends even: the means' range within the largest std."""
    if min(s.n for s in stats) < min_seeds:
        return f"{UNDECIDED} yet (n < {min_seeds})"
    means = [s.mean for s in stats]
    return HOLDS if max(means) - min(means) <= max(s.std for s in stats) else FAILS


def near_zero_legs(morphology: dict[str, float], defaults: dict[str, float]) -> dict[str, float]:
    """Per leg (b, f): min(shin, foot) / its default, the smaller ratio of the two."""
    out = {}
    for leg in ("b", "f"):
        ratios = [morphology[f"{leg}{seg}"] / defaults[f"{leg}{seg}"] for seg in ("shin", "foot")]
        out[leg] = float(min(ratios))
    return out


def shin_foot_verdict(legs: Sequence[dict[str, float]], min_seeds: int = MIN_SEEDS) -> str:
    if len(legs) < min_seeds:
        return f"{UNDECIDED} yet (n < {min_seeds})"
    both = [all(r < NEAR_ZERO for r in seed.values()) for seed in legs]
    neither = [all(r >= NEAR_ZERO for r in seed.values()) for seed in legs]
    if all(both):
        return HOLDS
    if any(neither):
        return FAILS
    return f"{UNDECIDED} (some seeds in one leg only)"


# ----------------------------------------------------------------------------------- bodies
def recommendation(run: RunRecord) -> dict[str, Any] | None:
    """The run's ``recommendation.json`` (:func:`~coil.reproduce.recommend.read_recommendation`)."""
    return read_recommendation(run.path)


def body_of(run: RunRecord, label: str) -> dict[str, Any]:
    """Body ``label`` of the run's ``recommendation.json`` (empty where it has none)."""
    return ((recommendation(run) or {}).get("bodies") or {}).get(label, {})


def reported_key(run: RunRecord) -> str:
    """Which body of ``recommendation.json`` the run reported (box for runs from before the
    rule option; the default body without adaptation)."""
    rec = recommendation(run)
    if rec is not None and "reported" in rec:
        return rec["reported"]
    return "box" if get_method(run.method).adapts_morphology else "default"


def headline_key(run: RunRecord) -> str:
    """The body the claims compare for every run alike: the README's default rule (BO's
    ``auto``: the GP-mean minimiser over the box from 10 observations per parameter, else the
    best tried body) applied to the run's observation count, whatever rule the run itself
    used; a run without BO: the body it reported."""
    rec = recommendation(run)
    if rec is None or "box" not in rec.get("bodies", {}):
        return reported_key(run)
    return BayesianOptimizer(task_space(run.task), recommend="auto").rule(rec["observations"])


def eval_stat(
    runs: Sequence[RunRecord], task: str, method: str, ground: str, label: str | None = None
) -> Stat:
    """The 10-episode re-evaluation (``recommendation.json``) of the reported body, or of the
    body labelled ``label`` (``default``, ``tried``, ``box``)."""
    values = []
    for r in select(runs, task, method):
        body = body_of(r, label or reported_key(r))
        if ground in body:
            values.append(float(body[ground]["distance_stacked"]))
    return Stat(values)


def headline_stat(runs: Sequence[RunRecord], task: str, method: str, ground: str = "W1") -> Stat:
    """10-episode distances of each run's :func:`headline_key` body (one rule for all)."""
    values = []
    for r in select(runs, task, method):
        body = body_of(r, headline_key(r))
        if ground in body:
            values.append(float(body[ground]["distance_stacked"]))
    return Stat(values)


# ----------------------------------------------------------------------------------- crossover
def crossover(
    runs: Sequence[RunRecord], task: str = "cheetah-2to3", a: str = "coil", b: str = "sail"
) -> dict[str, Any]:
    """Where ``a``'s mean distance over its seeds falls below ``b``'s over steps."""
    curves = {}
    for method in (a, b):
        chosen = select(runs, task, method)
        curves[method] = mean_std_over_seeds(
            [(r.evaluations["steps"], r.evaluations["distance_stacked"]) for r in chosen]
        )
    (sa, ma, _), (sb, mb, _) = curves[a], curves[b]
    if not len(sa) or not len(sb):
        return {"text": f"not measurable: {a} or {b} has no finished seed"}
    grid = np.intersect1d(sa, sb)
    if not len(grid):
        return {"text": f"not measurable: {a} and {b} share no evaluation step"}
    below = np.interp(grid, sa, ma) < np.interp(grid, sb, mb)
    first = int(grid[np.argmax(below)]) if below.any() else None
    stays = None
    for k in range(len(grid)):
        if below[k:].all():
            stays = int(grid[k])
            break
    n = f"{a} {len(select(runs, task, a))}, {b} {len(select(runs, task, b))} seeds"
    if first is None:
        text = f"{a}'s mean never falls below {b}'s up to {int(grid[-1])} steps ({n})"
    elif stays is None:
        text = f"first below at {first} steps, above again by the end ({n})"
    else:
        text = (
            f"first below at {first} steps; below from {stays} steps to the end "
            f"({int(grid[-1])}) ({n})"
        )
    return {"first_below": first, "below_from": stays, "last_step": int(grid[-1]), "text": text}


# ----------------------------------------------------------------------------------- the claims
def claims(runs: Sequence[RunRecord]) -> list[dict[str, str]]:
    """Each cheetah claim of the paper: what the runs show and the verdict, every run scored
    on the same rule (:func:`headline_key`), with BO's two bodies side by side."""

    def per_body(task: str, methods: Sequence[str], label: str) -> str:
        adaptive = [m for m in methods if get_method(m).adapts_morphology]
        return "; ".join(f"{m} {eval_stat(runs, task, m, 'W1', label).text()}" for m in adaptive)

    def cols(task: str, methods: Sequence[str]) -> dict[str, str]:
        return {
            "W1": "; ".join(f"{m} {headline_stat(runs, task, m).text()}" for m in methods),
            "box": per_body(task, methods, "box"),
            "tried": per_body(task, methods, "tried"),
            "W2sq": "; ".join(
                f"{m} {headline_stat(runs, task, m, 'W2sq').text()}" for m in methods
            ),
        }

    out = []
    a, b = headline_stat(runs, "cheetah-2to3", "coil"), headline_stat(runs, "cheetah-2to3", "sail")
    out.append(
        {
            "claim": "2to3: coil ends well below sail (Fig. 5a)",
            **cols("cheetah-2to3", ("coil", "sail")),
            "verdict": below_verdict(a, b),
        }
    )
    out.append(_shin_foot_claim(runs))
    methods = ("coil", "sail", "gail")
    stats = [headline_stat(runs, "cheetah-3to2", m) for m in methods]
    out.append(
        {
            "claim": "3to2: all methods end even (Fig. 5b)",
            **cols("cheetah-3to2", methods),
            "verdict": even_verdict(stats),
        }
    )
    sail, gail = stats[1], stats[2]
    out.append(
        {
            "claim": "3to2 without adaptation: sail beats gail (Fig. 4)",
            **cols("cheetah-3to2", ("sail", "gail")),
            "verdict": below_verdict(sail, gail),
        }
    )
    return out


def _shin_foot_claim(runs: Sequence[RunRecord]) -> dict[str, str]:
    """Fig. 8's claim on the body the rule picks for each 2to3 coil seed."""
    space = task_space("cheetah-2to3")
    defaults = dict(zip(space.names, space.defaults, strict=True))
    legs = []
    seeds = []
    for r in select(runs, "cheetah-2to3", "coil"):
        body = body_of(r, headline_key(r))
        ratios = near_zero_legs(body.get("xi") or r.summary["best_morphology"], defaults)
        legs.append(ratios)
        seeds.append(f"s{r.seed}: back {ratios['b']:.2f}, front {ratios['f']:.2f}")
    return {
        "claim": "2to3: every coil seed drives one of shin/foot toward zero (Fig. 8)",
        "W1": "min(shin, foot) / default of the body the rule picks, per leg: "
        + ("; ".join(seeds) or "no finished seed"),
        "box": "",
        "tried": "",
        "W2sq": "",
        "verdict": shin_foot_verdict(legs),
    }


def discriminator_stats(run: RunRecord) -> dict[str, float] | None:
    """A GAIL run's discriminator over its logged updates (``losses.csv``): the lowest and mean
    accuracy, the mean reward of the replay batches, and the reward a perfectly separated
    imitator gets at the smoothed labels' optimum, log(agent_label / expert_label)."""
    if run.method != "gail":
        return None
    source = RunDir(run.path)
    losses = source.columns("losses")
    accuracy = losses.get("rewarder_disc_accuracy", np.array([]))
    logged = np.isfinite(accuracy)
    if not logged.any():
        return None
    reward = losses.get("sac_reward_mean", np.full(len(accuracy), math.nan))[logged]
    reward = reward[np.isfinite(reward)]  # none yet while SAC waits for the warm-up
    labels = source.config().rewarder_options()
    return {
        "updates_logged": int(logged.sum()),
        "accuracy_min": float(accuracy[logged].min()),
        "accuracy_mean": float(accuracy[logged].mean()),
        "reward_mean": float(reward.mean()) if reward.size else math.nan,
        "separated_reward": math.log(labels["agent_label"] / labels["expert_label"]),
    }
