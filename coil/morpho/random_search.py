"""Model-free baselines: random search (the paper's) and hill climbing (the authors' code's)."""

from __future__ import annotations

import numpy as np

from coil.morpho.base import MorphologyOptimizer
from coil.robots.morphology import MorphologySpace


class RandomSearch(MorphologyOptimizer):
    """Random search as the paper describes it (Bergstra & Bengio 2012).

    Each proposal is drawn uniformly from the bounds, independent of the history; the best observed
    morphology is kept as the estimate. The first proposal is the default body (see ``base``).
    """

    name = "random"

    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.space.sample(self.rng)


class HillClimb(MorphologyOptimizer):
    """What the authors' code called random search: perturb the best so far.

    Proposal = best observed ξ + Gaussian noise with standard deviation ``step`` times each
    parameter's range, clipped to the bounds. Greedy, so it exploits far more than
    :class:`RandomSearch` and can stall in a local minimum.
    """

    name = "hillclimb"

    def __init__(self, space: MorphologySpace, seed: int = 0, step: float = 0.1) -> None:
        super().__init__(space, seed)
        if not step > 0:
            raise ValueError(f"step must be > 0, got {step}")
        self.step = float(step)

    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        lo, hi = self.space.bounds
        centre = x[int(np.argmin(y))]
        return np.clip(centre + self.rng.normal(0.0, self.step, self.space.dim) * (hi - lo), lo, hi)
