"""SAC gradient updates per second and SAC training throughput, beside SB3 and SBX, same run.

1. Updates/s of :meth:`coil.rl.sac.SAC.update` with the paper's networks (3 × 200 ReLU actor and
   twin critics; obs 17 + ξ 6, act 6) at each batch size, hidden layers in float32 and in
   bfloat16 (``hidden_dtype``): the update alone on pre-sampled batches, and replay sampling +
   update (``SAC.update(replay.sample(batch))``). Its FLOP rate (count:
   ``_common.sac_update_flops``) is compared with the machine's ``torch.mm`` rate on the same
   layer shapes and on 1024³.
2. Training throughput: env steps/s with one update per step (coil's rollout, replay and SAC,
   as expert training uses them: act, step, store, sample, update) on ``coil/Cheetah3-v0`` (ξ
   appended), beside Stable-Baselines3's SAC and SBX's SAC on Gymnasium's
   ``HalfCheetah-v5`` configured the same (3 × 200 ReLU, batch, γ 0.97, lr 3e-4, τ 0.005,
   ``train_freq=1, gradient_steps=1``, same ``learning_starts``, automatic entropy). Each runs
   ``--learning-starts`` random steps, ``--warmup`` untimed update steps, then ``--steps`` timed
   steps (a fifth row runs coil's SAC on ``HalfCheetah-v5`` itself, to separate the cost of the
   env's markers); the runners take turns of ``--chunk`` steps so that a changing load on a shared
   machine hits them alike, and each one's process CPU time / wall time is shown (≈ 1 for one
   thread).

Compiled rows (``coil SAC fp32 compiled``): the same agent, env and replay, the update done by
``coil.train.compiled_step.LearningStep`` (SAC's losses, ``torch.func`` gradients, functional Adam
and the target update as one ``torch.compile``-d function; the loop's own code path with
``compile: on`` for a method without a sampling-time rewarder). Its compile time is in the
untimed warm-up. bf16 stays eager (the fused step is float32 only).

Target (issue 8): at every batch size, coil's steps/s ≥ 1.0 × SBX's (and so ≥ 1.3 × SB3's).
Target (issue 12, the one checked): coil fp32 (best of eager and compiled) ≥ 1.2 × SBX and
≥ 1.3 × SB3 at every batch. A peer that is missing (SBX not importable, or ``--no-peers``) leaves
the target NOT met, with the reason in the output (``target_reason``): a target is only shown met
against the peers it names.

    python benchmarks/sac_update.py [--batch 256 1024] [--steps 1500] [--quick]

Prints tables, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np
import torch
from _common import (
    PAPER_HIDDEN,
    PeerResult,
    PeerSettings,
    Stepper,
    fmt,
    matmul_rate,
    ratio,
    sac_matmul_shapes,
    sac_update_flops,
    sb3_stepper,
    sbx_available,
    sbx_stepper,
    set_threads,
    time_interleaved,
    torch_op_profile,
)

from coil.envs.registration import register_envs
from coil.envs.rollout import rollout, unit_actions
from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC, SACConfig
from coil.train.compiled_step import LearningStep

register_envs()  # the coil/... Gymnasium ids
OBS, ACT, XI = 17, 6, 6
ENV_ID = "coil/Cheetah3-v0"
PEER_ENV_ID = "HalfCheetah-v5"
DTYPES = ("float32", "bfloat16")


def _random_replay(size: int, seed: int) -> ReplayBuffer:
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(size, OBS, ACT, XI, 0, seed=seed)
    buf.add_batch(
        obs=rng.normal(size=(size, OBS)),
        action=rng.uniform(-1, 1, (size, ACT)),
        next_obs=rng.normal(size=(size, OBS)),
        xi=rng.uniform(0.05, 0.2, (size, XI)),
        done=np.zeros(size),
        env_reward=rng.normal(size=size),
    )
    return buf


class UpdateRates:
    """Updates/s of ``SAC.update`` alone (pre-sampled batches) and of sampling + update."""

    def __init__(self, batch: int, dtype: str, seconds: float, seed: int) -> None:
        cfg = SACConfig(batch_size=batch, hidden_dtype=dtype, seed=seed)
        self.agent = SAC(OBS, ACT, XI, cfg)
        self.buf = _random_replay(100_000, seed)
        self.batches = [self.buf.sample(batch) for _ in range(8)]
        for b in self.batches * 3:  # warm-up: allocator, Adam state, oneDNN kernels
            self.agent.update(b)
        t0 = time.perf_counter()
        for b in self.batches:
            self.agent.update(b)
        per = (time.perf_counter() - t0) / len(self.batches)
        k = len(self.batches)
        self.n = max(k, int(seconds / 4 / per) // k * k)  # 2 rounds x (update, sampled)
        self.best = {"update_per_s": 0.0, "sample_update_per_s": 0.0}

    def round(self) -> None:
        """One timing of each; keep the best (least disturbed by other load)."""
        agent, n = self.agent, self.n
        t0 = time.perf_counter()
        for i in range(n):
            agent.update(self.batches[i % len(self.batches)])
        t1 = time.perf_counter()
        for _ in range(n):
            agent.update(self.buf.sample(agent.config.batch_size))
        t2 = time.perf_counter()
        self.best["update_per_s"] = max(self.best["update_per_s"], n / (t1 - t0))
        self.best["sample_update_per_s"] = max(self.best["sample_update_per_s"], n / (t2 - t1))


def counted_flops(batch: int) -> float:
    """FLOPs of one update by ``torch.utils.flop_counter`` (a check on the analytic count)."""
    from torch.utils.flop_counter import FlopCounterMode

    agent = SAC(OBS, ACT, XI, SACConfig(batch_size=batch))
    b = _random_replay(batch, 0).sample(batch)
    agent.update(b)
    with FlopCounterMode(display=False) as counter:
        agent.update(b)
    return float(counter.get_total_flops())


def profile_updates(batch: int, dtype: str) -> tuple[str, list[list]]:
    """``torch.profiler`` operator table of 48 updates (after 12 untimed)."""
    agent = SAC(OBS, ACT, XI, SACConfig(batch_size=batch, hidden_dtype=dtype))
    batches = [_random_replay(4 * batch, 0).sample(batch) for _ in range(4)]
    for b in batches * 3:
        agent.update(b)
    return torch_op_profile(lambda: [agent.update(b) for b in batches * 12])


class CoilSAC(Stepper):
    """coil's SAC (ξ appended) on one endless rollout, advanced in chunks: act, step, store,
    then one update per step once the replay holds ``update_after`` transitions."""

    def __init__(self, s: PeerSettings, dtype: str, env_id: str = ENV_ID) -> None:
        self.name = f"coil SAC {'bf16' if dtype == 'bfloat16' else 'fp32'}"
        self.env_id, self.settings = env_id, s
        self.env = unit_actions(gym.make(env_id))
        obs_dim, act_dim = self.env.observation_space.shape[0], self.env.action_space.shape[0]
        self.xi = np.atleast_1d(getattr(self.env.unwrapped, "morphology", [])).astype(np.float32)
        cfg = SACConfig(
            batch_size=s.batch_size,
            hidden_sizes=s.hidden,
            gamma=s.gamma,
            lr=s.lr,
            tau=s.tau,
            hidden_dtype=dtype,
            seed=s.seed,
        )
        self.agent = SAC(obs_dim, act_dim, len(self.xi), cfg)
        self.buffer = ReplayBuffer(s.total + 10, obs_dim, act_dim, len(self.xi), 0, seed=s.seed)
        self.rng = np.random.default_rng(s.seed)
        self.random_steps = 0  # uniform random actions still to take
        self.walk = rollout(self.env, self._act, None, s.seed)
        self.prev = next(self.walk)

    def _act(self, obs: np.ndarray) -> np.ndarray:
        if self.random_steps > 0:
            return self.rng.uniform(-1.0, 1.0, self.agent.act_dim).astype(np.float32)
        return self.agent.act(obs, self.xi)

    def update(self) -> None:
        """One learning step on a fresh replay batch."""
        self.agent.update(self.buffer.sample(self.settings.batch_size, device=self.agent.device))

    def _train(self, steps: int, random_steps: int, update_after: int) -> int:
        self.random_steps = random_steps
        for _ in range(steps):
            step = next(self.walk)
            if step.t == 0:  # the reset state of the next episode
                self.prev, step = step, next(self.walk)
            self.random_steps -= 1
            if not step.diverged:
                self.buffer.add(self.prev.obs, step.action, step.obs, self.xi, step.terminated,
                                step.reward)  # fmt: skip
            self.prev = step
            if len(self.buffer) >= update_after:
                self.update()
        return steps

    def warm(self) -> None:
        s = self.settings
        self._train(s.learning_starts + s.warmup, s.learning_starts, s.learning_starts)

    def advance(self, n: int) -> int:
        return self._train(n, 0, 0)


class CoilSACCompiled(CoilSAC):
    """coil's SAC with the compiled learning step: act, env step, store, sample, fused update."""

    def __init__(self, s: PeerSettings, env_id: str = ENV_ID, mode: str = "default") -> None:
        super().__init__(s, "float32", env_id)
        self.name = "coil SAC fp32 compiled" + ("" if mode == "default" else " (autotune)")
        self.step = LearningStep(self.agent, None, None, None, s.batch_size, s.batch_size, mode)

    def update(self) -> None:
        self.step(self.buffer.sample(self.settings.batch_size, device=self.agent.device))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--steps", type=int, default=1500, help="timed env steps per runner")
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--warmup", type=int, default=200, help="untimed update steps")
    parser.add_argument("--chunk", type=int, default=250, help="steps per turn of each runner")
    parser.add_argument(
        "--update-seconds", type=float, default=2.0, help="time spent per updates/s measurement"
    )
    parser.add_argument(
        "--no-same-env",
        dest="same_env",
        action="store_false",
        help="skip the extra row of coil's SAC on the peers' HalfCheetah-v5",
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--no-pin",
        dest="pin",
        action="store_false",
        help="do not bind the process to --threads CPUs (sched_setaffinity)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-peers", action="store_true", help="skip SB3 and SBX")
    parser.add_argument("--no-compile", action="store_true", help="skip the compiled row")
    parser.add_argument(
        "--autotune", action="store_true", help="add a max-autotune-no-cudagraphs compiled row"
    )
    parser.add_argument("--no-train", action="store_true", help="update rates only")
    parser.add_argument(
        "--profile",
        action="store_true",
        help="torch.profiler operator table of 50 fp32 and bf16 updates per batch",
    )
    parser.add_argument("--quick", action="store_true", help="seconds: a smoke test")
    args = parser.parse_args()
    if args.quick:
        args.steps, args.learning_starts, args.warmup, args.update_seconds = 60, 300, 10, 0.3
        args.chunk = 30
        args.batch = args.batch[:1] if len(args.batch) > 1 else args.batch
    cpus = set_threads(args.threads, pin=args.pin)
    figures: dict = {
        "bench": "sac_update",
        "threads": args.threads,
        "quick": args.quick,
        "hidden": list(PAPER_HIDDEN),
        "obs": OBS,
        "xi": XI,
        "act": ACT,
    }
    figures["pinned_cpus"] = cpus

    # ---------------------------------------------------------------- updates/s and FLOP rate
    peak = matmul_rate([(1024, 1024, 1024)], min_seconds=0.5 if not args.quick else 0.1)
    figures["mm_peak_gflops_fp32"] = round(peak, 1)
    print(
        f"SAC update, obs {OBS} + ξ {XI}, act {ACT}, {len(PAPER_HIDDEN)}×{PAPER_HIDDEN[0]} ReLU,"
        f" twin critics, {args.threads} thread(s); torch.mm 1024³ fp32: {peak:.1f} GFLOP/s"
    )
    head = (
        f"{'batch':>5s} {'hidden':>8s} {'upd/s':>7s} {'smp+upd/s':>9s} {'ms/upd':>7s} "
        f"{'GFLOP/upd':>9s} {'GFLOP/s':>8s} {'mm GFLOP/s':>10s} {'of mm':>6s} "
        f"{'of peak':>7s}"
    )
    print(head)
    for batch in args.batch:
        flops = sac_update_flops(OBS, ACT, XI, PAPER_HIDDEN, batch, 2)["per_update"]
        shapes = sac_matmul_shapes(OBS + XI, ACT, PAPER_HIDDEN, batch)
        mm = {
            d: matmul_rate(
                shapes,
                torch.float32 if d == "float32" else torch.bfloat16,
                min_seconds=0.6 if not args.quick else 0.1,
            )
            for d in DTYPES
        }
        figures[f"mm_layer_gflops_fp32_b{batch}"] = round(mm["float32"], 1)
        figures[f"mm_layer_gflops_bf16_b{batch}"] = round(mm["bfloat16"], 1)
        figures[f"update_gflop_b{batch}"] = round(flops / 1e9, 4)
        figures[f"update_gflop_torch_counter_b{batch}"] = round(counted_flops(batch) / 1e9, 4)
        benches = {d: UpdateRates(batch, d, args.update_seconds, args.seed) for d in DTYPES}
        for _ in range(2):  # alternate the two, best of each: load changes hit both alike
            for bench in benches.values():
                bench.round()
        for dtype in DTYPES:
            r = benches[dtype].best
            rate = r["update_per_s"] * flops / 1e9
            frac = rate / mm["float32"]
            short = "fp32" if dtype == "float32" else "bf16"
            print(
                f"{batch:5d} {short:>8s} {r['update_per_s']:7.1f} {r['sample_update_per_s']:9.1f} "
                f"{1000 / r['update_per_s']:7.2f} {flops / 1e9:9.3f} {rate:8.1f} "
                f"{mm['float32']:10.1f} {frac:6.1%} {rate / peak:7.1%}"
            )
            key = f"{short}_b{batch}"
            figures[f"updates_per_s_{key}"] = round(r["update_per_s"], 1)
            figures[f"sample_updates_per_s_{key}"] = round(r["sample_update_per_s"], 1)
            figures[f"update_gflops_{key}"] = round(rate, 1)
            figures[f"mm_fraction_{key}"] = round(frac, 3)
    print(
        "  GFLOP/upd: analytic count (_common.sac_update_flops); torch.utils.flop_counter says "
        + ", ".join(f"b{b} {figures[f'update_gflop_torch_counter_b{b}']:.3f}" for b in args.batch)
    )
    print(
        "  'of mm': achieved / fp32 torch.mm rate on the update's layer shapes (forward, "
        "weight- and input-gradient products); bf16 mm on those shapes: "
        + ", ".join(f"b{b} {figures[f'mm_layer_gflops_bf16_b{b}']:.0f}" for b in args.batch)
        + " GFLOP/s"
    )

    if args.profile:
        for batch in args.batch:
            for dtype in DTYPES:
                text, rows = profile_updates(batch, dtype)
                print(f"\ntorch.profiler, 48 updates, batch {batch}, hidden {dtype}:\n{text}")
                figures[f"profile_top_{dtype}_b{batch}"] = rows[:8]

    if args.no_train:
        figures["target_met"] = False
        figures["target_reason"] = "training throughput not measured (--no-train)"
        print(json.dumps(figures))
        return

    # ---------------------------------------------------------------- training throughput
    print(
        f"\nTraining: env steps/s, one update per step, {args.learning_starts} random steps + "
        f"{args.warmup} untimed update steps, then {args.steps} timed steps, runners taking "
        f"turns of {args.chunk} steps; cpu/wall: process CPU time over wall time (1 = 1 thread)"
    )
    print(
        f"{'batch':>5s} {'runner':14s} {'env':18s} {'steps/s':>8s} {'s':>6s} "
        f"{'cpu/wall':>8s} {'/ SBX':>6s} {'/ SB3':>6s}  note"
    )
    met = True
    reasons: list[str] = []
    if args.no_peers:
        reasons.append("peers not run (--no-peers): SB3 and SBX missing")
    for batch in args.batch:
        s = PeerSettings(batch, args.learning_starts, args.warmup, args.steps, seed=args.seed)
        steppers: list[Stepper] = [CoilSAC(s, dtype) for dtype in DTYPES]
        if not args.no_compile:
            steppers.append(CoilSACCompiled(s))
            if args.autotune:
                steppers.append(CoilSACCompiled(s, mode="max-autotune-no-cudagraphs"))
        if args.same_env:  # coil's SAC on the peers' env: no markers, no ξ
            same = CoilSAC(s, "float32", PEER_ENV_ID)
            same.name = "coil SAC fp32*"
            steppers.append(same)
        notes = {}
        if not args.no_peers:
            try:
                steppers.append(sb3_stepper(s, PEER_ENV_ID))
            except ImportError as exc:
                notes["SB3 SAC"] = f"stable_baselines3 not importable ({exc}); pip install sb3"
            sbx = sbx_stepper(s, PEER_ENV_ID)
            if sbx is None:
                notes["SBX SAC"] = sbx_available()
            else:
                steppers.append(sbx)
        timed = time_interleaved(steppers, args.steps, args.chunk)
        results = list(timed.values())
        for name, note in notes.items():
            results.append(PeerResult(name, PEER_ENV_ID, note=note))
        by = {r.name: r.steps_per_s for r in results}
        sbx, sb3 = by.get("SBX SAC"), by.get("SB3 SAC")
        for r in results:
            print(
                f"{batch:5d} {r.name:14s} {r.env_id:18s} {fmt(r.steps_per_s):>8s} "
                f"{r.seconds:6.1f} {fmt(r.cpu_per_wall, '.2f'):>8s} "
                f"{fmt(ratio(r.steps_per_s, sbx), '.2f'):>6s} "
                f"{fmt(ratio(r.steps_per_s, sb3), '.2f'):>6s}  {r.note}"
            )
            key = r.name.lower().replace(" sac", "").replace(" ", "_").replace("*", "_same_env")
            figures[f"train_steps_per_s_{key}_b{batch}"] = (
                None if r.steps_per_s is None else round(r.steps_per_s, 1)
            )
            figures[f"train_cpu_per_wall_{key}_b{batch}"] = (
                None if r.cpu_per_wall is None else round(r.cpu_per_wall, 2)
            )
        ours = max(by["coil SAC fp32"], by.get("coil SAC fp32 compiled") or 0.0)
        for peer, value, need in (("sbx", sbx, 1.2), ("sb3", sb3, 1.3)):
            q = ratio(ours, value)
            figures[f"ratio_{peer}_fp32_eager_b{batch}"] = (
                None if value is None else round(by["coil SAC fp32"] / value, 3)
            )
            figures[f"ratio_{peer}_fp32_b{batch}"] = None if q is None else round(q, 3)
            figures[f"ratio_{peer}_bf16_b{batch}"] = (
                None if value is None else round(by["coil SAC bf16"] / value, 3)
            )
            if q is None:  # a missing peer: the target is not met, and the output says why
                met = False
                if not args.no_peers:
                    why = notes.get(f"{peer.upper()} SAC", "no figure")
                    reasons.append(f"{peer.upper()} missing at batch {batch}: {why}")
            else:
                met = met and q >= need
                if q < need:
                    reasons.append(f"b{batch}: {q:.2f} x {peer.upper()} < {need}")
        if "SBX SAC" in notes:
            figures["sbx_note"] = notes["SBX SAC"]
    figures["target"] = (
        "coil fp32 steps/s (best of eager and compiled) >= 1.2 x SBX and >= 1.3 x SB3, every batch"
    )
    figures["target_met"] = met
    figures["target_reason"] = "; ".join(reasons) if reasons else None
    figures["load_avg_1min"] = round(os.getloadavg()[0], 2)
    figures["eager_parts"] = "bf16 rows; the act/env/store part of each step (not learning)"
    if args.same_env:
        print("  coil SAC fp32*: coil's SAC on the peers' HalfCheetah-v5 (no markers, no ξ)")
    print(
        f"target (fp32, every batch: ≥ 1.2 × SBX, ≥ 1.3 × SB3): {'met' if met else 'NOT met'}"
        + (f" ({'; '.join(reasons)})" if reasons else "")
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
