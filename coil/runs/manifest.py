"""Checksums of the files a run writes and later trusts, and the demonstrations it trained on.

A run directory holds ``manifest.json``::

    {"format": "coil-run-manifest", "format_version": 1,
     "files": {"config.json": {"sha256": ..., "bytes": ...}, "policy.pt": {...}, ...},
     "demonstrations": {"path": ..., "sha256": ..., "content_hash": ...}}

(the demonstrations' ``path`` is ``package:demos/NAME.npz`` for a shipped file, else relative to
the run directory: :func:`portable_path`)

and its ``checkpoint/`` holds its own ``manifest.json`` for ``agent.pt``, ``rewarder.pt``,
``replay.npz`` and ``state.json`` (written last, inside the directory that is swapped in
atomically, so a checkpoint and its checksums always belong together). Every load verifies the
file against the recorded sha256 and refuses a mismatch naming the file: a bit-flipped weight
file is never silently used.

Writes go through :func:`write_bytes_atomic` (a temporary file in the same directory, then a
rename), so an interrupted write leaves the previous file, and a full disk is an ``OSError`` that
names the file.

Manifests are required: a run or checkpoint without one is refused (its files cannot be told
from damaged ones) unless the command runs inside :func:`accepting_unverified` (``--unverified``),
which warns once and goes on. A manifest carries the sha256 of its own content
(``self_sha256``), so an edited manifest is told apart from an edited file. JSON that coil writes
is strict (:func:`json_bytes`: a NaN or infinity is written as ``null``).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

from coil.demos.format import Demonstrations
from coil.errors import IntegrityError, RunDirectoryError
from coil.io import json_bytes, read_json_object, sha256_bytes, sha256_file, write_bytes_atomic
from coil.runs.identity import named_demonstrations
from coil.runs.paths import PACKAGE_DATA, PACKAGE_PREFIX, portable_path
from coil.tasks import SHIPPED_DEMOS

MANIFEST = "manifest.json"
RUN_FORMAT = "coil-run-manifest"
CHECKPOINT_FORMAT = "coil-checkpoint-manifest"
FORMAT_VERSION = 1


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
#: What a run directory holds once a run has started in it.
RUN_MARKERS = ("config.json", "manifest.json", "checkpoint", "summary.json", "policy.pt")
#: Every name a run writes: a fresh run starts in a directory holding none of them.
RUN_NAMES = (*RUN_FILES, *RUN_DIRS)


def start_cut_short(directory: str | os.PathLike) -> bool:
    """Whether ``directory`` holds only what a run's start writes before its ``config.json``
    (the manifest): a start cut short there (a full disk, a kill), which a new start may
    clear, as nothing of a run is in it yet."""
    directory = Path(directory)
    present = {n for n in RUN_NAMES if (directory / n).exists() or (directory / n).is_symlink()}
    return bool(present) and present <= {"manifest.json"}


def check_run_entries(directory: str | os.PathLike, action: str = "write there") -> None:
    """Refuse ``directory`` if one of a run's own names in it is a symbolic link (coil would
    write, rewrite or remove through it, perhaps outside the run) or not the kind of entry a run
    writes; decided before anything is touched. The run directory itself may be a link."""
    directory = Path(directory)
    for name in RUN_NAMES:
        path = directory / name
        if path.is_symlink():
            raise RunDirectoryError(
                f"{path} is a symbolic link (to {os.readlink(path)}); coil writes a run's files "
                f"only inside its directory, so it will not {action} (replace the link by the "
                "file or folder itself)"
            )
        if path.exists() and (path.is_dir() != (name in RUN_DIRS)):
            kind = "folder" if name in RUN_DIRS else "file"
            raise RunDirectoryError(
                f"{path} is not a {kind} as a run writes it; coil will not {action}"
            )


def remove_stale_temporaries(directory: str | os.PathLike) -> list[str]:
    """Remove the temporary files (``.NAME.XXXXXXXX.tmp``, :func:`write_bytes_atomic`) that a
    writer killed mid-write left beside a run's own files; call it holding the run's lock.
    Returns the names removed."""
    removed = []
    for path in Path(directory).glob(".*.tmp"):
        name = path.name[1:].removesuffix(".tmp").rpartition(".")[0]
        if name in RUN_FILES and path.is_file() and not path.is_symlink():
            path.unlink(missing_ok=True)
            removed.append(path.name)
    return removed


def clear_run_files(directory: str | os.PathLike) -> None:
    """Remove a run's own files from ``directory`` so a run can start there afresh; anything
    else (a user's notes, a sweep's log) is kept.

    Whether it may is decided first (:func:`check_run_entries`: a link refuses it all, nothing
    removed); ``config.json`` goes last, so a clear cut short is recognised and done again."""
    directory = Path(directory)
    check_run_entries(directory, "remove the run's files")
    for name in RUN_DIRS:
        if (directory / name).exists():
            shutil.rmtree(directory / name)
    for name in sorted(RUN_FILES, key=lambda n: n == "config.json"):
        (directory / name).unlink(missing_ok=True)


# --------------------------------------------------------------------------------- manifests
_ACCEPT_UNVERIFIED: ContextVar[bool] = ContextVar("accept_unverified", default=False)
_WARNED: set[str] = set()


@contextmanager
def accepting_unverified(accept: bool = True) -> Iterator[None]:
    """Within: a run or checkpoint without a manifest (or a file it does not record) is used
    with a warning instead of refused: what ``--unverified`` asks for."""
    token = _ACCEPT_UNVERIFIED.set(bool(accept))
    try:
        yield
    finally:
        _ACCEPT_UNVERIFIED.reset(token)


def _unverified(problem: str) -> None:
    """Refuse ``problem`` (a missing manifest or checksum), or warn once under ``--unverified``."""
    if not _ACCEPT_UNVERIFIED.get():
        raise IntegrityError(
            f"{problem}; refusing to use files coil cannot verify (pass --unverified to use "
            "them anyway)"
        )
    if problem not in _WARNED:
        _WARNED.add(problem)
        print(f"coil: warning: {problem}; not verified (--unverified)", file=sys.stderr)


def _self_sha256(data: Mapping[str, Any]) -> str:
    body = {k: v for k, v in data.items() if k != "self_sha256"}
    return sha256_bytes(json.dumps(body, sort_keys=True).encode())


class Manifest:
    """The checksums of one directory's files (a run directory or a checkpoint)."""

    def __init__(self, directory: str | os.PathLike, kind: str = RUN_FORMAT) -> None:
        self.directory = Path(directory)
        self.kind = kind
        self.path = self.directory / MANIFEST
        self.data: dict[str, Any] = {"format": kind, "format_version": FORMAT_VERSION, "files": {}}

    @classmethod
    def read(cls, directory: str | os.PathLike, kind: str = RUN_FORMAT) -> Manifest:
        """The directory's manifest; an empty one if it has none (see :attr:`exists`).

        A manifest whose own checksum (``self_sha256``, written since coil checks it) does not
        match its content was edited or damaged, and is refused."""
        m = cls(directory, kind)
        if m.path.exists():
            data = read_json_object(m.path, "manifest")
            if data.get("format") != kind or not isinstance(data.get("files"), dict):
                raise IntegrityError(
                    f"{m.path}: not a {kind} (format {data.get('format')!r}); damaged file?"
                )
            if "self_sha256" in data and data["self_sha256"] != _self_sha256(data):
                raise IntegrityError(
                    f"{m.path} was edited or damaged after coil wrote it (its content no longer "
                    "matches its own sha256); refusing to trust the checksums in it"
                )
            m.data = data
        return m

    @classmethod
    def require(cls, directory: str | os.PathLike, kind: str = RUN_FORMAT) -> Manifest:
        """:meth:`read`, refusing a directory without a manifest (unless
        :func:`accepting_unverified`)."""
        m = cls.read(directory, kind)
        if not m.exists:
            what = "run" if kind == RUN_FORMAT else "checkpoint"
            _unverified(f"{m.path} is missing, so the {what}'s files cannot be verified")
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

    def record_bytes(self, name: str, data: bytes) -> None:
        """Record ``name`` as holding ``data`` (written after the manifest, or before)."""
        self.files[name] = {"sha256": sha256_bytes(data), "bytes": len(data)}

    def write(self) -> None:
        self.data["self_sha256"] = _self_sha256(self.data)
        write_bytes_atomic(self.path, json_bytes(self.data, sort_keys=True))

    def verify(self, name: str, required: bool = False) -> bool:
        """Check ``name`` against its recorded sha256; True when it was recorded and matches.

        A mismatch raises :class:`IntegrityError` naming the file. An unrecorded file passes
        (returns False) unless ``required``: then it is refused (or, under
        :func:`accepting_unverified`, used with a warning).
        """
        path = self.directory / name
        entry = self.files.get(name)
        if entry is None:
            if required and self.exists:
                _unverified(
                    f"{path} has no checksum in {self.path} (coil did not finish writing it: an "
                    "interrupted run? coil train --resume finishes it)"
                )
            elif required:
                _unverified(f"{self.path} is missing, so {path} cannot be verified")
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

    def verify_all(self, names: Iterable[str] | None = None, required: bool = False) -> list[str]:
        """Verify ``names`` (default: every recorded file); returns the names verified."""
        names = list(self.files) if names is None else list(names)
        return [n for n in names if self.verify(n, required)]


# --------------------------------------------------------------------------------- demonstrations
def demonstrations_record(demos: Any, run_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """What a run records about the demonstrations it trains on: the file (path and sha256)
    when they came from one, and the content hash of the features the run uses.

    The path is portable (:func:`portable_path`): a shipped file relative to the package, any
    other relative to ``run_dir``, so a run moved together with its files still finds them;
    a file outside the package also keeps its absolute path, for a run moved without them."""
    source = getattr(demos, "source", None) or {}
    record: dict[str, Any] = {"content_hash": demos.content_hash()}
    if source.get("path"):
        record["path"] = portable_path(source["path"], run_dir)
        record["sha256"] = source["sha256"]
        if not record["path"].startswith(PACKAGE_PREFIX):
            # also where it was: a run copied elsewhere without its files still finds them
            record["absolute_path"] = os.path.abspath(source["path"])
    return record


def resolve_recorded_path(run_dir: str | os.PathLike, recorded: str) -> Path:
    """The file a manifest's ``path`` names: ``package:…`` in coil's data folder, a relative
    path from the run directory, an absolute one (older coil wrote those) as it is."""
    if recorded.startswith(PACKAGE_PREFIX):
        return PACKAGE_DATA / recorded.removeprefix(PACKAGE_PREFIX)
    path = Path(recorded)
    return path if path.is_absolute() else Path(run_dir) / path


def _shipped_copy(recorded: str, sha: str) -> Path | None:
    """The shipped demonstrations file with the recorded content (the same name first, then
    any): where an older run's absolute path from another machine points to, or None."""
    same_name = SHIPPED_DEMOS / Path(recorded.removeprefix(PACKAGE_PREFIX)).name
    others = sorted(p for p in SHIPPED_DEMOS.glob("*.npz") if p != same_name)
    for path in ([same_name] if same_name.is_file() else []) + others:
        if sha256_file(path) == sha:
            return path
    return None


def run_demonstrations(
    run_dir: str | os.PathLike, explicit: str | os.PathLike | None = None
) -> Demonstrations | None:
    """The demonstrations a run trained on, as recorded in its manifest.

    ``explicit`` (a ``--demos`` option) must be the same file content as the recorded one.
    Returns ``Demonstrations``, or ``None`` when the run used demonstrations built in memory
    (the task's mocap preset): the caller then compares :func:`check_demonstrations`.
    A run without a record (an older coil) gets ``explicit`` or ``None`` (the task's own).
    A relative path that is not there (the run was moved without its files) is tried at the
    absolute path it was recorded at; a file that is not there either (an absolute path from the
    machine that made the run) is replaced by the shipped file of the same content, with a
    one-line note.
    """
    manifest = Manifest.read(run_dir)
    record = manifest.data.get("demonstrations")
    if record is None:  # no manifest (--unverified): the file config.json names, never another
        known, named = named_demonstrations(run_dir)
        if known and named is not None:
            record = named
    if record is None or not record.get("path"):
        return Demonstrations.load(explicit) if explicit else None
    recorded, sha = record["path"], record["sha256"]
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
    path = resolve_recorded_path(run_dir, recorded)
    if not path.is_file() and Path(record.get("absolute_path", "")).is_file():
        path = Path(record["absolute_path"])
    if not path.is_file():
        shipped = _shipped_copy(recorded, sha)
        if shipped is None:
            raise RunDirectoryError(
                f"{run_dir} trained on the demonstrations {recorded}, which no longer exists "
                f"({path}; no shipped file holds it); pass --demos with a copy of it "
                f"(sha256 {sha[:16]}…)"
            )
        print(
            f"coil: note: {run_dir} trained on {recorded}, which is not there; using the "
            f"shipped {shipped} (the same sha256)",
            file=sys.stderr,
        )
        return Demonstrations.load(shipped)
    _check_recorded_file(run_dir, manifest, path, sha)
    return Demonstrations.load(path)


def _check_recorded_file(
    run_dir: str | os.PathLike, manifest: Manifest, path: Path, sha: str
) -> None:
    """Refuse a recorded demonstrations file whose content is no longer the recorded one."""
    actual = sha256_file(path)
    if actual != sha:
        # the manifest checked its own sha256 when it was read (if it has one): then the file
        # changed; an older manifest cannot tell which of the two did
        which = (
            f"{path} changed since {run_dir} trained on it"
            if "self_sha256" in manifest.data
            else f"{path} or {manifest.path} changed since {run_dir} trained on it"
        )
        raise IntegrityError(
            f"{which} (sha256 now {actual[:16]}…, recorded {sha[:16]}…); refusing to mix "
            "demonstrations (pass --demos with the original file)"
        )


def check_demonstrations(run_dir: str | os.PathLike, demos: Any) -> None:
    """Refuse ``demos`` (as the run selected them) if their content differs from the record
    (the manifest's; without one, the file ``config.json`` names)."""
    record = Manifest.read(run_dir).data.get("demonstrations")
    if record is None:
        known, named = named_demonstrations(run_dir)
        source = getattr(demos, "source", None) or {}
        if known and (named or {}).get("sha256") != source.get("sha256"):
            what = named["path"] if named else "demonstrations built in memory (the task's)"
            raise IntegrityError(
                f"{run_dir} trained on {what}, not on these demonstrations; refusing to mix "
                "them (pass --demos with the file it trained on)"
            )
    if record and record.get("content_hash") and demos.content_hash() != record["content_hash"]:
        where = record.get("path") or "the task's demonstrations"
        raise IntegrityError(
            f"the demonstrations differ from those {run_dir} trained on ({where}); refusing to "
            "continue or score the run against other demonstrations"
        )


def record_run_start(
    run_dir: str | os.PathLike, demos: Any, config: bytes, run_id: str | None = None
) -> None:
    """Record ``config.json`` (its bytes, written after), the run's id and the demonstrations
    at the start of a fresh run: the manifest comes first, so a run directory with a
    config.json always has one."""
    manifest = Manifest.read(run_dir)
    manifest.record_bytes("config.json", config)
    manifest.data["demonstrations"] = demonstrations_record(demos, run_dir)
    if run_id is not None:
        manifest.data["run_id"] = run_id
    manifest.write()


def record_run_files(run_dir: str | os.PathLike, hashes: Mapping[str, str | bytes | None]) -> None:
    """Add (or update) files of a run to its manifest: by sha256 (the file is written), or by
    content (``bytes``: the file is written after the manifest)."""
    manifest = Manifest.read(run_dir)
    for name, value in hashes.items():
        if isinstance(value, bytes):
            manifest.record_bytes(name, value)
        else:
            manifest.record(name, value)
    manifest.write()


def verify_run(run_dir: str | os.PathLike, names: Iterable[str] = ("config.json",)) -> Manifest:
    """Verify a run's ``names`` (those that exist) against its manifest: a run without a
    manifest, or a file it does not record, is refused unless :func:`accepting_unverified`."""
    manifest = Manifest.require(run_dir)
    if manifest.exists:
        manifest.verify_all([n for n in names if (manifest.directory / n).exists()], True)
    return manifest
