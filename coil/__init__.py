"""coil — co-imitation: learning a robot's body and behaviour together from demonstrations.

Importing coil registers its Gymnasium environments (``gymnasium.make("coil/Cheetah3-v0")``
works after ``import coil``; see :mod:`coil.envs.registration`). The names most programs need
are here, imported on first use so that ``import coil`` stays light (no torch, no BoTorch):
:class:`RunConfig`, :func:`demo_config`, :class:`CoImitation`, :class:`Callback`,
:class:`RunDir`, :class:`Demonstrations`, :func:`make`, :class:`MorphologyObservation` and
:func:`versions`. The README's "Python API" section has a complete example.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os as _os
import sys
from typing import Any

__version__ = "0.1.0"

# Headless rendering by default: EGL unless the user chose a backend or has a display.
if "DISPLAY" not in _os.environ:
    _os.environ.setdefault("MUJOCO_GL", "egl")

import coil.envs as _envs  # noqa: E402, F401  (after MUJOCO_GL: MuJoCo; importing it registers)

# public name -> module it lives in (imported by __getattr__ on first use)
_EXPORTS = {
    "RunConfig": "coil.experiment.config",
    "demo_config": "coil.experiment.presets",
    "CoImitation": "coil.experiment.coimitation",
    "Callback": "coil.experiment.callbacks",
    "RunDir": "coil.experiment.rundir",
    "Demonstrations": "coil.demos",
    "make": "coil.envs",
    "MorphologyObservation": "coil.envs",
}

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


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562)."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'coil' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [*_EXPORTS, "__version__", "versions"]
