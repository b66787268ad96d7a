"""A run's checkpoint directory: written atomically, every file verified before it is used.

``checkpoint/`` holds ``agent.pt``, ``rewarder.pt`` (``torch.load(weights_only=True)``),
``replay.npz`` (no pickle), ``state.json`` (the loop's progress, optimiser and RNG states, numpy
arrays tagged) and a manifest of their sha256. A new checkpoint is built in ``checkpoint.tmp``
and swapped in with two renames, so a kill at any moment leaves a complete one. ``state.json`` is
strict JSON: a NaN or infinite float is tagged (``{"__float__": "nan"}``) and comes back exactly.
A checkpoint without its manifest is refused (``--unverified`` uses it with a warning).
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from coil.errors import RunDirectoryError
from coil.io import json_bytes, read_json_object, write_bytes_atomic
from coil.runs.manifest import CHECKPOINT_FORMAT, Manifest

FILES = ("agent.pt", "rewarder.pt", "replay.npz", "state.json")
#: The key of a checkpoint manifest naming the run that wrote it.
WRITER_KEY = "run"


def encode(value: Any) -> Any:
    """JSON with numpy arrays tagged (optimiser and RNG states hold them)."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": encode(value.tolist()), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return encode(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return {"__float__": repr(value)}  # 'nan', 'inf', '-inf': strict JSON has none
    if isinstance(value, dict):
        return {k: encode(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [encode(v) for v in value]
    return value


def decode(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.asarray(decode(value["__ndarray__"]), dtype=value["dtype"])
        if "__float__" in value and len(value) == 1:
            return float(value["__float__"])
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    return value


def write_checkpoint(
    run_dir: Path, files: Mapping[str, bytes], writer: Mapping[str, Any] | None = None
) -> None:
    """Write ``files`` (name → bytes) as ``run_dir/checkpoint`` atomically: build
    ``checkpoint.tmp``, its manifest last, then swap it in. ``writer``
    (:func:`coil.runs.identity.checkpoint_record`) goes into the manifest: the run's id and
    the digest of its settings."""
    tmp, final, old = (run_dir / n for n in ("checkpoint.tmp", "checkpoint", "checkpoint.old"))
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    manifest = Manifest(tmp, CHECKPOINT_FORMAT)
    if writer is not None:
        manifest.data[WRITER_KEY] = dict(writer)
    for name, data in files.items():
        manifest.record(name, write_bytes_atomic(tmp / name, data))
    manifest.write()  # last: a checkpoint directory with a manifest is complete
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def has_checkpoint(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a checkpoint to resume from (a run stopped before its first
    has none: it is started again from scratch)."""
    return any((run_dir / n / "state.json").exists() for n in ("checkpoint", "checkpoint.old"))


def open_checkpoint(
    run_dir: Path, check_writer: Callable[[Path, dict[str, Any] | None], None] | None = None
) -> tuple[Path, dict[str, Any]]:
    """The newest complete checkpoint, its files verified against its manifest, and its decoded
    ``state.json``; ``check_writer(source, what its manifest says of its writer)`` may refuse
    it (:func:`coil.runs.identity.check_checkpoint`) before anything is read from it."""
    final, old = run_dir / "checkpoint", run_dir / "checkpoint.old"
    source = final if (final / "state.json").exists() else old
    if not (source / "state.json").exists():
        raise RunDirectoryError(f"{run_dir} has no checkpoint to resume from")
    manifest = Manifest.require(source, CHECKPOINT_FORMAT)  # none: refused, or --unverified
    if manifest.exists:
        writer = manifest.data.get(WRITER_KEY)
    else:  # --unverified: what state.json says (a checkpoint without either is no run's)
        writer = read_json_object(source / "state.json", "checkpoint state").get(WRITER_KEY)
    if check_writer is not None:
        check_writer(source, writer if isinstance(writer, dict) else None)
    if manifest.exists:
        manifest.verify_all(FILES, required=True)
    return source, decode(read_json_object(source / "state.json", "checkpoint state"))


def state_bytes(state: Mapping[str, Any]) -> bytes:
    """``state.json``'s bytes (strict JSON on one line)."""
    return json_bytes(encode(dict(state)), indent=None)
