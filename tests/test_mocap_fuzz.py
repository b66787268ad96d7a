"""Corrupted copies of real CMU files: the readers either succeed or raise MocapFormatError.

Each example applies one to three corruptions (deleted, duplicated or swapped lines, a mangled
character in a number, truncation, inserted random bytes, a changed line end) to a real file: the
skeleton ``07.asf`` and the first frames of ``07_01.amc`` (kept short so examples are fast).
Derandomized, so a failure reproduces.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coil.demos.mocap import MocapFormatError, parse_amc, parse_asf, reference_pose

# The real files shipped with the tests (whole 07.asf, the first frames of 07_01.amc).
CMU_DIR = Path(__file__).resolve().parent / "fixtures" / "cmu"
FRAMES = 3
FUZZ = settings(
    max_examples=60, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def _real(name: str) -> bytes:
    return (CMU_DIR / name).read_bytes()


def _short_amc() -> bytes:
    """Header and the first FRAMES frames of 07_01.amc."""
    lines = _real("07_01.amc").split(b"\n")
    end = lines.index(str(FRAMES + 1).encode())
    return b"\n".join(lines[:end]) + b"\n"


@st.composite
def corruption(draw, data: bytes) -> bytes:
    lines = data.split(b"\n")
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(
            st.sampled_from(["delete", "duplicate", "swap", "mangle", "truncate", "bytes", "crlf"])
        )
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "delete" and len(lines) > 1:
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "mangle" and lines[i]:
            k = draw(st.integers(0, len(lines[i]) - 1))
            new = draw(
                st.sampled_from(
                    [b"", b"x", b"-", b".", b"e", b"9", b" ", b"nan", b"1e999", b"(", b"#"]
                )
            )
            lines[i] = lines[i][:k] + new + lines[i][k + 1 :]
        elif kind == "truncate":
            flat = b"\n".join(lines)
            lines = flat[: draw(st.integers(0, len(flat)))].split(b"\n")
        elif kind == "bytes":
            k = draw(st.integers(0, len(lines[i])))
            lines[i] = lines[i][:k] + draw(st.binary(min_size=1, max_size=6)) + lines[i][k:]
        elif kind == "crlf":
            lines[i] = lines[i] + b"\r"
    return b"\n".join(lines)


class _Files:
    """A private folder for the corrupted copies (hypothesis reruns one test many times)."""

    def __init__(self) -> None:
        self.dir = tempfile.TemporaryDirectory(prefix="coil-mocap-fuzz-")

    def write(self, name: str, data: bytes) -> Path:
        path = Path(self.dir.name) / name
        path.write_bytes(data)
        return path


@pytest.fixture(scope="module")
def files():
    f = _Files()
    yield f
    f.dir.cleanup()


@pytest.fixture(scope="module")
def skeleton():
    return parse_asf(CMU_DIR / "07.asf")


def test_fuzz_amc(files, skeleton):
    base = _short_amc()
    assert parse_amc(files.write("base.amc", base), skeleton).num_frames == FRAMES

    @FUZZ
    @given(data=corruption(base))
    def check(data: bytes) -> None:
        path = files.write("07_01.amc", data)
        try:
            motion = parse_amc(path, skeleton)
        except MocapFormatError as exc:
            assert str(exc).startswith(str(path))
            return
        assert motion.num_frames >= 1
        for bone, values in motion.values.items():
            assert values.shape == (motion.num_frames, skeleton.channels(bone))
            assert np.all(np.isfinite(values))

    check()


def test_fuzz_asf(files):
    base = _real("07.asf")

    @FUZZ
    @given(data=corruption(base))
    def check(data: bytes) -> None:
        path = files.write("07.asf", data)
        try:
            skeleton = parse_asf(path)
        except MocapFormatError as exc:
            assert str(exc).startswith(str(path))
            return
        pose = reference_pose(skeleton)  # a skeleton that parses is usable
        assert all(np.all(np.isfinite(p)) for p in pose.ends.values())

    check()
