"""Run a reproduction's runs through coil sweep (Ray; resumable, finished runs skipped), evaluate
the recommended bodies of finished runs once (recommendation.json), then write the figures and the
claims table (the co-adaptation and probe studies: their reports). With every run finished (e.g.
the committed ones) it only regenerates figures and tables."""

from __future__ import annotations

import argparse

from coil.cli.args import keywords, positive_int
from coil.reproduce.pipeline import reproduce
from coil.reproduce.spec import DEFAULT_DOCS, DEFAULT_OUT, REPRODUCTIONS

#: The repository's results folder, the CLI's default (run from a checkout's root).
RESULTS = "docs/results"
HELP = (
    "the paper's cheetah experiments (Figs. 4, 5, 8), the co-adaptation study and the probe "
    "study: runs, figures"
)


def add_reproduce_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("reproduce", help=HELP, description=__doc__)
    p.add_argument("name", choices=sorted(REPRODUCTIONS), help="which reproduction")
    p.add_argument(
        "--results",
        default=RESULTS,
        help=f"the folder that holds every study's runs and reports (default {RESULTS}, the "
        "repository's); --out and --docs default to the reproduction's folders in it",
    )
    p.add_argument(
        "--out",
        default=None,
        help=f"run folder (default: the reproduction's in --results, RESULTS/{DEFAULT_OUT} for "
        "cheetah)",
    )
    p.add_argument(
        "--docs",
        default=None,
        help=f"figures go into DOCS/, the tables to DOCS.md (default: the reproduction's in "
        f"--results, RESULTS/{DEFAULT_DOCS} for cheetah)",
    )
    p.add_argument("--address", default=None, help="an existing Ray cluster (e.g. auto)")
    p.add_argument("--num-cpus", type=positive_int, default=None, help="local Ray: runs at once")
    p.add_argument(
        "--figures-only",
        action="store_true",
        help="never train or evaluate: figures and table from the finished runs in --out",
    )
    p.add_argument(
        "--collect",
        default=None,
        metavar="SRC",
        help="copy the finished runs under SRC (same TASK/METHOD/sSEED layout) into --out, "
        "without checkpoints, replays, TensorBoard events or policies over 1 MB, and evaluate "
        "their recommended bodies with SRC's policies and exact histories; trains nothing",
    )
    p.add_argument(
        "--no-evaluate",
        action="store_true",
        help="skip the recommended-body evaluations (a later run of the command does them)",
    )
    p.set_defaults(func=_reproduce)


def _reproduce(args: argparse.Namespace) -> int:
    options = keywords(
        args, "out", "docs", "results", "address", "num_cpus", "figures_only", "collect"
    )
    result = reproduce(args.name, evaluate=not args.no_evaluate, **options)
    print(f"finished {len(result['finished'])}, missing {len(result['missing'])}")
    if result["failed"]:
        print(f"{len(result['failed'])} run(s) failed: {', '.join(result['failed'])}")
        return 1
    return 0
