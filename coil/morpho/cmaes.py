"""CMA-ES (Hansen 2001) behind the ask-one/tell-one morphology interface (appendix ablation).

CMA-ES wants a whole population evaluated before it updates, but Algorithm 1 evaluates one ξ at a
time. So a population of ``popsize`` (5) is asked at once, handed out one per :meth:`propose`, and
told back once every member's ``y`` has appeared in the history. Every generation ever evaluated is
told (the paper's "whole Ξ"); history entries that CMA did not ask for (the initial default body,
warm-up morphologies) only serve to pick the starting mean.

Search runs in the unit cube with ``bounds=[0, 1]`` and ``sigma0 = 0.3``. The recommended body
is, by ``recommend``, the best observed one (``best``) or the search distribution's mean
(``mean``): with one noisy episode per body the lowest observed score is mostly luck, while the
mean averages every generation's ranking. :meth:`CMAES.spread` tells a commit rule how far the
distribution has narrowed. The sampler draws from
its own seeded Generator (never numpy's global one), so replaying the told generations rebuilds the
exact internal state: that is how :meth:`state_dict` avoids pickling the ``cma`` object.
"""

from __future__ import annotations

from typing import Any

import cma
import numpy as np

from coil.morpho.base import MorphologyOptimizer, at_least
from coil.robots.morphology import MorphologySpace

_MATCH_ATOL = 1e-8  # unit-cube distance under which a history ξ "is" an asked candidate


RECOMMEND_RULES = ("best", "mean")


class CMAES(MorphologyOptimizer):
    """CMA-ES with population buffering.

    Args:
        popsize: candidates per generation (each scored by one block).
        sigma0: initial step size in the unit cube.
        recommend: ``best`` (the best observed body) or ``mean`` (the distribution's mean, once
            a generation has been told; the best observed before).
    """

    name = "cmaes"

    def __init__(
        self,
        space: MorphologySpace,
        seed: int = 0,
        popsize: int = 5,
        sigma0: float = 0.3,
        recommend: str = "best",
    ) -> None:
        super().__init__(space, seed)
        self.popsize = at_least("popsize", popsize, 2)
        self.sigma0 = float(sigma0)
        self.recommend = check_recommend(recommend)
        self._reset()

    def _reset(self) -> None:
        self._es: cma.CMAEvolutionStrategy | None = None
        self._x0: list[float] | None = None
        self._cma_seed: int | None = None
        self._generations: list[dict[str, list]] = []  # told: {"x": [[...]], "f": [...]}
        self._asked: list[np.ndarray] = []  # current population, unit cube
        self._values: list[float | None] = []
        self._issued_at: list[int | None] = []  # history length when handed out

    # -- cma plumbing -----------------------------------------------------------------------
    def _new_es(self) -> cma.CMAEvolutionStrategy:
        assert self._x0 is not None and self._cma_seed is not None
        sampler = np.random.default_rng(self._cma_seed)
        opts = {
            "popsize": self.popsize,
            "bounds": [0.0, 1.0],
            "seed": np.nan,  # leave numpy's global RNG alone ...
            "randn": lambda *shape: sampler.standard_normal(shape),  # ... and use our own
            "verbose": -9,
            "verb_log": 0,  # no outcmaes/ files
            "verb_disp": 0,
        }
        return cma.CMAEvolutionStrategy(list(self._x0), self.sigma0, opts)

    def _ask(self) -> None:
        assert self._es is not None
        self._asked = [np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0) for c in self._es.ask()]
        self._values = [None] * len(self._asked)
        self._issued_at = [None] * len(self._asked)

    def _start(self, x: np.ndarray, y: np.ndarray) -> None:
        self._x0 = [float(v) for v in self.space.to_unit(x[int(np.argmin(y))])]
        self._cma_seed = int(self.rng.integers(2**31 - 1))
        self._es = self._new_es()
        self._ask()

    def _match(self, x: np.ndarray, y: np.ndarray) -> None:
        """Fill each handed-out candidate's value from the first later history entry with its ξ."""
        units = self.space.to_unit(x)
        for i, cand in enumerate(self._asked):
            start = self._issued_at[i]
            if start is None or self._values[i] is not None:
                continue
            for j in range(start, len(y)):
                if np.max(np.abs(units[j] - cand)) <= _MATCH_ATOL:
                    self._values[i] = float(y[j])
                    break

    def _tell_if_complete(self) -> None:
        if any(v is None for v in self._values):
            return
        assert self._es is not None
        self._es.tell(self._asked, list(self._values))
        self._generations.append(
            {"x": [c.tolist() for c in self._asked], "f": [float(v) for v in self._values]}
        )
        self._ask()

    # -- MorphologyOptimizer ----------------------------------------------------------------
    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self._es is None:
            self._start(x, y)
        self._match(x, y)
        self._tell_if_complete()
        fresh = [i for i, at in enumerate(self._issued_at) if at is None]
        # Once all are handed out but some not evaluated, the oldest pending goes out again.
        pending = [i for i, v in enumerate(self._values) if v is None]
        i = fresh[0] if fresh else pending[0]
        self._issued_at[i] = len(y)
        return self.space.from_unit(self._asked[i])

    def _best(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.recommend == "mean" and self._es is not None:
            self._match(x, y)  # a generation complete in the history is told first (the next
            self._tell_if_complete()  # proposal would tell it, the same way)
        if self.recommend == "mean" and self._generations:
            assert self._es is not None
            mean = np.asarray(self._es.result.xfavorite, dtype=np.float64)  # phenotype: in bounds
            return self.space.from_unit(np.clip(mean, 0.0, 1.0))
        return super()._best(x, y)

    def spread(self) -> float | None:
        """The distribution's largest standard deviation in the unit cube (None before the
        first generation was told)."""
        if self._es is None or not self._generations:
            return None
        return float(np.max(self._es.result.stds))

    def _extra_state(self) -> dict[str, Any]:
        return {
            "popsize": self.popsize,
            "recommend": self.recommend,
            "sigma0": self.sigma0,
            "x0": self._x0,
            "cma_seed": self._cma_seed,
            "generations": self._generations,
            "asked": [c.tolist() for c in self._asked],
            "values": list(self._values),
            "issued_at": list(self._issued_at),
        }

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.popsize = int(state["popsize"])
        self.sigma0 = float(state["sigma0"])
        self.recommend = check_recommend(state.get("recommend", "best"))
        self._reset()
        if state["x0"] is None:
            return
        self._x0 = [float(v) for v in state["x0"]]
        self._cma_seed = int(state["cma_seed"])
        self._es = self._new_es()
        # Replay: the sampler is deterministic, so ask/tell in order rebuilds the exact state.
        for gen in state["generations"]:
            self._es.ask()
            self._es.tell([np.asarray(c, dtype=np.float64) for c in gen["x"]], list(gen["f"]))
            self._generations.append({"x": [list(c) for c in gen["x"]], "f": list(gen["f"])})
        self._ask()
        stored = [np.asarray(c, dtype=np.float64) for c in state["asked"]]
        if len(stored) != len(self._asked) or not all(
            np.allclose(a, b, rtol=0, atol=1e-12) for a, b in zip(stored, self._asked, strict=True)
        ):
            raise ValueError("CMA-ES state replay did not reproduce the stored population")
        self._values = [None if v is None else float(v) for v in state["values"]]
        self._issued_at = [None if v is None else int(v) for v in state["issued_at"]]


def check_recommend(rule: str) -> str:
    """``rule`` if it is a recommendation rule of CMA-ES, else a ValueError naming them."""
    if rule not in RECOMMEND_RULES:
        raise ValueError(f"recommend is {rule!r}; expected one of {', '.join(RECOMMEND_RULES)}")
    return rule
