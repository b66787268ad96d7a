"""Env steps/s of SAC + SAIL and SAC + GAIL (the co-imitation per-step path), beside SB3's SAC.

For each batch size, a :class:`coil.experiment.coimitation.CoImitation` on ``cheetah-2to3`` (method
``sail`` or ``gail``: fixed default body) with the paper's networks (SAC 3 × 200, rewarder batch =
SAC batch) and a tiny schedule: random actions and rewarder-only steps end as soon as the replay
holds one batch, SAIL's prior is pre-trained on ``--prior-steps`` random steps, episodes last
``--episode-steps``. After warm-up episodes (the first full updates are not timed) the benchmark
times whole episodes of ``CoImitation._run_episode``: per step act, env step, store, and
``_learn`` = replay sample, rewarder update (SAIL: WGAN-GP critic; GAIL: discriminator), SAIL's
``g_inv`` step, batch rewards, SAC update (SAIL: with the policy-prior loss). Beside it,
Stable-Baselines3's plain SAC on ``HalfCheetah-v5`` with the same networks and batch
(``train_freq=1, gradient_steps=1``), timed over the same number of steps after its warm-up.
The runners take turns of one episode (``time_interleaved``), so a changing load on a shared
machine hits them alike.

Rows: each method with ``compile: off`` (the eager reference path) and, for SAIL, ``compile: on``
(``coil/experiment/learner.py``: critic + gradient penalty, ``g_inv``, rewards and SAC + prior as
one ``torch.compile``-d function; its compile time falls in the untimed warm-up). GAIL stays
eager (dropout masks are not written into the fused step).

Target (issue 5): SAC + SAIL steps/s ≥ 1.0 × SB3's plain SAC at every batch size.

    python benchmarks/imitation_step.py [--batch 256 1024] [--steps 1000] [--quick]

Prints tables (with where the time goes), then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import (
    PAPER_HIDDEN,
    PeerSettings,
    Sections,
    Stepper,
    fmt,
    profile_top,
    ratio,
    sb3_stepper,
    set_threads,
    time_interleaved,
)

from coil.demos.format import Demonstrations
from coil.envs.registration import register_envs
from coil.experiment.coimitation import CoImitation
from coil.experiment.config import RunConfig
from coil.experiment.tasks import SHIPPED_DEMOS

register_envs()  # the coil/... Gymnasium ids
TASK = "cheetah-2to3"
METHODS = ("sail", "gail")
COMPILED = ("sail",)  # methods the fused step covers


def load_demos(path: str | None, seed: int) -> Demonstrations:
    """The shipped cheetah2 demonstrations, or a few recorded random-policy episodes."""
    file = Path(path) if path else SHIPPED_DEMOS / "cheetah2_expert.npz"
    if file.exists():
        return Demonstrations.load(file)
    import gymnasium as gym

    from coil.demos.recorder import record

    print(f"({file} missing: recording 3 random-policy episodes of coil/Cheetah2-v0 instead)")
    env = gym.make("coil/Cheetah2-v0")
    rng = np.random.default_rng(seed)
    return record(env, lambda obs: rng.uniform(-1, 1, env.action_space.shape), 3, seed=seed)


def make_config(
    method: str, batch: int, args: argparse.Namespace, total: int, compile_: str = "off"
) -> RunConfig:
    config = RunConfig(task=TASK, method=method, seed=args.seed, threads=args.threads)
    config.compile = compile_
    s = config.schedule
    s.total_steps = total
    s.max_episode_steps = args.episode_steps
    s.random_action_steps = batch  # nothing can update before the replay holds one batch
    s.rewarder_warmup_steps = batch
    s.eval_every_episodes = 10**9
    s.checkpoint_every_episodes = 10**9
    config.replay_capacity = total + 10_000
    config.sac.batch_size = batch
    config.sac.hidden_sizes = PAPER_HIDDEN
    config.rewarder.batch_size = batch
    config.prior.pretrain_steps = args.prior_steps
    config.prior.vae_epochs = args.prior_epochs
    config.prior.inverse_epochs = args.prior_epochs
    return config


def instrument(run: CoImitation, sections: Sections) -> list[str]:
    """Time the per-step pieces from outside (instance attributes); returns the row order."""
    rows = [
        ("env", "step", "env.step"),
        ("agent", "act", "agent.act"),
        ("replay", "add", "replay.add"),
        (None, "_learn", "_learn (all updates)"),
        ("replay", "sample", "  replay.sample"),
        ("rewarder", "update", "  rewarder.update"),
        ("rewarder", "update_auxiliary", "  rewarder.update_auxiliary (g_inv)"),
        ("rewarder", "reward", "  rewarder.reward"),
        ("agent", "update", "  agent.update"),
        ("rewarder", "policy_prior_loss", "    policy prior loss"),
    ]
    names = []
    for owner, attr, label in rows:
        obj = run if owner is None else getattr(run, owner)
        if hasattr(obj, attr):
            sections.wrap(obj, attr, label)
            names.append(label)
    return names


def run_episodes(run: CoImitation, until_steps: int) -> None:
    xi = run.space.default
    while run.state.steps < until_steps:
        run._run_episode(xi)
        run.state.episodes += 1


class ImitationRun(Stepper):
    """A ``CoImitation`` whose episodes are run one by one; pieces timed while advancing."""

    def __init__(
        self,
        method: str,
        batch: int,
        args: argparse.Namespace,
        work: Path,
        demos,
        compiled: bool = False,
    ) -> None:
        self.method, self.batch, self.args, self.compiled = method, batch, args, compiled
        self.name = f"SAC + {method.upper()}" + (" compiled" if compiled else "")
        self.env_id = "coil/Cheetah3-v0"
        # whole episodes: the warm-up ends on the first episode boundary past batch + warmup
        self.warm_steps = -(-(batch + args.warmup) // args.episode_steps) * args.episode_steps
        extra = args.profile_steps if args.profile else 0
        total = self.warm_steps + args.steps + extra + 2 * args.episode_steps
        t0 = time.perf_counter()
        self.run = CoImitation(
            make_config(method, batch, args, total, "on" if compiled else "off"),
            work / f"{method}-b{batch}{'-compiled' if compiled else ''}",
            demos=demos,
            progress=False,
        )
        self.run.pretrain()
        self.run._bar = None  # set by run(); _run_episode reads it
        self.setup_s = time.perf_counter() - t0
        self.sections = Sections()
        self.names = instrument(self.run, self.sections)
        self.sections.enabled = False
        self.updates0 = 0

    def warm(self) -> None:
        run_episodes(self.run, self.warm_steps)
        self.updates0 = self.run.agent.num_updates

    def advance(self, n: int) -> int:
        steps0 = self.run.state.steps
        self.sections.enabled = True
        run_episodes(self.run, steps0 + n)
        self.sections.enabled = False
        return self.run.state.steps - steps0

    def profile(self) -> tuple[str, list[list]]:
        steps = self.run.state.steps + self.args.profile_steps
        return profile_top(lambda: run_episodes(self.run, steps))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--steps", type=int, default=1000, help="timed env steps per runner")
    parser.add_argument("--warmup", type=int, default=100, help="untimed update steps (at least)")
    parser.add_argument("--episode-steps", type=int, default=250)
    parser.add_argument("--prior-steps", type=int, default=1000)
    parser.add_argument("--prior-epochs", type=int, default=2)
    parser.add_argument("--learning-starts", type=int, default=1000, help="SB3's")
    parser.add_argument("--demos", default=None, help="demonstrations .npz (default: shipped)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--no-pin",
        dest="pin",
        action="store_false",
        help="do not bind the process to --threads CPUs (sched_setaffinity)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-peers", action="store_true", help="skip SB3")
    parser.add_argument("--no-compile", action="store_true", help="skip the compiled rows")
    parser.add_argument(
        "--profile",
        action="store_true",
        help="cProfile extra steps of each runner (after the timed window)",
    )
    parser.add_argument("--profile-steps", type=int, default=250)
    parser.add_argument("--quick", action="store_true", help="seconds: a smoke test")
    args = parser.parse_args()
    if args.quick:
        args.steps, args.warmup, args.episode_steps, args.learning_starts = 40, 10, 20, 300
        args.prior_steps, args.prior_epochs, args.profile_steps = 200, 1, 20
        args.batch = args.batch[:1]
    cpus = set_threads(args.threads, pin=args.pin)
    demos = load_demos(args.demos, args.seed)
    figures: dict = {
        "bench": "imitation_step",
        "task": TASK,
        "threads": args.threads,
        "quick": args.quick,
        "hidden": list(PAPER_HIDDEN),
        "steps": args.steps,
        "episode_steps": args.episode_steps,
    }
    figures["pinned_cpus"] = cpus
    lines = [
        f"{'batch':>5s} {'runner':18s} {'env':18s} {'steps/s':>8s} {'ms/step':>8s} {'/ SB3':>6s}"
    ]
    details = []
    best: dict[int, float] = {}
    with tempfile.TemporaryDirectory(prefix="coil-imitation-bench-") as tmp:
        for batch in args.batch:
            runs = [ImitationRun(m, batch, args, Path(tmp), demos) for m in args.methods]
            if not args.no_compile:
                runs += [
                    ImitationRun(m, batch, args, Path(tmp), demos, compiled=True)
                    for m in args.methods
                    if m in COMPILED
                ]
            steppers: list[Stepper] = list(runs)
            sb3 = None
            if not args.no_peers:
                s = PeerSettings(batch, args.learning_starts, 200, args.steps, seed=args.seed)
                steppers.append(sb3_stepper(s))
            timed = time_interleaved(steppers, args.steps, args.episode_steps)
            if not args.no_peers:
                sb3 = timed["SB3 SAC"].steps_per_s
                figures[f"sb3_steps_per_s_b{batch}"] = round(sb3, 1)
            res = []
            for run in runs:
                t = timed[run.name]
                r = {
                    "method": run.method,
                    "compiled": run.compiled,
                    "label": run.name,
                    "batch": batch,
                    "steps": t.steps,
                    "wall_s": t.seconds,
                    "steps_per_s": t.steps_per_s,
                    "cpu_per_wall": t.cpu_per_wall,
                    "setup_s": run.setup_s,
                    "sections": run.sections,
                    "names": run.names,
                    "updates": run.run.agent.num_updates - run.updates0,
                }
                if args.profile:
                    r["profile"], r["profile_rows"] = run.profile()
                res.append(r)
            for r in res:
                q = ratio(r["steps_per_s"], sb3)
                label = r["label"]
                lines.append(
                    f"{batch:5d} {label:18s} {'coil/Cheetah3-v0':18s} "
                    f"{r['steps_per_s']:8.1f} {1000 / r['steps_per_s']:8.2f} "
                    f"{fmt(q, '.2f'):>6s}"
                )
                key = f"{r['method']}{'_compiled' if r['compiled'] else ''}_b{batch}"
                figures[f"{key}_steps_per_s"] = round(r["steps_per_s"], 1)
                figures[f"{key}_ratio_sb3"] = None if q is None else round(q, 3)
                learn = r["sections"].seconds.get("_learn (all updates)", 0.0)
                figures[f"{key}_learn_share"] = round(learn / r["wall_s"], 3)
                if r["method"] == "sail" and q is not None:
                    best[batch] = max(best.get(batch, 0.0), q)
                details.append(r)
            if sb3 is not None:
                lines.append(
                    f"{batch:5d} {'SB3 SAC (plain)':18s} {'HalfCheetah-v5':18s} "
                    f"{sb3:8.1f} {1000 / sb3:8.2f} {1.0:6.2f}"
                )
    print(
        f"Env steps/s on {TASK}, SAC {len(PAPER_HIDDEN)}×{PAPER_HIDDEN[0]}, rewarder batch = SAC "
        f"batch, {args.threads} thread(s), {args.steps} timed steps "
        f"(episodes of {args.episode_steps})"
    )
    print("\n".join(lines))
    for r in details:
        print(
            f"\n{r['label']} b{r['batch']}: {r['steps']} steps in {r['wall_s']:.2f} s, "
            f"{r['updates']} SAC updates (set-up + pre-training {r['setup_s']:.1f} s, untimed)"
        )
        print(r["sections"].table(r["wall_s"], r["names"]))
        if "profile" in r:
            print(f"  cProfile, {args.profile_steps} more steps, top by own time:")
            print(r["profile"])
            tag = f"{r['method']}{'_compiled' if r['compiled'] else ''}_b{r['batch']}"
            figures[f"{tag}_profile_top"] = r["profile_rows"][:8]
    met = bool(best) and all(q >= 1.0 for q in best.values())
    figures["target"] = (
        "SAC + SAIL steps/s >= 1.0 x SB3 plain SAC at every batch (best of eager and compiled)"
    )
    figures["eager_parts"] = (
        "GAIL (dropout); SAIL with compile on: nothing inside _learn (replay sampling is numpy)"
    )
    figures["target_met"] = None if args.no_peers else met
    print(
        f"\ntarget (SAC + SAIL ≥ 1.0 × SB3 plain SAC, every batch): "
        f"{'n/a' if args.no_peers else ('met' if met else 'NOT met')}"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
