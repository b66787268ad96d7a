"""``coil demos ...``: build, inspect and score demonstration files.

``add_demos_parser(subparsers)`` adds the group to the main ``coil`` parser (:mod:`coil.cli`);
every subcommand sets ``args.func(args) -> int``. Data errors (a malformed mocap file, a missing
directory) are raised as ``ValueError``/``FileNotFoundError`` and reported by ``coil.cli.main``.

- ``demos mocap --asf NN.asf --amc NN_MM.amc [...] -o OUT.npz``: one subject's CMU trials.
- ``demos preset {walk,jog,soccer} [--dir DIR] -o OUT.npz``: a paper task set; ``DIR`` defaults
  to ``$COIL_CMU_DIR``. Reports trials found, missing and skipped, and frames per trial.
- ``demos show FILE [-o OUT.png]``: stick-figure strip and marker heights (PNG).
- ``demos baseline FILE [--ground ...] [--positions ...]``: mean exact Wasserstein distance
  between pairs of the file's episodes, on marker positions (default ``pos_norm``, the paper
  authors' default position flavour; ground ``euclidean`` = W₁, the paper's definition).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coil.demos.format import Demonstrations
from coil.demos.mocap.presets import ENV_VAR, PRESETS, build_preset, find_preset_files, from_files
from coil.demos.mocap.resample import DEFAULT_CUTOFF_HZ
from coil.metrics.wasserstein import GROUNDS, demonstrations_baseline

# The plotting module (matplotlib) is imported only by ``demos show``: ``coil --help`` builds
# every parser and needs none of it.


def _wrote(output: str, demos: Demonstrations, what: str) -> None:
    """What a built file holds, one line per trial."""
    print(
        f"wrote {output}: {len(demos)} episodes, {demos.num_frames} frames at dt={demos.dt}s{what}"
    )
    trials = demos.provenance.get("trials", [])
    print(
        "\n".join(f"  {n}: {len(e)} frames" for n, e in zip(trials, demos.episodes, strict=False))
    )


def _mocap(args: argparse.Namespace) -> int:
    demos = from_files(args.asf, args.amc, scale=args.scale, cutoff_hz=args.lowpass_hz or None)
    demos.save(args.output)
    _wrote(args.output, demos, f", {len(demos.feature_names)} features")
    return 0


def _preset(args: argparse.Namespace) -> int:
    files = find_preset_files(args.name, args.dir)
    print(f"preset {args.name} in {files.directory}:")
    print(f"  found: {', '.join(files.trials) or '-'}")
    print(f"  missing: {', '.join(files.missing) or '-'}")
    for trial, reason in files.skipped.items():
        print(f"  skipped {trial}: {reason}")
    demos = build_preset(
        args.name, files.directory, scale=args.scale, cutoff_hz=args.lowpass_hz or None
    )
    demos.save(args.output)
    _wrote(args.output, demos, " after resampling:")
    return 0


def _show(args: argparse.Namespace) -> int:
    from coil.demos.plot import show

    demos = Demonstrations.load(args.file)
    output = args.output or str(Path(args.file).with_suffix(".png"))
    if args.seconds is not None:  # a short window shows a fast gait's strides
        if not 0 <= args.episode < len(demos):
            raise ValueError(f"--episode {args.episode}: the file has {len(demos)} episodes")
        frames = max(2, int(round(args.seconds / demos.dt)) + 1)
        episode = demos.episodes[args.episode][:frames]
        demos = Demonstrations([episode], demos.feature_names, demos.dt, demos.provenance)
        args.episode = 0
    show(demos, output, episode=args.episode, every=args.every)
    print(f"wrote {output}")
    return 0


def _baseline(args: argparse.Namespace) -> int:
    demos = Demonstrations.load(args.file)
    quantity = f"pos_{args.positions}"
    names = [n for n in demos.feature_names if n.split("/")[2:3] == [quantity]]
    if not names:
        raise ValueError(f"{args.file} has no {quantity} features")
    value = demonstrations_baseline(
        demos.episodes, ground=args.ground, feature_names=demos.feature_names, select=names
    )
    pairs = len(demos) * (len(demos) - 1) // 2
    kind = "W1, the paper's definition" if args.ground == "euclidean" else "W2 squared"
    print(
        f"demonstrations baseline of {args.file}: {value:.6g} ({args.ground} ground cost = "
        f"{kind}; {quantity} features, {len(names)} columns; mean over {pairs} pairs of "
        f"{len(demos)} episodes)"
    )
    return 0


def add_demos_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demos`` command group to ``subparsers``."""
    demos = subparsers.add_parser(
        "demos",
        help="build, inspect and score demonstrations",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = demos.add_subparsers(dest="demos_command", required=True, metavar="COMMAND")
    _add_build_parsers(commands)
    _add_show_parser(commands)
    _add_baseline_parser(commands)


def _add_build_parsers(commands: argparse._SubParsersAction) -> None:
    """``demos mocap`` and ``demos preset``: CMU motion capture into a demonstrations file."""
    mocap = commands.add_parser("mocap", help="CMU ASF/AMC files of one subject → .npz")
    mocap.add_argument("--asf", required=True, help="the subject's skeleton NN.asf")
    mocap.add_argument(
        "--amc", required=True, nargs="+", help="motions NN_MM.amc (one episode each)"
    )
    mocap.add_argument("-o", "--output", required=True, help="output .npz")
    mocap.set_defaults(func=_mocap)

    preset = commands.add_parser("preset", help="a paper task set (walk, jog, soccer) → .npz")
    preset.add_argument("name", choices=sorted(PRESETS))
    preset.add_argument("--dir", default=None, help=f"folder of CMU files (default: ${ENV_VAR})")
    preset.add_argument("-o", "--output", required=True, help="output .npz")
    preset.set_defaults(func=_preset)
    for command in (mocap, preset):
        command.add_argument(
            "--scale",
            type=float,
            default=1.0,
            help="uniform scale of the human's positions (default 1: measured size)",
        )
        command.add_argument(
            "--lowpass-hz",
            type=float,
            default=DEFAULT_CUTOFF_HZ,
            help="low-pass cut-off before resampling, Hz (default "
            f"{DEFAULT_CUTOFF_HZ:g}; 0 disables)",
        )


def _add_show_parser(commands: argparse._SubParsersAction) -> None:
    show = commands.add_parser("show", help="draw a demonstration file's markers (PNG)")
    show.add_argument("file", help="demonstrations .npz")
    show.add_argument("-o", "--output", default=None, help="PNG path (default: FILE.png)")
    show.add_argument("--episode", type=int, default=0, help="episode to draw (default 0)")
    show.add_argument(
        "--every", type=int, default=None, help="draw every k-th frame (default: about 12 figures)"
    )
    show.add_argument(
        "--seconds", type=float, default=None, help="draw only the first S seconds (default: all)"
    )
    show.set_defaults(func=_show)


def _add_baseline_parser(commands: argparse._SubParsersAction) -> None:
    baseline = commands.add_parser(
        "baseline", help="mean exact Wasserstein distance between episode pairs"
    )
    baseline.add_argument("file", help="demonstrations .npz")
    baseline.add_argument(
        "--ground",
        choices=GROUNDS,
        default="euclidean",
        help="euclidean: W1, the paper's definition (default); sqeuclidean: "
        "W2², what the authors' code reported",
    )
    baseline.add_argument(
        "--positions",
        choices=("norm", "rel", "abs"),
        default="norm",
        help="position flavour compared (default norm)",
    )
    baseline.set_defaults(func=_baseline)
