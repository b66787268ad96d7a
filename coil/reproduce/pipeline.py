"""``coil reproduce NAME``: train what is unfinished, evaluate finished runs once, report.

The runs go through :mod:`coil.train.sweep` (Ray, resumable, finished runs skipped), or are
copied in from another folder (``collect``: nothing is trained). Each finished run then gets its
``recommendation.json`` (:mod:`coil.reproduce.recommend`) and each task its demonstrator check,
once; the report (:mod:`coil.reproduce.report`, or the study's
:mod:`coil.reproduce.coadaptation_report`) reads only what a committed run keeps.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from coil.errors import RunDirectoryError, require_module
from coil.io import write_text_atomic
from coil.reproduce.coadaptation_report import study_claims, write_study_report
from coil.reproduce.collect import collect_runs, labelled_runs, source_of
from coil.reproduce.commit_report import write_commit_report
from coil.reproduce.demonstrator_check import ensure_demonstrator_check, read_demonstrator_check
from coil.reproduce.probes_report import probe_claim, write_probes_report
from coil.reproduce.recommend import ensure_recommendation
from coil.reproduce.report import write_report
from coil.reproduce.spec import (
    COADAPTATION,
    DEFAULT_OUT,
    DEMONSTRATOR_LIKE_2TO3,
    PROBES,
    Reproduction,
    describe_schedule,
    get_reproduction,
    plan_runs,
    schedule,
)
from coil.tasks import task_space
from coil.train.sweep import RAY_PIP, RunSpec, run_sweep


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
    results: str | Path = ".",
) -> dict[str, Any]:
    """Run what is unfinished (unless ``figures_only`` or ``collect``: then the runs are
    another folder's), evaluate the recommended bodies of finished runs that lack it (unless
    ``figures_only``), then write the figures and the claims table (or the study's report).

    ``results`` is the folder that holds every study's runs and reports (``coil reproduce``'s
    default: ``docs/results``); ``out`` and ``docs`` default to the reproduction's folders in it,
    and the studies a report compares with are read from it."""
    rep = get_reproduction(name)
    root = Path(results)
    out, docs = Path(out or root / rep.out), Path(docs or root / rep.docs)
    specs = plan_runs(rep, out)
    if figures_only:
        refuse_without_finished_runs(specs, out)
    sched = schedule(rep)
    log(describe_schedule(sched))
    result: dict[str, Any] = {"ran": [], "failed": {}}
    if not figures_only:
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "schedule.json", json.dumps(sched, indent=1) + "\n")
        if collect is not None:  # the runs are the source's: nothing is trained here
            result["collected"] = collect_and_evaluate(specs, collect, evaluate, log)
        todo = [s for s in specs if s.status != "done"]
        if todo and collect is None:
            require_module("ray", f"coil reproduce {name} (it trains {len(todo)} runs)", RAY_PIP)
            swept = run_sweep(specs, address=address, num_cpus=num_cpus, log=log)
            result["ran"], result["failed"] = swept["ran"], swept["failed"]
        if evaluate:
            _evaluate(rep, specs, out, log, root)
    if rep.report == "study":
        report = _study_report(rep, specs, out, docs, log, root)
    elif rep.report == "probes":
        report = _probes_report(rep, specs, out, docs, log, root)
    elif rep.report == "commit":
        task = rep.tasks[0]
        check = read_demonstrator_check(root / rep.checks if rep.checks else out, task)
        report = write_commit_report(
            specs, study_specs(root), docs, rep.steps, check, demonstrator_like(task), log=log
        )
    else:
        report = write_report(rep, specs, sched, docs, log=log, beside=beside_claims(rep, root))
    result.update(report)
    return result


def refuse_without_finished_runs(specs: Sequence[RunSpec], out: Path) -> None:
    """``--figures-only`` on a folder without one finished run of the reproduction (a typo in
    ``--out``, the wrong directory) is an error, not a report of every run missing."""
    if any(s.status == "done" for s in specs):
        return
    where = "does not exist" if not out.exists() else "holds no finished run of it"
    raise RunDirectoryError(
        f"--figures-only: {out} {where} (expected "
        f"TASK/METHOD/sSEED run directories with a summary.json, e.g. "
        f"{specs[0].dir.relative_to(out)}); point --out at them, or leave --figures-only out "
        "to train them"
    )


def collect_and_evaluate(
    specs: Sequence[RunSpec], source: str | Path, evaluate: bool, log: Callable[[str], None]
) -> dict[str, list[str]]:
    """:func:`~coil.reproduce.collect.collect_runs`; with ``evaluate``, a copied run gets its
    ``recommendation.json`` from the source's policy and history (a kept one too, where the
    source still has its policy: that completes a partial evaluation)."""
    collected = collect_runs(specs, source, log=log)
    for spec in specs if evaluate else ():
        src = source_of(spec, source)
        copied = str(spec.dir) in collected["copied"]
        kept = str(spec.dir) in collected["kept"] and (src / "policy.pt").is_file()
        if copied or kept:
            ensure_recommendation(spec.dir, src, log=log)
    return collected


def _evaluate(
    rep: Reproduction,
    specs: Sequence[RunSpec],
    out: Path,
    log: Callable[[str], None],
    root: Path,
) -> None:
    """Every finished run's recommended bodies and every task's demonstrator check, each
    computed once (what is there already is kept)."""
    for spec in specs:
        if spec.status == "done":
            ensure_recommendation(spec.dir, log=log)
    for task in rep.tasks:
        ensure_demonstrator_check(root / rep.checks if rep.checks else out, task, log=log)


def _study_report(
    rep: Reproduction,
    specs: Sequence[RunSpec],
    out: Path,
    docs: Path,
    log: Callable[[str], None],
    root: Path,
) -> dict[str, Any]:
    task = rep.tasks[0]
    check = read_demonstrator_check(out, task) or read_demonstrator_check(root / DEFAULT_OUT, task)
    return write_study_report(specs, docs, check, demonstrator_like(task), log=log)


def beside_claims(rep: Reproduction, results: str | Path = ".") -> list[dict[str, str]]:
    """The co-adaptation and probe studies' rows for the cheetah claims table, where their
    committed runs exist (in the results folder ``results``)."""
    if rep.name != "cheetah":
        return []
    study = labelled_runs(study_specs(results))
    row = probe_claim(labelled_runs(plan_runs(PROBES, Path(results) / PROBES.out)), study)
    return study_claims(study) + ([row] if row is not None else [])


def demonstrator_like(task: str) -> dict[str, float]:
    """The demonstrator-like body of ``task``'s space, by parameter."""
    space = task_space(task)
    return dict(zip(space.names, map(float, space.parse(DEMONSTRATOR_LIKE_2TO3)), strict=True))


def study_specs(results: str | Path = ".") -> list[RunSpec]:
    """The co-adaptation study's runs, in its folder in the results folder ``results``."""
    return plan_runs(COADAPTATION, Path(results) / COADAPTATION.out)


def _probes_report(
    rep: Reproduction,
    specs: Sequence[RunSpec],
    out: Path,
    docs: Path,
    log: Callable[[str], None],
    root: Path,
) -> dict[str, Any]:
    """The probe study beside the co-adaptation study's committed runs (and its check)."""
    task = rep.tasks[0]
    check = read_demonstrator_check(root / rep.checks if rep.checks else out, task)
    study = study_specs(root)
    return write_probes_report(specs, study, docs, check, demonstrator_like(task), log=log)
