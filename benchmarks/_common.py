"""Shared pieces of the SAC, imitation and co-imitation benchmarks (one place for each).

- :func:`set_threads`: one compute thread for torch, BLAS (threadpoolctl) and XLA.
- :class:`Sections`: named wall-clock accumulators; :meth:`Sections.wrap` times a method of an
  object from the outside (instance attribute), so coil itself is never edited.
- :func:`matmul_rate`: the machine's float32 (or bfloat16) ``torch.mm`` rate on given shapes.
- :func:`sac_update_flops`: the FLOPs of one coil SAC update (count documented there).
- :class:`Stepper` / :func:`time_interleaved`: runners timed over a fixed window of env steps
  after a warm-up, advanced in turns so that a changing machine load hits all alike;
  :func:`sb3_stepper` / :func:`sbx_stepper`: Stable-Baselines3 / SBX SAC peers on a Gymnasium
  env configured like coil's SAC (``learn`` in chunks).
- :func:`profile_top`: cProfile of a callable, top entries by own time;
  :func:`torch_op_profile`: ``torch.profiler`` operator table of a callable.

Peers are benchmark-only: nothing under ``coil/`` imports them.
"""

from __future__ import annotations

import contextlib
import cProfile
import os
import pstats
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.tasks import SHIPPED_DEMOS

PAPER_HIDDEN = (200, 200, 200)


# --------------------------------------------------------------------------------- threads
def set_threads(threads: int, pin: bool = True) -> list[int] | None:
    """Limit torch, BLAS/OpenMP pools and (if imported later) XLA to ``threads`` threads.

    With ``pin`` the process is also bound to ``threads`` CPUs (``sched_setaffinity``), so no
    runner can use more cores than that whatever threads its library starts: XLA (SBX) was
    measured at 1.6 cores of CPU time per wall second on an idle 2-core machine despite the
    XLA flags. Returns the CPUs bound to (None if not pinned).
    """
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" not in flags:
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_cpu_multi_thread_eigen={'true' if threads > 1 else 'false'} "
            f"intra_op_parallelism_threads={threads}"
        ).strip()
    torch.set_num_threads(threads)
    with contextlib.suppress(RuntimeError):  # only allowed before the first parallel op
        torch.set_num_interop_threads(threads)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=threads)
    except ImportError:
        pass
    if not pin or not hasattr(os, "sched_setaffinity"):
        return None
    cpus = sorted(os.sched_getaffinity(0))[-threads:]
    os.sched_setaffinity(0, cpus)
    return cpus


# --------------------------------------------------------------------------------- timing
class Sections:
    """Named wall-clock totals and call counts."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.enabled = True

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if self.enabled:
                self.add(name, time.perf_counter() - t0)

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        self.calls[name] = self.calls.get(name, 0) + 1

    def wrap(self, obj: Any, attr: str, name: str | None = None) -> None:
        """Replace ``obj.attr`` (a method) by a timed call of the original, on the instance."""
        original = getattr(obj, attr)
        label = name or attr

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                if self.enabled:
                    self.add(label, time.perf_counter() - t0)

        setattr(obj, attr, timed)

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()

    def table(self, total: float, names: Sequence[str] | None = None, indent: str = "  ") -> str:
        """Lines ``name  seconds  share-of-total  calls  ms/call``."""
        names = list(names) if names is not None else list(self.seconds)
        lines = [f"{indent}{'section':34s} {'s':>8s} {'share':>6s} {'calls':>7s} {'ms/call':>8s}"]
        for n in names:
            s, c = self.seconds.get(n, 0.0), self.calls.get(n, 0)
            share = s / total if total > 0 else float("nan")
            per = 1000 * s / c if c else float("nan")
            lines.append(f"{indent}{n:34s} {s:8.2f} {share:6.1%} {c:7d} {per:8.3f}")
        return "\n".join(lines)


def best_time(fn: Callable[[], Any], repeats: int = 3) -> float:
    """Smallest wall time of ``repeats`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


# --------------------------------------------------------------------------------- FLOPs
def mlp_macs(dims: Sequence[int]) -> int:
    """Multiply-adds per sample of a dense MLP with layer widths ``dims`` (in, h..., out)."""
    return sum(a * b for a, b in zip(dims[:-1], dims[1:], strict=True))


def sac_update_flops(
    obs_dim: int, act_dim: int, morph_dim: int, hidden: Sequence[int], batch: int, n_critics: int
) -> dict[str, float]:
    """FLOPs of one :meth:`coil.rl.sac.SAC.update` (matrix products only; 1 MAC = 2 FLOPs).

    With ``F_a`` one actor forward (``[obs, ξ] → 2·act``) and ``F_q`` one critic member forward
    (``[obs, ξ, a] → 1``), per sample:

    - target: actor forward on s' (``F_a``) and the target critics (``n_critics · F_q``);
    - critic loss: forward + backward of the trained critics, backward ≈ 2 forwards
      (weight and input gradients): ``3 · n_critics · F_q``;
    - actor loss: actor forward + backward (``3 F_a``), plus the critics on π(s) with detached
      weights: forward + input-gradient backward only (``2 · n_critics · F_q``).

    Total ``4 F_a + 6 · n_critics · F_q`` per sample (the issue's rule "≈ 3× forward for each
    trained net, 1× for the target" gives ``4 F_a + 4 · n_critics · F_q``; the extra
    ``2 · n_critics · F_q`` is the critic evaluation inside the actor loss). Element-wise work
    (activations, log-probabilities, Adam) is not counted.
    """
    in_dim = obs_dim + morph_dim
    f_a = 2 * mlp_macs([in_dim, *hidden, 2 * act_dim])
    f_q = 2 * mlp_macs([in_dim + act_dim, *hidden, 1])
    per_sample = 4 * f_a + 6 * n_critics * f_q
    return {
        "actor_forward": f_a,
        "critic_forward": f_q,
        "per_sample": per_sample,
        "per_update": float(per_sample * batch),
    }


def sac_matmul_shapes(
    in_dim: int, act_dim: int, hidden: Sequence[int], batch: int
) -> list[tuple[int, int, int]]:
    """``(m, k, n)`` of the forward, weight-gradient and input-gradient products of the SAC
    networks' layers at ``batch`` (actor and one critic member)."""
    shapes = []
    for dims in ([in_dim, *hidden, 2 * act_dim], [in_dim + act_dim, *hidden, 1]):
        for k, n in zip(dims[:-1], dims[1:], strict=True):
            shapes += [(batch, k, n), (k, batch, n), (batch, n, k)]
    return shapes


def matmul_rate(
    shapes: Sequence[tuple[int, int, int]],
    dtype: torch.dtype = torch.float32,
    min_seconds: float = 0.3,
    repeats: int = 3,
) -> float:
    """GFLOP/s of ``torch.mm`` cycling through ``shapes`` (best of ``repeats`` timed rounds)."""
    gen = torch.Generator().manual_seed(0)
    mats = [
        (
            torch.randn(m, k, generator=gen).to(dtype),
            torch.randn(k, n, generator=gen).to(dtype),
            torch.empty(m, n, dtype=dtype),
        )
        for m, k, n in shapes
    ]
    flops = sum(2.0 * m * k * n for m, k, n in shapes)

    def one_round() -> None:
        for a, b, out in mats:
            torch.mm(a, b, out=out)

    one_round()
    t0 = time.perf_counter()
    rounds = 0
    while time.perf_counter() - t0 < min_seconds / 4 or rounds < 3:
        one_round()
        rounds += 1
    per_round = (time.perf_counter() - t0) / rounds
    n = max(1, int(min_seconds / repeats / per_round))

    def timed() -> None:
        for _ in range(n):
            one_round()

    return n * flops / best_time(timed, repeats) / 1e9


# --------------------------------------------------------------------------------- peers
@dataclass
class PeerSettings:
    """How a peer SAC is configured and timed (the same settings as coil's runs)."""

    batch_size: int
    learning_starts: int = 1000
    warmup: int = 200  # update steps after learning_starts, not timed (JIT, allocator)
    steps: int = 1500  # timed env steps, one update each
    hidden: tuple[int, ...] = PAPER_HIDDEN
    gamma: float = 0.97
    lr: float = 3e-4
    tau: float = 0.005
    seed: int = 0

    @property
    def total(self) -> int:
        return self.learning_starts + self.warmup + self.steps


@dataclass
class PeerResult:
    """Timed window of one runner: env steps, wall and process CPU seconds."""

    name: str
    env_id: str = ""
    steps: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    note: str = ""

    @property
    def steps_per_s(self) -> float | None:
        return self.steps / self.seconds if self.seconds > 0 else None

    @property
    def cpu_per_wall(self) -> float | None:
        """Process CPU time / wall time in the window: about 1.0 for one busy thread."""
        return self.cpu_seconds / self.seconds if self.seconds > 0 else None


class Stepper:
    """A runner that can be warmed up, then advanced by ``n`` env steps at a time."""

    name: str = "runner"
    env_id: str = ""

    def warm(self) -> None:
        """Everything before the timed window (random steps, first updates, JIT)."""

    def advance(self, n: int) -> int:
        """Run about ``n`` more env steps (one update each); returns the steps taken."""
        raise NotImplementedError


def time_interleaved(
    steppers: Sequence[Stepper], steps: int, chunk: int, warm: bool = True
) -> dict[str, PeerResult]:
    """Warm every runner (unless ``warm=False``), then advance them in turns by ``chunk``
    steps until each took ``steps``, rotating the order every round: a load that changes
    while the benchmark runs (a shared machine) hits every runner alike."""
    if warm:
        for st in steppers:
            st.warm()
    results = {st.name: PeerResult(st.name, st.env_id) for st in steppers}
    order = list(steppers)
    while any(results[st.name].steps < steps for st in steppers):
        for st in order:
            r = results[st.name]
            if r.steps >= steps:
                continue
            w0, c0 = time.perf_counter(), time.process_time()
            r.steps += st.advance(min(chunk, steps - r.steps))
            r.seconds += time.perf_counter() - w0
            r.cpu_seconds += time.process_time() - c0
        order = order[1:] + order[:1]
    return results


class SB3Stepper(Stepper):
    """Stable-Baselines3 (or SBX, same API) SAC, configured like coil's; ``learn`` in chunks."""

    def __init__(self, cls: Any, name: str, env_id: str, s: PeerSettings) -> None:
        self.name, self.env_id, self.settings = name, env_id, s
        self.model = cls(
            "MlpPolicy",
            gym.make(env_id),
            learning_rate=s.lr,
            buffer_size=s.total + 10,
            learning_starts=s.learning_starts,
            batch_size=s.batch_size,
            tau=s.tau,
            gamma=s.gamma,
            train_freq=1,
            gradient_steps=1,
            ent_coef="auto",
            policy_kwargs={"net_arch": list(s.hidden)},
            seed=s.seed,
            device="cpu",
            verbose=0,
        )

    def warm(self) -> None:
        s = self.settings
        self.model.learn(total_timesteps=s.learning_starts + s.warmup, progress_bar=False)

    def advance(self, n: int) -> int:
        before = self.model.num_timesteps
        self.model.learn(total_timesteps=n, reset_num_timesteps=False, progress_bar=False)
        return self.model.num_timesteps - before


def sb3_stepper(s: PeerSettings, env_id: str = "HalfCheetah-v5") -> SB3Stepper:
    """Stable-Baselines3 SAC (torch): 3×200 ReLU actor and twin critics, one update per step."""
    from stable_baselines3 import SAC

    return SB3Stepper(SAC, "SB3 SAC", env_id, s)


def sbx_available() -> str | None:
    """None if SBX imports, else why not."""
    try:
        import sbx  # noqa: F401
    except Exception as exc:  # ImportError, or jaxlib failing to load
        return f"sbx not importable ({type(exc).__name__}: {exc}); pip install sbx-rl"
    return None


def sbx_stepper(s: PeerSettings, env_id: str = "HalfCheetah-v5") -> SB3Stepper | None:
    """SBX SAC (JAX, jitted update): same networks, Adam, one update per step; None without
    SBX (see :func:`sbx_available`)."""
    if sbx_available() is not None:
        return None
    from sbx import SAC

    return SB3Stepper(SAC, "SBX SAC", env_id, s)


def sb3_sac(s: PeerSettings, env_id: str = "HalfCheetah-v5") -> PeerResult:
    """SB3's SAC alone: warm-up, then ``s.steps`` timed steps."""
    return time_interleaved([sb3_stepper(s, env_id)], s.steps, s.steps)["SB3 SAC"]


# --------------------------------------------------------------------------------- profiling
def profile_top(fn: Callable[[], Any], top: int = 15) -> tuple[str, list[list]]:
    """Run ``fn`` under cProfile; the top entries by own time as text and as JSON-able rows."""
    prof = cProfile.Profile()
    prof.enable()
    try:
        fn()
    finally:
        prof.disable()
    return profile_rows(prof, top)


def profile_rows(prof: cProfile.Profile, top: int = 15) -> tuple[str, list[list]]:
    """A finished profile's top entries by own time, as text and as JSON-able rows."""
    stats = pstats.Stats(prof)
    rows = []
    for (path, line, func), (_, ncalls, tottime, cumtime, _) in sorted(
        stats.stats.items(), key=lambda kv: -kv[1][2]
    )[:top]:
        where = f"{os.path.basename(path)}:{line}({func})" if path != "~" else func
        rows.append([where, ncalls, round(tottime, 3), round(cumtime, 3)])
    lines = [f"  {'tottime s':>9s} {'cumtime s':>9s} {'calls':>8s}  function"]
    lines += [f"  {t:9.3f} {c:9.3f} {n:8d}  {w}" for w, n, t, c in rows]
    return "\n".join(lines), rows


def torch_op_profile(fn: Callable[[], Any], top: int = 15) -> tuple[str, list[list]]:
    """Run ``fn`` under ``torch.profiler`` (CPU); the top operators by self CPU time."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        fn()
    events = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in events) or 1.0
    rows = [
        [
            e.key,
            e.count,
            round(e.self_cpu_time_total / 1e3, 2),
            round(e.self_cpu_time_total / total, 4),
        ]
        for e in events[:top]
    ]
    lines = [f"  {'self ms':>9s} {'share':>6s} {'calls':>7s}  operator"]
    lines += [f"  {ms:9.2f} {sh:6.1%} {n:7d}  {k}" for k, n, ms, sh in rows]
    return "\n".join(lines), rows


def ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def fmt(x: float | None, spec: str = ".1f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else format(x, spec)


def load_demos(path: str | None, seed: int) -> Demonstrations:
    """The shipped cheetah2 demonstrations, or a few recorded random-policy episodes."""
    file = Path(path) if path else SHIPPED_DEMOS / "cheetah2_expert.npz"
    if file.exists():
        return Demonstrations.load(file)
    print(f"({file} missing: recording 3 random-policy episodes of coil/Cheetah2-v0 instead)")
    env = gym.make("coil/Cheetah2-v0")
    rng = np.random.default_rng(seed)
    return record(env, lambda obs: rng.uniform(-1, 1, env.action_space.shape), 3, seed=seed)
