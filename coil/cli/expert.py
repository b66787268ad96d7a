"""``coil expert train | record``: the demonstrators of the cheetah tasks."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from coil.cli.args import add_device, keywords, positive_int, seed_int
from coil.config import check_device
from coil.errors import CoilError
from coil.io import load_torch
from coil.robots import expert_bodies

# Torch and the expert trainer are imported only by the actions that use them: ``coil --help``
# builds every parser and needs neither.


def add_expert_parser(subparsers) -> None:
    p = subparsers.add_parser("expert", help="train and record SAC experts (demonstrators)")
    sub = p.add_subparsers(dest="expert_command", metavar="ACTION", required=True)

    t = sub.add_parser("train", help="train SAC on a body's running reward (checkpoints, resume)")
    t.add_argument("--body", required=True, choices=expert_bodies())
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
    t.set_defaults(func=_train)

    r = sub.add_parser("record", help="roll an expert out deterministically into demonstrations")
    r.add_argument("--body", required=True, choices=expert_bodies())
    r.add_argument("--policy", required=True, help="expert checkpoint (.pt)")
    r.add_argument("--episodes", type=positive_int, default=10)
    r.add_argument("--seed", type=seed_int, default=0)
    r.add_argument("-o", "--output", required=True, help="output .npz")
    add_device(r, default="cpu")
    r.set_defaults(func=_record)


def _train(args: argparse.Namespace) -> int:
    import torch

    from coil.train.expert import train_expert

    check_device(args.device, "--device")
    if args.threads:
        torch.set_num_threads(args.threads)
    options = keywords(args, "seed", "device", "resume", "checkpoint_every", total_steps="steps")
    run = train_expert(args.body, args.out, **options)
    last = run.returns[-10:]
    print(
        f"trained {run.body} for {run.steps} steps ({run.episodes} episodes); mean return of "
        f"the last {len(last)} episodes {np.mean(last):.1f}; policy: "
        f"{args.out}/expert_{run.body}.pt"
    )
    return 0


def _record(args: argparse.Namespace) -> int:
    from coil.train.expert import record_expert

    check_device(args.device, "--device")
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
        args.body, args.policy, episodes=args.episodes, seed=args.seed, device=args.device
    )
    demo.save(args.output)
    returns = demo.provenance["episode_returns"]
    col = demo.feature_names.index("torso/root/vel_abs/x")
    speed = float(np.mean([ep[1:, col].mean() for ep in demo.episodes]))
    print(
        f"wrote {args.output}: {len(demo)} episodes × {len(demo.episodes[0]) - 1} steps; "
        f"return {np.mean(returns):.1f} ± {np.std(returns):.1f}; forward speed {speed:.2f} m/s"
    )
    return 0
