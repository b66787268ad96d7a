"""``coil train`` and ``coil imitate``: a run of Algorithm 1 (settings: :mod:`coil.cli.settings`).

One writer per run directory (:mod:`coil.runs.lock`): a directory another process writes is
refused, and so is one that already holds a run (``--resume`` continues it). A run without a
manifest is resumed only with ``--unverified``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from coil.cli.args import (
    add_device,
    add_morphology,
    add_no_progress,
    add_unverified,
    positive_int,
    seed_int,
)
from coil.cli.report import print_report
from coil.cli.settings import SETTINGS_EPILOG, SettingsHelp, build_config
from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.errors import RunDirectoryError
from coil.robots.mjcf import load_body, resolve_mjcf
from coil.runs.lock import refuse_if_live
from coil.runs.manifest import RUN_MARKERS, run_demonstrations, start_cut_short
from coil.tasks import BODY_TASK_SEPARATOR, METHODS, TASKS

# The training loop is imported only by the commands that run it: ``coil --help`` builds every
# parser and needs none of it.


def add_train_parsers(subparsers: argparse._SubParsersAction) -> None:
    t = _settings_parser(subparsers, "train", "co-imitation run: a method on a task (Algorithm 1)")
    t.add_argument("--method", default=None, help=f"one of: {', '.join(METHODS)} (default coil)")
    t.set_defaults(func=_train)

    i = _settings_parser(
        subparsers, "imitate", "imitation only, default morphology (no adaptation baseline)"
    )
    i.add_argument(
        "--rewarder", default=None, choices=["sail", "gail", "pwil"], help="(default sail)"
    )
    i.set_defaults(func=_imitate)


def _settings_parser(subparsers: argparse._SubParsersAction, name: str, summary: str):
    """A command that starts or resumes a run: the setting options, the settings in its help."""
    p = subparsers.add_parser(
        name, help=summary, epilog=SETTINGS_EPILOG, formatter_class=SettingsHelp
    )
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
    add_device(p, "cpu (default), cuda or cuda:N")
    p.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR with its own settings (--steps: up to that new budget; "
        "--device: on that device)",
    )
    add_no_progress(p, "no progress bar")
    add_unverified(
        p,
        help="with --resume: continue a run whose manifest (or its checkpoint's) is missing, "
        "with a warning (its files cannot be verified)",
    )
    return p


def _body_options(p: argparse.ArgumentParser) -> None:
    """Which body trains: a robot given by files, or a pinned morphology."""
    p.add_argument(
        "--robot",
        default=None,
        type=mjcf_file,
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
    add_morphology(
        p,
        "pin the body of a method without adaptation (sail, gail, pwil): the parameters named "
        "take these values, the others their default (recorded in config.json as 'morphology')",
    )


def mjcf_file(text: str) -> str:
    """``--robot``: an MJCF file that exists (a path, or ``gymnasium:FILE.xml``), so a missing
    one is refused as the option, not as the body file's ``mjcf`` key it replaces."""
    path = resolve_mjcf(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such MJCF file {text!r} ({path.absolute()})")
    return text


def _train(args: argparse.Namespace) -> int:
    return _run(build_config(args, args.method), args)


def _imitate(args: argparse.Namespace) -> int:
    return _run(build_config(args, args.rewarder), args)


def _run(config: RunConfig, args: argparse.Namespace) -> int:
    from coil.config import run_threads
    from coil.config.device import apply_threads
    from coil.train.loop import CoImitation

    out = Path(
        args.resume or args.out or f"runs/{_task_label(config)}/{config.method}/s{config.seed}"
    )
    if args.demos:
        check_encodable(args.demos, "--demos")
    if args.resume:
        check_encodable(out, "--resume")
        refuse_if_live(out, "resume it")
        demos = run_demonstrations(out, args.demos)
    else:
        check_new_run_dir(out)
        demos = Demonstrations.load(args.demos) if args.demos else None
    started = time.perf_counter()
    apply_threads(run_threads(config))
    run = CoImitation(config, out, demos=demos, progress=not args.no_progress)
    summary = run.run(resume=bool(args.resume))
    print_report(summary, str(out), time.perf_counter() - started)
    return 0


def _task_label(config: RunConfig) -> str:
    """The task's name for a directory: a robot given by files goes by its robot's name."""
    if BODY_TASK_SEPARATOR not in config.task:
        return config.task
    mjcf, _, body = config.task.rpartition(BODY_TASK_SEPARATOR)
    return load_body(body, mjcf=mjcf or None).name


def check_new_run_dir(out: Path, option: str = "--out") -> None:
    """Refuse a directory that another process writes, that already holds a run, or that
    cannot be written (the run's lock decides again when it starts)."""
    if out.exists() and not out.is_dir():
        raise RunDirectoryError(f"{option} {out} is a file, not a directory")
    refuse_if_live(out, "start a run there")
    held = [m for m in RUN_MARKERS if (out / m).exists() or (out / m).is_symlink()]
    if held and not start_cut_short(out):  # a start cut short before config.json: cleared
        raise RunDirectoryError(
            f"{option} {out} already holds a run ({held[0]}); use --resume {out} to continue "
            "it, or choose another --out"
        )
    check_writable(out, option)


def check_encodable(path: str | os.PathLike, option: str) -> None:
    """Refuse a path that is not UTF-8 text (``$'runs/\\xff'``): JSON cannot hold it, so the run
    would stop after its first files, in a directory nothing can resume."""
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError:
        shown = os.fsencode(path).decode("utf-8", "backslashreplace")
        raise RunDirectoryError(
            f"{option} {shown}: the path is not UTF-8 text (coil records paths in JSON); "
            "choose a name of text characters"
        ) from None


def check_writable(out: Path, option: str) -> None:
    """Refuse ``out`` if it cannot be created or written, or if its name is not text (checked
    before anything is: the run writes its path into JSON files)."""
    check_encodable(out, option)
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise RunDirectoryError(f"{option} {out}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise RunDirectoryError(f"{option} {out}: {probe} is not writable (permission denied)")
