"""The study trainers' guard: train only on the frozen snapshot their runs are compared on.

``PYTHONPATH=/work/snap-...`` selects the snapshot, but an editable install in setuptools'
default mode puts an import hook ahead of ``PYTHONPATH``, and then the trainer would silently
train today's package instead (a fresh machine on 2026-12-24 did). Each trainer calls
:func:`require_snapshot` before it imports ``coil``'s training code.
"""

from __future__ import annotations

import subprocess
from pathlib import Path


def require_snapshot(commit: str) -> None:
    """Exit, saying what to do, unless ``coil`` is imported from a checkout at ``commit``."""
    import coil

    root = Path(coil.__file__).resolve().parents[1]
    head = subprocess.run(
        ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    if not head.startswith(commit):
        raise SystemExit(
            f"coil is imported from {root} (commit {head[:7] or 'unknown'}), not from the snapshot"
            f" {commit}: check it out as a worktree (git worktree add --detach DIR {commit}), put"
            " DIR on PYTHONPATH, and if coil is installed editable, reinstall it with"
            " `pip install -e . --config-settings editable_mode=compat` (the default mode's import"
            " hook takes precedence over PYTHONPATH)"
        )
