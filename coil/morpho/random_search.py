"""Model-free baselines: random search (the paper's) and hill climbing (the authors' code's)."""

from __future__ import annotations

import numpy as np

from coil.morpho.base import MorphologyOptimizer
from coil.robots.morphology import MorphologySpace


class RandomSearch(MorphologyOptimizer):
    """Random search as the paper describes it (Bergstra & Bengio 2012).

    Each proposal is drawn uniformly from the bounds, independent of the history; the best observed
    morphology is kept as the estimate. The first proposal is the default body (see ``base``).

    With probes, the candidates are uniform draws (the base rule) and the proposal is the
    best-probing body of the latest round: random screening, the one use of a probe that needs
    no model. The estimate stays the best observed block.
    """

    name = "random"

    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.space.sample(self.rng)

    def _propose_with_probes(self, x: np.ndarray, y: np.ndarray, probe: np.ndarray) -> np.ndarray:
        last_block = int(np.flatnonzero(~probe)[-1])
        latest = np.arange(last_block + 1, len(y))  # the round after the newest block
        if len(latest) == 0:
            return self._propose(x[~probe], y[~probe])
        return x[latest[int(np.argmin(y[latest]))]]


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
