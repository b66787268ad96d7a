"""Refit BO's GP on each committed adaptive run's history: does it still ignore dimensions?

    python experiments/coadaptation/gp_check.py

With 12 bodies in 6-D the reproduction's GP put 4-5 of its 6 lengthscales at 10²-10³ of the box
(a dimension it ignores) and proposed many coordinates exactly on a bound (issue 22). This asks
the same of the study's ≈ 30 bodies per run. For each run in ``cheetah-2to3/{coil,coil-rs}`` it
fits the GP that BO fits (today's ``BayesianOptimizer.fit``: the plain GP, unchanged since the
snapshot) on the first 12 measured blocks and on all of them (lengthscales, noise), and counts
the coordinates of the bodies after the warm-up (BO's proposals, or random search's draws) that
lie on a bound of the box. Prints a Markdown table; reads only committed files, so it runs on
a fresh clone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coil.morpho.bo import BayesianOptimizer
from coil.robots import get_robot
from coil.runs.rundir import RunDir

STUDY = Path(__file__).resolve().parents[2] / "docs" / "results" / "coadaptation" / "cheetah-2to3"
WARMUP_ROWS = 4  # the default body and three random bodies before morphology_warmup_steps
IGNORED = 10.0  # a lengthscale over 10 box widths: the GP treats that parameter as irrelevant
ON_BOUND = 1e-4  # distance to a bound in box widths


def _fitted(bo: BayesianOptimizer, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """The GP's lengthscales (box widths) and its noise (a share of y's variance: the GP is
    fitted on standardised y)."""
    model = bo.fit(x, y)
    lengthscales = model.covar_module.base_kernel.lengthscale.detach().numpy().ravel()
    return lengthscales, float(model.likelihood.noise.detach())


def main() -> None:
    space = get_robot("cheetah3").space
    print("| run | measured blocks | ignored dims at 12 | ignored dims at all | fitted noise "
          "at all | coordinates on a bound after warm-up | lowest y (block) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for method in ("coil", "coil-rs"):
        for run in sorted((STUDY / method).glob("s*")):
            if not (run / "summary.json").exists():
                continue
            source = RunDir(run)
            history, _ = source.morphology_history(space.names)  # the blocks BO learnt from
            xm = np.array([x for x, _ in history])
            ym = np.array([y for _, y in history])
            bo = BayesianOptimizer(space, seed=0)
            first, _ = _fitted(bo, xm[:12], ym[:12])
            every, noise = _fitted(bo, xm, ym)
            table = source.columns("morphologies")
            xi = np.column_stack([table[f"xi_{n}"] for n in space.names])
            unit = space.to_unit(xi[WARMUP_ROWS:])
            on_bound = int(((unit < ON_BOUND) | (unit > 1 - ON_BOUND)).sum())
            best, d = int(np.argmin(ym)), space.dim
            print(f"| {method} {run.name} | {len(ym)} | {(first > IGNORED).sum()} of {d} | "
                  f"{(every > IGNORED).sum()} of {d} | {noise:.3f} | {on_bound} of {unit.size} | "
                  f"{ym[best]:.3f} ({best + 1} of {len(ym)}) |")  # fmt: skip


if __name__ == "__main__":
    main()
