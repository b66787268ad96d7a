"""Median best true value after 30 evaluations over 10 seeds, per optimiser and objective.

Usage: ``python benchmarks/morpho_synthetic.py [--evals 30] [--seeds 10] [--fast]``
(``--fast`` uses the reduced BO settings of the tests). Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
import torch

from coil.morpho import make_optimizer
from coil.morpho.synthetic import objective, run

OPTIMIZERS = ("bo", "random", "hillclimb", "cmaes")
OBJECTIVES = (("quadratic", 3), ("quadratic", 6), ("multimodal", 3), ("multimodal", 6))
FAST_BO = {"num_restarts": 2, "raw_samples": 64, "maxiter": 50, "fit_maxiter": 50}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--evals", type=int, default=30)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--fast", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore")

    table: dict[str, dict[str, float]] = {}
    seconds: dict[str, float] = {}
    for kind, dim in OBJECTIVES:
        for name in OPTIMIZERS:
            kw = FAST_BO if (name == "bo" and args.fast) else {}
            t0 = time.perf_counter()
            values = []
            for seed in range(args.seeds):
                obj = objective(kind, dim, seed)
                opt = make_optimizer(name, obj.space, seed=seed, **kw)
                _, best = run(opt, obj, args.evals, seed)
                values.append(obj.true(best))
            key = objective(kind, dim).name
            table.setdefault(name, {})[key] = float(np.median(values))
            seconds[f"{name}/{key}"] = round(time.perf_counter() - t0, 1)

    cols = [objective(k, d).name for k, d in OBJECTIVES]
    print(
        f"median true f(best) after {args.evals} evaluations over {args.seeds} seeds "
        f"(lower is better; minimum 0)"
    )
    print(f"{'optimiser':<10}" + "".join(f"{c:>15}" for c in cols))
    for name in OPTIMIZERS:
        print(f"{name:<10}" + "".join(f"{table[name][c]:>15.4f}" for c in cols))
    print(
        json.dumps(
            {
                "bench": "morpho_synthetic",
                "evals": args.evals,
                "seeds": args.seeds,
                "fast_bo": args.fast,
                "median_best_true": table,
                "seconds": seconds,
            }
        )
    )


if __name__ == "__main__":
    main()
