"""Fuzzing the demonstration format: a damaged or malformed ``.npz`` raises only
``DemonstrationFormatError`` (naming the file), never another exception, never a silent load
of different data.

Byte-level damage (truncation, flipped bits, garbage, overwritten runs of bytes) and structural
damage (metadata fields of the wrong type, missing or extra arrays, wrong dtypes and shapes),
all from fixed seeds.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coil.demos.format import FORMAT, FORMAT_VERSION, DemonstrationFormatError, Demonstrations

NAMES = ("a/knee/pos_norm/x", "a/knee/pos_norm/z", "a/tip/vel_rel/x")
FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _demos() -> Demonstrations:
    rng = np.random.default_rng(0)
    return Demonstrations(
        [rng.normal(size=(12, 3)), rng.normal(size=(9, 3))],
        NAMES,
        0.05,
        {"source": "fuzz", "seed": 0},
        [False, True],
    )


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> tuple[Path, bytes]:
    path = tmp_path_factory.mktemp("fuzz") / "good.npz"
    _demos().save(path)
    return path, path.read_bytes()


def _load_or_refuse(path: Path) -> Demonstrations | None:
    """Load ``path``; a refusal must be the format's error and name the file."""
    try:
        return Demonstrations.load(path)
    except DemonstrationFormatError as exc:
        assert str(path) in str(exc)
        assert "\n" not in str(exc)
        return None


def _same(a: Demonstrations, b: Demonstrations) -> bool:
    return (
        a.feature_names == b.feature_names
        and a.dt == b.dt
        and len(a) == len(b)
        and all(np.array_equal(x, y) for x, y in zip(a.episodes, b.episodes, strict=True))
    )


def _mutate_bytes(raw: bytes, rng: np.random.Generator) -> bytes:
    data = bytearray(raw)
    kind = rng.integers(5)
    if kind == 0:  # truncated
        return bytes(data[: rng.integers(0, len(data))])
    if kind == 1:  # a few flipped bits
        for _ in range(rng.integers(1, 4)):
            i = rng.integers(len(data))
            data[i] ^= 1 << int(rng.integers(8))
        return bytes(data)
    if kind == 2:  # a run of garbage bytes
        i = rng.integers(len(data))
        n = int(rng.integers(1, 64))
        data[i : i + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        return bytes(data[: len(raw)])
    if kind == 3:  # pure garbage
        return rng.integers(0, 256, int(rng.integers(0, 2048)), dtype=np.uint8).tobytes()
    # bytes cut out of the middle
    i = rng.integers(len(data))
    del data[i : i + int(rng.integers(1, 200))]
    return bytes(data)


def test_damaged_bytes_raise_only_the_format_error(good, tmp_path):
    path, raw = good
    original = Demonstrations.load(path)
    rng = np.random.default_rng(20240613)
    target = tmp_path / "damaged.npz"
    refused = 0
    cases = 600
    for _ in range(cases):
        target.write_bytes(_mutate_bytes(raw, rng))
        loaded = _load_or_refuse(target)
        if loaded is None:
            refused += 1
        else:  # only damage the zip format tolerates (e.g. in a comment) may load
            assert _same(loaded, original)
    assert refused > cases * 0.9


# ----- structural damage ------------------------------------------------------------------------
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=6,
)
META_KEYS = (
    "format",
    "format_version",
    "feature_names",
    "dt",
    "episode_lengths",
    "terminated",
    "provenance",
)


def _meta() -> dict:
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "feature_names": list(NAMES),
        "dt": 0.05,
        "episode_lengths": [12, 9],
        "terminated": [False, True],
        "provenance": {},
    }


def _write(path: Path, arrays: dict) -> None:
    np.savez(path, **arrays)


@FUZZ
@given(
    changes=st.dictionaries(st.sampled_from(META_KEYS), JSON | st.just("<drop>"), min_size=1),
)
def test_metadata_of_wrong_types_raises_only_the_format_error(changes, tmp_path):
    meta = _meta()
    for key, value in changes.items():
        if value == "<drop>":
            meta.pop(key, None)
        else:
            meta[key] = value
    rng = np.random.default_rng(1)
    arrays = {"episode_000": rng.normal(size=(12, 3)), "episode_001": rng.normal(size=(9, 3))}
    _write(tmp_path / "meta.npz", {"metadata": np.array(json.dumps(meta)), **arrays})
    _load_or_refuse(tmp_path / "meta.npz")


ARRAY = st.one_of(
    st.tuples(
        st.sampled_from(["f8", "f4", "i8", "u1", "bool", "c16", "U3", "S2", "m8[s]"]),
        st.lists(st.integers(0, 14), min_size=0, max_size=3),
    ),
    st.just(("missing", [])),
)


def _array(spec) -> np.ndarray | None:
    dtype, shape = spec
    if dtype == "missing":
        return None
    n = int(np.prod(shape)) if shape else 1
    return np.arange(n).astype(dtype).reshape(shape)


@FUZZ
@given(
    episodes=st.lists(ARRAY, min_size=0, max_size=4),
    metadata=st.one_of(
        st.just("ok"),
        st.just("missing"),
        st.sampled_from(["f8", "i8", "U5", "list"]),
    ),
    extra=st.booleans(),
)
def test_arrays_of_wrong_dtypes_and_shapes_raise_only_the_format_error(
    episodes, metadata, extra, tmp_path
):
    meta = _meta()
    arrays: dict[str, np.ndarray] = {}
    lengths = []
    for i, spec in enumerate(episodes):
        array = _array(spec)
        lengths.append(int(array.shape[0]) if array is not None and array.ndim else 0)
        if array is not None:
            arrays[f"episode_{i:03d}"] = array
    meta["episode_lengths"] = lengths
    meta["terminated"] = [False] * len(lengths)
    if metadata == "ok":
        arrays["metadata"] = np.array(json.dumps(meta))
    elif metadata == "list":
        arrays["metadata"] = np.array([json.dumps(meta)] * 2)
    elif metadata != "missing":
        arrays["metadata"] = np.zeros(2).astype(metadata)
    if extra:
        arrays["episode_999"] = np.zeros((3, 3))
    _write(tmp_path / "arrays.npz", arrays)
    loaded = _load_or_refuse(tmp_path / "arrays.npz")
    if loaded is not None:
        assert all(e.dtype == np.float64 and e.shape[1] == len(NAMES) for e in loaded.episodes)


@FUZZ
@given(member=st.sampled_from(["metadata", "episode_000", "episode_001"]), data=st.binary())
def test_a_garbled_member_of_a_valid_zip_raises_only_the_format_error(member, data, good, tmp_path):
    _, raw = good
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(raw)) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            body = data if info.filename == f"{member}.npy" else src.read(info.filename)
            dst.writestr(info.filename, body)
    target = tmp_path / "member.npz"
    target.write_bytes(out.getvalue())
    _load_or_refuse(target)


def test_not_an_npz_and_directories_are_refused(tmp_path):
    np.save(tmp_path / "single.npy", np.zeros(3))
    (tmp_path / "single.npz").write_bytes((tmp_path / "single.npy").read_bytes())
    with pytest.raises(DemonstrationFormatError, match="not a readable .npz"):
        Demonstrations.load(tmp_path / "single.npz")
    with pytest.raises(DemonstrationFormatError, match="is a directory"):
        Demonstrations.load(tmp_path)
    with pytest.raises(FileNotFoundError):
        Demonstrations.load(tmp_path / "absent.npz")
