"""No adaptation: the paper's plain SAIL/GAIL baselines keep the default body throughout."""

from __future__ import annotations

import numpy as np

from coil.morpho.base import MorphologyOptimizer


class FixedMorphology(MorphologyOptimizer):
    """Always the default morphology, for proposals and for the best estimate alike."""

    name = "fixed"

    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.space.default

    def _best(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.space.default
