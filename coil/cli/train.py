"""``coil train``, ``coil imitate``, ``coil evaluate``, ``coil demo``: runs of Algorithm 1.

Settings come from, in increasing precedence: the defaults, a ``--config`` file, then the options
typed on the command line (``--task``, ``--method``, ``--seed``, ``--steps``, ``--device``,
``--set``); an option not typed never overrides the file. Everything is validated before
anything is written. ``--resume DIR`` continues DIR with its own settings: it applies
``--steps`` and ``--device`` (saying so) and refuses every other setting option.

One writer per run directory (:mod:`coil.runs.lock`): ``train``, ``imitate`` and ``demo``
refuse a directory another process writes; ``evaluate`` reads a live run and says it is
unfinished. A run without a manifest is refused unless ``--unverified`` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from coil.cli.args import add_unverified, positive_int, seed_int
from coil.config import (
    RunConfig,
    check_device,
    parse_set_arguments,
    read_config_file,
    settings_help,
)
from coil.config.presets import demo_config  # coil demo's run (importable without the CLI)
from coil.errors import ConfigError, RunDirectoryError
from coil.runs.manifest import RUN_MARKERS  # what a run directory holds once started
from coil.tasks import METHODS, TASKS, get_method


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--task", default=None, help=f"one of: {', '.join(TASKS)} (default cheetah-2to3)"
    )
    p.add_argument("--seed", type=seed_int, default=None, help="random seed ≥ 0 (default 0)")
    p.add_argument(
        "--steps",
        type=positive_int,
        default=None,
        help="total environment steps (default: the paper's 1.5 M)",
    )
    p.add_argument("--out", default=None, help="run directory (default runs/TASK/METHOD/sSEED)")
    p.add_argument(
        "--config",
        default=None,
        help="JSON, TOML or YAML file of settings (see config.json of any run for the keys); "
        "options typed on the command line take precedence over it",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        default=[],
        help="override a setting, e.g. --set sac.batch_size=256 (repeatable)",
    )
    p.add_argument("--demos", default=None, help="demonstrations .npz (default: the task's)")
    _body_options(p)
    p.add_argument("--device", default=None, help="cpu (default), cuda or cuda:N")
    p.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR with its own settings (--steps: up to that new budget; "
        "--device: on that device)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--unverified",
        action="store_true",
        help="with --resume: continue a run whose manifest (or its checkpoint's) is missing, "
        "with a warning (its files cannot be verified)",
    )


def _body_options(p: argparse.ArgumentParser) -> None:
    """Which body trains: a robot given by files, or a pinned morphology."""
    p.add_argument(
        "--robot",
        default=None,
        metavar="MJCF",
        help="the imitator's MJCF model (a .xml path or gymnasium:FILE.xml), with --body; "
        "default: the one the body file names",
    )
    p.add_argument(
        "--body",
        default=None,
        metavar="BODY.toml",
        help="train a robot given by files instead of a --task: its body file (parameters, "
        "markers, mass rule, task; see examples/walker/walker.toml); needs --demos",
    )
    p.add_argument(
        "--morphology",
        default=None,
        metavar="NAME=VALUE,...",
        help="pin the body of a method without adaptation (sail, gail, pwil): the parameters "
        "named take these values, the others their default (recorded in config.json as "
        "'morphology')",
    )


_SETTINGS = "(settings: filled in when help is printed)"


class _SettingsHelp(argparse.RawDescriptionHelpFormatter):
    """Help whose epilog is the list of settings (:func:`settings_help`), made only when help is
    printed: it imports every component to read their types and docstrings."""

    def add_text(self, text):
        super().add_text(settings_help() if text == _SETTINGS else text)


def add_experiment_parsers(subparsers) -> None:
    t = subparsers.add_parser(
        "train",
        help="co-imitation run: a method on a task (Algorithm 1)",
        epilog=_SETTINGS,
        formatter_class=_SettingsHelp,
    )
    _common(t)
    t.add_argument("--method", default=None, help=f"one of: {', '.join(METHODS)} (default coil)")
    t.set_defaults(func=_train)

    i = subparsers.add_parser(
        "imitate",
        help="imitation only, default morphology (no adaptation baseline)",
        epilog=_SETTINGS,
        formatter_class=_SettingsHelp,
    )
    _common(i)
    i.add_argument(
        "--rewarder", default=None, choices=["sail", "gail", "pwil"], help="(default sail)"
    )
    i.set_defaults(func=_imitate)

    e = subparsers.add_parser("evaluate", help="re-evaluate a run's best morphology")
    e.add_argument("run_dir")
    e.add_argument("--episodes", type=positive_int, default=10)
    e.add_argument("--seed", type=seed_int, default=2_000_003)
    e.add_argument("--device", default=None, help="device to evaluate on (default: the run's)")
    e.add_argument(
        "--morphology",
        default=None,
        metavar="NAME=VALUE,...",
        help="score the policy on this body instead of the run's best (parameters not named "
        "keep their default)",
    )
    e.add_argument(
        "--demos",
        default=None,
        help="a copy of the demonstrations the run trained on, if the recorded file moved",
    )
    add_unverified(e)
    e.set_defaults(func=_evaluate)

    d = subparsers.add_parser(
        "demo",
        help="the main job: a short co-imitation on cheetah-2to3 (about 10 minutes on 2 CPU cores)",
    )
    d.add_argument(
        "--out",
        default="runs/demo",
        help="run directory (default runs/demo); a finished demo there is replaced, anything "
        "else is refused",
    )
    d.add_argument("--seed", type=seed_int, default=0)
    d.add_argument("--steps", type=positive_int, default=None)
    d.add_argument("--method", default="coil")
    d.add_argument("--no-progress", action="store_true")
    d.set_defaults(func=_demo)


# --------------------------------------------------------------------------------- configs
def _typed_options(args: argparse.Namespace, method_option: str) -> list[str]:
    """The setting options the user typed (their defaults are all None or empty)."""
    options = (
        ("--task", args.task),
        ("--robot", getattr(args, "robot", None)),
        ("--body", getattr(args, "body", None)),
        (f"--{method_option}", getattr(args, method_option, None)),
        ("--seed", args.seed),
        ("--morphology", getattr(args, "morphology", None)),
        ("--config", args.config),
        ("--set", args.set or None),
    )
    return [flag for flag, value in options if value is not None]


def _resume_config(args: argparse.Namespace, method_option: str) -> RunConfig:
    from coil.train.loop import load_run_config

    refused = _typed_options(args, method_option)
    if args.out is not None and Path(args.out).resolve() != Path(args.resume).resolve():
        refused.append("--out")
    if refused:
        raise ConfigError(
            f"--resume {args.resume} continues the run with its own settings; it does not "
            f"apply {', '.join(refused)} (leave {'it' if len(refused) == 1 else 'them'} out; "
            "--steps and --device may be given)"
        )
    config = load_run_config(args.resume)
    applied = []
    if args.steps is not None and args.steps != config.schedule.total_steps:
        applied.append(f"--steps {args.steps} (was {config.schedule.total_steps})")
        config = config.with_overrides({"schedule.total_steps": args.steps})
    if args.device is not None and args.device != config.device:
        check_device(args.device, "--device")
        applied.append(f"--device {args.device} (was {config.device})")
        config = config.replace(device=args.device)
    config.validate()
    if applied:
        print(f"resuming {args.resume}: applying {', '.join(applied)}")
    return config


def build_config(args: argparse.Namespace, method: str | None) -> RunConfig:
    """Defaults < ``--config`` file < typed options; validated, nothing written."""
    method_option = "rewarder" if hasattr(args, "rewarder") else "method"
    if args.resume:
        return _resume_config(args, method_option)
    if getattr(args, "unverified", False):
        raise ConfigError("--unverified applies to --resume DIR only (a new run writes a manifest)")
    file = read_config_file(args.config) if args.config else {}
    typed: dict = {}  # the typed options, applied to the file's settings before it is read
    if args.task is not None:
        typed["task"] = args.task
    if args.robot is not None and args.body is None:
        raise ConfigError("--robot MJCF needs --body BODY.toml (a registered robot is a --task)")
    if args.body is not None:
        from coil.tasks import body_task_name

        if args.task is not None:
            raise ConfigError("give either --task or --body (a robot given by files), not both")
        if args.demos is None:
            raise ConfigError(f"--body {args.body}: a robot given by files needs --demos FILE.npz")
        typed["task"] = body_task_name(args.body, args.robot)
    if method is not None:
        typed["method"] = method
    elif method_option == "rewarder":  # imitate: a method without morphology adaptation
        typed["method"] = file.get("method", "sail")
        if get_method(typed["method"]).adapts_morphology:
            raise ConfigError(
                f"{args.config}: method {typed['method']!r} adapts the morphology; coil imitate "
                "runs sail, gail or pwil on the default body (use coil train, or --rewarder)"
            )
    if isinstance(file, dict):  # the method decides where an old file's optimizer/extra go
        file = {**file, **typed}
    config = RunConfig.from_dict(file, where=args.config) if args.config else RunConfig()
    if args.seed is not None:
        typed["seed"] = args.seed
    if args.steps is not None:
        typed["schedule.total_steps"] = args.steps
    if args.device is not None:
        check_device(args.device, "--device")
        typed["device"] = args.device
    if args.morphology is not None:
        typed["morphology"] = args.morphology
    config = config.with_overrides({**typed, **parse_set_arguments(args.set)})
    return config.validate()


# --------------------------------------------------------------------------------- paths
def _writable_parent(out: Path, option: str) -> None:
    """Refuse ``out`` if it cannot be created or written (checked before anything is)."""
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise RunDirectoryError(f"{option} {out}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise RunDirectoryError(f"{option} {out}: {probe} is not writable (permission denied)")


def check_new_run_dir(out: Path, option: str = "--out") -> None:
    """Refuse a directory that another process writes, that already holds a run, or that
    cannot be written (the run's lock decides again when it starts)."""
    from coil.runs.lock import refuse_if_live

    if out.exists() and not out.is_dir():
        raise RunDirectoryError(f"{option} {out} is a file, not a directory")
    refuse_if_live(out, "start a run there")
    held = [m for m in RUN_MARKERS if (out / m).exists() or (out / m).is_symlink()]
    if held:
        raise RunDirectoryError(
            f"{option} {out} already holds a run ({held[0]}); use --resume {out} to continue "
            "it, or choose another --out"
        )
    _writable_parent(out, option)


def _run(config: RunConfig, args: argparse.Namespace) -> int:
    from coil.demos.format import Demonstrations
    from coil.runs.manifest import run_demonstrations
    from coil.train.loop import CoImitation

    out = Path(
        args.resume or args.out or f"runs/{_task_label(config)}/{config.method}/s{config.seed}"
    )
    if args.resume:
        from coil.runs.lock import refuse_if_live

        refuse_if_live(out, "resume it")
        demos = run_demonstrations(out, args.demos)
    else:
        check_new_run_dir(out)
        demos = Demonstrations.load(args.demos) if args.demos else None
    started = time.perf_counter()
    run = CoImitation(config, out, demos=demos, progress=not args.no_progress)
    summary = run.run(resume=bool(args.resume))
    _report(summary, str(out), time.perf_counter() - started)
    return 0


def _task_label(config: RunConfig) -> str:
    """The task's name for a directory: a robot given by files goes by its robot's name."""
    from coil.tasks import BODY_TASK_SEPARATOR

    if BODY_TASK_SEPARATOR not in config.task:
        return config.task
    from coil.robots.mjcf import load_body

    mjcf, _, body = config.task.rpartition(BODY_TASK_SEPARATOR)
    return load_body(body, mjcf=mjcf or None).name


def _report(summary: dict, out: str, wall: float) -> None:
    morph = " ".join(f"{k}={v:.3g}" for k, v in summary["best_morphology"].items())
    final = summary["final_distance"]
    print(
        f"\nrun finished in {wall / 60:.1f} min: {summary['steps']} steps, "
        f"{summary['episodes']} episodes, {summary['morphologies']} morphologies"
    )
    print(f"best morphology: {morph}")
    if final is not None:
        print(
            f"distance to the demonstrations (W, {summary['ground']}, positions "
            f"'{summary['position_features']}'): {final:.4f}  (demonstrations baseline "
            f"{_baseline_text(summary['demonstrations_baseline'])})"
        )
    print(f"results: {out}/summary.json, metrics: {out}/*.csv, TensorBoard: {out}/tensorboard")


def _baseline_text(baseline: float | None) -> str:
    """The baseline as a report prints it (none with a single demonstration episode)."""
    if baseline is None or not np.isfinite(baseline):
        return "none: a single demonstration episode"
    return f"{baseline:.4f}"


def _train(args: argparse.Namespace) -> int:
    return _run(build_config(args, args.method), args)


def _imitate(args: argparse.Namespace) -> int:
    return _run(build_config(args, args.rewarder), args)


# Files a finished or interrupted ``coil demo`` leaves in its directory: the only ones it removes.
def _clear_previous_demo(out: Path) -> None:
    """Remove a previous demo's own files from ``out`` (the demo always starts fresh).

    Only a directory whose config.json is a demo's (same task and method family) is cleared,
    and only the files a run writes; anything else in it (a user's notes) is kept. A directory
    holding something else is refused.
    """
    from coil.runs.manifest import check_run_entries, clear_run_files

    if not out.exists():
        return
    if not out.is_dir():
        raise RunDirectoryError(f"--out {out} is a file, not a directory")
    check_run_entries(out, "replace the previous demo")  # a link: refused, nothing removed
    if not (out / "config.json").exists():
        if any((out / m).exists() for m in RUN_MARKERS):
            raise RunDirectoryError(
                f"--out {out} holds a run without config.json; not replacing it (choose "
                "another --out)"
            )
        return
    if not _is_demo(out / "config.json"):
        raise RunDirectoryError(
            f"--out {out} holds a run that is not a coil demo (its config.json differs from "
            "the demo's); not replacing it (choose another --out)"
        )
    clear_run_files(out)
    print(f"replaced the previous demo in {out} (other files there are kept)")


def _is_demo(config_file: Path) -> bool:
    """Whether ``config_file`` is the config of a ``coil demo`` (any steps, method, seed)."""
    try:
        stored = RunConfig.from_dict(read_config_file(config_file)).to_dict()
    except ValueError:
        return False
    expected = demo_config(
        stored["schedule"]["total_steps"], stored["method"], stored["seed"]
    ).to_dict()
    for d in (stored, expected):  # set by the run from its task and seed, not by the demo
        for key in ("absorbing", "device", "seed"):
            d["sac"].pop(key, None)
    return stored == expected


def _demo(args: argparse.Namespace) -> int:
    from coil.runs.lock import RunLock, refuse_if_live
    from coil.train.loop import CoImitation

    get_method(args.method)  # unknown: one line with the valid ones
    config = demo_config(args.steps, args.method, args.seed).validate()
    out = Path(args.out)
    _writable_parent(out, "--out")
    if out.is_dir():
        refuse_if_live(out, "replace it")
    run = CoImitation(config, out, progress=not args.no_progress)  # checks sizes, writes nothing
    with RunLock(out):  # held from clearing the old demo to the end of the new one
        _clear_previous_demo(out)  # only after every argument was checked
        started = time.perf_counter()
        summary = run.run()
    _report(summary, str(out), time.perf_counter() - started)
    print(DEMO_EVIDENCE)
    return 0


#: What the demo's number means, from the committed evidence (README "First results").
DEMO_EVIDENCE = (
    "what this shows: the pipeline at work, not that co-adaptation pays. At 60 000 steps (three "
    "seeds, docs/results/reproduction.md) coil ends at W1 0.589 ± 0.231 against sail's 0.628 ± "
    "0.039 on the default body (not decidable: the spreads overlap), while sail trained on the "
    "demonstrator-like body (both shins ~0) reaches 0.10-0.16: a good body is worth a factor of "
    "four at that budget. Whether BO finds it given 150 000 steps is the study in "
    "docs/results/coadaptation.md (in progress)."
)


def _evaluate(args: argparse.Namespace) -> int:
    """``coil evaluate``: the run's policy on its best body, deterministic episodes scored against
    the demonstrations it trained on. The run is read through :class:`RunDir` (config.json,
    policy.pt or the checkpoint's agent, final_morphology.json or the last evaluation's body), so a
    finished run needs no checkpoint/; only the imitation problem (envs, features,
    demonstrations) is built."""
    from coil.io import strict
    from coil.runs.manifest import check_demonstrations, run_demonstrations
    from coil.runs.rundir import RunDir
    from coil.train.problem import Problem, deterministic

    run = RunDir(args.run_dir)
    config = run.config()
    if args.device is not None:
        config = config.replace(device=check_device(args.device, "--device"))
    config.validate()
    problem = Problem(config, run_demonstrations(run.path, args.demos))
    problem.check_sizes(args.episodes, "--episodes")
    check_demonstrations(run.path, problem.demos)
    note = run.unfinished_note()
    agent = run.agent(config.device)
    if note is not None:
        print(
            f"coil evaluate: note: {note}; scoring the policy of its last checkpoint",
            file=sys.stderr,
        )
    if args.morphology is None:
        xi, which = run.best_morphology(problem.space), "best morphology"
    else:
        xi, which = problem.space.parse(args.morphology, "--morphology"), "given morphology"
    ev = problem.evaluate(deterministic(agent), xi, args.episodes, seed=args.seed)
    per, baseline = (ev["distance_mean"], ev["distance_std"]), problem.baseline
    print(f"{run.path}: {which} {problem.space.describe(xi)}")
    print(
        f"  {args.episodes} deterministic episodes: distance per episode {per[0]:.4f} ± "
        f"{per[1]:.4f}; all frames stacked {ev['distance_stacked']:.4f}; demonstrations "
        f"baseline {_baseline_text(baseline)} (W, {config.metric.ground}); return "
        f"{ev['return_mean']:.1f}"
    )
    report = {"run": str(run.path), **ev, "baseline": baseline, "xi": np.asarray(xi).tolist()}
    print(json.dumps(strict(report), allow_nan=False))
    return 0
