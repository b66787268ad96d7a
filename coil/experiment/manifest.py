"""Checksums of the files a run writes and later trusts, and the demonstrations it trained on.

A run directory holds ``manifest.json``::

    {"format": "coil-run-manifest", "format_version": 1,
     "files": {"config.json": {"sha256": ..., "bytes": ...}, "policy.pt": {...}, ...},
     "demonstrations": {"path": ..., "sha256": ..., "content_hash": ...}}

and its ``checkpoint/`` holds its own ``manifest.json`` for ``agent.pt``, ``rewarder.pt``,
``replay.npz`` and ``state.json`` (written last, inside the directory that is swapped in
atomically, so a checkpoint and its checksums always belong together). Every load verifies the
file against the recorded sha256 and refuses a mismatch naming the file: a bit-flipped weight
file is never silently used.

Writes go through :func:`write_bytes_atomic` (a temporary file in the same directory, then a
rename), so an interrupted write leaves the previous file, and a full disk is an ``OSError`` that
names the file.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from coil.errors import CoilError, IntegrityError, RunDirectoryError

MANIFEST = "manifest.json"
RUN_FORMAT = "coil-run-manifest"
CHECKPOINT_FORMAT = "coil-checkpoint-manifest"
FORMAT_VERSION = 1
NO_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
_UMASK = os.umask(0o022)
os.umask(_UMASK)


# --------------------------------------------------------------------------------- bytes
def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> str:
    """Write ``data`` to ``path`` via a temporary file and a rename; returns its sha256.

    A failed write (a full disk included) removes the temporary file and raises ``OSError``
    naming ``path``; the previous content of ``path`` is untouched.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # as open() would create it (mkstemp makes it 0600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        if exc.errno in NO_SPACE:
            raise OSError(exc.errno, f"no space left writing {path} ({exc.strerror})") from None
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return sha256_bytes(data)


def torch_bytes(obj: Any) -> bytes:
    """``torch.save`` into memory (then written with :func:`write_bytes_atomic`)."""
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def npz_bytes(arrays: Mapping[str, Any]) -> bytes:
    """An uncompressed ``.npz`` of ``arrays`` in memory."""
    import numpy as np

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


# --------------------------------------------------------------------------------- clearing
#: What a run writes in its directory: the only names coil ever removes to start a run afresh.
RUN_FILES = (
    "config.json",
    "manifest.json",
    "summary.json",
    "final_morphology.json",
    "policy.pt",
    "episodes.csv",
    "morphologies.csv",
    "evaluations.csv",
    "losses.csv",
)
RUN_DIRS = ("checkpoint", "checkpoint.tmp", "checkpoint.old", "tensorboard")


def clear_run_files(directory: str | os.PathLike) -> None:
    """Remove a run's own files from ``directory`` so a run can start there afresh; anything
    else (a user's notes, a sweep's log) is kept."""
    import shutil

    directory = Path(directory)
    for name in RUN_FILES:
        (directory / name).unlink(missing_ok=True)
    for name in RUN_DIRS:
        shutil.rmtree(directory / name, ignore_errors=True)


# --------------------------------------------------------------------------------- reading
def read_json_object(path: str | os.PathLike, what: str = "file") -> dict[str, Any]:
    """A JSON object from ``path``; anything else is a :class:`CoilError` naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise CoilError(f"{path}: {what} is not text (damaged file?)") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CoilError(f"{path}: {what} is not valid JSON ({exc}; truncated file?)") from None
    if not isinstance(data, dict):
        raise CoilError(
            f"{path}: {what} must be a JSON object, got a {type(data).__name__} ({text[:40]!r})"
        )
    return data


def load_torch(path: str | os.PathLike, map_location: Any = "cpu") -> Any:
    """``torch.load(weights_only=True)``; an unreadable file is a :class:`CoilError` naming it."""
    import torch

    path = Path(path)
    if path.is_dir():
        raise CoilError(f"{path} is a directory; expected a .pt file")
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    with open(path, "rb") as f:
        if f.read(2) != b"PK":
            raise IntegrityError(f"{path}: not a .pt file (torch's zip format); damaged file?")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # truncated, garbled or foreign file
        raise IntegrityError(f"{path}: not a readable .pt file ({_first_line(exc)})") from exc


def load_npz(path: str | os.PathLike) -> dict[str, Any]:
    """Every array of an ``.npz`` (no pickle); an unreadable file is a :class:`CoilError`."""
    import numpy as np

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise IntegrityError(f"{path}: not a readable .npz file ({_first_line(exc)})") from exc


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{type(exc).__name__}: {text[:160]}"


# --------------------------------------------------------------------------------- manifests
class Manifest:
    """The checksums of one directory's files (a run directory or a checkpoint)."""

    def __init__(self, directory: str | os.PathLike, kind: str = RUN_FORMAT) -> None:
        self.directory = Path(directory)
        self.kind = kind
        self.path = self.directory / MANIFEST
        self.data: dict[str, Any] = {"format": kind, "format_version": FORMAT_VERSION, "files": {}}

    @classmethod
    def read(cls, directory: str | os.PathLike, kind: str = RUN_FORMAT) -> Manifest:
        """The directory's manifest; an empty one if it has none (a run from an older coil)."""
        m = cls(directory, kind)
        if m.path.exists():
            data = read_json_object(m.path, "manifest")
            if data.get("format") != kind or not isinstance(data.get("files"), dict):
                raise IntegrityError(
                    f"{m.path}: not a {kind} (format {data.get('format')!r}); damaged file?"
                )
            m.data = data
        return m

    @property
    def exists(self) -> bool:
        return self.path.exists()

    @property
    def files(self) -> dict[str, dict[str, Any]]:
        return self.data["files"]

    def record(self, name: str, sha256: str | None = None) -> None:
        """Record ``name`` (relative to the directory) with its sha256 (computed if not given)."""
        path = self.directory / name
        self.files[name] = {
            "sha256": sha256 or sha256_file(path),
            "bytes": path.stat().st_size,
        }

    def write(self) -> None:
        write_bytes_atomic(self.path, json.dumps(self.data, indent=1, sort_keys=True).encode())

    def verify(self, name: str, required: bool = False) -> bool:
        """Check ``name`` against its recorded sha256; True when it was recorded and matches.

        A mismatch raises :class:`IntegrityError` naming the file. An unrecorded file passes
        (returns False) unless ``required``.
        """
        path = self.directory / name
        entry = self.files.get(name)
        if entry is None:
            if required:
                raise IntegrityError(
                    f"{path}: no checksum recorded in {self.path}; coil did not finish writing "
                    "it (an interrupted run?)"
                )
            return False
        if not path.is_file():
            raise IntegrityError(f"{path} is missing (recorded in {self.path})")
        actual = sha256_file(path)
        if actual != entry["sha256"]:
            raise IntegrityError(
                f"{path} is damaged or was changed: its sha256 {actual[:16]}… differs from the "
                f"{entry['sha256'][:16]}… recorded in {self.path}; refusing to use it"
            )
        return True

    def verify_all(self, names: Iterable[str] | None = None) -> list[str]:
        """Verify ``names`` (default: every recorded file); returns the names verified."""
        names = list(self.files) if names is None else list(names)
        return [n for n in names if self.verify(n)]


# --------------------------------------------------------------------------------- demonstrations
def demonstrations_record(demos: Any) -> dict[str, Any]:
    """What a run records about the demonstrations it trains on: the file (path and sha256)
    when they came from one, and the content hash of the features the run uses."""
    source = getattr(demos, "source", None) or {}
    record: dict[str, Any] = {"content_hash": demos.content_hash()}
    if source.get("path"):
        record["path"] = source["path"]
        record["sha256"] = source["sha256"]
    return record


def run_demonstrations(run_dir: str | os.PathLike, explicit: str | os.PathLike | None = None):
    """The demonstrations a run trained on, as recorded in its manifest.

    ``explicit`` (a ``--demos`` option) must be the same file content as the recorded one.
    Returns ``Demonstrations``, or ``None`` when the run used demonstrations built in memory
    (the task's mocap preset): the caller then compares :func:`check_demonstrations`.
    A run without a record (an older coil) gets ``explicit`` or ``None`` (the task's own).
    """
    from coil.demos.format import Demonstrations

    manifest = Manifest.read(run_dir)
    record = manifest.data.get("demonstrations")
    if record is None or not record.get("path"):
        return Demonstrations.load(explicit) if explicit else None
    recorded, sha = Path(record["path"]), record["sha256"]
    if explicit is not None:
        path = Path(explicit)
        if not path.is_file():
            raise FileNotFoundError(f"--demos {explicit}: no such file")
        if sha256_file(path) != sha:
            raise IntegrityError(
                f"--demos {explicit} is not the demonstrations {run_dir} trained on ({recorded}, "
                f"sha256 {sha[:16]}…); leave --demos out to use the recorded file"
            )
        return Demonstrations.load(path)
    if not recorded.is_file():
        raise RunDirectoryError(
            f"{run_dir} trained on the demonstrations {recorded}, which no longer exists; "
            f"pass --demos with a copy of it (sha256 {sha[:16]}…)"
        )
    if sha256_file(recorded) != sha:
        raise IntegrityError(
            f"{recorded} changed since {run_dir} trained on it (sha256 recorded {sha[:16]}…); "
            "refusing to mix demonstrations (pass --demos with the original file)"
        )
    return Demonstrations.load(recorded)


def check_demonstrations(run_dir: str | os.PathLike, demos: Any) -> None:
    """Refuse ``demos`` (as the run selected them) if their content differs from the record."""
    record = Manifest.read(run_dir).data.get("demonstrations")
    if record and record.get("content_hash") and demos.content_hash() != record["content_hash"]:
        where = record.get("path") or "the task's demonstrations"
        raise IntegrityError(
            f"the demonstrations differ from those {run_dir} trained on ({where}); refusing to "
            "continue or score the run against other demonstrations"
        )


def record_run_start(run_dir: str | os.PathLike, demos: Any) -> None:
    """Record ``config.json`` and the demonstrations at the start of a fresh run."""
    manifest = Manifest.read(run_dir)
    manifest.record("config.json")
    manifest.data["demonstrations"] = demonstrations_record(demos)
    manifest.write()


def record_run_files(run_dir: str | os.PathLike, hashes: Mapping[str, str | None]) -> None:
    """Add (or update) files of a run to its manifest."""
    manifest = Manifest.read(run_dir)
    for name, sha in hashes.items():
        manifest.record(name, sha)
    manifest.write()


def verify_run(run_dir: str | os.PathLike, names: Iterable[str] = ("config.json",)) -> Manifest:
    """Verify a run's ``names`` against its manifest (unrecorded files pass)."""
    manifest = Manifest.read(run_dir)
    manifest.verify_all(names)
    return manifest
