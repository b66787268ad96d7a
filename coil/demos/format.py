"""Demonstrations: episodes of named marker features, stored as ``.npz`` without pickle.

File layout, all arrays plain numeric or unicode so ``np.load`` needs no pickle:

- ``metadata``: a 0-d unicode array holding JSON — ``format``, ``format_version``,
  ``feature_names``, ``dt`` (seconds per frame), ``episode_lengths``, ``terminated`` (per episode)
  and ``provenance`` (source, body, morphology, seed, tool version, and any extras such as mocap
  subject/trial and source file hashes); version 2 adds ``recorded``, the names below;
- ``episode_000``, ``episode_001``, ...: float64 arrays of shape ``(T_i, F)``, one row per visited
  state (including the initial state, so ``T_i`` is the number of steps + 1);
- version 2 only, for each name in ``recorded``: ``NAME_000``, ... — what a policy's recording
  holds beside the features, so other tools can train from the file (:data:`RECORDED`):
  ``observations`` and ``qpos``/``qvel`` (the MuJoCo state) per visited state, ``actions`` and
  ``rewards`` per step.

A file without recorded arrays (mocap, or anything built from features) is written as version 1,
byte for byte what coil wrote before version 2, so older coils still read it; both load.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coil.errors import CoilError, one_line
from coil.io import limit, npz_headers, parse_json_bounded, sha256_bytes, write_bytes_atomic
from coil.markers import column_indices, is_position

FORMAT = "coil-demonstrations"
FORMAT_VERSION = 2
#: Versions this coil reads (1: features only).
READ_VERSIONS = (1, 2)
#: Arrays a recording may hold beside the features, each with how many frames fewer than the
#: features' it has (a step's action and reward lie between two visited states).
RECORDED = {"observations": 0, "actions": 1, "rewards": 1, "qpos": 0, "qvel": 0}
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
    # Name (a key of RECORDED) → one float64 array per episode: what a recording kept beside
    # the features (empty: features only, as from mocap).
    recorded: dict[str, list[np.ndarray]] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.feature_names = tuple(self.feature_names)
        self.episodes = [np.asarray(e, dtype=np.float64) for e in self.episodes]
        self.recorded = {
            k: [np.asarray(a, dtype=np.float64) for a in v] for k, v in self.recorded.items()
        }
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
        for key, arrays in self.recorded.items():
            self._check_recorded(where, key, arrays)

    def _check_recorded(self, where: str, key: str, arrays: list[np.ndarray]) -> None:
        """One recorded array per episode, of the episode's length less RECORDED[key] frames,
        the same width in every episode, finite."""
        if key not in RECORDED:
            raise DemonstrationFormatError(
                f"{where}: recorded array {key!r} is not one of {sorted(RECORDED)}"
            )
        if len(arrays) != len(self.episodes):
            raise DemonstrationFormatError(
                f"{where}: {key} has {len(arrays)} arrays for {len(self.episodes)} episodes"
            )
        ndim = 1 if key == "rewards" else 2
        for i, (a, ep) in enumerate(zip(arrays, self.episodes, strict=True)):
            frames = len(ep) - RECORDED[key]
            width = a.shape[1:] if i == 0 else arrays[0].shape[1:]
            if a.ndim != ndim or a.shape[0] != frames or a.shape[1:] != width:
                expected = (frames, *width) if ndim == 2 else (frames,)
                raise DemonstrationFormatError(
                    f"{where}: {key}_{i:03d} has shape {a.shape}, expected {expected} "
                    f"(episode_{i:03d} has {len(ep)} frames)"
                )
            if not np.all(np.isfinite(a)):
                raise DemonstrationFormatError(
                    f"{where}: {key}_{i:03d} has a non-finite value at frame "
                    f"{np.argwhere(~np.isfinite(a))[0][0]}"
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
            {k: list(v) for k, v in self.recorded.items()},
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
            "format_version": FORMAT_VERSION if self.recorded else 1,
            "feature_names": list(self.feature_names),
            "dt": self.dt,
            "episode_lengths": [int(len(e)) for e in self.episodes],
            "terminated": [bool(t) for t in self.terminated],
            "provenance": jsonable(self.provenance),
        }
        if self.recorded:
            meta["recorded"] = list(self.recorded)
        arrays = {f"episode_{i:03d}": ep for i, ep in enumerate(self.episodes)}
        for key, values in self.recorded.items():
            arrays.update({f"{key}_{i:03d}": a for i, a in enumerate(values)})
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
        most = limit("NPZ_BYTES")
        with open(path, "rb") as f:  # FileNotFoundError passes through
            raw = f.read(most + 1)
        if len(raw) > most:
            raise DemonstrationFormatError(
                f"{path}: larger than {most:,} bytes (the limit is COIL_MAX_NPZ_BYTES)"
            )
        if not raw.startswith(b"PK"):
            raise DemonstrationFormatError(f"{path}: not a readable .npz file (not a zip archive)")
        try:  # every member's size and header, before any array is inflated
            headers = npz_headers(raw, path, most)
        except CoilError as exc:
            raise DemonstrationFormatError(str(exc)) from None
        try:
            archive = np.load(io.BytesIO(raw), allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise ValueError("a single array, not an .npz archive")
        except Exception as exc:  # zip or format corruption
            raise DemonstrationFormatError(
                f"{path}: not a readable .npz file ({one_line(exc, _QUOTED)})"
            ) from None
        with archive:
            meta, episodes, recorded = _read_archive(path, archive, headers)
        try:
            demos = cls(
                episodes,
                tuple(meta["feature_names"]),
                float(meta["dt"]),
                meta.get("provenance", {}),
                meta.get("terminated"),
                recorded=recorded,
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


def _read_archive(
    path: str, archive: Any, headers: dict[str, tuple[tuple[int, ...], np.dtype]]
) -> tuple[dict[str, Any], list[np.ndarray], dict[str, list[np.ndarray]]]:
    """The checked metadata, episode arrays and recorded arrays of an open ``.npz``
    (``headers``: :func:`coil.io.npz_headers`, so no episode is read whose header disagrees
    with the metadata)."""
    files = list(archive.files)
    meta = _read_metadata(path, archive, files, headers)
    _check_metadata(path, meta)
    lengths = meta["episode_lengths"]
    _check_headers(path, headers, lengths, len(meta["feature_names"]))
    recorded_names = meta.get("recorded", [])
    listed = {f"{k}_{i:03d}" for k in ["episode", *recorded_names] for i in range(len(lengths))}
    extra = sorted(f for f in files if f != "metadata" and f not in listed)
    if extra:
        raise DemonstrationFormatError(
            f"{path}: field {extra[0]!r} is not listed in metadata.episode_lengths "
            f"({len(lengths)} episodes listed) and metadata.recorded ({recorded_names})"
        )
    width = len(meta["feature_names"])
    episodes = [_read_episode(path, archive, files, i, lengths, width) for i in range(len(lengths))]
    recorded = {
        key: [_read_recorded(path, archive, files, key, i) for i in range(len(lengths))]
        for key in recorded_names
    }
    return meta, episodes, recorded


def _read_recorded(path: str, archive: Any, files: list[str], key: str, i: int) -> np.ndarray:
    """Recorded array ``key`` of episode ``i``: present and numeric (shapes are checked with the
    episodes, by :meth:`Demonstrations.validate`)."""
    name = f"{key}_{i:03d}"
    if name not in files:
        raise DemonstrationFormatError(f"{path}: field {name!r} is missing (metadata.recorded)")
    value = _member(path, archive, name)
    if value.dtype.kind not in "fiu":
        raise DemonstrationFormatError(
            f"{path}: field {name!r} is a {value.dtype} array, expected float64"
        )
    return value


def _check_headers(
    path: str, headers: dict[str, tuple[tuple[int, ...], np.dtype]], lengths: list, width: int
) -> None:
    """Frame counts within ``COIL_MAX_FRAMES`` and every episode's header agreeing with the
    metadata, before any episode is inflated."""
    most = limit("FRAMES")
    if sum(lengths) > most:
        raise DemonstrationFormatError(
            f"{path}: metadata.episode_lengths add up to {sum(lengths):,} frames, more than "
            f"{most:,} (the limit is COIL_MAX_FRAMES)"
        )
    for i, length in enumerate(lengths):
        key = f"episode_{i:03d}"
        if key not in headers:
            continue  # missing, or no .npy: _read_episode names it
        shape, dtype = headers[key]
        if dtype.kind not in "fiu" or len(shape) != 2:
            raise DemonstrationFormatError(
                f"{path}: field {key!r} is a {dtype} array of shape {shape}, expected "
                f"float64 of shape ({length}, {width})"
            )
        if shape[0] != length:
            raise DemonstrationFormatError(
                f"{path}: field {key!r} has {shape[0]} frames, metadata says {length}"
                " (truncated file?)"
            )


def _read_metadata(
    path: str, archive: Any, files: list[str], headers: dict[str, Any] | None = None
) -> Any:
    """The ``metadata`` member decoded: one JSON string, format and version this coil reads."""
    if "metadata" not in files:
        raise DemonstrationFormatError(f"{path}: missing field 'metadata'")
    shape, dtype = (headers or {}).get("metadata", ((), np.dtype("U1")))
    if dtype.itemsize * math.prod(shape) > limit("RUN_FILE_BYTES"):
        raise DemonstrationFormatError(
            f"{path}: field 'metadata' is {dtype.itemsize * math.prod(shape):,} bytes, more than "
            f"{limit('RUN_FILE_BYTES'):,} (the limit is COIL_MAX_RUN_FILE_BYTES)"
        )
    raw_meta = _member(path, archive, "metadata")
    if raw_meta.shape != () or raw_meta.dtype.kind != "U":
        raise DemonstrationFormatError(
            f"{path}: field 'metadata' is a {raw_meta.dtype} array of shape {raw_meta.shape}, "
            "expected one JSON string"
        )
    try:  # coil.io's limits: nesting, duplicate keys, integer range
        meta = parse_json_bounded(str(raw_meta[()]), f"{path}: field 'metadata'")
    except CoilError as exc:
        raise DemonstrationFormatError(one_line(exc, 600).partition(": ")[2]) from None
    if not isinstance(meta, dict):
        raise DemonstrationFormatError(
            f"{path}: field 'metadata' must be a JSON object, got {type(meta).__name__}"
        )
    if meta.get("format") != FORMAT:
        raise DemonstrationFormatError(
            f"{path}: metadata.format is {meta.get('format')!r}, expected {FORMAT!r}"
        )
    version = meta.get("format_version")
    if isinstance(version, bool) or version not in READ_VERSIONS:
        raise DemonstrationFormatError(
            f"{path}: metadata.format_version is {version!r}; this coil reads versions "
            f"{', '.join(map(str, READ_VERSIONS))}"
        )
    if version == 1 and "recorded" in meta:
        raise DemonstrationFormatError(f"{path}: metadata.recorded needs format_version 2")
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
    recorded = meta.get("recorded", [])
    if (
        not isinstance(recorded, list)
        or not all(isinstance(k, str) and k in RECORDED for k in recorded)
        or len(set(recorded)) != len(recorded)
    ):
        raise DemonstrationFormatError(
            f"{path}: metadata.recorded must list distinct names of {sorted(RECORDED)}"
        )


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


def jsonable(value: Any) -> Any:
    """``value`` with NumPy arrays and scalars as lists and numbers, so JSON can hold it (a
    provenance written here or into a Minari dataset's metadata)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
