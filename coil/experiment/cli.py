"""``coil train``, ``coil imitate``, ``coil evaluate``, ``coil demo``: runs of Algorithm 1."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from coil.experiment.config import (
    RunConfig,
    apply_overrides,
    parse_set_arguments,
)
from coil.experiment.tasks import METHODS, TASKS


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="cheetah-2to3", help=f"one of: {', '.join(TASKS)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="total environment steps (default: the paper's 1.5 M)",
    )
    p.add_argument("--out", default=None, help="run directory (default runs/TASK/METHOD/sSEED)")
    p.add_argument(
        "--config",
        default=None,
        help="JSON file of settings (see config.json of any run for the keys)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        default=[],
        help="override a setting, e.g. --set sac.batch_size=256 (repeatable)",
    )
    p.add_argument("--demos", default=None, help="demonstrations .npz (default: the task's)")
    p.add_argument("--device", default=None, help="cpu or cuda")
    p.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run in DIR (with --steps: up to that new budget)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_experiment_parsers(subparsers) -> None:
    t = subparsers.add_parser("train", help="co-imitation run: a method on a task (Algorithm 1)")
    _common(t)
    t.add_argument("--method", default="coil", help=f"one of: {', '.join(METHODS)}")
    t.set_defaults(func=_train)

    i = subparsers.add_parser(
        "imitate", help="imitation only, default morphology (no adaptation baseline)"
    )
    _common(i)
    i.add_argument("--rewarder", default="sail", choices=["sail", "gail", "pwil"])
    i.set_defaults(func=_imitate)

    e = subparsers.add_parser("evaluate", help="re-evaluate a run's best morphology")
    e.add_argument("run_dir")
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--seed", type=int, default=2_000_003)
    e.set_defaults(func=_evaluate)

    d = subparsers.add_parser(
        "demo",
        help="the main job: a short co-imitation on cheetah-2to3 (about 10 minutes on 2 CPU cores)",
    )
    d.add_argument("--out", default="runs/demo")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--steps", type=int, default=None)
    d.add_argument("--method", default="coil")
    d.add_argument("--no-progress", action="store_true")
    d.set_defaults(func=_demo)


def build_config(args: argparse.Namespace, method: str) -> RunConfig:
    if args.resume:
        from coil.experiment.coimitation import load_run_config

        config = load_run_config(args.resume)
        if args.steps is not None:  # continue to a new budget (longer, or stop early)
            config.schedule.total_steps = args.steps
        return config
    config = RunConfig.load(args.config) if args.config else RunConfig()
    if args.task not in TASKS:
        raise ValueError(f"unknown task {args.task!r}; valid tasks: {', '.join(TASKS)}")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid methods: {', '.join(METHODS)}")
    config.task, config.method, config.seed = args.task, method, args.seed
    if args.steps is not None:
        config.schedule.total_steps = args.steps
    if args.device:
        config.device = args.device
    apply_overrides(config, parse_set_arguments(args.set))
    return config


def _run(config: RunConfig, args: argparse.Namespace) -> int:
    from coil.demos.format import Demonstrations
    from coil.experiment.coimitation import CoImitation

    out = args.resume or args.out or f"runs/{config.task}/{config.method}/s{config.seed}"
    demos = Demonstrations.load(args.demos) if getattr(args, "demos", None) else None
    started = time.perf_counter()
    run = CoImitation(config, out, demos=demos, progress=not args.no_progress)
    summary = run.run(resume=bool(args.resume))
    _report(summary, out, time.perf_counter() - started)
    return 0


def _report(summary: dict, out: str, wall: float) -> None:
    morph = " ".join(f"{k}={v:.3g}" for k, v in summary["best_morphology"].items())
    final = summary["final_distance"]
    print(
        f"\nrun finished in {wall / 60:.1f} min: {summary['steps']} steps, "
        f"{summary['episodes']} episodes, {summary['morphologies']} morphologies"
    )
    print(f"best morphology: {morph}")
    if final is not None:
        print(
            f"distance to the demonstrations (W, {summary['ground']}, positions "
            f"'{summary['position_features']}'): {final:.4f}  (demonstrations baseline "
            f"{summary['demonstrations_baseline']:.4f})"
        )
    print(f"results: {out}/summary.json, metrics: {out}/*.csv, TensorBoard: {out}/tensorboard")


def _train(args: argparse.Namespace) -> int:
    return _run(build_config(args, args.method), args)


def _imitate(args: argparse.Namespace) -> int:
    return _run(build_config(args, args.rewarder), args)


def demo_config(steps: int | None = None, method: str = "coil", seed: int = 0) -> RunConfig:
    """A short but real co-imitation on cheetah-2to3 sized for ~10 minutes on 2 cores.

    Smaller than the paper's in every budget (stated here, saved in config.json): 12 episodes of
    1000 steps, 2 episodes per morphology (4 random warm-up bodies, then 2 from BO), batch 256,
    2 × 128 networks, SAIL prior pre-trained on 5 000 random steps, 2 evaluation episodes.
    """
    config = RunConfig(task="cheetah-2to3", method=method, seed=seed)
    s = config.schedule
    s.total_steps = steps or 12_000
    s.episodes_per_morphology = 2
    s.random_action_steps = 2_000
    s.rewarder_warmup_steps = 3_000
    s.morphology_warmup_steps = 8_000
    s.eval_every_episodes = 8
    s.eval_episodes = 2
    s.checkpoint_every_episodes = 4
    config.sac.batch_size = 256
    config.sac.hidden_sizes = (128, 128)
    config.rewarder.batch_size = 256
    config.prior.pretrain_steps = 5_000
    config.prior.vae_epochs = 30
    config.prior.inverse_epochs = 10
    if config.method in ("coil", "coil-gail", "coil-pwil"):  # the BO methods
        config.optimizer = {"num_restarts": 4, "raw_samples": 128}
    return config


def _demo(args: argparse.Namespace) -> int:
    from coil.experiment.coimitation import CoImitation

    config = demo_config(args.steps, args.method, args.seed)
    out = Path(args.out)
    if (out / "checkpoint").exists():
        import shutil

        shutil.rmtree(out)  # the demo always starts fresh
    started = time.perf_counter()
    summary = CoImitation(config, out, progress=not args.no_progress).run()
    _report(summary, str(out), time.perf_counter() - started)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from coil.experiment.coimitation import CoImitation, load_run_config
    from coil.rl.sac import SAC

    run_dir = Path(args.run_dir)
    config = load_run_config(run_dir)
    run = CoImitation(config, run_dir, progress=False)
    run.load_checkpoint()
    policy = run_dir / "policy.pt"
    if policy.exists():
        run.agent = SAC.load(policy, device=config.device)
    xi = run.best_morphology()
    ev = run.evaluate(xi, args.episodes, seed=args.seed)
    per = ev["distance_mean"], ev["distance_std"]
    print(f"{run_dir}: best morphology {run.space.describe(xi)}")
    print(
        f"  {args.episodes} deterministic episodes: distance per episode {per[0]:.4f} ± "
        f"{per[1]:.4f}; all frames stacked {ev['distance_stacked']:.4f}; demonstrations "
        f"baseline {run.baseline:.4f} (W, {config.metric.ground}); return "
        f"{ev['return_mean']:.1f}"
    )
    print(
        json.dumps(
            {"run": str(run_dir), **ev, "baseline": run.baseline, "xi": np.asarray(xi).tolist()}
        )
    )
    return 0
