"""``coil demo``: the main job, a short co-imitation on cheetah-2to3 (:func:`demo_config`).

It always starts fresh: a previous demo in ``--out`` is replaced (only the files a run writes),
anything else there is refused, and nothing is removed before every argument was checked.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from coil.cli.args import add_no_progress, positive_int, seed_int
from coil.cli.report import print_report
from coil.cli.train import check_writable
from coil.config import RunConfig, read_config_file
from coil.config.presets import demo_config
from coil.errors import RunDirectoryError
from coil.runs.lock import RunLock, refuse_if_live
from coil.runs.manifest import RUN_MARKERS, check_run_entries, clear_run_files
from coil.tasks import get_method

# The training loop is imported only when the demo runs: ``coil --help`` builds every parser and
# needs none of it.

#: The committed reports the closing text reads: a checkout's docs/results (a wheel has none).
REPORTS = Path(__file__).resolve().parents[2] / "docs" / "results"
STUDY_REPORT = "coadaptation.md"
DEMO_CAVEAT = (
    "what this shows: the pipeline at work (one seed, a short budget), not that co-adaptation pays."
)


def demo_evidence(reports: Path = REPORTS) -> str:
    """``coil demo``'s closing text: what its number means, with the measured verdicts read
    from the committed co-adaptation report where it is there (a checkout), else where to find
    them. No measured number is written here: a regenerated report changes the text."""
    report = reports / STUDY_REPORT
    try:
        lines = report.read_text(encoding="utf-8").splitlines()
    except OSError:
        lines = []
    verdicts = [line[2:].replace("**", "") for line in lines if line.startswith("- **")]
    if not verdicts:
        return (
            f"{DEMO_CAVEAT} The measured comparison (three seeds each of coil, sail and random "
            "search) is in the repository's reports docs/results/reproduction.md and "
            f"docs/results/{STUDY_REPORT} (the documentation's Results page)."
        )
    lines = [f"{DEMO_CAVEAT} Measured in {report} (three seeds each):"]
    return "\n".join(lines + [f"  - {verdict}" for verdict in verdicts])


def add_demo_parser(subparsers: argparse._SubParsersAction) -> None:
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
    add_no_progress(d)
    d.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from coil.config import run_threads
    from coil.config.device import apply_threads
    from coil.train.loop import CoImitation

    get_method(args.method)  # unknown: one line with the valid ones
    config = demo_config(args.steps, args.method, args.seed).validate()
    out = Path(args.out)
    check_writable(out, "--out")
    if out.is_dir():
        refuse_if_live(out, "replace it")
    apply_threads(run_threads(config))
    run = CoImitation(config, out, progress=not args.no_progress)  # checks sizes, writes nothing
    with RunLock(out):  # held from clearing the old demo to the end of the new one
        _clear_previous_demo(out)  # only after every argument was checked
        started = time.perf_counter()
        summary = run.run()
    print_report(summary, str(out), time.perf_counter() - started)
    print(demo_evidence())
    return 0


def _clear_previous_demo(out: Path) -> None:
    """Remove a previous demo's own files from ``out`` (the demo always starts fresh).

    Only a directory whose config.json is a demo's (same task and method family) is cleared,
    and only the files a run writes; anything else in it (a user's notes) is kept. A directory
    holding something else is refused.
    """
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
