"""``coil expert train | record``: SAC demonstrators, for the cheetah tasks or any robot a body
file describes (``--body FILE.toml``), at its default body or a pinned one (``--morphology``)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from coil.cli.args import add_device, add_morphology, keywords, positive_int, seed_int
from coil.config import check_device
from coil.errors import CoilError
from coil.io import load_torch
from coil.markers import FRAMES, frame_axes
from coil.robots import expert_bodies, get_robot, is_body_file

# Torch and the expert trainer are imported only by the actions that use them: ``coil --help``
# builds every parser and needs neither.


BODY_HELP = (
    f"the demonstrator: {', '.join(expert_bodies())}, or the body file (.toml) of a robot given "
    "by files (see examples/walker/walker.toml)"
)
MORPHOLOGY_HELP = (
    "the demonstrator's body: the parameters named take these values, the others their default "
    "(default: the default body)"
)


def expert_body(text: str) -> str:
    """``--body``: an expert robot's name or a body file (one line naming both otherwise)."""
    if is_body_file(text) or text in expert_bodies():
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is neither an expert body ({', '.join(expert_bodies())}) nor a body file (.toml)"
    )


def _body_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--body", required=True, type=expert_body, metavar="BODY", help=BODY_HELP)
    add_morphology(p, MORPHOLOGY_HELP)


def body_morphology(args: argparse.Namespace) -> np.ndarray | None:
    """The ξ ``--morphology`` names on ``--body`` (``None`` without it); a bad name or value is
    one line naming the option and the body's parameters."""
    if args.morphology is None:
        return None
    return get_robot(args.body).space.parse(args.morphology, "--morphology")


def add_expert_parser(subparsers) -> None:
    p = subparsers.add_parser("expert", help="train and record SAC experts (demonstrators)")
    sub = p.add_subparsers(dest="expert_command", metavar="ACTION", required=True)

    t = sub.add_parser("train", help="train SAC on a body's running reward (checkpoints, resume)")
    _body_arguments(t)
    t.add_argument(
        "--steps", type=positive_int, default=300_000, help="environment steps (default 300k)"
    )
    t.add_argument("--seed", type=seed_int, default=0)
    t.add_argument("--out", required=True, help="run directory")
    add_device(t, "cpu or cuda", default="cpu")
    t.add_argument("--resume", action="store_true", help="continue the run in --out")
    t.add_argument(
        "--checkpoint-every", type=positive_int, default=10, help="episodes between checkpoints"
    )
    t.add_argument(
        "--threads", type=positive_int, default=None, help="torch threads (default: torch's)"
    )
    t.add_argument(
        "--start-steps",
        type=positive_int,
        default=10_000,
        help="uniform random actions before SAC acts and learns (default 10 000; a resumed run "
        "keeps its own)",
    )
    t.set_defaults(func=_train)

    r = sub.add_parser("record", help="roll an expert out deterministically into demonstrations")
    _body_arguments(r)
    r.add_argument("--policy", required=True, help="expert checkpoint (.pt)")
    r.add_argument("--episodes", type=positive_int, default=10)
    r.add_argument("--seed", type=seed_int, default=0)
    r.add_argument("-o", "--output", required=True, help="output .npz")
    r.add_argument(
        "--frame",
        choices=FRAMES,
        default="world",
        help="frame of the recorded features: world (default) or heading (the root's yaw frame, "
        "for runs with metric.frame=heading)",
    )
    add_device(r, default="cpu")
    r.set_defaults(func=_record)


def _train(args: argparse.Namespace) -> int:
    from coil.config.device import apply_threads
    from coil.train.expert import train_expert

    check_device(args.device, "--device")
    xi = body_morphology(args)
    if args.threads:
        apply_threads(args.threads)
    options = keywords(
        args, "seed", "device", "resume", "checkpoint_every", "start_steps", total_steps="steps"
    )
    run = train_expert(args.body, args.out, morphology=xi, **options)
    last = run.returns[-10:]
    print(
        f"trained {run.body} for {run.steps} steps ({run.episodes} episodes); mean return of "
        f"the last {len(last)} episodes {np.mean(last):.1f}; policy: "
        f"{args.out}/expert_{run.body}.pt (record it with coil expert record --policy "
        f"{args.out}/expert_{run.body}.pt; agent.pt beside it is the last checkpoint, the same "
        "weights)"
    )
    return 0


def _record(args: argparse.Namespace) -> int:
    from coil.train.expert import record_expert

    check_device(args.device, "--device")
    xi = body_morphology(args)
    policy = Path(args.policy)
    if policy.is_dir():
        found = sorted(policy.glob("expert_*.pt"))
        hint = f" (it holds {found[0]})" if found else ""
        raise CoilError(f"--policy {policy} is a directory; expected a policy .pt file{hint}")
    state = load_torch(policy)  # refuses a truncated or foreign file, naming it
    if not isinstance(state, dict) or "shapes" not in state:
        raise CoilError(f"--policy {policy} is not a SAC policy checkpoint")
    output = Path(args.output)
    if output.is_dir() or not output.parent.is_dir():
        raise CoilError(f"-o {output}: expected a .npz path in an existing directory")
    demo = record_expert(
        args.body,
        args.policy,
        episodes=args.episodes,
        seed=args.seed,
        device=args.device,
        morphology=xi,
        feature_frame=args.frame,
    )
    demo.save(args.output)
    returns = demo.provenance["episode_returns"]
    col = demo.feature_names.index("torso/root/vel_abs/" + frame_axes(args.frame)[0])
    speed = float(np.mean([ep[1:, col].mean() for ep in demo.episodes]))
    print(
        f"wrote {args.output}: {demo.provenance['body']} at "
        f"{get_robot(args.body).space.describe(np.array(demo.provenance['morphology']))}, "
        f"{len(demo)} episodes, {_steps(demo)} steps; return {np.mean(returns):.1f} ± "
        f"{np.std(returns):.1f}; forward speed {speed:.2f} m/s"
    )
    return 0


def _steps(demo) -> str:
    """Steps per episode: one number when every episode has it (a cheetah's 1000), else the
    range (episodes that ended when the body fell)."""
    lengths = [len(e) - 1 for e in demo.episodes]
    low, high = min(lengths), max(lengths)
    return f"{low}" if low == high else f"{low}–{high}"
