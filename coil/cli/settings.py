"""A run's settings from the command line (``coil train``, ``coil imitate``).

Settings come from, in increasing precedence: the defaults, a ``--config`` file, then the options
typed on the command line (``--task``, ``--method``, ``--seed``, ``--steps``, ``--device``,
``--set``); an option not typed never overrides the file. Everything is validated before
anything is written. ``--resume DIR`` continues DIR with its own settings: it applies
``--steps`` and ``--device`` (saying so) and refuses every other setting option.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coil.config import (
    RunConfig,
    check_device,
    parse_set_arguments,
    read_config_file,
    settings_help,
)
from coil.errors import ConfigError
from coil.runs.rundir import RunDir
from coil.tasks import body_task_name, get_method

#: The epilog of a parser using :class:`SettingsHelp`: replaced by the list of settings.
SETTINGS_EPILOG = "(settings: filled in when help is printed)"


class SettingsHelp(argparse.RawDescriptionHelpFormatter):
    """Help whose epilog is the list of settings (:func:`settings_help`), made only when help is
    printed: it imports every component to read their types and docstrings."""

    def add_text(self, text):
        super().add_text(settings_help() if text == SETTINGS_EPILOG else text)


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
    refused = _typed_options(args, method_option)
    if args.out is not None and Path(args.out).resolve() != Path(args.resume).resolve():
        refused.append("--out")
    if refused:
        raise ConfigError(
            f"--resume {args.resume} continues the run with its own settings; it does not "
            f"apply {', '.join(refused)} (leave {'it' if len(refused) == 1 else 'them'} out; "
            "--steps and --device may be given)"
        )
    config = RunDir(args.resume).config()  # verified against the run's manifest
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
