"""Time the exact Wasserstein distance (cheetah-sized) beside plain POT, and BO's propose().

Cases, all on seeded synthetic marker-like features (12 columns, gait-like periodic signals):

- one episode: 1 000 imitator frames vs 10 demonstration episodes × 1 000 frames stacked;
- test set: 10 episodes stacked (10 000) vs the 10 000 demonstration frames;
- y(ξ): ``morphology_distance`` over 20 episodes, seconds per episode;
- BO: ``propose()`` with 200 points in 6-D (target ≤ 3 s).

"Plain POT" is ``ot.dist`` + ``ot.emd2`` with uniform weights, demonstrations as rows. Values must
agree to 1e-6 relative. Output ends with one JSON line. ``--quick`` shrinks the problems (smoke).

Same threads on both sides (``--threads``, default 1, stated in the output): coil builds the cost
matrix with ``scipy``'s ``cdist`` (one thread) and solves with ``ot.emd2`` (POT's network simplex,
one thread per problem), spreading a set of episodes over ``--threads`` worker threads
(``episode_distances(workers=...)``; the run loop computes each training episode's distance on one
worker thread). Plain POT's ``ot.dist`` is a BLAS matrix product, which would use every core: the
BLAS/OpenMP pools are limited to ``--threads`` for the whole benchmark (``threadpoolctl``), and
plain POT's episodes of the y(ξ) set go through a pool of ``--threads`` threads, as coil's do.
The y(ξ) comparison is on the same ``--plain-episodes`` episodes for both, alternating
(``--threads`` episodes with coil, the same with plain POT, and so on).
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import ot
import torch
from threadpoolctl import threadpool_info, threadpool_limits

from coil.metrics import episode_distances, morphology_distance, wasserstein
from coil.morpho import BayesianOptimizer
from coil.morpho.synthetic import box

N_FEATURES = 12


def gait_episodes(
    rng: np.random.Generator, n_episodes: int, frames: int, stride: float, reach: float
) -> list[np.ndarray]:
    """Knee/foot (x, z) positions of 3 markers on 2 legs: phase-shifted sinusoids plus noise."""
    eps = []
    for _ in range(n_episodes):
        phase = rng.uniform(0, 2 * np.pi) + np.linspace(0, 40 * np.pi, frames)
        cols = []
        for leg in range(2):
            for marker in range(3):
                amp = reach * (0.3 + 0.25 * marker) * (1.0 + 0.1 * leg)
                lag = phase + leg * np.pi + 0.4 * marker
                cols.append(amp * np.cos(lag * stride))
                cols.append(-0.2 * (marker + 1) + 0.5 * amp * np.sin(lag * stride))
        x = np.stack(cols, axis=1) + rng.normal(0, 0.02, (frames, N_FEATURES))
        eps.append(x)
    return eps


def plain_pot(a: np.ndarray, b: np.ndarray, metric: str) -> float:
    m = ot.dist(a, b, metric=metric)
    return float(ot.emd2(ot.unif(len(a)), ot.unif(len(b)), m, numItermax=10**10))


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="10x smaller problems")
    parser.add_argument(
        "--threads",
        "--workers",
        dest="threads",
        type=int,
        default=1,
        help="threads for coil and for plain POT alike (coil's workers; BLAS/OpenMP limit)",
    )
    parser.add_argument("--ground", default="euclidean", choices=["euclidean", "sqeuclidean"])
    parser.add_argument(
        "--plain-episodes",
        type=int,
        default=4,
        help="episodes of the y(xi) set also timed with plain POT",
    )
    args = parser.parse_args()
    threads = max(1, args.threads)
    torch.set_num_threads(threads)
    threadpool_limits(limits=threads)  # plain POT's ot.dist is a BLAS product
    pools = sorted({p["num_threads"] for p in threadpool_info()})
    warnings.filterwarnings("ignore")
    frames = 100 if args.quick else 1000
    rng = np.random.default_rng(0)
    demos = gait_episodes(rng, 10, frames, stride=1.0, reach=1.0)
    imitator = gait_episodes(rng, 20, frames, stride=1.05, reach=0.9)
    demo_stack = np.concatenate(demos)
    g = args.ground
    out: dict = {
        "bench": "wasserstein",
        "ground": g,
        "workers": threads,
        "threads": threads,
        "blas_threads": pools,
        "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "frames_per_episode": frames,
        "features": N_FEATURES,
    }

    # One episode vs all demonstration frames.
    ours, t_ours = timed(lambda: wasserstein(demo_stack, imitator[0], g))
    plain, t_plain = timed(lambda: plain_pot(demo_stack, imitator[0], g))
    print(
        f"episode  {frames}x{len(demo_stack)}: coil {t_ours:.2f}s  plain POT {t_plain:.2f}s  "
        f"value {ours:.6f} (rel diff {rel(ours, plain):.1e})"
    )
    assert rel(ours, plain) < 1e-6
    out["episode"] = {
        "coil_s": round(t_ours, 3),
        "plain_pot_s": round(t_plain, 3),
        "value": ours,
        "rel_diff": rel(ours, plain),
    }

    # y(xi): 20 episodes, parallel over episodes (threads workers); the same k episodes with
    # plain POT over a pool of as many threads, and with coil again on just those k.
    per_ep, t_y = timed(lambda: episode_distances(imitator, demos, g, workers=threads))
    y = morphology_distance(imitator[:1], demos, g)  # same code path; value check below
    assert rel(y, float(per_ep[0])) < 1e-12
    k = max(1, min(args.plain_episodes, len(imitator)))

    def plain_set(eps: list[np.ndarray]) -> list[float]:
        with ThreadPoolExecutor(threads) as pool:
            return list(pool.map(lambda e: plain_pot(demo_stack, e, g), eps))

    # alternating, `threads` episodes at a time (coil, then plain POT, on the same episodes):
    # a load that changes while the benchmark runs hits both alike
    t_coil_k = t_plain_k = 0.0
    plain_vals: list[float] = []
    for i in range(0, k, threads):
        chunk = imitator[i : min(i + threads, k)]
        _, t = timed(lambda c=chunk: episode_distances(c, demos, g, workers=threads))
        t_coil_k += t
        vals, t = timed(lambda c=chunk: plain_set(c))
        t_plain_k += t
        plain_vals += vals
    worst = max(rel(float(a), b) for a, b in zip(per_ep[:k], plain_vals, strict=True))
    assert worst < 1e-6
    print(
        f"y(xi)    20 episodes: coil {t_y:.2f}s = {t_y / 20:.2f}s/episode "
        f"({threads} thread(s)); same {k} episodes, {threads} thread(s) each: coil "
        f"{t_coil_k / k:.2f}s/episode, plain POT {t_plain_k / k:.2f}s/episode; "
        f"y = {per_ep.mean():.6f} (max rel diff {worst:.1e})"
    )
    out["y_xi"] = {
        "episodes": 20,
        "coil_s": round(t_y, 3),
        "coil_s_per_episode": round(t_y / 20, 3),
        "plain_pot_s_per_episode": round(t_plain_k / k, 3),
        "plain_episodes": k,
        "coil_s_per_episode_same_episodes": round(t_coil_k / k, 3),
        "coil_over_plain_time": round(t_coil_k / t_plain_k, 3),
        "threads": threads,
        "y": float(per_ep.mean()),
        "max_rel_diff": worst,
    }

    # Test set: 10 episodes stacked vs all demonstration frames.
    test_stack = np.concatenate(imitator[:10])
    ours, t_ours = timed(lambda: wasserstein(demo_stack, test_stack, g))
    plain, t_plain = timed(lambda: plain_pot(demo_stack, test_stack, g))
    print(
        f"test set {len(test_stack)}x{len(demo_stack)}: coil {t_ours:.2f}s  plain POT "
        f"{t_plain:.2f}s  value {ours:.6f} (rel diff {rel(ours, plain):.1e})"
    )
    assert rel(ours, plain) < 1e-6
    out["test_set"] = {
        "coil_s": round(t_ours, 3),
        "plain_pot_s": round(t_plain, 3),
        "value": ours,
        "rel_diff": rel(ours, plain),
    }

    # BO propose with 200 points in 6-D (fit + LCB multi-start), default settings.
    space = box(6)
    xs = np.array([space.sample(rng) for _ in range(200)])
    ys = [float(np.sum((space.to_unit(x) - 0.3) ** 2) + 0.01 * rng.normal()) for x in xs]
    history = list(zip(xs, ys, strict=True))
    times = []
    for seed in range(3):
        _, t = timed(lambda s=seed: BayesianOptimizer(space, seed=s).propose(history))
        times.append(t)
    print(f"BO propose, 200 points, 6-D: median {np.median(times):.2f}s over 3 (target <= 3 s)")
    out["bo_propose_200x6_s"] = round(float(np.median(times)), 3)
    print(f"threads: {threads} for coil and plain POT (BLAS/OpenMP pools limited to {pools})")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
