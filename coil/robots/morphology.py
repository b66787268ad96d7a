"""Morphologies: named, bounded parameter vectors.

Every robot, optimiser and run talks about a body through a :class:`MorphologySpace`, so that a
parameter always travels with its name, unit and bounds and a bad value is caught where it enters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MorphologySpace:
    """The box of admissible morphologies ξ of one robot.

    Attributes:
        names: parameter names, e.g. ``("bthigh", "bshin", ...)``.
        defaults: the reference body (Gymnasium's model for the built-in robots).
        lower, upper: inclusive bounds per parameter.
        units: unit of each parameter (``"m"`` for lengths, ``"x"`` for scale factors).
        descriptions: what each parameter is, in words (``"back thigh half-length"``), so a
            figure or table can say it without the code name; empty: none given.
    """

    names: tuple[str, ...]
    defaults: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    units: tuple[str, ...]
    descriptions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.names)
        for field in ("defaults", "lower", "upper", "units"):
            if len(getattr(self, field)) != n:
                raise ValueError(
                    f"MorphologySpace.{field} has {len(getattr(self, field))} "
                    f"entries, expected {n} (one per name)"
                )
        if self.descriptions and len(self.descriptions) != n:
            raise ValueError(
                f"MorphologySpace.descriptions has {len(self.descriptions)} entries, expected "
                f"{n} (one per name) or none"
            )
        if len(set(self.names)) != n:
            raise ValueError(f"MorphologySpace names must be unique, got {self.names}")
        for name, lo, hi, d in zip(self.names, self.lower, self.upper, self.defaults, strict=True):
            if not lo <= d <= hi:
                raise ValueError(f"default of {name!r} ({d}) is outside its bounds [{lo}, {hi}]")

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def default(self) -> np.ndarray:
        return np.array(self.defaults, dtype=np.float64)

    @property
    def bounds(self) -> np.ndarray:
        """Array of shape ``(2, dim)``: row 0 the lower, row 1 the upper bounds."""
        return np.array([self.lower, self.upper], dtype=np.float64)

    def validate(self, xi: Sequence[float] | np.ndarray, what: str = "morphology") -> np.ndarray:
        """Return ``xi`` as a float array, or raise ``ValueError`` naming the bad parameter."""
        arr = np.asarray(xi, dtype=np.float64)
        if arr.ndim != 1 or arr.shape[0] != self.dim:
            raise ValueError(
                f"{what} has shape {arr.shape}, expected ({self.dim},) for parameters {self.names}"
            )
        for name, value, lo, hi in zip(self.names, arr, self.lower, self.upper, strict=True):
            if not np.isfinite(value):
                raise ValueError(
                    f"{what}: parameter {name!r} is {value}, expected a finite number "
                    f"in [{lo}, {hi}]"
                )
            if not lo <= value <= hi:
                raise ValueError(
                    f"{what}: parameter {name!r} = {value} is outside its bounds [{lo}, {hi}]"
                )
        return arr

    def parse(self, text: str, what: str = "morphology") -> np.ndarray:
        """A body from ``"NAME=VALUE,NAME=VALUE"`` (the parameters not named keep their
        default), validated; an unknown name or a bad value raises ``ValueError`` naming it."""
        xi = dict(zip(self.names, self.defaults, strict=True))
        for part in (p.strip() for p in str(text).split(",")):
            if not part:
                continue
            name, sep, value = (s.strip() for s in part.partition("="))
            if not sep or name not in xi:
                raise ValueError(
                    f"{what}: {part!r} is not NAME=VALUE with NAME one of {', '.join(self.names)}"
                )
            try:
                xi[name] = float(value)
            except ValueError:
                raise ValueError(f"{what}: {name}={value!r} is not a number") from None
        return self.validate([xi[n] for n in self.names], what)

    def format(self, xi: np.ndarray) -> str:
        """``xi`` as :meth:`parse` reads it (every parameter, full precision)."""
        return ",".join(f"{n}={float(v)!r}" for n, v in zip(self.names, xi, strict=True))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A morphology drawn uniformly from the box."""
        return rng.uniform(self.lower, self.upper)

    def clip(self, xi: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(xi, dtype=np.float64), self.lower, self.upper)

    def to_unit(self, xi: np.ndarray) -> np.ndarray:
        """Map to the unit cube (optimisers work there)."""
        lo, hi = self.bounds
        return (np.asarray(xi) - lo) / (hi - lo)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds
        return lo + np.asarray(u) * (hi - lo)

    def describe(self, xi: np.ndarray | None = None) -> str:
        """A one-line human-readable rendering, e.g. ``bthigh=0.145m shin=0.150m``."""
        xi = self.default if xi is None else np.asarray(xi)
        return " ".join(
            f"{n}={v:.3g}{u}" for n, v, u in zip(self.names, xi, self.units, strict=True)
        )

    def to_json(self) -> dict:
        return {
            "names": list(self.names),
            "defaults": list(self.defaults),
            "lower": list(self.lower),
            "upper": list(self.upper),
            "units": list(self.units),
        }
