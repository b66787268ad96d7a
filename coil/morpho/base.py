"""The one interface every morphology optimiser (Morpho-Opt of Algorithm 1) implements.

The experiment loop owns the data: after each batch of ``N_ξ`` episodes it appends ``(ξ, y)`` to a
history and asks the optimiser for the next ξ. Optimisers therefore take the full history on every
call rather than being told results one by one, which keeps them easy to checkpoint and lets BO
re-fit on the most recent window. Lower ``y`` is better (it is a distance).

Initial design: with an empty history *every* optimiser proposes the robot's default morphology,
the ξ₀ of Algorithm 1 (random search included, so all methods start from the same body).

Probe observations: the loop may score candidate bodies with deterministic episodes of
the current policy between blocks. It asks :meth:`MorphologyOptimizer.probe_candidates` which
bodies, and hands the results back inside the history as ``(ξ, y, "probe")`` triples beside the
blocks' ``(ξ, y)`` pairs. A probe's y is another quantity than a block's (one deterministic
episode of a policy that did not train on that body, against a block of stochastic, learning
episodes), so an optimiser sees the kind and decides: by default it gets the blocks alone and
behaves as without probes; BO models probes with an input flag; random search trains on the
best-probing of its uniform candidates.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from coil.registry import Registry
from coil.robots.morphology import MorphologySpace

#: The kind of a history entry: a training block's y(ξ) (a pair, or a triple ending in
#: ``BLOCK``) or a probe's (a triple ending in ``PROBE``).
BLOCK, PROBE = "block", "probe"
HistoryEntry = (
    tuple[Sequence[float] | np.ndarray, float] | tuple[Sequence[float] | np.ndarray, float, str]
)
History = Sequence[HistoryEntry]


@dataclass(frozen=True)
class OptimizerContext:
    """What the loop knows that an optimiser may use when it proposes or recommends a body.

    ``env_steps``: environment steps so far (schedules, e.g. the Q-function baseline's ε);
    ``initial_states``: recent reset observations ``(S, o)``; ``q_function(obs, xi) -> values``:
    the policy's critic at its own action; ``device``: where that critic lives.
    Most optimisers read none of it.
    """

    env_steps: int = 0
    initial_states: np.ndarray | None = None
    q_function: Callable | None = None
    device: str = "cpu"


def validate_history(space: MorphologySpace, history: History) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(X, y)`` arrays of shape ``(n, d)`` and ``(n,)`` of every entry, whatever its
    kind, or raise naming the bad entry."""
    x, y, _ = validate_observations(space, history)
    return x, y


def validate_observations(
    space: MorphologySpace, history: History
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(X, y, probe)``: as :func:`validate_history`, and ``probe[i]`` true where entry ``i``
    is a probe observation ``(ξ, y, "probe")``."""
    xs, ys, probe = [], [], []
    for i, entry in enumerate(history):
        try:
            xi, y, *kind = entry
        except (TypeError, ValueError) as err:
            raise ValueError(f"history entry {i} is not an (xi, y) pair: {entry!r}") from err
        if len(kind) > 1 or (kind and not isinstance(kind[0], str)):
            raise ValueError(
                f"history entry {i} is not an (xi, y) pair or an (xi, y, kind) triple: {entry!r}"
            )
        if kind and kind[0] not in (BLOCK, PROBE):
            raise ValueError(f"history entry {i}: kind {kind[0]!r} is not {BLOCK!r} or {PROBE!r}")
        probe.append(bool(kind) and kind[0] == PROBE)
        xs.append(space.validate(xi, what=f"history entry {i}"))
        try:
            y = float(y)
        except (TypeError, ValueError) as err:
            raise ValueError(f"history entry {i}: y = {y!r} is not a number") from err
        if not math.isfinite(y):
            raise ValueError(f"history entry {i}: y = {y} is not finite")
        ys.append(y)
    x = np.stack(xs) if xs else np.zeros((0, space.dim))
    return x, np.asarray(ys, dtype=np.float64), np.asarray(probe, dtype=bool)


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """JSON-able snapshot of a numpy Generator (ints only; Python's json keeps big ints exact)."""
    return rng.bit_generator.state


def restore_rng(state: dict[str, Any]) -> np.random.Generator:
    name = state["bit_generator"]
    bit_gen = getattr(np.random, name)()
    bit_gen.state = state
    return np.random.Generator(bit_gen)


def at_least(name: str, value: int, low: int) -> int:
    """``int(value)`` for a setting that must be ``>= low``, else a ValueError naming it."""
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")
    return int(value)


#: Every optimiser class by its ``name``: a subclass that sets ``name`` registers itself (see
#: :mod:`coil.registry`), and :mod:`coil.morpho` imports each of its modules, so a new optimiser
#: is one new file there.
OPTIMIZERS: Registry[type[MorphologyOptimizer]] = Registry("morphology optimiser")


class MorphologyOptimizer(ABC):
    """Propose morphologies ξ inside ``space`` that minimise a noisy, drifting distance ``y(ξ)``.

    Subclasses implement :meth:`_propose` and :meth:`_best` on validated arrays; the public
    methods validate the history and guarantee the returned ξ is inside the bounds.
    """

    name: ClassVar[str] = "base"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            OPTIMIZERS.register(cls)

    def __init__(self, space: MorphologySpace, seed: int = 0) -> None:
        self.space = space
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.env_steps = 0

    # -- public API -------------------------------------------------------------------------
    def propose(self, history: History, ctx: OptimizerContext | None = None) -> np.ndarray:
        """The next morphology to evaluate (the default body while no block is in ``history``)."""
        self._use_context(ctx)
        x, y, probe = validate_observations(self.space, history)
        if probe.all():  # no block yet (probes alone do not replace the initial design)
            return self._inside(self.space.default)
        xi = self._propose(x, y) if not probe.any() else self._propose_with_probes(x, y, probe)
        return self._inside(xi)

    def best(self, history: History, ctx: OptimizerContext | None = None) -> np.ndarray:
        """Current best estimate of the minimiser (for evaluation episodes)."""
        self._use_context(ctx)
        x, y, probe = validate_observations(self.space, history)
        if probe.all():
            return self._inside(self.space.default)
        xi = self._best(x, y) if not probe.any() else self._best_with_probes(x, y, probe)
        return self._inside(xi)

    def probe_candidates(
        self, history: History, q: int, ctx: OptimizerContext | None = None, seed: int = 0
    ) -> np.ndarray:
        """``q`` bodies ``(q, d)`` worth a probe episode before the next proposal.

        Draws come from a generator seeded by ``seed`` (the loop's, per round), never from the
        optimiser's own, so probing leaves its proposal sequence and its checkpoint state alone.
        """
        q = at_least("q", q, 1)
        self._use_context(ctx)
        x, y, probe = validate_observations(self.space, history)
        cands = self._probe_candidates(x, y, probe, q, np.random.default_rng(seed))
        return np.stack([self._inside(np.asarray(c, dtype=np.float64)) for c in cands])

    def spread(self) -> float | None:
        """How wide the search distribution still is (its largest standard deviation in the
        unit box), for a commit rule; None for optimisers without one (the default)."""
        return None

    def set_env_steps(self, steps: int) -> None:
        """Tell the optimiser how many environment steps have run (schedules use it).

        Every optimiser accepts it so the loop can call it uniformly; only the Q-function
        baseline's ε-schedule reads it.
        """
        self.env_steps = at_least("env steps", steps, 0)

    def _use_context(self, ctx: OptimizerContext | None) -> None:
        """Take what this optimiser needs from the loop's context (the base: the step count)."""
        if ctx is not None:
            self.set_env_steps(ctx.env_steps)

    def state_dict(self) -> dict[str, Any]:
        """JSON-able state (plus numpy arrays where noted) so a resumed run proposes the same ξ."""
        return {
            "name": self.name,
            "seed": self.seed,
            "rng": rng_state(self.rng),
            "env_steps": self.env_steps,
            **self._extra_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name:
            raise ValueError(f"state is for optimiser {state.get('name')!r}, not {self.name!r}")
        self.seed = int(state["seed"])
        self.rng = restore_rng(state["rng"])
        self.env_steps = int(state["env_steps"])
        self._load_extra_state(state)

    # -- for subclasses ---------------------------------------------------------------------
    @abstractmethod
    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Next ξ from a non-empty validated history ``x (n, d)``, ``y (n,)``."""

    def _best(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Default: the best observed morphology."""
        return x[int(np.argmin(y))]

    def _propose_with_probes(self, x: np.ndarray, y: np.ndarray, probe: np.ndarray) -> np.ndarray:
        """Next ξ from a history with probe observations (``probe`` marks them; at least one
        block). Default: the blocks alone, so an optimiser that does not model probes proposes
        exactly as without them."""
        return self._propose(x[~probe], y[~probe])

    def _best_with_probes(self, x: np.ndarray, y: np.ndarray, probe: np.ndarray) -> np.ndarray:
        """Best ξ from a history with probe observations. Default: from the blocks alone."""
        return self._best(x[~probe], y[~probe])

    def _probe_candidates(
        self, x: np.ndarray, y: np.ndarray, probe: np.ndarray, q: int, rng: np.random.Generator
    ) -> np.ndarray:
        """``q`` candidates for probing. Default: uniform draws from the box (any optimiser can
        probe; one that has a model of y(ξ) should name the bodies it is considering)."""
        return np.stack([self.space.sample(rng) for _ in range(q)])

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        return None

    def _inside(self, xi: np.ndarray) -> np.ndarray:
        # Clip away round-off from unit-cube maps, then insist: a proposal outside is a bug.
        return self.space.validate(self.space.clip(xi), what=f"{self.name} proposal")
