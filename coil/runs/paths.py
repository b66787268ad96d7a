"""How a run records a file's path so that a committed run finds it on any clone or install."""

from __future__ import annotations

import os
from pathlib import Path

from coil.tasks import SHIPPED_DEMOS

#: How a manifest names a shipped demonstrations file: relative to the package's data folder
#: (``package:demos/cmu_jog.npz``), so a committed run finds it on any clone or install.
PACKAGE_PREFIX = "package:"
PACKAGE_DATA = SHIPPED_DEMOS.parent


def portable_path(path: str | os.PathLike, run_dir: str | os.PathLike | None = None) -> str:
    """``path`` as a manifest stores it: ``package:…`` inside coil's data folder, else relative
    to ``run_dir`` (absolute where there is no relative path, another drive on Windows)."""
    absolute = Path(os.path.abspath(path))
    data = PACKAGE_DATA.resolve()
    if absolute.resolve().is_relative_to(data):
        return PACKAGE_PREFIX + absolute.resolve().relative_to(data).as_posix()
    if run_dir is None:
        return str(absolute)
    try:
        return Path(os.path.relpath(absolute, os.path.abspath(run_dir))).as_posix()
    except ValueError:
        return str(absolute)
