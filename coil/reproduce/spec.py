"""``coil reproduce cheetah``: the paper's cheetah experiments (Figs. 4, 5, 8) as one command.

One schedule for every run (``coil/data/reproduce/cheetah.json``), scaled from the paper's where
the budget does not allow it; every deviation is printed and written to ``OUT/schedule.json``.
The runs go through :mod:`coil.train.sweep` (Ray, resumable, finished runs skipped). After
the sweep, each finished run gets ``recommendation.json``: 10 deterministic evaluation episodes
of its final policy on the bodies a recommendation rule picks (BO's box and tried minimisers for
runs that adapt the body, the default body otherwise), in W₁ and W₂². That file is computed once
and committed, so regenerating the figures and the claims table
(:mod:`coil.reproduce.figures`) needs no policy and takes seconds.

Run directories are committed without their checkpoints, replays, TensorBoard events and
policies over 1 MB (:func:`collect_runs`); ``summary.json`` stays, so the sweep still sees them
as finished.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coil.errors import ConfigError, IntegrityError, RunDirectoryError
from coil.train.sweep import RunSpec, plan, run_status

DATA = Path(__file__).resolve().parents[1] / "data" / "reproduce"
DEFAULT_OUT = Path("docs/results/reproduction/cheetah")  # not "runs/": the repository ignores that
DEFAULT_DOCS = Path("docs/results/reproduction")
EVAL_EPISODES = 10
EVAL_SEED = 2_000_003  # coil evaluate's: the run's own final evaluation starts with these episodes
GROUNDS = {"W1": "euclidean", "W2sq": "sqeuclidean"}
RECOMMENDATION = "recommendation.json"
# What a committed run directory leaves out: regenerable or large, never read by the figures.
EXCLUDED_DIRS = ("checkpoint", "checkpoint.old", "checkpoint.tmp", "tensorboard", ".cache")
MAX_POLICY_BYTES = 1_000_000

# The paper's schedule (appendix; DESIGN.md 4b), beside which every deviation is stated.
PAPER = {
    "schedule.total_steps": 1_500_000,
    "schedule.episodes_per_morphology": 20,
    "schedule.random_action_steps": 10_000,
    "schedule.rewarder_warmup_steps": 20_000,
    "schedule.morphology_warmup_steps": 60_000,
    "schedule.eval_every_episodes": 20,
    "schedule.eval_episodes": 10,
    "sac.batch_size": 1024,
    "rewarder.batch_size": 1024,
    "sac.hidden_sizes": [200, 200, 200],
    "sac.gamma": 0.97,
    "sac.lr": 0.0003,
}


@dataclass(frozen=True)
class Arm:
    """Runs of a method with settings of their own beside a reproduction's groups (a control),
    in ``OUT/TASK/LABEL/sSEED``."""

    task: str
    label: str
    method: str
    steps: int
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class Reproduction:
    """A set of runs reproducing one group of the paper's figures (or a study beside them)."""

    name: str
    groups: tuple[tuple[str, tuple[str, ...]], ...]  # (task, methods)
    seeds: tuple[int, ...]
    steps: int
    config: Path
    arms: tuple[Arm, ...] = ()  # planned first: the controls are shorter
    out: Path = DEFAULT_OUT  # where its committed runs live (--out)
    docs: Path = DEFAULT_DOCS  # DOCS.md and DOCS/ (figures)
    report: str = "paper"  # "paper": the claims table; "study": coadaptation_report

    @property
    def tasks(self) -> list[str]:
        return [task for task, _ in self.groups]


CHEETAH = Reproduction(
    name="cheetah",
    groups=(("cheetah-2to3", ("coil", "sail")), ("cheetah-3to2", ("coil", "sail", "gail"))),
    seeds=(0, 1, 2),
    steps=60_000,
    config=DATA / "cheetah.json",
)
#: The body that makes imitation easy on cheetah-2to3: both shins at the lower bound, the other
#: lengths at the default, so each 3-segment leg moves like the demonstrator's 2-segment one.
DEMONSTRATOR_LIKE_2TO3 = "bshin=1e-06,fshin=1e-06"
#: Does co-adaptation pay with enough bodies? 150 000 steps (about 30 bodies a run) on the code
#: with the settled start and the measured-blocks-only BO history, beside random search, and
#: the ceiling: sail trained on the demonstrator-like body at the reproduction's 60 000 steps.
COADAPTATION = Reproduction(
    name="coadaptation",
    groups=(("cheetah-2to3", ("coil", "sail", "coil-rs")),),
    seeds=(0, 1, 2),
    steps=150_000,
    config=DATA / "cheetah.json",
    arms=(
        Arm(
            "cheetah-2to3",
            "sail-demonstrator-body",
            "sail",
            60_000,
            {"morphology": DEMONSTRATOR_LIKE_2TO3},
        ),
    ),
    out=Path("docs/results/coadaptation"),
    docs=Path("docs/results/coadaptation"),
    report="study",
)
REPRODUCTIONS = {"cheetah": CHEETAH, "coadaptation": COADAPTATION}


def get_reproduction(name: str) -> Reproduction:
    if name not in REPRODUCTIONS:
        raise ConfigError(
            f"unknown reproduction {name!r}; valid: {', '.join(sorted(REPRODUCTIONS))}"
        )
    return REPRODUCTIONS[name]


def plan_runs(rep: Reproduction, out: str | Path) -> list[RunSpec]:
    """Every run of ``rep`` under ``out`` (``OUT/TASK/METHOD/sSEED``), one schedule for all."""
    from coil.config import RunConfig

    base = RunConfig.load(rep.config)
    specs: list[RunSpec] = []
    for arm in rep.arms:
        for spec in plan([arm.task], [arm.method], list(rep.seeds), out, steps=arm.steps,
                         overrides=dict(arm.overrides), base=base):  # fmt: skip
            labelled = spec.dir.parent.parent / arm.label / spec.dir.name
            specs.append(dataclasses.replace(spec, dir=labelled))
    for task, methods in rep.groups:
        specs += plan([task], list(methods), list(rep.seeds), out, steps=rep.steps, base=base)
    return specs


# ----------------------------------------------------------------------------------- schedule
def _get(config: dict[str, Any], key: str) -> Any:
    value: Any = config
    for part in key.split("."):
        value = value[part]
    return list(value) if isinstance(value, tuple) else value


def schedule(rep: Reproduction) -> dict[str, Any]:
    """The settings every run shares, and where they differ from the paper's."""
    spec = plan_runs(rep, Path("OUT"))[0]
    config = spec.config
    settings = {key: _get(config, key) for key in PAPER}
    deviations = [
        {"setting": key, "here": settings[key], "paper": paper}
        for key, paper in PAPER.items()
        if settings[key] != paper
    ]
    return {
        "reproduction": rep.name,
        "runs": [f"{task} × {{{', '.join(methods)}}}" for task, methods in rep.groups]
        + [
            f"{a.task} {a.label} ({a.method}, {a.steps} steps, {dict(a.overrides)})"
            for a in rep.arms
        ],
        "seeds": list(rep.seeds),
        "config_file": f"coil/data/reproduce/{rep.config.name}",
        "settings": settings,
        "paper": dict(PAPER),
        "deviations": deviations,
        "recommendation_evaluation": f"{EVAL_EPISODES} deterministic episodes, seeds "
        f"{EVAL_SEED}…, W1 (euclidean) and W2sq (sqeuclidean)",
    }


def describe_schedule(sched: dict[str, Any]) -> str:
    lines = [
        f"reproduce {sched['reproduction']}: {'; '.join(sched['runs'])}; seeds "
        f"{' '.join(map(str, sched['seeds']))}; schedule {sched['config_file']}",
        "deviations from the paper (setting: here / paper):",
    ]
    lines += [f"  {d['setting']}: {d['here']} / {d['paper']}" for d in sched["deviations"]]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------- collecting
def _excluded(path: Path) -> bool:
    if path.is_dir():
        return path.name in EXCLUDED_DIRS
    return path.name == "policy.pt" and path.stat().st_size > MAX_POLICY_BYTES


def copy_run(source: Path, dest: Path) -> list[str]:
    """Copy a finished run's files, leaving out checkpoints, replays, TensorBoard events and a
    policy over 1 MB; returns the names copied."""
    dest.mkdir(parents=True, exist_ok=True)
    copied = []
    for path in sorted(source.iterdir()):
        if _excluded(path):
            continue
        if path.is_dir():
            shutil.copytree(path, dest / path.name, dirs_exist_ok=True)
        else:
            shutil.copy2(path, dest / path.name)
        copied.append(path.name)
    return copied


def collect_runs(
    specs: Sequence[RunSpec],
    source: str | Path,
    evaluate: bool = True,
    log: Callable[[str], None] = print,
) -> dict[str, list[str]]:
    """Copy the finished runs of ``specs`` found under ``source`` (same ``TASK/METHOD/sSEED``
    layout) into their directories; a run already finished at its destination is kept. With
    ``evaluate``, a copied run gets its ``recommendation.json`` from the source's policy.

    Returns ``{"copied": [...], "kept": [...], "unfinished": [...]}`` (destination paths)."""
    source = Path(source)
    if not source.is_dir():
        raise RunDirectoryError(f"--collect {source}: no such directory")
    out = {"copied": [], "kept": [], "unfinished": []}
    for spec in specs:
        rel = spec.dir.relative_to(spec.dir.parent.parent.parent)
        src = source / rel
        if run_status(spec.dir) == "done":
            out["kept"].append(str(spec.dir))
            if evaluate and (src / "policy.pt").is_file():  # completes a partial evaluation
                ensure_recommendation(spec.dir, src / "policy.pt", log=log)
            continue
        if run_status(src) != "done":
            out["unfinished"].append(str(spec.dir))
            continue
        if spec.dir.exists():
            shutil.rmtree(spec.dir)  # an unfinished copy: replaced by the finished run
        copy_run(src, spec.dir)
        out["copied"].append(str(spec.dir))
        log(f"collected {src} -> {spec.dir}")
        if evaluate:
            ensure_recommendation(spec.dir, src / "policy.pt", log=log)
    return out


# ------------------------------------------------------------------------ recommendations
def read_history(run_dir: Path, names: Sequence[str]) -> list[tuple[np.ndarray, float]]:
    """The run's (ξ, y) history as its optimiser saw it, from ``morphologies.csv`` (columns
    ``index, y, xi_*``; rows with ``measured`` 0 left out, as the loop leaves them out)."""
    from coil.results.plots import _read_csv

    table = _read_csv(run_dir / "morphologies.csv")
    if not table:
        return []
    missing = [f"xi_{n}" for n in names if f"xi_{n}" not in table] + [
        c for c in ("index", "y") if c not in table
    ]
    if missing:
        raise RunDirectoryError(
            f"{run_dir / 'morphologies.csv'}: no column {missing[0]} (expected index, y, "
            f"{', '.join('xi_' + n for n in names)})"
        )
    order = np.argsort(table["index"])
    if "measured" in table:  # blocks that did not measure their body are not BO's
        order = order[table["measured"][order] == 1]
    x = np.stack([table[f"xi_{n}"] for n in names], axis=1)
    return [(x[i], float(table["y"][i])) for i in order]


def _recommendation_case(run_dir: Path) -> tuple[str, Any, list[tuple[np.ndarray, float]]]:
    """Which bodies a run is evaluated on: ``"fixed"`` (no adaptation), ``"best"`` (an
    optimiser other than BO, or no history) or ``"bo"``; with the run's config and history."""
    from coil.morpho import OPTIMIZERS
    from coil.morpho.bo import BayesianOptimizer
    from coil.results.plots import task_space
    from coil.tasks import get_method
    from coil.train.loop import load_run_config

    config = load_run_config(run_dir)
    method = get_method(config.method)
    if not method.adapts_morphology:
        return "fixed", config, []
    history = read_history(run_dir, task_space(config.task).names)
    if not issubclass(OPTIMIZERS[method.optimizer], BayesianOptimizer) or not history:
        return "best", config, history
    return "bo", config, history


BODY_LABELS = {
    "fixed": ("default",),
    "best": ("reported", "default"),
    "bo": ("box", "tried", "best_y", "default"),
}


def body_labels(run_dir: Path) -> tuple[str, ...]:
    """The labels :func:`recommended_bodies` gives, without fitting a GP: all a cache check
    needs (the refits cost ~2 s per BO run, most of a regeneration's time)."""
    return BODY_LABELS[_recommendation_case(run_dir)[0]]


def recommended_bodies(run_dir: Path) -> dict[str, dict[str, Any]]:
    """The bodies to evaluate: for a BO run, ``box`` (BO's GP-mean minimiser over the box) and
    ``tried`` (the tried body with the lowest GP mean); the one the run reported (its rule: the
    ``bo.recommend`` of its config.json, ``box`` for runs from before the option) is its
    summary.json body, exact; the other is refitted on morphologies.csv. Every run also gets
    ``default``, the body the no-adaptation baselines train on: for an adaptive run it tells
    the cost of its body search (its policy on the baselines' body) from that of its body."""
    from coil.morpho.bo import BayesianOptimizer
    from coil.results.plots import task_space
    from coil.tasks import get_method

    case, config, history = _recommendation_case(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    space = task_space(config.task)
    reported = np.array([summary["best_morphology"][n] for n in space.names])
    if case == "fixed":
        return {"default": {"xi": reported, "rule": "the default body (no adaptation)"}}
    default = {
        "xi": np.asarray(space.defaults, dtype=float),
        "rule": "the default body (the baselines'), for reference",
        "reported": False,
    }
    if case == "best":
        optimizer = get_method(config.method).optimizer
        return {
            "reported": {"xi": reported, "rule": f"{optimizer}'s best body"},
            "default": default,
        }
    raw = json.loads((run_dir / "config.json").read_text()).get("bo") or {}
    options = {**config.optimizer_options(), "recommend": raw.get("recommend", "box")}
    rule = BayesianOptimizer(space, seed=config.seed, **options).rule(len(history))
    x = np.stack([h[0] for h in history])
    y = np.array([h[1] for h in history])
    bodies: dict[str, dict[str, Any]] = {}
    for name, text in (
        ("box", "GP-mean minimiser over the box"),
        ("tried", "tried body with the lowest GP mean"),
    ):
        refit = BayesianOptimizer(space, seed=config.seed, **{**options, "recommend": name})
        xi = refit.best(history)
        body = {"xi": reported if rule == name else xi, "rule": text, "reported": rule == name}
        if rule == name:
            body["refit_xi"] = xi
        if name == "tried":
            k = int(np.argmin(np.abs(x - xi).sum(axis=1)))
            body.update(index=k + 1, y=float(y[k]))
        bodies[name] = body
    bodies["best_y"] = {
        "xi": x[int(np.argmin(y))],
        "rule": "tried body with the lowest observed y (not evaluated, for reference)",
        "index": int(np.argmin(y)) + 1,
        "y": float(y.min()),
    }
    bodies["default"] = default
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
class _PolicyOnProblem:
    """A run's final policy on its imitation problem."""

    config: Any
    problem: Any
    agent: Any

    @property
    def space(self) -> Any:
        return self.problem.space

    @property
    def demo_positions(self) -> list[np.ndarray]:
        return self.problem.demo_positions

    def evaluate(self, xi: np.ndarray, episodes: int, seed: int) -> dict[str, dict[str, Any]]:
        """Deterministic episodes on ``xi`` in each ground cost (:func:`scores_in_grounds`)."""
        from coil.train.problem import deterministic

        return scores_in_grounds(self.problem, deterministic(self.agent), xi, episodes, seed)


def _load_run(run_dir: Path, policy: Path) -> _PolicyOnProblem:
    """The run's policy ``policy`` on its problem (no learners built)."""
    import torch

    from coil.io import sha256_file
    from coil.rl.sac import SAC
    from coil.runs.manifest import Manifest, check_demonstrations, run_demonstrations
    from coil.runs.rundir import RunDir
    from coil.train.problem import Problem

    config = RunDir(run_dir).config().validate()
    entry = Manifest.read(run_dir).files.get("policy.pt")
    if entry is not None and sha256_file(policy) != entry["sha256"]:
        raise IntegrityError(f"{policy} is not the policy {run_dir}/manifest.json records")
    torch.set_num_threads(1)
    problem = Problem(config, run_demonstrations(run_dir))
    check_demonstrations(run_dir, problem.demos)
    return _PolicyOnProblem(config, problem, SAC.load(policy, device=config.device))


def evaluate_recommendations(
    run_dir: str | Path,
    policy: str | Path | None = None,
    episodes: int = EVAL_EPISODES,
    cached: dict[str, Any] | None = None,
    bodies: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """``EVAL_EPISODES`` deterministic episodes of the run's final policy on each recommended
    body (``bodies``, default :func:`recommended_bodies`), distance in W₁ and W₂²; written to
    ``recommendation.json``. Bodies ``cached`` (an earlier result for the same policy and
    episodes) already has distances for are kept, not evaluated again."""
    from coil.io import sha256_file, write_bytes_atomic
    from coil.metrics.wasserstein import demonstrations_baseline

    run_dir = Path(run_dir)
    policy = Path(policy) if policy is not None else run_dir / "policy.pt"
    if not policy.is_file():
        raise RunDirectoryError(f"{run_dir}: no policy to evaluate ({policy} is missing)")
    started = time.perf_counter()
    bodies = bodies if bodies is not None else recommended_bodies(run_dir)
    run = _load_run(run_dir, policy)
    names = run.space.names
    result: dict[str, Any] = {
        "format": "coil-recommendation",
        "format_version": 1,
        "task": run.config.task,
        "method": run.config.method,
        "seed": run.config.seed,
        "policy": "final policy (policy.pt)",
        "observations": len(read_history(run_dir, names)),
        "episodes": episodes,
        "eval_seed": EVAL_SEED,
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
    kept = cached["bodies"] if same else {}
    for label, body in bodies.items():
        result["bodies"][label] = _body_entry(label, body, names, run, episodes, kept.get(label))
    earlier = cached.get("wall_s", 0) if same else 0  # the time of the bodies kept
    result["wall_s"] = round(time.perf_counter() - started + earlier, 1)
    write_bytes_atomic(run_dir / RECOMMENDATION, json.dumps(result, indent=1).encode())
    return result


def _body_entry(
    label: str,
    body: dict[str, Any],
    names: Sequence[str],
    run: _PolicyOnProblem,
    episodes: int,
    cached: dict[str, Any] | None,
) -> dict[str, Any]:
    """One body of ``recommendation.json``: how it was chosen, ξ, and its distances, taken from
    ``cached`` (the same body's earlier entry) where that has them, else evaluated."""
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


def read_recommendation(run_dir: Path) -> dict[str, Any] | None:
    """``recommendation.json`` if it belongs to the run's current summary, else None."""
    from coil.io import sha256_file

    path = run_dir / RECOMMENDATION
    if not path.exists() or not (run_dir / "summary.json").exists():
        return None
    data = json.loads(path.read_text())
    if data.get("summary_sha256") != sha256_file(run_dir / "summary.json"):
        return None  # the run was redone since
    return data


def ensure_recommendation(
    run_dir: Path, policy: Path | None = None, log: Callable[[str], None] = print
) -> dict[str, Any] | None:
    """The run's cached recommendation evaluation, completed (the bodies it lacks) where a
    policy exists; the cache as it is without one."""
    cached = read_recommendation(run_dir)
    if cached is not None and not unevaluated_bodies(body_labels(run_dir), cached):
        return cached  # complete: no GP refit needed to know it
    bodies = recommended_bodies(run_dir)
    todo = unevaluated_bodies(bodies, cached)
    if not todo:
        return cached
    policy = policy or run_dir / "policy.pt"
    if not policy.is_file():
        log(f"{run_dir}: no policy.pt to evaluate the {', '.join(todo)} body on")
        return cached
    log(f"evaluating bodies {', '.join(todo)} of {run_dir} ({EVAL_EPISODES} episodes each)")
    result = evaluate_recommendations(
        run_dir, policy, episodes=EVAL_EPISODES, cached=cached, bodies=bodies
    )
    log(f"  done in {result['wall_s']:.0f} s")
    return result


def demonstrator_check_path(out: Path, task: str) -> Path:
    return out / f"demonstrator-on-imitator-{task}.json"


def read_demonstrator_check(out: Path | None, task: str) -> dict[str, Any] | None:
    """The demonstrator check ``coil reproduce`` stored in ``out`` for ``task``, or None."""
    path = demonstrator_check_path(out, task) if out is not None else None
    return json.loads(path.read_text()) if path is not None and path.exists() else None


def ensure_demonstrator_check(
    out: Path, task: str, log: Callable[[str], None] = print
) -> dict[str, Any] | None:
    """The demonstrator's policy on the imitator of ``task`` (:mod:`demonstrator_check`),
    computed once into ``OUT``; None where its policy cannot drive the imitator."""
    from coil.reproduce.demonstrator_check import demonstrator_on_imitator

    cached = read_demonstrator_check(out, task)
    if cached is not None:
        return cached
    try:
        log(f"{task}: the demonstrator's policy on the imitator ({EVAL_EPISODES} episodes)")
        result = demonstrator_on_imitator(task, episodes=EVAL_EPISODES)
    except ValueError as exc:
        log(f"{task}: no demonstrator check ({exc})")
        return None
    demonstrator_check_path(out, task).write_text(json.dumps(result, indent=1) + "\n")
    return result


# ----------------------------------------------------------------------------------- the command
def reproduce(
    name: str = "cheetah",
    out: str | Path | None = None,
    docs: str | Path | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
    figures_only: bool = False,
    collect: str | Path | None = None,
    evaluate: bool = True,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run what is unfinished (unless ``figures_only`` or ``collect``: then the runs are
    another folder's), evaluate the recommended bodies of finished runs that lack it (unless
    ``figures_only``), then write the figures and the claims table."""
    from coil.reproduce.figures import write_report
    from coil.train.sweep import run_sweep

    rep = get_reproduction(name)
    out, docs = Path(out or rep.out), Path(docs or rep.docs)
    sched = schedule(rep)
    log(describe_schedule(sched))
    specs = plan_runs(rep, out)
    result: dict[str, Any] = {"ran": [], "failed": {}}
    if not figures_only:
        out.mkdir(parents=True, exist_ok=True)
        (out / "schedule.json").write_text(json.dumps(sched, indent=1) + "\n")
        if collect is not None:  # the runs are the source's: nothing is trained here
            result["collected"] = collect_runs(specs, collect, evaluate=evaluate, log=log)
        todo = [s for s in specs if s.status != "done"]
        if todo and collect is None:
            swept = run_sweep(specs, address=address, num_cpus=num_cpus, log=log)
            result["ran"], result["failed"] = swept["ran"], swept["failed"]
        for spec in specs:
            if evaluate and spec.status == "done":
                ensure_recommendation(spec.dir, log=log)
        for task in rep.tasks if evaluate else ():
            ensure_demonstrator_check(out, task, log=log)
    if rep.report == "study":
        report = _study_report(rep, specs, out, docs, log)
    else:
        report = write_report(rep, specs, sched, docs, log=log)
    result.update(report)
    return result


def _study_report(
    rep: Reproduction, specs: Sequence[RunSpec], out: Path, docs: Path, log: Callable
) -> dict[str, Any]:
    from coil.reproduce.coadaptation_report import write_study_report
    from coil.tasks import get_task

    task = rep.tasks[0]
    space = get_task(task).space
    target = dict(zip(space.names, map(float, space.parse(DEMONSTRATOR_LIKE_2TO3)), strict=True))
    check = read_demonstrator_check(out, task) or read_demonstrator_check(DEFAULT_OUT, task)
    return write_study_report(specs, docs, check, target, log=log)


def add_reproduce_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="the paper's cheetah experiments (Figs. 4, 5, 8): runs, figures, claims table",
        description="Run the reproduction's runs through coil sweep (Ray; resumable, finished "
        "runs skipped), evaluate the recommended bodies of finished runs once "
        "(recommendation.json), then write the figures and the claims table. With every run "
        "finished (e.g. the committed ones) it only regenerates figures and table.",
    )
    p.add_argument("name", choices=sorted(REPRODUCTIONS), help="which reproduction")
    p.add_argument(
        "--out", default=None, help=f"run folder (default: the reproduction's, {DEFAULT_OUT} "
        "for cheetah)",
    )  # fmt: skip
    p.add_argument(
        "--docs",
        default=None,
        help=f"figures go into DOCS/, the tables to DOCS.md (default: the reproduction's, "
        f"{DEFAULT_DOCS} for cheetah)",
    )
    p.add_argument("--address", default=None, help="an existing Ray cluster (e.g. auto)")
    p.add_argument("--num-cpus", type=_positive, default=None, help="local Ray: runs at once")
    p.add_argument(
        "--figures-only",
        action="store_true",
        help="never train or evaluate: figures and table from the finished runs in --out",
    )
    p.add_argument(
        "--collect",
        default=None,
        metavar="SRC",
        help="copy the finished runs under SRC (same TASK/METHOD/sSEED layout) into --out, "
        "without checkpoints, replays, TensorBoard events or policies over 1 MB, and evaluate "
        "their recommended bodies with SRC's policies; trains nothing",
    )
    p.add_argument(
        "--no-evaluate",
        action="store_true",
        help="skip the recommended-body evaluations (a later run of the command does them)",
    )
    p.set_defaults(func=_reproduce_command)


def _positive(text: str) -> int:
    from coil.cli.train import positive_int

    return positive_int(text)


def _reproduce_command(args) -> int:
    result = reproduce(
        args.name,
        out=args.out,
        docs=args.docs,
        address=args.address,
        num_cpus=args.num_cpus,
        figures_only=args.figures_only,
        collect=args.collect,
        evaluate=not args.no_evaluate,
    )
    print(f"finished {len(result['finished'])}, missing {len(result['missing'])}")
    if result["failed"]:
        print(f"{len(result['failed'])} run(s) failed: {', '.join(result['failed'])}")
        return 1
    return 0
