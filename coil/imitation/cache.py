"""On-disk cache for pre-trained models (SAIL's VAE and inverse dynamics).

The authors' code cached these by environment name alone, so runs with different demonstration
sets silently shared one model. Here the key is the SHA-256 of a canonical JSON of
*everything that changes the result*: the demonstration content hash, the body, the feature
names, the training settings (including a hash of any other training data) and the seed.
:func:`cache_key` refuses key parts that lack any of these.

Files are ``<directory>/<key>.pt`` (a ``torch.save`` of a state dict: tensors and plain values,
loaded back with ``weights_only=True``, so a cache file cannot run code), ``<key>.sha256`` (its
checksum, verified on every load: a damaged entry is rebuilt with a one-line notice) and
``<key>.json`` beside it, the readable key parts. Every write goes through
:func:`coil.io.write_bytes_atomic` (temporary file + rename: an interrupted write leaves the
previous file), so concurrent runs at worst train the same model twice.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from coil.io import json_bytes, sha256_bytes, torch_bytes, write_bytes_atomic, write_text_atomic

CACHE_VERSION = 1
REQUIRED_KEY_PARTS: tuple[str, ...] = ("demo_hash", "body", "feature_names", "settings", "seed")


def _canonical(value: Any, where: str) -> Any:
    """JSON-ready copy of ``value``; tuples become lists, numpy scalars Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"cache key part {where} has type {type(value).__name__}; use plain values")


def cache_key(key_parts: Mapping[str, Any]) -> str:
    """SHA-256 hex digest of the canonical JSON of ``key_parts`` (plus the cache version)."""
    missing = [k for k in REQUIRED_KEY_PARTS if k not in key_parts]
    if missing:
        raise ValueError(
            f"cache key parts lack {missing}; a pre-trained model depends on the demonstrations, "
            f"the body, the features, the settings and the seed, never on the env name alone"
        )
    canon = _canonical({**key_parts, "cache_version": CACHE_VERSION}, "key_parts")
    text = json.dumps(canon, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return sha256_bytes(text.encode())


def array_hash(*arrays: Any) -> str:
    """SHA-256 of arrays' shapes, dtypes and bytes: names training data other than demos."""
    h = hashlib.sha256()
    for a in arrays:
        if isinstance(a, torch.Tensor):
            a = a.detach().cpu().numpy()
        a = np.ascontiguousarray(a)
        h.update(json.dumps([list(a.shape), str(a.dtype)]).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def pretrain_key_parts(
    kind: str,
    demos: Any,
    body: str,
    settings: Mapping[str, Any],
    seed: int | None,
    feature_names: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Key parts for a model pre-trained with ``demos`` (a ``Demonstrations``) on ``body``."""
    names = feature_names if feature_names is not None else demos.feature_names
    return {
        "kind": kind,
        "demo_hash": demos.content_hash(),
        "body": body,
        "feature_names": list(names),
        "settings": dict(settings),
        "seed": seed,
    }


def _notice(message: str) -> None:
    """A one-line notice on stderr (a cache entry is being rebuilt)."""
    print(f"coil: notice: {' '.join(message.split())}", file=sys.stderr, flush=True)


def _read_entry(path: Path, digest_path: Path) -> dict[str, Any] | None:
    """The cached state dict at ``path`` if its sha256 matches the one recorded beside it;
    otherwise None, after a one-line notice saying why it is rebuilt."""
    if not digest_path.exists():
        _notice(f"rebuilding cache entry {path}: it has no recorded sha256 ({digest_path.name})")
        return None
    raw = path.read_bytes()
    recorded = digest_path.read_text().split()[0] if digest_path.read_text().strip() else ""
    actual = sha256_bytes(raw)
    if actual != recorded:
        _notice(
            f"rebuilding cache entry {path}: its sha256 {actual[:16]}… differs from the "
            f"recorded {recorded[:16]}… (damaged file)"
        )
        return None
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # a foreign file with a matching digest: rebuild it
        _notice(f"rebuilding unreadable cache entry {path}: {type(exc).__name__}")
        return None
    if not isinstance(state, dict):
        _notice(f"rebuilding cache entry {path}: not a state dict")
        return None
    return state


def load_or_train(
    key_parts: Mapping[str, Any],
    train_fn: Callable[[], Mapping[str, Any]],
    directory: str | os.PathLike,
) -> tuple[dict[str, Any], bool]:
    """The cached state dict for ``key_parts``, or ``train_fn()``'s result, saved for next time.

    Returns ``(state_dict, from_cache)``. Tensors come back on the CPU; ``load_state_dict``
    copies them to the model's device. Each entry's sha256 is stored beside it
    (``<key>.sha256``) and checked on load: a damaged, unreadable or unrecorded entry is
    retrained and replaced, with a one-line notice on stderr.
    """
    key = cache_key(key_parts)
    directory = Path(directory)
    path = directory / f"{key}.pt"
    digest_path = directory / f"{key}.sha256"
    if path.exists():
        state = _read_entry(path, digest_path)
        if state is not None:
            return state, True
    state = dict(train_fn())
    directory.mkdir(parents=True, exist_ok=True)
    canon = _canonical(dict(key_parts), "key_parts")
    digest = write_bytes_atomic(path, torch_bytes(state))
    write_text_atomic(digest_path, f"{digest}  {path.name}\n")
    write_bytes_atomic(directory / f"{key}.json", json_bytes(canon, sort_keys=True))
    return state, False


def load_or_train_module(
    module: nn.Module,
    key_parts: Mapping[str, Any],
    fit_fn: Callable[[], Any],
    directory: str | os.PathLike,
) -> bool:
    """Load ``module``'s weights from the cache, or run ``fit_fn()`` (which trains ``module`` in
    place) and cache them. Returns True on a cache hit."""

    def train() -> dict[str, Any]:
        fit_fn()
        return {k: v.detach().cpu() for k, v in module.state_dict().items()}

    state, hit = load_or_train(key_parts, train, directory)
    if hit:
        module.load_state_dict(state)
    return hit
