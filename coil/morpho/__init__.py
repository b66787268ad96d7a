"""Morphology optimisers (Morpho-Opt): one interface, ``propose(history) -> ξ``.

``make_optimizer(name, space, **kw)`` builds one by name: ``bo`` (the paper's method), ``random``,
``hillclimb``, ``cmaes``, ``qfunction`` and ``fixed``.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

from coil.morpho.base import (
    OPTIMIZERS,
    History,
    MorphologyOptimizer,
    OptimizerContext,
    validate_history,
)
from coil.morpho.bo import BayesianOptimizer
from coil.morpho.cmaes import CMAES
from coil.morpho.fixed import FixedMorphology
from coil.morpho.pso import PSOResult, pso
from coil.morpho.qfunction import QFunctionOptimizer
from coil.morpho.random_search import HillClimb, RandomSearch
from coil.robots.morphology import MorphologySpace

# Every module of this package, so an optimiser in a new file registers without an edit here.
for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")


def make_optimizer(name: str, space: MorphologySpace, **kwargs: Any) -> MorphologyOptimizer:
    """Build the optimiser registered as ``name``; keyword arguments go to its constructor."""
    try:
        cls = OPTIMIZERS[name]
    except KeyError:
        raise ValueError(
            f"unknown morphology optimiser {name!r}; valid names: {', '.join(sorted(OPTIMIZERS))}"
        ) from None
    return cls(space, **kwargs)


__all__ = [
    "CMAES",
    "OPTIMIZERS",
    "BayesianOptimizer",
    "FixedMorphology",
    "HillClimb",
    "History",
    "MorphologyOptimizer",
    "OptimizerContext",
    "PSOResult",
    "QFunctionOptimizer",
    "RandomSearch",
    "make_optimizer",
    "pso",
    "validate_history",
]
