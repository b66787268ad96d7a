"""Env steps/s of SAC + SAIL and SAC + GAIL (the co-imitation per-step path), beside SB3's SAC.

For each batch size, a :class:`coil.train.loop.CoImitation` on ``cheetah-2to3`` (method
``sail`` or ``gail``: fixed default body) with the paper's networks (SAC 3 × 200, rewarder batch =
SAC batch) and a tiny schedule: random actions and rewarder-only steps end as soon as the replay
holds one batch, SAIL's prior is pre-trained on ``--prior-steps`` random steps, episodes last
``--episode-steps``; no evaluation, checkpoint or block end inside the timed steps. Each loop runs
its own ``run()`` on a thread of its own and hands the turn back at every episode end (a callback's
``on_episode_end`` waits there), so the runners take turns of one episode (``time_interleaved``)
and a changing load on a shared machine hits them alike; only one runner computes at a time
(the loops' distance workers aside: each episode's exact distance is computed beside the loop, as
in every run). Nothing in coil is patched: the time of each part comes from the loop's section
clock (``loop.clock``): ``learn`` (``CoImitation.learn_step``: replay sample, rewarder update
(SAIL: WGAN-GP critic; GAIL: discriminator), SAIL's ``g_inv`` step, batch rewards, SAC update
(SAIL: with the policy-prior loss)), ``act``, ``env`` (step + markers), ``store``, and the rest
(episode resets, queueing the distance, logs). After warm-up episodes (the first full updates are
not timed) the benchmark times whole episodes. Beside it, Stable-Baselines3's plain SAC on
``HalfCheetah-v5`` with the same networks and batch (``train_freq=1, gradient_steps=1``), timed
over the same number of steps after its warm-up.

Rows: each method with ``compile: off`` (the eager reference path) and, for SAIL, ``compile: on``
(``coil/train/compiled_step.py``: critic + gradient penalty, ``g_inv``, rewards and SAC + prior as
one ``torch.compile``-d function; its compile time falls in the untimed warm-up). GAIL stays
eager (dropout masks are not written into the fused step).

Target (issue 5): SAC + SAIL steps/s ≥ 1.0 × SB3's plain SAC at every batch size.

    python benchmarks/imitation_step.py [--batch 256 1024] [--steps 1000] [--quick]

Prints tables (with where the time goes), then one JSON line.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import tempfile
import threading
import time
from pathlib import Path

from _common import (
    PAPER_HIDDEN,
    PeerSettings,
    Stepper,
    fmt,
    load_demos,
    profile_rows,
    ratio,
    sb3_stepper,
    set_threads,
    time_interleaved,
)

from coil.config import RunConfig
from coil.envs.registration import register_envs
from coil.train.callbacks import Callback
from coil.train.loop import CoImitation

register_envs()  # the coil/... Gymnasium ids
TASK = "cheetah-2to3"
METHODS = ("sail", "gail")
COMPILED = ("sail",)  # methods the fused step covers


def make_config(
    method: str, batch: int, args: argparse.Namespace, total: int, compile_: str = "off"
) -> RunConfig:
    """A new config (``with_overrides``, nothing assigned): updates from the first full batch,
    no evaluation, checkpoint or block end before the benchmark stops the loop."""
    return RunConfig().with_overrides(
        {
            "task": TASK,
            "method": method,
            "seed": args.seed,
            "threads": args.threads,
            "compile": compile_,
            # never reached: the benchmark stops the loop (Stop) after its steps
            "schedule.total_steps": 10**9,
            "schedule.max_episode_steps": args.episode_steps,
            # nothing can update before the replay holds one batch
            "schedule.random_action_steps": batch,
            "schedule.rewarder_warmup_steps": batch,
            "schedule.eval_every_episodes": 10**9,
            "schedule.checkpoint_every_episodes": 10**9,
            "schedule.episodes_per_morphology": 10**9,  # no block end: no wait for distances
            "schedule.eval_episodes": 1,
            "replay_capacity": total + 10_000,
            "sac.batch_size": batch,
            "sac.hidden_sizes": list(PAPER_HIDDEN),
            "rewarder.batch_size": batch,
            "prior.pretrain_steps": args.prior_steps,
            "prior.vae_epochs": args.prior_epochs,
            "prior.inverse_epochs": args.prior_epochs,
        }
    )


SECTIONS = ("learn", "act", "env", "store")


class Stop(Exception):
    """Raised by :class:`Turns` to end a loop after its timed steps (a hook that raises stops the
    run): the run's own end (its final distances, evaluation and checkpoint) never enters a turn."""


class Turns(Callback):
    """Pause the loop's thread at an episode end once it reached ``until`` steps, until the next
    turn (or stop it); optionally profile its turns (cProfile, enabled on the loop's thread)."""

    def __init__(self) -> None:
        self.until = 0
        self.stop = False
        self.go, self.paused = threading.Event(), threading.Event()
        self.profiler: cProfile.Profile | None = None

    def on_episode_end(self, loop: CoImitation) -> None:
        if loop.state.steps < self.until:
            return
        if self.profiler is not None:
            self.profiler.disable()
        self.paused.set()
        self.go.wait()
        self.go.clear()
        if self.stop:
            raise Stop
        if self.profiler is not None:
            self.profiler.enable()


class ImitationRun(Stepper):
    """A ``CoImitation`` running on its own thread, advanced by whole episodes in turns."""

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
        self.total = self.warm_steps + args.steps + extra
        self.turns = Turns()
        t0 = time.perf_counter()
        self.loop = CoImitation(
            make_config(method, batch, args, self.total, "on" if compiled else "off"),
            work / f"{method}-b{batch}{'-compiled' if compiled else ''}",
            demos=demos,
            progress=False,
            callbacks=[self.turns],
        )
        self.setup_s = time.perf_counter() - t0  # + pre-training, inside warm()
        self.seconds: dict[str, float] = {}
        self.updates0 = 0
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name=f"bench-{self.name}", daemon=True)

    def _run(self) -> None:
        try:
            self.loop.run()
        except Stop:
            pass
        except BaseException as exc:  # re-raised on the main thread
            self.error = exc
        finally:
            self.turns.until = 0
            self.turns.paused.set()

    def _turn(self, until: int) -> None:
        """Let the loop run to the first episode end at or past ``until`` steps."""
        self.turns.until = until
        if self.thread.is_alive():
            self.turns.go.set()
        elif not self.turns.paused.is_set():
            self.thread.start()
        self.turns.paused.wait()
        self.turns.paused.clear()
        if self.error is not None:
            raise RuntimeError(f"{self.name}: the loop failed") from self.error

    def warm(self) -> None:
        t0 = time.perf_counter()
        self._turn(self.warm_steps)  # pre-training, then the warm-up episodes
        self.setup_s += time.perf_counter() - t0
        self.updates0 = getattr(self.loop.agent, "num_updates", 0)

    def advance(self, n: int) -> int:
        clock, steps0 = self.loop.clock, self.loop.state.steps
        before = dict(clock.seconds)
        self._turn(steps0 + n)
        for k, v in clock.seconds.items():
            self.seconds[k] = self.seconds.get(k, 0.0) + v - before.get(k, 0.0)
        return self.loop.state.steps - steps0

    def profile(self) -> tuple[str, list[list]]:
        """cProfile of ``--profile-steps`` more steps, on the loop's thread."""
        self.turns.profiler = prof = cProfile.Profile()
        self._turn(self.loop.state.steps + self.args.profile_steps)
        self.turns.profiler = None
        return profile_rows(prof, 15)

    def close(self) -> None:
        """Stop the loop at the episode end where it waits (nothing more runs)."""
        if self.thread.is_alive():
            self.turns.stop = True
            self.turns.go.set()
            self.thread.join()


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
                    "seconds": dict(run.seconds),
                    "updates": getattr(run.loop.agent, "num_updates", 0) - run.updates0,
                }
                if args.profile:
                    r["profile"], r["profile_rows"] = run.profile()
                run.close()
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
                learn = r["seconds"].get("learn", 0.0)
                figures[f"{key}_learn_share"] = round(learn / r["wall_s"], 3)
                figures[f"{key}_section_shares"] = {
                    k: round(r["seconds"].get(k, 0.0) / r["wall_s"], 4) for k in SECTIONS
                }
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
        print(f"  {'section':8s} {'s':>8s} {'share':>6s} {'ms/step':>8s}")
        for name in SECTIONS:
            sec = r["seconds"].get(name, 0.0)
            print(
                f"  {name:8s} {sec:8.2f} {sec / r['wall_s']:6.1%} "
                f"{1000 * sec / max(r['steps'], 1):8.3f}"
            )
        rest = r["wall_s"] - sum(r["seconds"].get(k, 0.0) for k in SECTIONS)
        print(
            f"  {'(rest)':8s} {rest:8.2f} {rest / r['wall_s']:6.1%} "
            f"{1000 * rest / max(r['steps'], 1):8.3f}  resets, distance queue, logs, turns"
        )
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
        "GAIL (dropout); SAIL with compile on: replay sampling (numpy) inside learn_step"
    )
    figures["target_met"] = False if args.no_peers else met
    if args.no_peers:
        figures["target_reason"] = "SB3 not run (--no-peers)"
    figures["load_avg_1min"] = round(os.getloadavg()[0], 2)
    print(
        f"\ntarget (SAC + SAIL ≥ 1.0 × SB3 plain SAC, every batch): "
        f"{'NOT met (SB3 not run)' if args.no_peers else ('met' if met else 'NOT met')}"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
