"""Bytes in and out of files, the same way everywhere in coil.

Every file coil writes goes through :func:`write_bytes_atomic` (a temporary file in the same
directory, then a rename: an interrupted write leaves the previous file; a full disk is an
``OSError`` naming the file), serialised by :func:`json_bytes` (strict JSON: NaN and infinities
as ``null``), :func:`torch_bytes` (equal content, equal bytes) or :func:`npz_bytes`. Every file
it reads back comes through :func:`read_json_object`, :func:`load_torch` (``weights_only=True``)
or :func:`load_npz` (no pickle), whose errors name the file and what was expected.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from coil.errors import CoilError, IntegrityError, one_line, quote

NO_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
_UMASK = os.umask(0o022)
os.umask(_UMASK)


# --------------------------------------------------------------------------------- writing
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
    """``torch.save`` of :func:`canonical` ``obj`` into memory (then written with
    :func:`write_bytes_atomic`): equal content gives equal bytes, so a resumed run's
    ``policy.pt`` is byte for byte the uninterrupted run's."""
    import torch  # here, not at the top: coil.io also serves readers that need no torch

    buf = io.BytesIO()
    torch.save(canonical(obj), buf)
    return buf.getvalue()


def canonical(obj: Any) -> Any:
    """``obj`` rebuilt so that pickling it depends on its values only.

    Pickle refers back to an object it has already written by identity, so two equal state
    dicts serialise differently when one shares a string or container the other holds twice
    (an optimiser's ``'lr'`` key is the interned literal in a fresh run, a new string after
    ``load_state_dict``). Here every string is interned, every container is new and every tensor
    owns its storage: no sharing but that of equal strings, in both."""
    import torch  # here, not at the top: coil.io also serves readers that need no torch

    if isinstance(obj, torch.Tensor):
        return obj.detach().clone()
    if isinstance(obj, str):
        return sys.intern(str(obj))
    if isinstance(obj, dict):
        return {canonical(k): canonical(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [canonical(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(canonical(v) for v in obj)
    return obj


def strict(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by ``None`` (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict(v) for v in value]
    return value


def json_bytes(value: Any, indent: int | None = 1, sort_keys: bool = False) -> bytes:
    """Strict JSON of ``value`` (:func:`strict`: NaN and infinities as ``null``)."""
    return json.dumps(strict(value), indent=indent, sort_keys=sort_keys, allow_nan=False).encode()


def npz_bytes(arrays: Mapping[str, Any]) -> bytes:
    """An uncompressed ``.npz`` of ``arrays`` in memory."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def write_text_atomic(path: str | os.PathLike, text: str) -> str:
    """:func:`write_bytes_atomic` of ``text`` (UTF-8); returns its sha256."""
    return write_bytes_atomic(path, text.encode())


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
    import torch  # here, not at the top: coil.io also serves readers that need no torch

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
        raise IntegrityError(f"{path}: not a readable .pt file ({one_line(exc)})") from exc


def load_npz(path: str | os.PathLike) -> dict[str, Any]:
    """Every array of an ``.npz`` (no pickle); an unreadable file is a :class:`CoilError`."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise IntegrityError(f"{path}: not a readable .npz file ({one_line(exc)})") from exc


# ------------------------------------------------------------------------------ TOML errors
_TOML_AT = re.compile(r"(?s)(.*) \(at (?:line (\d+), column (\d+)|end of document)\)")


def toml_error_text(exc: Exception, text: str) -> str:
    """A TOML syntax error (:class:`tomllib.TOMLDecodeError` on ``text``) as one line: where
    tomllib stopped (its line and column, the line's text quoted, so the number can be checked
    at a glance), and, when it stopped at the first character of a line, the line of the
    statement before it: a missing comma or bracket there is only found on the next line."""
    found = _TOML_AT.fullmatch(str(exc))
    if found is None:
        return str(exc)
    reason, lines = found.group(1), text.split("\n")
    if found.group(2) is None:
        last = _last_statement(lines, len(lines))
        return f"{reason} at the end of the file (last statement: line {last})"
    line, column = int(found.group(2)), int(found.group(3))
    source = lines[line - 1] if line <= len(lines) else ""
    message = f"line {line}, column {column}: {reason} (line {line}: {quote(source.strip())})"
    if line > 1 and not source[: column - 1].strip():
        before = _last_statement(lines, line - 1)
        if before:
            message += f", right after line {before}: {quote(lines[before - 1].strip())}"
    return message


def _last_statement(lines: list[str], end: int) -> int:
    """The number of the last line up to ``end`` with more than blanks or a comment (0: none)."""
    for number in range(end, 0, -1):
        if lines[number - 1].split("#", 1)[0].strip():
            return number
    return 0
