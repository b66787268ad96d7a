"""Env steps/s of the whole co-imitation loop (method ``coil``), beside SB3's plain SAC.

For each batch size, ``CoImitation.run()`` on ``cheetah-2to3`` with method ``coil`` (SAC 3 × 200,
SAIL with policy prior and online ``g_inv``, BO over ξ, exact per-episode Wasserstein distances,
logging, the final checkpoint) for ``--episodes`` episodes of 1000 steps, with ``N_ξ =
--n-xi`` episodes per morphology and random ξ only for the first ``--morph-warmup`` episodes, so
BO proposals and distances happen inside the timed window. Random actions and rewarder-only
steps end as soon as the replay holds one batch; SAIL's prior is pre-trained on a small budget
(untimed). The window runs from the first SAC update to the start of the evaluation that every
run ends with (it and ``finish()`` are one-off work, reported apart; ``--eval-episodes``).

Every piece is timed from outside by wrapping methods on the instances (and
``coimitation.episode_distances`` on the module) for the duration of the run; coil is not
edited. Reported: steps/s in the window, the share of its wall time outside ``_learn`` (the
gradient updates: replay sample, SAIL critic, ``g_inv``, rewards, SAC), and where that time
goes. Beside it: Stable-Baselines3's plain SAC on ``HalfCheetah-v5``, same networks and batch,
timed for half its ``--peer-steps`` just before the coil run and half just after (a load that
changes on a shared machine is bracketed).

Each batch runs once per ``--compile`` setting (default ``off`` then ``on``): ``off`` is the eager
reference path, ``on`` the fused learning step of ``coil/experiment/learner.py`` (critic + gradient
penalty, ``g_inv``, rewards, SAC + prior in one ``torch.compile``-d function; the compile happens
at the first SAC update, inside the window, and is reported apart as ``compile_s``: the steps/s
figure excludes it, the loop being meant for runs of hours). What stays eager with ``on``: replay
sampling (numpy), acting, the env, distances, BO, checkpoints.

Targets (issue 6): steps/s ≥ 1.0 × SB3's plain SAC; ≤ 10 % of the wall time outside updates.

    python benchmarks/coil_loop.py [--batch 256 1024] [--episodes 3] [--profile] [--quick]

Prints tables, then one JSON line.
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
    fmt,
    profile_top,
    ratio,
    sb3_stepper,
    set_threads,
    time_interleaved,
)

import coil.experiment.coimitation as coimitation
from coil.demos.format import Demonstrations
from coil.envs.registration import register_envs
from coil.experiment.coimitation import CoImitation
from coil.experiment.config import RunConfig
from coil.experiment.tasks import SHIPPED_DEMOS

register_envs()  # the coil/... Gymnasium ids
TASK = "cheetah-2to3"
LEARN = "_learn (all updates)"
INSIDE = [
    "  replay.sample",
    "  rewarder.update (SAIL critic)",
    "  rewarder.update_auxiliary (g_inv)",
    "  rewarder.reward",
    "  agent.update (SAC + prior)",
    "  fused learning step (compiled)",
]
OUTSIDE = [
    "env.step",
    "agent.act",
    "replay.add",
    "episode distances (exact W)",
    "optimizer.propose (BO)",
    "save_checkpoint",
]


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


def make_config(batch: int, args: argparse.Namespace, compile_: str = "off") -> RunConfig:
    config = RunConfig(task=TASK, method="coil", seed=args.seed, threads=args.threads)
    config.compile = compile_
    s = config.schedule
    s.max_episode_steps = args.episode_steps
    s.total_steps = args.episodes * args.episode_steps
    s.episodes_per_morphology = args.n_xi
    s.random_action_steps = batch  # nothing can update before the replay holds one batch
    s.rewarder_warmup_steps = batch
    s.morphology_warmup_steps = args.morph_warmup * args.episode_steps
    s.eval_every_episodes = 10**9  # only the evaluation every run ends with (after the window)
    s.eval_episodes = args.eval_episodes
    config.sac.batch_size = batch
    config.sac.hidden_sizes = PAPER_HIDDEN
    config.rewarder.batch_size = batch
    config.prior.pretrain_steps = args.prior_steps
    config.prior.vae_epochs = args.prior_epochs
    config.prior.inverse_epochs = args.prior_epochs
    return config


def instrument(run: CoImitation, sections: Sections, mark: dict) -> None:
    """Wrap the pieces of the loop; the window starts at the first SAC update."""
    for obj, attr, label in [
        (run.env, "step", "env.step"),
        (run.agent, "act", "agent.act"),
        (run.replay, "add", "replay.add"),
        (run.replay, "sample", INSIDE[0]),
        (run.rewarder, "update", INSIDE[1]),
        (run.rewarder, "update_auxiliary", INSIDE[2]),
        (run.rewarder, "reward", INSIDE[3]),
        (run.agent, "update", INSIDE[4]),
        (run.optimizer, "propose", "optimizer.propose (BO)"),
        (run, "save_checkpoint", "save_checkpoint"),
    ]:
        sections.wrap(obj, attr, label)
    if run._step is not None:
        sections.wrap(run, "_step", INSIDE[5])
    learn = run._learn

    def timed_learn() -> None:
        t0 = time.perf_counter()
        before = run.agent.num_updates
        learn()
        t1 = time.perf_counter()
        if before == 0 and run.agent.num_updates > 0:  # the window opens after this step
            sections.reset()  # (its first update compiles the fused step: reported apart)
            mark["t0"], mark["steps0"] = t1, run.state.steps
            mark["first_update_s"] = t1 - t0
            return
        sections.add(LEARN, t1 - t0)

    run._learn = timed_learn
    evaluate_and_log = run._evaluate_and_log

    def final_evaluation() -> object:
        if run.state.steps >= run.config.schedule.total_steps and "t_end" not in mark:
            mark["t_end"] = time.perf_counter()  # the window closes: one-off work follows
            sections.enabled = False
        return evaluate_and_log()

    run._evaluate_and_log = final_evaluation


def measure(
    batch: int, args: argparse.Namespace, work: Path, demos: Demonstrations, compile_: str
) -> dict:
    t_setup = time.perf_counter()
    run = CoImitation(
        make_config(batch, args, compile_),
        work / f"coil-b{batch}-{compile_}",
        demos=demos,
        progress=False,
    )
    setup_s = time.perf_counter() - t_setup
    learner = run._step  # the fused step (None: eager), before instrument() wraps it
    sections, mark = Sections(), {}
    instrument(run, sections, mark)
    pretrain = run.pretrain
    pre: dict[str, float] = {}

    def timed_pretrain() -> None:
        t0 = time.perf_counter()
        pretrain()
        pre["s"] = time.perf_counter() - t0

    run.pretrain = timed_pretrain
    original_distances = coimitation.episode_distances
    sections.wrap(coimitation, "episode_distances", "episode distances (exact W)")
    result: dict = {}
    try:
        if args.profile:
            text, rows = profile_top(lambda: result.update(run.run()), args.profile_top)
        else:
            result.update(run.run())
        t_after = time.perf_counter()
    finally:
        coimitation.episode_distances = original_distances
    if "t0" not in mark:
        raise SystemExit(
            f"no SAC update ran: {run.state.steps} steps is not more than batch {batch}"
        )
    t_end = mark.get("t_end", t_after)
    wall = t_end - mark["t0"]
    steps = run.state.steps - mark["steps0"]
    learn = sections.seconds.get(LEARN, 0.0)
    out = {
        "batch": batch,
        "compile": compile_,
        "compiled": learner is not None and not learner.failed,
        "compile_s": mark.get("first_update_s", float("nan")),
        "steps": steps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "learn_s": learn,
        "outside_share": 1 - learn / wall,
        "sections": sections,
        "setup_s": setup_s,
        "pretrain_s": pre.get("s", float("nan")),
        "morphologies": len(run.state.history),
        "episodes": run.state.episodes,
        "bo_proposals": sections.calls.get("optimizer.propose (BO)", 0),
        "summary": result,
        "final_s": t_after - t_end,
    }
    if args.profile:
        out["profile"], out["profile_rows"] = text, rows
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--episode-steps", type=int, default=1000)
    parser.add_argument("--n-xi", type=int, default=1, help="episodes per morphology (N_ξ)")
    parser.add_argument(
        "--morph-warmup",
        type=int,
        default=2,
        help="episodes with uniformly drawn ξ before BO proposes",
    )
    parser.add_argument("--prior-steps", type=int, default=1000)
    parser.add_argument("--prior-epochs", type=int, default=2)
    parser.add_argument("--peer-steps", type=int, default=1000, help="SB3's timed steps")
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
    parser.add_argument(
        "--compile", nargs="+", default=["off", "on"], choices=["off", "on", "auto"]
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=1,
        help="episodes of the evaluation every run ends with (after the window)",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="run under cProfile (slower) and print the top entries",
    )
    parser.add_argument("--profile-top", type=int, default=20)
    parser.add_argument("--quick", action="store_true", help="seconds: a smoke test")
    args = parser.parse_args()
    if args.quick:
        args.episodes, args.episode_steps, args.morph_warmup = 3, 150, 1
        args.prior_steps, args.prior_epochs = 200, 1
        args.peer_steps, args.learning_starts = 40, 300
        args.batch = [min(args.batch)]
    cpus = set_threads(args.threads, pin=args.pin)
    demos = load_demos(args.demos, args.seed)
    figures: dict = {
        "bench": "coil_loop",
        "task": TASK,
        "method": "coil",
        "threads": args.threads,
        "quick": args.quick,
        "hidden": list(PAPER_HIDDEN),
        "episodes": args.episodes,
        "episode_steps": args.episode_steps,
        "n_xi": args.n_xi,
        "profiled": args.profile,
    }
    figures["pinned_cpus"] = cpus
    rows, details = [], []
    met_speed = met_share = True
    with tempfile.TemporaryDirectory(prefix="coil-loop-bench-") as tmp:
        for batch in args.batch:
            peer, sb3 = None, None
            if not args.no_peers:  # half its window before the coil run, half after
                s = PeerSettings(batch, args.learning_starts, 200, args.peer_steps, seed=args.seed)
                peer = sb3_stepper(s)
                peer.warm()
                before = time_interleaved([peer], args.peer_steps // 2, args.peer_steps, warm=False)
            runs = [measure(batch, args, Path(tmp), demos, c) for c in args.compile]
            if peer is not None:
                rest = args.peer_steps - args.peer_steps // 2
                after = time_interleaved([peer], rest, args.peer_steps, warm=False)
                b, a = before["SB3 SAC"], after["SB3 SAC"]
                sb3 = (b.steps + a.steps) / (b.seconds + a.seconds)
            best = max(runs, key=lambda r: r["steps_per_s"])
            for r in runs:
                q = ratio(r["steps_per_s"], sb3)
                rows.append((batch, r, sb3, q))
                details.append(r)
                # today's keys carry the eager run (compile off) when there is one
                eager = r["compile"] == "off" or "off" not in args.compile
                key = f"b{batch}" if eager else f"compiled_b{batch}"
                if r is best:
                    figures[f"best_ratio_sb3_b{batch}"] = None if q is None else round(q, 3)
                    figures[f"best_compile_b{batch}"] = r["compile"]
                figures[f"coil_steps_per_s_{key}"] = round(r["steps_per_s"], 1)
                figures[f"sb3_steps_per_s_{key}"] = None if sb3 is None else round(sb3, 1)
                figures[f"ratio_sb3_{key}"] = None if q is None else round(q, 3)
                figures[f"outside_updates_share_{key}"] = round(r["outside_share"], 4)
                figures[f"window_steps_{key}"] = r["steps"]
                figures[f"bo_proposals_{key}"] = r["bo_proposals"]
                figures[f"compile_s_{key}"] = round(r["compile_s"], 1)
                for name in ("episode distances (exact W)", "optimizer.propose (BO)"):
                    c = r["sections"].calls.get(name, 0)
                    per = r["sections"].seconds.get(name, 0.0) / c if c else None
                    short = "distance" if "distance" in name else "bo_propose"
                    figures[f"{short}_s_per_call_{key}"] = None if per is None else round(per, 3)
                figures[f"final_evaluation_s_{key}"] = round(r["final_s"], 2)
            q = ratio(best["steps_per_s"], sb3)
            if q is not None:
                met_speed = met_speed and q >= 1.0
            met_share = met_share and best["outside_share"] <= 0.10
    print(
        f"Whole loop, method coil on {TASK}: SAC {len(PAPER_HIDDEN)}×{PAPER_HIDDEN[0]}, SAIL "
        f"batch = SAC batch, BO, N_ξ {args.n_xi}, {args.episodes} episodes × "
        f"{args.episode_steps} steps, {args.threads} thread(s)"
        + (" (under cProfile: slower)" if args.profile else "")
    )
    print(
        f"{'batch':>5s} {'compile':>8s} {'window steps':>12s} {'steps/s':>8s} "
        f"{'SB3 steps/s':>11s} {'/ SB3':>6s} {'outside updates':>15s} {'compile s':>9s}"
    )
    for batch, r, sb3, q in rows:
        tag = r["compile"] + ("" if r["compiled"] or r["compile"] == "off" else "(eager)")
        print(
            f"{batch:5d} {tag:>8s} {r['steps']:12d} {r['steps_per_s']:8.1f} {fmt(sb3):>11s} "
            f"{fmt(q, '.2f'):>6s} {r['outside_share']:15.1%} {r['compile_s']:9.1f}"
        )
    for r in details:
        print(
            f"\nb{r['batch']} compile {r['compile']}: window {r['steps']} steps in "
            f"{r['wall_s']:.1f} s "
            f"({r['episodes']} episodes, {r['morphologies']} morphologies scored, "
            f"{r['bo_proposals']} BO proposals); untimed: set-up {r['setup_s']:.1f} s, "
            f"pre-training {r['pretrain_s']:.1f} s"
        )
        sec = r["sections"]
        print(sec.table(r["wall_s"], [LEARN, *INSIDE, *OUTSIDE]))
        known = sum(sec.seconds.get(n, 0.0) for n in OUTSIDE) + r["learn_s"]
        rest = r["wall_s"] - known
        print(f"  {'other (loop, logging, resets)':34s} {rest:8.2f} {rest / r['wall_s']:6.1%}")
        print(
            f"  after the window, once per run: final evaluation ({args.eval_episodes} "
            f"episode(s), their distances and the stacked distance) + finish: "
            f"{r['final_s']:.1f} s"
        )
        if "profile" in r:
            print(f"  cProfile of run(), top {args.profile_top} by own time:")
            print(r["profile"])
            figures[f"profile_top_{r['compile']}_b{r['batch']}"] = r["profile_rows"][:10]
    figures["targets"] = (
        "steps/s >= 1.0 x SB3 plain SAC; <= 10% of wall time outside updates (best compile row)"
    )
    figures["eager_parts"] = (
        "replay sampling (numpy), agent.act, env step, exact distances, BO, checkpoints"
    )
    figures["target_speed_met"] = None if args.no_peers else met_speed
    figures["target_outside_met"] = met_share
    print(
        f"\ntargets: ≥ 1.0 × SB3 plain SAC: "
        f"{'n/a' if args.no_peers else ('met' if met_speed else 'NOT met')}; "
        f"≤ 10 % outside updates: {'met' if met_share else 'NOT met'}"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
