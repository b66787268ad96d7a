"""Morphology optimisers (Morpho-Opt): one interface, ``propose(history) -> ξ``.

``make_optimizer(name, space, **kw)`` builds one by name: ``bo`` (the paper's method), ``random``,
``hillclimb``, ``cmaes``, ``qfunction`` and ``fixed``.
"""

from __future__ import annotations

from typing import Any

from coil.morpho.base import History, MorphologyOptimizer, validate_history
from coil.morpho.bo import BayesianOptimizer
from coil.morpho.cmaes import CMAES
from coil.morpho.fixed import FixedMorphology
from coil.morpho.pso import PSOResult, pso
from coil.morpho.qfunction import QFunctionOptimizer
from coil.morpho.random_search import HillClimb, RandomSearch
from coil.robots.morphology import MorphologySpace

OPTIMIZERS: dict[str, type[MorphologyOptimizer]] = {
    cls.name: cls
    for cls in (
        BayesianOptimizer,
        RandomSearch,
        HillClimb,
        CMAES,
        QFunctionOptimizer,
        FixedMorphology,
    )
}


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
    "PSOResult",
    "QFunctionOptimizer",
    "RandomSearch",
    "make_optimizer",
    "pso",
    "validate_history",
]
