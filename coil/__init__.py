"""coil — co-imitation: learning a robot's body and behaviour together from demonstrations."""

import os as _os

__version__ = "0.1.0"

# Headless rendering by default: EGL unless the user chose a backend or has a display.
if "DISPLAY" not in _os.environ:
    _os.environ.setdefault("MUJOCO_GL", "egl")

from coil.envs.registration import register_envs as _register_envs  # noqa: E402

_register_envs()
