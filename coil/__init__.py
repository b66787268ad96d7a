"""coil — co-imitation: learning a robot's body and behaviour together from demonstrations.

Importing coil registers its Gymnasium environments (``gymnasium.make("coil/Cheetah3-v0")``
works after ``import coil``; see :mod:`coil.envs.registration`). The names most programs need
are here, imported on first use so that ``import coil`` stays light (no torch, no BoTorch):
:class:`RunConfig`, :func:`demo_config`, :class:`CoImitation`, :class:`Callback`,
:class:`RunDir`, :class:`Demonstrations`, :func:`make`, :class:`MorphologyObservation` and
:func:`versions`. The documentation's getting-started page (``docs/getting-started.md``) has a
complete example.
"""

from __future__ import annotations

import importlib
import os as _os
from typing import Any

# Headless rendering by default: EGL unless the user chose a backend or has a display.
if "DISPLAY" not in _os.environ:
    _os.environ.setdefault("MUJOCO_GL", "egl")

import coil.envs as _envs  # noqa: E402, F401  (after MUJOCO_GL: MuJoCo; importing it registers)
from coil.version import __version__, versions  # noqa: E402

# public name -> module it lives in (imported by __getattr__ on first use)
_EXPORTS = {
    "RunConfig": "coil.config",
    "demo_config": "coil.config.presets",
    "CoImitation": "coil.train.loop",
    "Callback": "coil.train.callbacks",
    "RunDir": "coil.runs.rundir",
    "Demonstrations": "coil.demos",
    "make": "coil.envs",
    "MorphologyObservation": "coil.envs",
}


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
