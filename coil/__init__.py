"""coil — co-imitation: learning a robot's body and behaviour together from demonstrations.

Importing coil registers nothing: build environments with :func:`coil.envs.make` (or call
:func:`coil.envs.register_envs` before ``gymnasium.make("coil/...")``).
"""

import os as _os

__version__ = "0.1.0"

# Headless rendering by default: EGL unless the user chose a backend or has a display.
if "DISPLAY" not in _os.environ:
    _os.environ.setdefault("MUJOCO_GL", "egl")
