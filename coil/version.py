"""The version of coil and of the libraries its numbers depend on (a run's ``summary.json``)."""

from __future__ import annotations

import importlib.metadata
import sys

__version__ = "0.1.0"

# module -> distribution of the libraries a run's numbers depend on (summary.json "versions")
_VERSIONED = {
    "torch": "torch",
    "mujoco": "mujoco",
    "gymnasium": "gymnasium",
    "numpy": "numpy",
    "ot": "POT",
    "botorch": "botorch",
}


def versions() -> dict[str, str | None]:
    """The versions of coil and of the libraries its results depend on (torch, mujoco,
    gymnasium, numpy, POT as ``ot``, BoTorch), so a run's ``summary.json`` says what made it.

    A module already imported reports its own ``__version__`` (what actually ran, even if
    another copy is installed); otherwise the installed distribution's version is read without
    importing it; ``None`` when neither is there.
    """
    found: dict[str, str | None] = {"coil": __version__}
    for module, dist in _VERSIONED.items():
        version = getattr(sys.modules.get(module), "__version__", None)
        if version is None:
            try:
                version = importlib.metadata.version(dist)
            except importlib.metadata.PackageNotFoundError:
                version = None
        found[module] = None if version is None else str(version)
    return found
