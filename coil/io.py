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
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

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
    """A JSON object from ``path``; anything else is a :class:`CoilError` naming the file.

    Read by :func:`read_text_bounded` and :func:`parse_json_bounded` (run files are coil's own,
    but a user can edit or replace them): at most ``COIL_MAX_RUN_FILE_BYTES``, nested at most
    ``COIL_MAX_DEPTH``, no key twice."""
    path = Path(path)
    text = read_text_bounded(path, what, limit("RUN_FILE_BYTES"))
    data = parse_json_bounded(text, f"{path}: {what}", max_int=MAX_STORED_INT)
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
    if path.is_file():  # sizes and headers first: no member inflates beyond its header
        try:
            npz_headers(path, str(path))
        except CoilError as exc:
            raise IntegrityError(str(exc)) from None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise IntegrityError(f"{path}: not a readable .npz file ({one_line(exc)})") from exc


# ------------------------------------------------------------------------- bounded readers
#: Defaults of the limits on what coil reads; each is overridden by the environment variable
#: ``COIL_MAX_<NAME>`` (a positive integer). They bound what an input may expand to before it
#: is expanded, so a hostile or damaged file is one line, not an exhausted memory.
LIMITS = {
    "DEPTH": 32,  # nesting of lists and mappings in any settings, body, manifest or metadata
    "TEXT_BYTES": 1 << 20,  # a text file of settings (--config, a body file, --set values)
    "RUN_FILE_BYTES": 64 << 20,  # a JSON file coil wrote into a run (manifest, state.json)
    "NPZ_BYTES": 1 << 30,  # one demonstrations or joint-angle .npz, on disk and inflated
    "FRAMES": 2_000_000,  # frames of one demonstrations file or joint-angle import
}
#: The largest integer a file of settings may hold (a signed 64-bit integer's range).
MAX_SETTING_INT = 2**63 - 1
#: The largest integer in a file coil wrote (random generator states are 128-bit).
MAX_STORED_INT = 2**256


def limit(name: str) -> int:
    """The limit ``name`` of :data:`LIMITS`, or the environment's ``COIL_MAX_<name>``."""
    variable = f"COIL_MAX_{name}"
    text = os.environ.get(variable, "").strip()
    if not text:
        return LIMITS[name]
    if not text.isdecimal() or len(text) > 19 or int(text) < 1:
        raise CoilError(f"{variable}={quote(text)}: expected a positive integer")
    return int(text)


def read_text_bounded(path: str | os.PathLike, what: str, max_bytes: int | None = None) -> str:
    """The UTF-8 text of ``path``, read at most ``max_bytes`` (default ``COIL_MAX_TEXT_BYTES``)
    so that ``/dev/zero`` or a 10 GB file is refused without being read to its end."""
    path = Path(path)
    max_bytes = limit("TEXT_BYTES") if max_bytes is None else max_bytes
    if path.is_dir():
        raise CoilError(f"{path}: {what} is a directory, expected a file")
    with path.open("rb") as f:  # FileNotFoundError passes through
        raw = f.read(max_bytes + 1)
    if len(raw) > max_bytes:
        raise CoilError(
            f"{path}: {what} is larger than {max_bytes:,} bytes (the limit; is this the right "
            "file?)"
        )
    try:
        return raw.decode()
    except UnicodeDecodeError:
        raise CoilError(f"{path}: {what} is not text (damaged file?)") from None


class _LongInt:
    """An integer literal too long to convert (Python refuses 4 300 digits): its digit count,
    so that :func:`check_tree` names the key holding it."""

    def __init__(self, text: str) -> None:
        self.digits = len(text.lstrip("+-"))


_INT_DIGITS = 80  # longer literals are never converted (MAX_STORED_INT has 78 digits)


def _json_int(text: str) -> int | _LongInt:
    return int(text) if len(text) <= _INT_DIGITS else _LongInt(text)


def _no_duplicates(where: str) -> Any:
    def hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                raise CoilError(f"{where}: the key {quote(key)} is given twice")
            out[key] = value
        return out

    return hook


_STRINGS = {
    "json": re.compile(r'"(?:[^"\\]|\\.)*"'),
    "toml": re.compile(
        r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*'
    ),
}
_BRACKETS = re.compile(r"[\[\]{}]")


def check_brackets(text: str, where: str, syntax: str = "json") -> None:
    """Refuse ``text`` whose brackets (outside strings and comments) nest deeper than
    ``COIL_MAX_DEPTH``, before a recursive parser meets them (10 000 levels are a
    ``RecursionError``)."""
    most = limit("DEPTH")
    depth = 0
    for match in _BRACKETS.finditer(_STRINGS[syntax].sub("", text)):
        depth += 1 if match.group() in "[{" else -1
        if depth > most:
            raise CoilError(f"{where}: nested deeper than {most} levels (COIL_MAX_DEPTH)")


def check_tree(data: Any, where: str, max_int: int = MAX_SETTING_INT) -> None:
    """Refuse parsed data nested deeper than ``COIL_MAX_DEPTH`` or holding an integer beyond
    ``±max_int``, naming the key (walked without recursion: the data may be deep)."""
    most = limit("DEPTH")
    stack: list[tuple[str, Any, int]] = [("", data, 0)]
    while stack:
        key, value, depth = stack.pop()
        if isinstance(value, dict | list | tuple):
            if depth >= most:
                raise CoilError(
                    f"{where}: {key or 'the top level'} is nested deeper than {most} levels "
                    "(COIL_MAX_DEPTH)"
                )
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for k, v in items:
                stack.append((f"{key}.{k}" if key else str(k), v, depth + 1))
        elif isinstance(value, _LongInt) or (
            isinstance(value, int) and not isinstance(value, bool) and abs(value) > max_int
        ):
            size = value.digits if isinstance(value, _LongInt) else len(str(abs(value)))
            raise CoilError(
                f"{where}: {key or 'the value'}: an integer of {size:,} digits is out of range "
                f"(at most {max_int:.3g} in size)"
            )


def parse_json_bounded(text: str, where: str, max_int: int = MAX_SETTING_INT) -> Any:
    """JSON ``text`` parsed within coil's limits: nesting, duplicate keys, integer range;
    ``where`` (the file, and what it is) starts every error line."""
    check_brackets(text, where, "json")
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicates(where), parse_int=_json_int)
    except json.JSONDecodeError as exc:
        raise CoilError(f"{where} is not valid JSON ({exc}; truncated file?)") from None
    check_tree(data, where, max_int)
    return data


_LONG_TOML_INT = re.compile(r"(?m)^\s*([\w.\"' -]+?)\s*=\s*[+-]?([0-9_]{%d,})" % _INT_DIGITS)  # noqa: UP031


def parse_toml_bounded(text: str, where: str) -> dict[str, Any]:
    """TOML ``text`` parsed within coil's limits (tomllib refuses duplicate keys itself); a
    syntax error is one line with its line and column (:func:`toml_error_text`)."""
    check_brackets(text, where, "toml")
    long_number = _LONG_TOML_INT.search(text)
    if long_number:
        digits = len(long_number.group(2))
        raise CoilError(
            f"{where}: {long_number.group(1).strip()}: an integer of {digits:,} digits is out "
            f"of range (at most {MAX_SETTING_INT:.3g} in size)"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CoilError(f"{where}: not valid TOML: {toml_error_text(exc, text)}") from None
    except ValueError as exc:  # an integer tomllib cannot convert
        raise CoilError(f"{where}: {one_line(exc)}") from None
    check_tree(data, where)
    return data


class BoundedYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader within coil's limits: no aliases (a 1 KB "billion laughs" expands
    to gigabytes), nesting at most ``COIL_MAX_DEPTH`` (the composer recurses), no key twice
    (PyYAML keeps the last silently) and no integer literal too long to convert."""

    where = "YAML"

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise CoilError(
                f"{self.where}: line {event.start_mark.line + 1}: YAML aliases (*name) are not "
                "read by coil; write the value out"
            )
        depth = getattr(self, "_depth", 0)
        if depth >= limit("DEPTH"):
            event = self.peek_event()
            raise CoilError(
                f"{self.where}: line {event.start_mark.line + 1}: nested deeper than "
                f"{limit('DEPTH')} levels (COIL_MAX_DEPTH)"
            )
        self._depth = depth + 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth = depth

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else id(key_node)
            if key in seen:
                raise CoilError(
                    f"{self.where}: line {key_node.start_mark.line + 1}: the key {quote(key)} "
                    "is given twice"
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: Any) -> Any:
        text = str(node.value).replace("_", "")
        if len(text) > _INT_DIGITS:
            return _LongInt(text)
        return super().construct_yaml_int(node)


BoundedYamlLoader.add_constructor("tag:yaml.org,2002:int", BoundedYamlLoader.construct_yaml_int)


def parse_yaml_bounded(
    text: str, where: str, loader: type[BoundedYamlLoader] = BoundedYamlLoader
) -> Any:
    """YAML ``text`` parsed by ``loader`` (a :class:`BoundedYamlLoader`) within coil's limits;
    a YAML syntax error is one line."""
    bound = type(loader.__name__, (loader,), {"where": where})
    try:
        data = yaml.load(text, Loader=bound)  # noqa: S506  (a SafeLoader: no objects)
    except yaml.YAMLError as exc:
        raise CoilError(f"{where}: not valid YAML ({' '.join(str(exc).split())})") from None
    check_tree(data, where)
    return data


# ------------------------------------------------------------------------------- archives
_NPY_MAGIC = b"\x93NUMPY"


def npz_headers(
    source: str | os.PathLike | bytes, where: str, max_bytes: int | None = None
) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Each ``.npy`` member's ``(shape, dtype)`` from the zip directory and the member's header,
    before any array is inflated; keys as ``np.load`` names them (no ``.npy``).

    Refused in one line naming ``where``: not a zip; members whose declared sizes add up to more
    than ``max_bytes`` (None: no total limit); an object (pickled) array; and a member whose
    inflated size disagrees with its header (a zip bomb, or a header that lies about its shape:
    NumPy would allocate what the header says first)."""
    import zipfile

    handle = io.BytesIO(source) if isinstance(source, bytes) else open(source, "rb")  # noqa: SIM115
    try:
        try:
            archive = zipfile.ZipFile(handle)
            members = archive.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
            raise CoilError(f"{where}: not a readable .npz file ({one_line(exc)})") from None
        total, out = 0, {}
        for info in members:
            total += info.file_size
            if max_bytes is not None and total > max_bytes:
                raise CoilError(
                    f"{where}: its arrays inflate to more than {max_bytes:,} bytes (member "
                    f"{quote(info.filename)} declares {info.file_size:,}); the limit is "
                    "COIL_MAX_NPZ_BYTES"
                )
            name = info.filename.removesuffix(".npy")
            out[name] = _npy_header(archive, info, f"{where}: field {quote(name)}")
        return {k: v for k, v in out.items() if v is not None}
    finally:
        handle.close()


def _npy_header(archive: Any, info: Any, where: str) -> tuple[tuple[int, ...], np.dtype] | None:
    """One member's ``(shape, dtype)``, checked against its declared size; None when the member
    is no ``.npy`` (NumPy hands such a member back as bytes; its reader refuses it)."""
    try:
        with archive.open(info) as member:
            if member.read(6) != _NPY_MAGIC:
                return None
            version = (member.read(1)[0], member.read(1)[0])
            reader = {
                (1, 0): np.lib.format.read_array_header_1_0,
                (2, 0): np.lib.format.read_array_header_2_0,
            }.get(version)
            if reader is None:
                raise ValueError(f"unknown .npy version {version}")
            shape, _, dtype = reader(member)
            header = member.tell()
    except Exception as exc:  # a damaged stream or header
        raise CoilError(f"{where} has an unreadable .npy header ({one_line(exc)})") from None
    if dtype.hasobject:
        raise CoilError(
            f"{where} is unreadable (it holds Python objects, a pickle; coil reads arrays with "
            "allow_pickle=False)"
        )
    expected = header + math.prod(shape) * dtype.itemsize
    if expected != info.file_size:
        raise CoilError(
            f"{where}: its header says {dtype} of shape {shape} ({expected:,} bytes) but the "
            f"archive says it inflates to {info.file_size:,} bytes (damaged or forged file)"
        )
    return tuple(shape), dtype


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
