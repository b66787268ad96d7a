"""``coil evaluate``: a run's policy on its best body (or a given one), deterministic episodes
scored against the demonstrations it trained on.

The run is read through :class:`RunDir` (config.json, policy.pt or the checkpoint's agent,
final_morphology.json or the last evaluation's body), so a finished run needs no checkpoint/; only
the imitation problem (envs, features, demonstrations) is built. A live run is read too, with a
note that it is unfinished.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from coil.cli.args import add_device, add_morphology, add_unverified, positive_int, seed_int
from coil.cli.report import baseline_text
from coil.config import check_device
from coil.envs.rollout import EVAL_SEED
from coil.io import strict
from coil.runs.manifest import check_demonstrations, run_demonstrations
from coil.runs.rundir import RunDir

# The imitation problem is imported only when a run is evaluated: ``coil --help`` builds every
# parser and needs none of it.


def add_evaluate_parser(subparsers: argparse._SubParsersAction) -> None:
    e = subparsers.add_parser("evaluate", help="re-evaluate a run's best morphology")
    e.add_argument("run_dir")
    e.add_argument("--episodes", type=positive_int, default=10)
    e.add_argument("--seed", type=seed_int, default=EVAL_SEED)
    add_device(e, "device to evaluate on (default: the run's)")
    add_morphology(
        e,
        "score the policy on this body instead of the run's best (parameters not named keep "
        "their default)",
    )
    e.add_argument(
        "--demos",
        default=None,
        help="a copy of the demonstrations the run trained on, if the recorded file moved",
    )
    add_unverified(e)
    e.set_defaults(func=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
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
        f"baseline {baseline_text(baseline)} (W, {config.metric.ground}); return "
        f"{ev['return_mean']:.1f}"
    )
    rule = problem.distance_rule()
    print(f"  distance rule: {rule}")
    report = {"run": str(run.path), **ev, "baseline": baseline, "xi": np.asarray(xi).tolist()}
    report["distance_rule"] = rule
    print(json.dumps(strict(report), allow_nan=False))
    return 0
