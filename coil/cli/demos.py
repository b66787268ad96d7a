"""``coil demos ...``: build, inspect and score demonstration files.

- ``demos mocap --asf NN.asf --amc NN_MM.amc [...] -o OUT.npz``: one subject's CMU trials.
- ``demos preset {walk,jog,soccer} [--dir DIR] -o OUT.npz``: a paper task set; ``DIR`` defaults
  to ``$COIL_CMU_DIR``. Reports trials found, missing and skipped, and frames per trial.
- ``demos show FILE [-o OUT.png]``: stick-figure strip and marker heights (PNG).
- ``demos baseline FILE [--ground ...] [--positions ...]``: mean exact Wasserstein distance
  between pairs of the file's episodes, on marker positions (default ``pos_norm``, the paper
  authors' default position flavour; ground ``euclidean`` = W₁, the paper's definition).
- ``demos export FILE --minari NAME``: a recorded file (observations, actions, rewards) as the
  local Minari dataset NAME (under ``$MINARI_DATASETS_PATH``); needs ``coil-coimitation[minari]``.
- ``demos import NAME -o OUT.npz [--robot R [--morphology ...]] [--from-states]``: a local
  Minari dataset as demonstrations; features from its infos, or rebuilt from its states
  (rules: :mod:`coil.demos.minari`).
- ``demos import-qpos FILE... --robot R [--fps F] [--map A=B,...] -o OUT.npz``: joint-angle
  (qpos) trajectories, one episode per file, onto a coil robot (rules: :mod:`coil.demos.qpos`).

For developers: ``add_demos_parser(subparsers)`` adds the group to the main ``coil`` parser
(:mod:`coil.cli`); every subcommand sets ``args.func(args) -> int``. Data errors (a malformed
mocap file, a missing directory) are raised as ``ValueError``/``FileNotFoundError`` and reported
by ``coil.cli.main``. ``coil demos --help`` shows this docstring up to this paragraph.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coil.cli.args import add_morphology
from coil.config.help import plain
from coil.demos.format import Demonstrations
from coil.demos.mocap.presets import ENV_VAR, PRESETS, build_preset, find_preset_files, from_files
from coil.demos.mocap.resample import DEFAULT_CUTOFF_HZ
from coil.errors import CoilError
from coil.markers import FRAMES
from coil.metrics.wasserstein import GROUNDS, demonstrations_baseline
from coil.robots import ROBOTS, get_robot, is_body_file, robot_entry

# The plotting module (matplotlib) is imported only by ``demos show``, the Minari and qpos
# converters only by their commands: ``coil --help`` builds every parser and needs none of them.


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


def _export(args: argparse.Namespace) -> int:
    from coil.demos.minari import export_minari

    demos = Demonstrations.load(args.file)
    dataset = export_minari(demos, args.minari, description=args.description, author=args.author)
    print(
        f"wrote Minari dataset {args.minari} ({dataset.storage.data_path}): "
        f"{dataset.total_episodes} episodes, {dataset.total_steps} steps"
    )
    return 0


def _morphology(args: argparse.Namespace):
    """The body ``--morphology`` names, parsed by ``--robot``'s space (``None`` without it)."""
    if args.morphology is None:
        return None
    if args.robot is None:
        raise CoilError("--morphology needs --robot NAME (the robot whose parameters it names)")
    return get_robot(args.robot).space.parse(args.morphology, "--morphology")


def _check_robot(name: str | None) -> None:
    """``--robot`` names a coil robot, a coil env id or a body file (checked before any work:
    a misspelt name is one line listing the robots, not Gymnasium's traceback)."""
    if name is None or is_body_file(name):
        return
    import gymnasium as gym

    from coil.envs.registration import register_envs

    register_envs()
    if name not in ROBOTS and name not in gym.registry:
        robot_entry(name)  # raises, listing coil's robots


def _output(path: str) -> None:
    """``-o`` must be a file path in an existing folder (checked before any work)."""
    out = Path(path)
    if out.is_dir() or not out.parent.is_dir():
        raise CoilError(f"-o {out}: expected a .npz path in an existing directory")


def _import(args: argparse.Namespace) -> int:
    from coil.demos.minari import import_minari

    _output(args.output)
    _check_robot(args.robot)
    xi = _morphology(args)
    demos = import_minari(
        args.name, robot=args.robot, morphology=xi, from_states=args.from_states, frame=args.frame
    )
    demos.save(args.output)
    how = demos.provenance.get("features_from", ["the dataset's coil metadata"])
    skipped = demos.provenance.get("skipped_episodes", [])
    _wrote(args.output, demos, f"; features from {', '.join(how)}")
    if skipped:
        print(f"  skipped episodes {skipped}: fewer than 2 frames before they diverged")
    return 0


def _joint_map(text: str | None) -> dict[str, str]:
    """``--map FILE_JOINT=ROBOT_JOINT,...`` as a dictionary."""
    if not text:
        return {}
    pairs = [p.split("=") for p in text.split(",") if p.strip()]
    if any(len(p) != 2 or not p[0].strip() or not p[1].strip() for p in pairs):
        raise CoilError(f"--map {text!r}: expected FILE_JOINT=ROBOT_JOINT,...")
    return {a.strip(): b.strip() for a, b in pairs}


def _import_qpos(args: argparse.Namespace) -> int:
    from coil.demos.qpos import import_qpos

    _output(args.output)
    _check_robot(args.robot)
    demos = import_qpos(
        args.files,
        args.robot,
        morphology=_morphology(args),
        fps=args.fps,
        joint_map=_joint_map(args.map),
        fill_missing=args.fill_missing,
        degrees=args.degrees,
        frame=args.frame or "world",
    )
    demos.save(args.output)
    notes = demos.provenance["files"]
    _wrote(args.output, demos, f" on {demos.provenance['body']}")
    for note, episode in zip(notes, demos.episodes, strict=True):
        filled = note["filled_at_initial_pose"]
        print(
            f"  {note['file']}: {len(episode)} frames from {note['fps']:g} fps, velocities from "
            f"{note['velocities']}" + (f", held at the initial pose: {filled}" if filled else "")
        )
    return 0


def add_demos_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demos`` command group to ``subparsers``."""
    demos = subparsers.add_parser(
        "demos",
        help="build, inspect and score demonstrations",
        description=plain(__doc__.split("\n\nFor developers:", 1)[0]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = demos.add_subparsers(dest="demos_command", required=True, metavar="COMMAND")
    _add_build_parsers(commands)
    _add_show_parser(commands)
    _add_baseline_parser(commands)
    _add_minari_parsers(commands)
    _add_qpos_parser(commands)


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


def _add_minari_parsers(commands: argparse._SubParsersAction) -> None:
    """``demos export --minari`` and ``demos import``: Minari datasets."""
    export = commands.add_parser("export", help="a recorded .npz → a local Minari dataset")
    export.add_argument("file", help="demonstrations .npz holding observations and actions")
    export.add_argument(
        "--minari", required=True, metavar="NAME", help="dataset id, e.g. coil/cheetah3-expert-v0"
    )
    export.add_argument("--description", default=None, help="the dataset's description")
    export.add_argument("--author", default=None, help="the dataset's author")
    export.set_defaults(func=_export)

    imp = commands.add_parser("import", help="a local Minari dataset → demonstrations .npz")
    imp.add_argument("name", help="dataset id (under $MINARI_DATASETS_PATH)")
    imp.add_argument("-o", "--output", required=True, help="output .npz")
    imp.add_argument(
        "--robot",
        default=None,
        help="coil robot name or body file to read it on (default: the dataset's coil env)",
    )
    add_morphology(imp, "the body to read it on (with --robot; default: the dataset's)")
    imp.add_argument(
        "--from-states",
        action="store_true",
        help="rebuild the features from the states even where the dataset holds features",
    )
    _add_frame(imp, "default: the dataset's coil env's, else world")
    imp.set_defaults(func=_import)


def _add_qpos_parser(commands: argparse._SubParsersAction) -> None:
    qpos = commands.add_parser(
        "import-qpos", help="joint-angle (qpos) files → demonstrations .npz on a coil robot"
    )
    qpos.add_argument("files", nargs="+", help="joint-angle .npz or .csv files, one episode each")
    qpos.add_argument("--robot", required=True, help="coil robot name or body file")
    add_morphology(qpos, "the body (default: the robot's default)")
    qpos.add_argument("--fps", type=float, default=None, help="frame rate (default: the file's)")
    qpos.add_argument(
        "--map", default=None, metavar="FILE=ROBOT,...", help="file joint names → robot joints"
    )
    qpos.add_argument(
        "--fill-missing",
        action="store_true",
        help="hold robot coordinates the file lacks at the robot's initial pose",
    )
    qpos.add_argument("--degrees", action="store_true", help="hinge angles are in degrees")
    _add_frame(qpos, "default world")
    qpos.add_argument("-o", "--output", required=True, help="output .npz")
    qpos.set_defaults(func=_import_qpos)


def _add_frame(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--frame", choices=FRAMES, default=None, help=f"the features' frame ({default})")
