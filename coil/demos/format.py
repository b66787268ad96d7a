"""Demonstrations: episodes of named marker features, stored as ``.npz`` without pickle.

File layout (format version 1), all arrays plain numeric or unicode so ``np.load`` needs no
pickle:

- ``metadata``: a 0-d unicode array holding JSON — ``format``, ``format_version``,
  ``feature_names``, ``dt`` (seconds per frame), ``episode_lengths``, ``terminated`` (per episode)
  and ``provenance`` (source, body, morphology, seed, tool version, and any extras such as mocap
  subject/trial and source file hashes);
- ``episode_000``, ``episode_001``, ...: float64 arrays of shape ``(T_i, F)``, one row per visited
  state (including the initial state, so ``T_i`` is the number of steps + 1).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coil.errors import CoilError, one_line
from coil.io import sha256_bytes, write_bytes_atomic
from coil.markers import column_indices, is_position

FORMAT = "coil-demonstrations"
FORMAT_VERSION = 1
_QUOTED = 200  # characters of a library error a message quotes


class DemonstrationFormatError(CoilError):
    """A demonstration file or object is malformed; the message names the file and field."""


@dataclass
class Demonstrations:
    """A set of episodes of named marker features at a known control frequency."""

    episodes: list[np.ndarray]
    feature_names: tuple[str, ...]
    dt: float
    provenance: dict[str, Any] = field(default_factory=dict)
    terminated: list[bool] | None = None
    # Where the set was read from ({"path", "sha256"} of the file), or None (built in memory).
    source: dict[str, str] | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        self.feature_names = tuple(self.feature_names)
        self.episodes = [np.asarray(e, dtype=np.float64) for e in self.episodes]
        if self.terminated is None:
            self.terminated = [False] * len(self.episodes)
        self.validate()

    # ----- checks -------------------------------------------------------------------------
    def validate(self, where: str = "Demonstrations") -> None:
        """Raise :class:`DemonstrationFormatError` naming the first inconsistent field."""
        if not self.episodes:
            raise DemonstrationFormatError(f"{where}: no episodes")
        if len(set(self.feature_names)) != len(self.feature_names):
            raise DemonstrationFormatError(f"{where}: feature_names has duplicates")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise DemonstrationFormatError(f"{where}: dt = {self.dt}, expected a positive number")
        if len(self.terminated) != len(self.episodes):
            raise DemonstrationFormatError(
                f"{where}: terminated has {len(self.terminated)} entries for "
                f"{len(self.episodes)} episodes"
            )
        width = len(self.feature_names)
        for i, ep in enumerate(self.episodes):
            name = f"{where}: episode_{i:03d}"
            if ep.ndim != 2 or ep.shape[1] != width:
                raise DemonstrationFormatError(
                    f"{name} has shape {ep.shape}, expected (T, {width}) for {width} features"
                )
            if ep.shape[0] < 2:
                raise DemonstrationFormatError(f"{name} has {ep.shape[0]} frames, expected ≥ 2")
            if not np.all(np.isfinite(ep)):
                row, col = np.argwhere(~np.isfinite(ep))[0]
                raise DemonstrationFormatError(
                    f"{name} has a non-finite value at frame {row}, feature "
                    f"{self.feature_names[col]!r}"
                )

    # ----- views --------------------------------------------------------------------------
    @property
    def num_frames(self) -> int:
        return int(sum(len(e) for e in self.episodes))

    def __len__(self) -> int:
        return len(self.episodes)

    def select(self, names: Sequence[str]) -> Demonstrations:
        """The same episodes restricted to ``names`` (in that order)."""
        idx = column_indices(self.feature_names, names)
        return Demonstrations(
            [e[:, idx] for e in self.episodes],
            tuple(names),
            self.dt,
            dict(self.provenance),
            list(self.terminated),
            self.source,
        )

    def positions(self) -> Demonstrations:
        """Only the position features (what the morphology distance compares)."""
        return self.select([n for n in self.feature_names if is_position(n)])

    def stacked(self) -> np.ndarray:
        """All frames of all episodes, ``(sum T_i, F)``."""
        return np.concatenate(self.episodes, axis=0)

    def transitions(self) -> tuple[np.ndarray, np.ndarray]:
        """``(φ(s), φ(s'))`` pairs of all episodes, each ``(sum (T_i - 1), F)``."""
        return (
            np.concatenate([e[:-1] for e in self.episodes]),
            np.concatenate([e[1:] for e in self.episodes]),
        )

    def content_hash(self) -> str:
        """SHA-256 of names, dt and every value: the key for caches built on this set."""
        h = hashlib.sha256()
        h.update(json.dumps([list(self.feature_names), self.dt]).encode())
        for ep in self.episodes:
            h.update(np.ascontiguousarray(ep, dtype=np.float64).tobytes())
        return h.hexdigest()

    # ----- storage ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write ``path`` (``.npz``) atomically."""
        self.validate()
        meta = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "feature_names": list(self.feature_names),
            "dt": self.dt,
            "episode_lengths": [int(len(e)) for e in self.episodes],
            "terminated": [bool(t) for t in self.terminated],
            "provenance": _jsonable(self.provenance),
        }
        arrays = {f"episode_{i:03d}": ep for i, ep in enumerate(self.episodes)}
        buf = io.BytesIO()
        np.savez_compressed(buf, metadata=np.array(json.dumps(meta)), **arrays)
        write_bytes_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Demonstrations:
        """Read and check a file written by :meth:`save`; errors name the file and field.

        Anything wrong with the file (truncated, garbled, wrong types or shapes, missing fields)
        is a :class:`DemonstrationFormatError`; a missing file is ``FileNotFoundError``. The
        result's ``source`` holds the file's absolute path and sha256.
        """
        path = os.fspath(path)
        if os.path.isdir(path):
            raise DemonstrationFormatError(f"{path} is a directory; expected a .npz file")
        with open(path, "rb") as f:  # FileNotFoundError passes through
            raw = f.read()
        if not raw.startswith(b"PK"):
            raise DemonstrationFormatError(f"{path}: not a readable .npz file (not a zip archive)")
        try:
            archive = np.load(io.BytesIO(raw), allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise ValueError("a single array, not an .npz archive")
        except Exception as exc:  # zip or format corruption
            raise DemonstrationFormatError(
                f"{path}: not a readable .npz file ({one_line(exc, _QUOTED)})"
            ) from None
        with archive:
            meta, episodes = _read_archive(path, archive)
        try:
            demos = cls(
                episodes,
                tuple(meta["feature_names"]),
                float(meta["dt"]),
                meta.get("provenance", {}),
                meta.get("terminated"),
            )
        except DemonstrationFormatError as exc:
            raise DemonstrationFormatError(f"{path}: {exc}") from None
        demos.source = {
            "path": os.path.abspath(path),
            "sha256": sha256_bytes(raw),
        }
        return demos


def _member(path: str, archive: Any, key: str) -> np.ndarray:
    """One array of the archive; a damaged member names the field."""
    try:
        value = archive[key]
    except Exception as exc:  # bad CRC, truncated stream, not an .npy, object array ...
        raise DemonstrationFormatError(
            f"{path}: field {key!r} is unreadable ({one_line(exc, _QUOTED)})"
        ) from None
    if not isinstance(value, np.ndarray):  # NumPy hands back a non-.npy member's raw bytes
        raise DemonstrationFormatError(f"{path}: field {key!r} is not an array (.npy)")
    return value


def _read_archive(path: str, archive: Any) -> tuple[dict[str, Any], list[np.ndarray]]:
    """The checked metadata and episode arrays of an open ``.npz``."""
    files = list(archive.files)
    meta = _read_metadata(path, archive, files)
    _check_metadata(path, meta)
    lengths = meta["episode_lengths"]
    listed = {f"episode_{i:03d}" for i in range(len(lengths))}
    extra = sorted(f for f in files if f != "metadata" and f not in listed)
    if extra:
        raise DemonstrationFormatError(
            f"{path}: field {extra[0]!r} is not listed in metadata.episode_lengths "
            f"({len(lengths)} episodes listed)"
        )
    width = len(meta["feature_names"])
    return meta, [
        _read_episode(path, archive, files, i, lengths, width) for i in range(len(lengths))
    ]


def _read_metadata(path: str, archive: Any, files: list[str]) -> Any:
    """The ``metadata`` member decoded: one JSON string, format and version this coil reads."""
    if "metadata" not in files:
        raise DemonstrationFormatError(f"{path}: missing field 'metadata'")
    raw_meta = _member(path, archive, "metadata")
    if raw_meta.shape != () or raw_meta.dtype.kind != "U":
        raise DemonstrationFormatError(
            f"{path}: field 'metadata' is a {raw_meta.dtype} array of shape {raw_meta.shape}, "
            "expected one JSON string"
        )
    try:
        meta = json.loads(str(raw_meta[()]))
    except (ValueError, TypeError, RecursionError) as exc:
        raise DemonstrationFormatError(
            f"{path}: field 'metadata' is not JSON ({one_line(exc, _QUOTED)})"
        ) from None
    if not isinstance(meta, dict):
        raise DemonstrationFormatError(
            f"{path}: field 'metadata' must be a JSON object, got {type(meta).__name__}"
        )
    if meta.get("format") != FORMAT:
        raise DemonstrationFormatError(
            f"{path}: metadata.format is {meta.get('format')!r}, expected {FORMAT!r}"
        )
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise DemonstrationFormatError(
            f"{path}: metadata.format_version is {version!r}; this coil reads version "
            f"{FORMAT_VERSION}"
        )
    return meta


def _check_metadata(path: str, meta: dict[str, Any]) -> None:
    """Every metadata field present and of its type (the arrays are checked against them)."""
    for key in ("feature_names", "dt", "episode_lengths"):
        if key not in meta:
            raise DemonstrationFormatError(f"{path}: metadata has no field {key!r}")
    names = meta["feature_names"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise DemonstrationFormatError(f"{path}: metadata.feature_names must be a list of strings")
    dt = meta["dt"]
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not 0 < abs(dt) < 1e6:
        raise DemonstrationFormatError(
            f"{path}: metadata.dt is {str(dt)[:40]}, expected a positive number of seconds"
        )
    lengths = meta["episode_lengths"]
    if not isinstance(lengths, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in lengths
    ):
        raise DemonstrationFormatError(
            f"{path}: metadata.episode_lengths must be a list of frame counts (integers ≥ 0)"
        )
    terminated = meta.get("terminated")
    if terminated is not None and (
        not isinstance(terminated, list) or not all(isinstance(t, bool) for t in terminated)
    ):
        raise DemonstrationFormatError(f"{path}: metadata.terminated must be a list of booleans")
    if not isinstance(meta.get("provenance", {}), dict):
        raise DemonstrationFormatError(f"{path}: metadata.provenance must be a JSON object")


def _read_episode(
    path: str, archive: Any, files: list[str], i: int, lengths: list[int], width: int
) -> np.ndarray:
    """Episode ``i``'s array: numeric, two-dimensional, as many frames as listed."""
    key, length = f"episode_{i:03d}", lengths[i]
    if key not in files:
        raise DemonstrationFormatError(
            f"{path}: field {key!r} is missing ({len(lengths)} episodes listed)"
        )
    ep = _member(path, archive, key)
    if ep.dtype.kind not in "fiu" or ep.ndim != 2:
        raise DemonstrationFormatError(
            f"{path}: field {key!r} is a {ep.dtype} array of shape {ep.shape}, expected "
            f"float64 of shape ({length}, {width})"
        )
    if ep.shape[0] != length:
        raise DemonstrationFormatError(
            f"{path}: field {key!r} has {ep.shape[0]} frames, metadata says {length}"
            " (truncated file?)"
        )
    return ep


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
