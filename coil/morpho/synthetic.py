"""Seeded synthetic objectives for checking optimisers where the true minimiser is known.

Each lives on a :class:`MorphologySpace` with uneven, cheetah-like bounds, so an optimiser that
forgets to rescale to the unit cube is caught. ``true(xi)`` is noise-free; ``noisy(xi, rng)`` adds
Gaussian observation noise, standing in for the episode-to-episode spread of y(ξ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coil.robots.morphology import MorphologySpace


def box(dim: int, seed: int = 0) -> MorphologySpace:
    """A ``dim``-D space with lengths like the cheetah's: [1e-6, 2 × default]."""
    defaults = np.random.default_rng(1000 + seed).uniform(0.07, 0.15, dim)
    return MorphologySpace(
        names=tuple(f"len{i}" for i in range(dim)),
        defaults=tuple(float(v) for v in defaults),
        lower=(1e-6,) * dim,
        upper=tuple(float(2 * v) for v in defaults),
        units=("m",) * dim,
    )


@dataclass(frozen=True)
class Objective:
    """``kind`` is ``"quadratic"`` (shifted, anisotropic bowl) or ``"multimodal"`` (Rastrigin)."""

    name: str
    space: MorphologySpace
    kind: str
    optimum_unit: np.ndarray
    noise: float

    @property
    def minimiser(self) -> np.ndarray:
        return self.space.from_unit(self.optimum_unit)

    def true(self, xi: np.ndarray) -> float:
        u = self.space.to_unit(np.asarray(xi, dtype=np.float64)) - self.optimum_unit
        if self.kind == "quadratic":
            w = np.linspace(1.0, 3.0, len(u))
            return float(np.sum(w * u**2))
        # Rastrigin with ~3 basins per axis across the box, scaled so the global bowl still
        # dominates: f = Σ z² + A(1 − cos 2πz), z = 3u, minimum 0 at the optimum.
        z = 3.0 * u
        return float(np.sum(z**2 + 2.0 * (1 - np.cos(2 * np.pi * z))) / len(u))

    def noisy(self, xi: np.ndarray, rng: np.random.Generator) -> float:
        return self.true(xi) + self.noise * float(rng.normal())


def objective(kind: str, dim: int, seed: int = 0) -> Objective:
    """Objective ``kind`` in ``dim`` dimensions, optimum placed off-centre by ``seed``."""
    if kind not in ("quadratic", "multimodal"):
        raise ValueError(f"kind must be 'quadratic' or 'multimodal', got {kind!r}")
    rng = np.random.default_rng(seed)
    optimum = rng.uniform(0.15, 0.85, dim)
    noise = 0.01 if kind == "quadratic" else 0.05
    short = "quad" if kind == "quadratic" else "multimodal"
    return Objective(f"{short}-{dim}d", box(dim, seed), kind, optimum, noise)


def run(optimizer, obj: Objective, n_evals: int, seed: int) -> tuple[list, np.ndarray]:
    """Evaluate ``n_evals`` proposals with noisy observations; return (history, best ξ)."""
    rng = np.random.default_rng(10_000 + seed)
    history: list[tuple[np.ndarray, float]] = []
    for _ in range(n_evals):
        xi = optimizer.propose(history)
        history.append((xi, obj.noisy(xi, rng)))
    return history, optimizer.best(history)
