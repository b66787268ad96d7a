"""``coil plot``, ``coil video``, ``coil sweep``: figures, videos and sweeps of runs.

They read runs (a live one too: they say it is unfinished), verified against the runs' manifests
(``--unverified`` reads a run without one). ``video`` and ``sweep`` need optional packages; a
missing one is a one-line error naming what to ``pip install``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from coil.cli.args import add_unverified, keywords, positive_int, seed_int
from coil.config import RunConfig, parse_set_arguments
from coil.errors import require_module
from coil.io import strict
from coil.results.plots import plot_runs
from coil.results.video import RendererUnavailable, render_video
from coil.runs.manifest import run_demonstrations
from coil.runs.rundir import RunDir
from coil.tasks import METHODS, TASKS
from coil.train.sweep import RAY_PIP, plan, run_sweep

#: ``coil --help``'s line and the ``--help`` text of each command.
PLOT = (
    "figures of runs: distance vs steps (mean ± std over seeds), morphology",
    "Draw the Wasserstein distance to the demonstrations against environment steps (mean ± std "
    "over seeds, one line per method, the demonstrations baseline dashed) and the morphology "
    "parameters against steps (one line per seed), as PNG and PDF. Give run directories or "
    "folders holding them (a sweep's OUT/TASK); all runs must be of one task.",
)
VIDEO = (
    "MP4 + GIF of a run's imitator at its best morphology beside the demonstrator",
    "Render the run's policy at its best morphology (MuJoCo, offscreen) beside the "
    "demonstrator: its expert re-simulated where the demonstrations name a shipped one, else a "
    "stick figure of their markers; matched markers share a colour. Writes OUT.mp4 and OUT.gif.",
)
SWEEP = (
    "every task × method × seed as Ray tasks; resumable; results table",
    "Run every combination as a Ray task (one CPU and one thread each), on this machine or on "
    "a cluster (--address). Re-running the same command resumes: finished runs are skipped, "
    "checkpointed ones continue. Writes OUT/TASK/METHOD/sSEED, OUT/results.{md,csv} and "
    "OUT/figures/.",
)


def add_plot_parsers(subparsers: argparse._SubParsersAction) -> None:
    for name, (help, description), add in (
        ("plot", PLOT, _plot_options),
        ("video", VIDEO, _video_options),
        ("sweep", SWEEP, _sweep_options),
    ):
        add(subparsers.add_parser(name, help=help, description=description))


def _plot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument(
        "-o",
        "--out",
        default=None,
        metavar="OUT_PREFIX",
        help="writes OUT_PREFIX_distance.{png,pdf} and OUT_PREFIX_morphology.{png,pdf} "
        "(default: beside the runs, named by task)",
    )
    p.add_argument(
        "--metric",
        default="distance_stacked",
        choices=["distance_stacked", "distance_mean"],
        help="all evaluation frames stacked (default), or the mean over episodes",
    )
    add_unverified(p)
    p.set_defaults(func=_plot)


def _video_options(v: argparse.ArgumentParser) -> None:
    v.add_argument("run_dir", metavar="RUN_DIR")
    v.add_argument(
        "-o", "--out", default=None, help="output path without extension (default RUN_DIR/video)"
    )
    v.add_argument("--episodes", type=positive_int, default=1)
    v.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        metavar="N",
        help="stop after N frames (default: whole episodes)",
    )
    v.add_argument(
        "--demos",
        default=None,
        help="a copy of the demonstrations the run imitated (default: the file its manifest "
        "records, checked against its sha256)",
    )
    v.add_argument(
        "--size", type=_size, default=320, help="panel height in pixels (multiple of 16)"
    )
    v.add_argument("--formats", nargs="+", default=["mp4", "gif"], choices=["mp4", "gif"])
    v.add_argument("--shadows", action="store_true", help="MuJoCo shadows (slower)")
    v.add_argument(
        "--demonstrator",
        default="auto",
        choices=["auto", "body", "markers"],
        help="body: re-simulate the shipped expert that recorded the demonstrations (cheetah "
        "tasks); markers: a stick figure from the file's markers (mocap); auto: body if possible",
    )
    add_unverified(v)
    v.set_defaults(func=_video)


def _sweep_options(s: argparse.ArgumentParser) -> None:
    s.add_argument(
        "--tasks", nargs="+", required=True, metavar="TASK", help=f"of: {', '.join(TASKS)}"
    )
    s.add_argument(
        "--methods", nargs="+", required=True, metavar="METHOD", help=f"of: {', '.join(METHODS)}"
    )
    s.add_argument("--seeds", nargs="+", type=seed_int, default=[0, 1, 2])
    s.add_argument(
        "--steps",
        type=positive_int,
        default=None,
        help="environment steps per run (default: the paper's 1.5 M)",
    )
    s.add_argument("--out", default="runs/sweep")
    s.add_argument(
        "--address",
        default=None,
        help="an existing Ray cluster (e.g. auto or "
        "HOST:6379); default: a local Ray on this machine's cores",
    )
    s.add_argument(
        "--num-cpus",
        type=positive_int,
        default=None,
        help="local Ray: runs at once (default: all cores)",
    )
    s.add_argument(
        "--gpus-per-run",
        type=float,
        default=0.0,
        help="GPUs Ray reserves per run (e.g. 0.25); use with --set device=cuda",
    )
    s.add_argument("--config", default=None, help="JSON, TOML or YAML settings for every run")
    s.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        default=[],
        help="override a setting in every run (repeatable)",
    )
    s.add_argument(
        "--demos",
        action="append",
        default=[],
        metavar="[TASK=]PATH",
        help="demonstrations for a task instead of its own (repeatable; TASK= may "
        "be left out when the sweep has one task)",
    )
    s.add_argument("--dry-run", action="store_true", help="list the runs and their state only")
    s.set_defaults(func=_sweep)


#: What ``coil video`` and ``coil sweep`` import beyond coil's own dependencies, and how to get it.
VIDEO_PACKAGES = ("imageio_ffmpeg",)
VIDEO_PIP = '"coil-coimitation[video]"'


def _size(text: str) -> int:
    value = positive_int(text)
    if value % 16:
        raise argparse.ArgumentTypeError(f"{value} is not a multiple of 16")
    return value


def _plot(args: argparse.Namespace) -> int:
    # The runs' config.json and summary.json are verified as they are read.
    for path in plot_runs(args.runs, args.out, args.metric, note=_note("coil plot")):
        print(path)
    return 0


def _note(command: str):
    """A reader's note about a run it reads before it finished, printed on stderr."""
    return lambda text: print(f"{command}: note: {text}", file=sys.stderr)


def _video(args: argparse.Namespace) -> int:
    for module in VIDEO_PACKAGES:  # MP4 and GIF both go through ffmpeg: before any work
        require_module(module, "coil video", VIDEO_PIP)
    run = RunDir(args.run_dir)
    run.config()  # a run directory, its config.json as it was written
    run.policy_path()  # policy.pt (or the checkpoint's agent) as it was written
    demos = run_demonstrations(args.run_dir, args.demos)  # the recorded file, checked
    note = run.unfinished_note()
    if note is not None:
        _note("coil video")(f"{note}; rendering the policy of its last checkpoint")
    try:
        options = keywords(args, "episodes", "frames", "size", "formats", "shadows", "demonstrator")
        result = render_video(args.run_dir, args.out, demos=demos, **options)
    except RendererUnavailable as exc:  # not one of the errors coil's main() reports
        print(f"coil video: error: {exc}", file=sys.stderr)
        return 2
    for path in result["files"]:
        print(path)
    print(json.dumps(strict(result), allow_nan=False))
    return 0


def parse_demos(pairs: list[str], tasks: list[str]) -> dict[str, str]:
    """``TASK=PATH`` pairs (a bare ``PATH`` when there is one task) → task → path."""
    out = {}
    for pair in pairs:
        task, sep, path = pair.partition("=")
        if not sep:
            if len(tasks) != 1:
                raise ValueError(
                    f"--demos {pair}: name the task (TASK=PATH) when the sweep has several"
                )
            task, path = tasks[0], pair
        if not Path(path).exists():
            raise FileNotFoundError(f"--demos {pair}: {path} does not exist")
        out[task] = path
    return out


def _sweep(args: argparse.Namespace) -> int:
    base = RunConfig.load(args.config) if args.config else None
    specs = plan(
        args.tasks,
        args.methods,
        args.seeds,
        args.out,
        steps=args.steps,
        overrides=parse_set_arguments(args.set),
        base=base,
        demos=parse_demos(args.demos, args.tasks),
    )
    if args.dry_run:
        for spec in specs:
            print(f"{spec.status:7s} {spec.dir}")
        return 0
    require_module("ray", "coil sweep", RAY_PIP)
    try:
        result = run_sweep(
            specs,
            address=args.address,
            num_cpus=args.num_cpus,
            gpus_per_run=args.gpus_per_run,
            plot=plot_runs,
        )
    except KeyboardInterrupt:
        print(
            "\ninterrupted: run the same command again to resume (finished runs are kept, "
            "checkpointed ones continue)"
        )
        return 130
    print(Path(result["table"][1]).read_text())
    if result["failed"]:
        print(f"{len(result['failed'])} run(s) failed: {', '.join(result['failed'])}")
        return 1
    return 0
