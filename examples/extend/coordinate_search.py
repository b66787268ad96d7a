"""A morphology optimiser in one file: coordinate search around the best body so far.

Each proposal moves one parameter of the best body observed so far, cycling through the
parameters, up in one cycle and down in the next, the move halving every two cycles. Put this
file in ``coil/morpho/`` (every module there is imported; a subclass that sets ``name``
registers itself) or import it before building a run; ``sail+coordinate`` then pairs it with
SAIL.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coil.morpho.base import MorphologyOptimizer
from coil.robots.morphology import MorphologySpace


class CoordinateSearch(MorphologyOptimizer):
    """``step``: the first move, as a fraction of each parameter's range."""

    name = "coordinate"

    def __init__(self, space: MorphologySpace, seed: int = 0, step: float = 0.25) -> None:
        super().__init__(space, seed)
        self.step = float(step)

    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        lo, hi = self.space.bounds
        cycle, axis = divmod(len(y) - 1, self.space.dim)  # the default body was proposal 0
        move = (1.0 if cycle % 2 == 0 else -1.0) * self.step * 0.5 ** (cycle // 2)
        xi = x[int(np.argmin(y))].copy()
        xi[axis] += move * (hi[axis] - lo[axis])
        return np.clip(xi, lo, hi)

    def _extra_state(self) -> dict[str, Any]:
        return {"step": self.step}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.step = float(state["step"])
