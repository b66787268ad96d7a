"""The studies ``coil reproduce`` runs: which runs, on which schedule, evaluated how.

``cheetah`` is the paper's cheetah experiments (Figs. 4, 5, 8); ``coadaptation`` asks whether
the body search pays with enough bodies; ``probes`` whether probe episodes let it pay sooner.
All use one schedule for every run (``coil/data/reproduce/cheetah.json``), scaled from the
paper's where the budget does not allow it; every deviation is printed and written to
``OUT/schedule.json``. A run lives in ``OUT/TASK/METHOD/sSEED`` (a control arm in
``OUT/TASK/LABEL/sSEED``). A reproduction's folders (``out``, ``docs``, ``checks``) are relative
to a results folder that the caller names (:func:`coil.reproduce.pipeline.reproduce`'s
``results``; ``coil reproduce --results``, whose default is the repository's ``docs/results``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coil.config import RunConfig
from coil.envs.rollout import EVAL_SEED  # coil evaluate's, where a run's final evaluation starts
from coil.errors import ConfigError
from coil.train.sweep import RunSpec, plan

DATA = Path(__file__).resolve().parents[1] / "data" / "reproduce"
# Relative to the results folder (RESULTS/reproduction/cheetah, RESULTS/reproduction.md).
DEFAULT_OUT = Path("reproduction/cheetah")
DEFAULT_DOCS = Path("reproduction")
#: How a finished run's recommended bodies are evaluated (``recommendation.json``): episodes
#: from ``EVAL_SEED`` on, the distance in each ground cost.
EVAL_EPISODES = 10
GROUNDS = {"W1": "euclidean", "W2sq": "sqeuclidean"}

# The paper's schedule (its appendix), beside which every deviation is stated.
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
    out: Path = DEFAULT_OUT  # where its runs live, in the results folder (--out)
    docs: Path = DEFAULT_DOCS  # DOCS.md and DOCS/ (figures), in the results folder
    report: str = "paper"  # "paper": the claims table; "study": coadaptation_report; "probes";
    # "commit": commit_report
    # where its demonstrator check is computed and read (None: its run folder); a study beside
    # another on the same code shares that one's
    checks: Path | None = None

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
    out=Path("coadaptation"),
    docs=Path("coadaptation"),
    report="study",
)
#: Can the body search reach the good body within 60 000 steps when candidate bodies are scored
#: with the current policy? coil-probe on the study's schedule, beside the study's
#: coil and sail at 60 000 steps and its ceiling (``coil.reproduce.probes_report``).
PROBES = Reproduction(
    name="probes",
    groups=(("cheetah-2to3", ("coil-probe",)),),
    seeds=(0, 1, 2),
    steps=60_000,
    config=DATA / "cheetah.json",
    out=Path("probes"),
    docs=Path("probes"),
    report="probes",
    checks=COADAPTATION.out,  # the settled start's check (the reproduction's predates it)
)
#: Do the searches that commit reach the good body? coil-pop and coil-commit for 100 000 steps
#: on the seeds where the study's coil did not, beside the study's coil, sail and ceiling
#: (``coil.reproduce.commit_report``).
COMMIT_PILOT = Reproduction(
    name="commit-pilot",
    groups=(("cheetah-2to3", ("coil-pop", "coil-commit")),),
    seeds=(1, 2),
    steps=100_000,
    config=DATA / "cheetah.json",
    out=Path("commit-pilot"),
    docs=Path("commit-pilot"),
    report="commit",
    checks=COADAPTATION.out,
)
REPRODUCTIONS = {
    "cheetah": CHEETAH,
    "coadaptation": COADAPTATION,
    "probes": PROBES,
    "commit-pilot": COMMIT_PILOT,
}


def get_reproduction(name: str) -> Reproduction:
    if name not in REPRODUCTIONS:
        raise ConfigError(
            f"unknown reproduction {name!r}; valid: {', '.join(sorted(REPRODUCTIONS))}"
        )
    return REPRODUCTIONS[name]


def plan_runs(rep: Reproduction, out: str | Path) -> list[RunSpec]:
    """Every run of ``rep`` under ``out`` (``OUT/TASK/METHOD/sSEED``), one schedule for all."""
    base = RunConfig.load(rep.config)
    specs: list[RunSpec] = []
    for arm in rep.arms:
        for spec in plan(
            [arm.task],
            [arm.method],
            list(rep.seeds),
            out,
            steps=arm.steps,
            overrides=dict(arm.overrides),
            base=base,
        ):
            labelled = spec.dir.parent.parent / arm.label / spec.dir.name
            specs.append(dataclasses.replace(spec, dir=labelled))
    for task, methods in rep.groups:
        specs += plan([task], list(methods), list(rep.seeds), out, steps=rep.steps, base=base)
    return specs


def runs_folder(specs: Sequence[RunSpec]) -> Path | None:
    """The folder that holds the runs' ``TASK/METHOD/sSEED`` directories (``--out``)."""
    return specs[0].dir.parent.parent.parent if specs else None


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
