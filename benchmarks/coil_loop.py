"""Env steps/s of the whole co-imitation loop (method ``coil``) in a real run, beside SB3's SAC.

What runs: ``CoImitation.run()`` on ``cheetah-2to3``, method ``coil`` (SAC 3 × 200, SAIL with the
policy prior and online ``g_inv``, BO over ξ, exact per-episode Wasserstein distances on the
distance worker, logs, evaluations, checkpoints), with the schedule of the reproduction runs
(``docs/results/reproduction/cheetah-config.json``: N_ξ = 5 episodes per body, an evaluation of
the best body every 5 episodes over 5 episodes, a checkpoint every 5 episodes; SAC and rewarder
batch = ``--batch``). Nothing in coil is patched: the figures come from the loop's own section
clock (``loop.clock``: ``learn``, ``act``, ``env``, ``store``, ``distances``, ``evaluate``,
``morphology``, ``checkpoint``, ``log``) and from callbacks (``coil.train.callbacks``).

Mid-run, not at the start: an ``on_run_start`` callback puts the fresh run where a real run is
at episode ``--at-episode`` (default 60 = step 60 000 of 1000-step episodes, the end of the
60 000-step reproduction runs): ``loop.state`` gets that many steps and episodes and a history of
``--at-episode / N_ξ`` scored bodies (12 by default; ξ drawn from the bounds, y a smooth bowl plus
noise in the range real runs see), so BO's GP fit and proposal cost what they cost there; the
replay is filled with as many transitions (random values, of the replay's widths), so replay
sampling and the checkpoint (which writes the replay) cost what they cost there; the warm-up
phases (random actions, rewarder-only steps, random bodies) lie behind it. SAIL's prior is
pre-trained on a small budget (untimed).

The window: from the end of the first learning step (with ``compile on``, the compile happens
there; reported apart as ``compile_s``) to the checkpoint that ends the run, which closes the
body's block: the block's episodes, the distance worker's results, y(ξ) and BO's proposal, the
evaluation of the best body (5 episodes, their distances and the stacked distance) and the
checkpoint. ``--episodes`` training episodes run in it (default N_ξ = 5: a whole block, the real
run's cycle); fewer (1–4) start the block with its first episodes already scored
(``state.block_distances``) to save time, and the cycle's rate is then projected: the per-episode
sections (learn, act, env, store, log, the rest) scaled to N_ξ episodes, plus the once-per-block
ones (distances wait, morphology, evaluate, checkpoint) once. With ``--episodes`` = N_ξ the
projection is the measurement (``cycle_projected: false``). After the window, only ``finish()``.

Beside it, Stable-Baselines3's plain SAC on ``HalfCheetah-v5`` (same networks and batch), timed for
half its ``--peer-steps`` just before the coil runs of a batch and half just after.

Each batch runs once per ``--compile`` setting (default ``off`` then ``on``): ``off`` is the eager
reference path, ``on`` the fused learning step of ``coil/train/compiled_step.py``. What stays eager
with ``on``: replay sampling (numpy), acting, the env, distances, BO, evaluation, checkpoints.

Targets (issue 12): steps/s ≥ 1.0 × SB3's plain SAC; ≤ 10 % of the wall time outside ``learn``.

    python benchmarks/coil_loop.py [--batch 256 1024] [--episodes 5] [--episode-steps 1000]
                                   [--compile off on] [--threads 1] [--profile] [--quick]

Prints tables, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from _common import (
    PAPER_HIDDEN,
    PeerSettings,
    fmt,
    load_demos,
    profile_top,
    ratio,
    sb3_stepper,
    set_threads,
    time_interleaved,
)

from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.envs.registration import register_envs
from coil.train.callbacks import Callback
from coil.train.loop import CoImitation

register_envs()  # the coil/... Gymnasium ids
TASK = "cheetah-2to3"
REPO = Path(__file__).resolve().parents[1]
SCHEDULE_FILE = REPO / "docs" / "results" / "reproduction" / "cheetah-config.json"
LEARN = "learn"
#: sections paid once per episode or step (scaled to N_ξ episodes in the cycle projection)
PER_EPISODE = ("learn", "act", "env", "store", "log")
#: sections paid once per body's block (y(ξ) + BO, the evaluation, the checkpoint)
PER_BLOCK = ("distances", "morphology", "evaluate", "checkpoint")
SECTION_NOTES = {
    "learn": "replay sample + every update (SAIL critic, g_inv, rewards, SAC + prior)",
    "act": "agent.act",
    "env": "env.step + markers",
    "store": "replay.add",
    "log": "CSV rows, TensorBoard scalars",
    "distances": "waiting for the distance worker",
    "morphology": "y(xi) + BO fit and proposal",
    "evaluate": "5 episodes of the best body + distances",
    "checkpoint": "agent, rewarder, replay, state",
}


def make_config(batch: int, args: argparse.Namespace, compile_: str = "off") -> RunConfig:
    """The reproduction runs' schedule (``--schedule``), the benchmark's batch and length (a new
    config: ``with_overrides``, nothing assigned)."""
    base = RunConfig.load(args.schedule) if args.schedule else RunConfig()
    total = args.at_episode * args.real_episode_steps + args.episodes * args.episode_steps
    overrides = {
        "task": TASK,
        "method": "coil",
        "seed": args.seed,
        "threads": args.threads,
        "compile": compile_,
        "schedule.max_episode_steps": args.episode_steps,
        "schedule.total_steps": total,
        "sac.batch_size": batch,
        "sac.hidden_sizes": list(PAPER_HIDDEN),
        "rewarder.batch_size": batch,
        "prior.pretrain_steps": args.prior_steps,
        "prior.vae_epochs": args.prior_epochs,
        "prior.inverse_epochs": args.prior_epochs,
    }
    if args.eval_episodes is not None:
        overrides["schedule.eval_episodes"] = args.eval_episodes
    return base.with_overrides(overrides)


class MidRun(Callback):
    """On run start: the loop's state, history and replay as a real run's at ``at_episode``.

    History: ``at_episode // N_ξ`` bodies drawn uniformly from the bounds, scored by a smooth
    bowl in the unit cube plus noise (0.8–1.6, the range of the cheetah runs' y). The block in
    progress has ``N_ξ - episodes`` episodes already scored, so it closes with the window's last
    episode. The replay gets ``at_episode × real_episode_steps`` transitions (at most its
    capacity) of random values: their cost is what matters, not what SAC learns from them.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.rng = np.random.default_rng(args.seed + 17)

    def y(self, loop: CoImitation, xi: np.ndarray) -> float:
        u = loop.space.to_unit(xi)
        return float(0.8 + 2.0 * np.mean((u - 0.4) ** 2) + 0.05 * self.rng.normal())

    def on_run_start(self, loop: CoImitation) -> None:
        args, st, space, rng = self.args, loop.state, loop.space, self.rng
        n_xi = loop.config.schedule.episodes_per_morphology
        bodies = [space.sample(rng) for _ in range(args.at_episode // n_xi)]
        st.history = [[list(map(float, x)), self.y(loop, x)] for x in bodies]
        st.episodes = args.at_episode
        st.steps = args.at_episode * args.real_episode_steps
        st.xi = list(map(float, space.sample(rng)))
        done = max(0, n_xi - args.episodes)
        st.block_distances = [self.y(loop, np.asarray(st.xi)) for _ in range(done)]
        st.episodes += done  # they ran before the window (st.steps: the run's own count)
        replay = loop.replay
        n = min(st.steps, replay.capacity)
        fields: dict[str, np.ndarray] = {}
        for name, width in replay.dims.items():
            if name in ("done", "absorbing", "next_absorbing"):
                fields[name] = np.zeros((n, width), np.float32)
            elif name == "action":
                fields[name] = rng.uniform(-1, 1, (n, width)).astype(np.float32)
            elif name == "xi":
                fields[name] = np.stack([space.sample(rng) for _ in range(16)])[
                    rng.integers(0, 16, n)
                ].astype(np.float32)
            else:
                fields[name] = rng.normal(size=(n, width)).astype(np.float32)
        chunk = 20_000
        for i in range(0, n, chunk):
            replay.add_batch(**{k: v[i : i + chunk] for k, v in fields.items()})
        self.replay_rows = len(replay)


class Window(Callback):
    """The timed window: from the end of the first learning step to the checkpoint that ends
    the run. Reads ``loop.clock`` (section totals) at both ends; counts blocks, evaluations and
    checkpoints inside."""

    def __init__(self) -> None:
        self.t0: float | None = None
        self.t_end: float | None = None
        self.start: dict[str, float] = {}
        self.seconds: dict[str, float] = {}
        self.counts = {"morphology": 0, "evaluate": 0, "checkpoint": 0, "episodes": 0}
        self.compile_s = float("nan")
        self.steps0 = self.steps = 0
        self.updates_at_start: int | None = None

    def on_step(self, loop: CoImitation) -> None:
        if self.t0 is None:
            self.compile_s = loop.clock.seconds.get(LEARN, 0.0)  # the first learning step
            self.updates_at_start = getattr(loop.agent, "num_updates", None)
            self.start = dict(loop.clock.seconds)
            self.steps0 = loop.state.steps
            self.t0 = time.perf_counter()

    def on_episode(self, loop: CoImitation, row: dict[str, Any]) -> None:
        if self.t0 is not None and self.t_end is None:
            self.counts["episodes"] += 1

    def on_morphology(self, loop: CoImitation, xi: list[float], y: float) -> None:
        if self.t0 is not None and self.t_end is None:
            self.counts["morphology"] += 1

    def on_evaluation(self, loop: CoImitation, result: dict[str, Any]) -> None:
        if self.t0 is not None and self.t_end is None:
            self.counts["evaluate"] += 1

    def on_checkpoint(self, loop: CoImitation) -> None:
        if self.t0 is None or self.t_end is not None:
            return
        self.counts["checkpoint"] += 1
        if loop.state.steps >= loop.config.schedule.total_steps:
            self.close(loop)

    def on_close(self, loop: CoImitation) -> None:
        if self.t0 is not None and self.t_end is None:
            self.close(loop)

    def close(self, loop: CoImitation) -> None:
        self.t_end = time.perf_counter()
        self.steps = loop.state.steps - self.steps0
        now = loop.clock.seconds
        self.seconds = {k: v - self.start.get(k, 0.0) for k, v in now.items()}

    @property
    def wall(self) -> float:
        return (self.t_end or time.perf_counter()) - (self.t0 or 0.0)


def cycle(w: Window, n_xi: int, episodes: int, episode_steps: int) -> dict[str, float]:
    """The run's cycle (N_ξ episodes + one block's work) from the window: measured when the
    window is a whole block, else per-episode sections scaled to N_ξ episodes."""
    scale = n_xi / max(episodes, 1)
    block = sum(w.seconds.get(k, 0.0) for k in PER_BLOCK)
    per_episode = w.wall - block  # learn, act, env, store, log and the unaccounted rest
    wall = scale * per_episode + block
    learn = scale * w.seconds.get(LEARN, 0.0)
    evaluate = w.seconds.get("evaluate", 0.0)
    return {
        "steps": n_xi * episode_steps,
        "wall_s": wall,
        "evaluate_share": evaluate / wall,
        "steps_per_s_without_evaluation": n_xi * episode_steps / (wall - evaluate),
        "steps_per_s": n_xi * episode_steps / wall,
        "outside_share": 1 - learn / wall,
        "block_s": block,
        "per_episode_s": per_episode / max(episodes, 1),
    }


def measure(
    batch: int, args: argparse.Namespace, work: Path, demos: Demonstrations, compile_: str
) -> dict:
    window, midrun = Window(), MidRun(args)
    t_setup = time.perf_counter()
    loop = CoImitation(
        make_config(batch, args, compile_),
        work / f"coil-b{batch}-{compile_}",
        demos=demos,
        progress=False,
        callbacks=[midrun, window],
    )
    setup_s = time.perf_counter() - t_setup
    result: dict = {}
    t_run = time.perf_counter()
    if args.profile:
        text, rows = profile_top(lambda: result.update(loop.run()), args.profile_top)
    else:
        result.update(loop.run())
    t_after = time.perf_counter()
    if window.t0 is None or window.t_end is None:
        raise SystemExit("the window did not open and close: no step ran")
    # compile on: a failing compile is an error, so a finished run was compiled; auto: whether
    # the loop built a fused step (read, not patched)
    compiled = compile_ == "on" or (compile_ == "auto" and getattr(loop, "_step", None) is not None)
    n_xi = loop.config.schedule.episodes_per_morphology
    c = cycle(window, n_xi, args.episodes, args.episode_steps)
    out = {
        "batch": batch,
        "compile": compile_,
        "compiled": compiled,
        "compile_s": window.compile_s,
        "steps": window.steps,
        "wall_s": window.wall,
        "window_steps_per_s": window.steps / window.wall,
        "learn_s": window.seconds.get(LEARN, 0.0),
        "window_outside_share": 1 - window.seconds.get(LEARN, 0.0) / window.wall,
        "steps_per_s": c["steps_per_s"],
        "outside_share": c["outside_share"],
        "cycle": c,
        "projected": args.episodes != n_xi,
        "seconds": window.seconds,
        "counts": window.counts,
        "setup_s": setup_s,
        # set-up inside run(): pre-training, the mid-run state, the first episode's reset
        "before_window_s": window.t0 - t_run,
        "history": len(loop.state.history),
        "replay_rows": midrun.replay_rows,
        "episodes": loop.state.episodes,
        "summary": result,
        "final_s": t_after - window.t_end,
        "shares": {k: v / window.wall for k, v in window.seconds.items()},
    }
    if args.profile:
        out["profile"], out["profile_rows"] = text, rows
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="training episodes in the window (default N_ξ: one whole block)",
    )
    parser.add_argument("--episode-steps", type=int, default=1000)
    parser.add_argument(
        "--at-episode",
        type=int,
        default=60,
        help="the run's episode when the window starts (history: at-episode / N_ξ bodies)",
    )
    parser.add_argument(
        "--real-episode-steps",
        type=int,
        default=1000,
        help="steps per episode of the run being imitated (state.steps = at-episode × this)",
    )
    parser.add_argument(
        "--schedule",
        default=str(SCHEDULE_FILE),
        help="run config whose schedule is used ('' for coil's defaults)",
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
        default=None,
        help="episodes per evaluation (default: the schedule's, 5)",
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
        args.episode_steps, args.at_episode = 60, 10
        args.prior_steps, args.prior_epochs = 200, 1
        args.peer_steps, args.learning_starts = 40, 300
        args.eval_episodes = args.eval_episodes or 2
        args.batch = [min(args.batch)]
    n_xi = make_config(256, argparse.Namespace(**{**vars(args), "episodes": 1})).schedule
    n_xi = n_xi.episodes_per_morphology
    if args.episodes is None:
        args.episodes = n_xi
    if not 1 <= args.episodes <= n_xi:
        parser.error(f"--episodes must be 1..N_ξ = {n_xi} (the window ends with a block)")
    if args.at_episode % n_xi:
        parser.error(f"--at-episode must be a multiple of N_ξ = {n_xi} (a block's start)")
    cpus = set_threads(args.threads, pin=args.pin)
    demos = load_demos(args.demos, args.seed)
    sched = make_config(256, args).schedule
    figures: dict = {
        "bench": "coil_loop",
        "task": TASK,
        "method": "coil",
        "threads": args.threads,
        "quick": args.quick,
        "hidden": list(PAPER_HIDDEN),
        "episodes": args.episodes,
        "episode_steps": args.episode_steps,
        "n_xi": n_xi,
        "profiled": args.profile,
        "schedule": {
            "file": os.path.relpath(args.schedule, REPO) if args.schedule else None,
            "episodes_per_morphology": n_xi,
            "eval_every_episodes": sched.eval_every_episodes,
            "eval_episodes": sched.eval_episodes,
            "checkpoint_every_episodes": sched.checkpoint_every_episodes,
        },
        "at_episode": args.at_episode,
        "at_step": args.at_episode * args.real_episode_steps,
        "load_avg_start": [round(x, 2) for x in os.getloadavg()],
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
                # the same cycle without its evaluation (what SB3's plain SAC does not do)
                c = r["cycle"]
                figures[f"evaluation_share_of_cycle_{key}"] = round(c["evaluate_share"], 4)
                figures[f"coil_steps_per_s_without_evaluation_{key}"] = round(
                    c["steps_per_s_without_evaluation"], 1
                )
                qe = ratio(c["steps_per_s_without_evaluation"], sb3)
                figures[f"ratio_sb3_without_evaluation_{key}"] = (
                    None if qe is None else round(qe, 3)
                )
                figures[f"window_steps_{key}"] = r["steps"]
                figures[f"window_steps_per_s_{key}"] = round(r["window_steps_per_s"], 1)
                figures[f"window_outside_share_{key}"] = round(r["window_outside_share"], 4)
                figures[f"cycle_projected_{key}"] = r["projected"]
                figures[f"bo_proposals_{key}"] = r["counts"]["morphology"]
                figures[f"evaluations_{key}"] = r["counts"]["evaluate"]
                figures[f"checkpoints_{key}"] = r["counts"]["checkpoint"]
                figures[f"history_{key}"] = r["history"]
                figures[f"compile_s_{key}"] = round(r["compile_s"], 1)
                # distances: the loop's wait for the worker, per episode of the window
                n_ep = max(r["counts"]["episodes"], 1)
                figures[f"distance_s_per_call_{key}"] = round(
                    r["seconds"].get("distances", 0.0) / n_ep, 3
                )
                m = r["counts"]["morphology"]
                figures[f"bo_propose_s_per_call_{key}"] = (
                    round(r["seconds"].get("morphology", 0.0) / m, 3) if m else None
                )
                e = r["counts"]["evaluate"]
                figures[f"evaluate_s_per_call_{key}"] = (
                    round(r["seconds"].get("evaluate", 0.0) / e, 2) if e else None
                )
                figures[f"section_shares_{key}"] = {
                    k: round(v, 4) for k, v in sorted(r["shares"].items())
                }
                figures[f"final_evaluation_s_{key}"] = round(r["final_s"], 2)
            q = ratio(best["steps_per_s"], sb3)
            met_speed = met_speed and q is not None and q >= 1.0
            met_share = met_share and best["outside_share"] <= 0.10
    print(
        f"Whole loop, method coil on {TASK}: SAC {len(PAPER_HIDDEN)}×{PAPER_HIDDEN[0]}, SAIL "
        f"batch = SAC batch, BO, N_ξ {n_xi}, evaluation every {sched.eval_every_episodes} "
        f"episodes × {sched.eval_episodes}, checkpoint every "
        f"{sched.checkpoint_every_episodes}; window: {args.episodes} episode(s) × "
        f"{args.episode_steps} steps from episode {args.at_episode} "
        f"(history {args.at_episode // n_xi} bodies), {args.threads} thread(s)"
        + (" (under cProfile: slower)" if args.profile else "")
    )
    print(
        f"{'batch':>5s} {'compile':>8s} {'steps':>6s} {'window/s':>8s} {'cycle/s':>8s} "
        f"{'SB3/s':>6s} {'/ SB3':>6s} {'outside learn':>13s} {'compile s':>9s}"
    )
    for batch, r, sb3, q in rows:
        tag = r["compile"] + ("" if r["compiled"] or r["compile"] == "off" else "(eager)")
        print(
            f"{batch:5d} {tag:>8s} {r['steps']:6d} {r['window_steps_per_s']:8.1f} "
            f"{r['steps_per_s']:8.1f}{'*' if r['projected'] else ' '}{fmt(sb3):>6s} "
            f"{fmt(q, '.2f'):>6s} {r['outside_share']:13.1%} {r['compile_s']:9.1f}"
        )
    if any(r["projected"] for r in details):
        print(f"  * projected: per-episode sections × {n_xi}/{args.episodes} + one block's work")
    for r in details:
        c = r["counts"]
        print(
            f"\nb{r['batch']} compile {r['compile']}: window {r['steps']} steps in "
            f"{r['wall_s']:.1f} s ({c['episodes']} episodes, {c['morphology']} BO proposal(s) "
            f"on a history of {r['history'] - c['morphology']}, {c['evaluate']} evaluation(s), "
            f"{c['checkpoint']} checkpoint(s) of a {r['replay_rows']}-row replay); untimed: "
            f"set-up {r['setup_s']:.1f} s, pre-training etc. {r['before_window_s']:.1f} s, "
            f"finish {r['final_s']:.1f} s"
        )
        print(f"  {'section':12s} {'s':>8s} {'share':>6s}  what")
        sec = r["seconds"]
        for name in [n for n in (*PER_EPISODE, *PER_BLOCK) if n in sec]:  # timed by the loop
            s = sec[name]
            print(f"  {name:12s} {s:8.2f} {s / r['wall_s']:6.1%}  {SECTION_NOTES[name]}")
        for name in sorted(set(sec) - set(PER_EPISODE) - set(PER_BLOCK)):
            print(f"  {name:12s} {sec[name]:8.2f} {sec[name] / r['wall_s']:6.1%}")
        rest = r["wall_s"] - sum(sec.values())
        print(f"  {'(rest)':12s} {rest:8.2f} {rest / r['wall_s']:6.1%}  callbacks, resets, loop")
        if "profile" in r:
            print(f"  cProfile of run(), top {args.profile_top} by own time:")
            print(r["profile"])
            figures[f"profile_top_{r['compile']}_b{r['batch']}"] = r["profile_rows"][:10]
    figures["targets"] = (
        "steps/s >= 1.0 x SB3 plain SAC; <= 10% of wall time outside the learning step "
        "(best compile row, the run's cycle)"
    )
    figures["eager_parts"] = (
        "replay sampling (numpy), agent.act, env step, exact distances, BO, evaluation, checkpoints"
    )
    figures["target_speed_met"] = met_speed
    if args.no_peers:
        figures["target_speed_reason"] = "SB3 not run (--no-peers)"
    figures["target_outside_met"] = met_share
    figures["load_avg_end"] = [round(x, 2) for x in os.getloadavg()]
    print(
        f"\ntargets: ≥ 1.0 × SB3 plain SAC: "
        f"{'NOT met (SB3 not run)' if args.no_peers else ('met' if met_speed else 'NOT met')}; "
        f"≤ 10 % outside the learning step: {'met' if met_share else 'NOT met'}"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
