"""Who a run is: an id made with the run, kept where the run's parts are, so parts of two runs
are never mixed.

``config.json`` holds, beside the settings, ``"run": {"id": ..., "demonstrations": {"path":
..., "sha256": ...}}`` (``demonstrations`` is null for demonstrations built in memory, the task's
mocap preset). The run manifest records the same id, and every checkpoint's manifest records the
id and the digest of the settings it was written under (:func:`settings_digest`). A resume
refuses a checkpoint of another run, or of other settings, by name; and the demonstrations file
named in ``config.json`` is what a resume trains on even where the manifest is gone
(``--unverified``): without a file of that content it refuses and asks for ``--demos``, never
falling back to other data.

A run from an older coil has no ``"run"`` key: nothing is compared for it.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path
from typing import Any

from coil.errors import IntegrityError
from coil.io import read_json_object, sha256_bytes
from coil.runs.paths import portable_path

#: The key of ``config.json`` holding the run's identity (not a setting: RunConfig skips it).
RUN_KEY = "run"
#: Settings a resume may change (``--steps``, ``--device``): outside the digest.
_RESUMABLE = (("schedule", "total_steps"), ("device",))


def new_identity(demos: Any, run_dir: str | os.PathLike) -> dict[str, Any]:
    """A fresh run's identity: a new id and the demonstrations file it trains on (portable
    path and sha256; None for demonstrations built in memory)."""
    source = getattr(demos, "source", None) or {}
    named = None
    if source.get("path"):
        named = {"path": portable_path(source["path"], run_dir), "sha256": source["sha256"]}
    return {"id": uuid.uuid4().hex, "demonstrations": named}


def config_bytes(settings: dict[str, Any], identity: dict[str, Any]) -> bytes:
    """``config.json``'s bytes: the settings (as ``RunConfig.save`` writes them) and the run's
    identity under :data:`RUN_KEY`."""
    return json.dumps({**settings, RUN_KEY: identity}, indent=2).encode()


def settings_digest(data: dict[str, Any]) -> str:
    """The sha256 of a ``config.json``'s settings, less the identity and what a resume may
    change: a checkpoint records it, and a resume under other settings is refused."""
    settings = json.loads(json.dumps({k: v for k, v in data.items() if k != RUN_KEY}))
    for path in _RESUMABLE:
        section = settings
        for key in path[:-1]:
            section = section.get(key, {}) if isinstance(section, dict) else {}
        if isinstance(section, dict):
            section.pop(path[-1], None)
    return sha256_bytes(json.dumps(settings, sort_keys=True).encode())


def read_identity(run_dir: str | os.PathLike) -> tuple[dict[str, Any] | None, str | None]:
    """The identity in ``run_dir/config.json`` (None for a run from an older coil, or without
    config.json) and its :func:`settings_digest`."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        return None, None
    data = read_json_object(path, "run config")
    identity = data.get(RUN_KEY)
    if not isinstance(identity, dict) or not isinstance(identity.get("id"), str):
        return None, settings_digest(data)
    return identity, settings_digest(data)


def checkpoint_record(identity: dict[str, Any] | None, digest: str | None) -> dict[str, Any]:
    """What a checkpoint's manifest records of the run that wrote it."""
    return {"id": (identity or {}).get("id"), "settings_sha256": digest}


def check_checkpoint(
    source: Path,
    recorded: dict[str, Any] | None,
    identity: dict[str, Any] | None,
    digest: str | None,
) -> None:
    """Refuse checkpoint ``source`` if it is not the run's own (``recorded``: what its manifest
    says of its writer; ``identity``, ``digest``: :func:`read_identity` of the run)."""
    if identity is None:
        return  # a run from an older coil: nothing to compare with
    run_dir = source.parent
    theirs = (recorded or {}).get("id")
    if theirs != identity["id"]:
        whose = f"run {theirs}" if theirs else "a run with no id (another coil's, or another run's)"
        raise IntegrityError(
            f"{source} is not this run's checkpoint: it belongs to {whose}, while "
            f"{run_dir / 'config.json'} names run {identity['id']}; refusing to mix two runs "
            f"(put {run_dir}'s own checkpoint back, or start the run again elsewhere)"
        )
    if recorded.get("settings_sha256") != digest:
        raise IntegrityError(
            f"{source} was written under other settings than {run_dir / 'config.json'} holds "
            "now (their digests differ); refusing to resume it under changed settings"
        )


def named_demonstrations(run_dir: str | os.PathLike) -> tuple[bool, dict[str, str] | None]:
    """Whether ``config.json`` names the run's demonstrations (False: an older run), and the
    file it names (None: demonstrations built in memory)."""
    identity, _ = read_identity(run_dir)
    if identity is None or "demonstrations" not in identity:
        return False, None
    named = identity["demonstrations"]
    if named is not None and not (
        isinstance(named, dict)
        and isinstance(named.get("path"), str)
        and isinstance(named.get("sha256"), str)
    ):
        raise IntegrityError(f"{Path(run_dir) / 'config.json'}: run.demonstrations is damaged")
    return True, named
