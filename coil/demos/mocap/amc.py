"""Acclaim motion (``.amc``) reader, checked against its skeleton.

Layout: header keywords (``:FULLY-SPECIFIED`` required; ``:DEGREES`` or ``:RADIANS``, else the
skeleton's angle unit), then frames, each a frame number on its own line followed by one line per
bone that has degrees of freedom (``root`` included): ``<bone> <values...>`` with exactly as many
values as the skeleton gives that bone. Frame numbers must rise by one with no gap. Every
mismatch raises :class:`~coil.demos.mocap.asf.MocapFormatError` naming the file and line.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from coil.demos.mocap.asf import Line, MocapFormatError, Skeleton, parse_number, read_lines

CMU_FPS = 120.0


@dataclass(frozen=True)
class Motion:
    """Per-frame channel values of one trial, in file units.

    Attributes:
        path: the file it came from.
        frames: the frame numbers, consecutive.
        values: bone name (``"root"`` included) to a ``(T, channels)`` array, ordered as the
            skeleton's ``dof`` (``order`` for the root). Angles in ``angle_unit``; root
            translations in the skeleton's length unit.
        angle_unit: ``"deg"`` or ``"rad"``.
    """

    path: str
    frames: np.ndarray
    values: dict[str, np.ndarray]
    angle_unit: str

    @property
    def num_frames(self) -> int:
        return int(len(self.frames))

    def radians(self, bone: str) -> np.ndarray:
        """Rotation values of ``bone`` in radians (not for the root's translations)."""
        scale = np.pi / 180.0 if self.angle_unit == "deg" else 1.0
        return self.values[bone] * scale


def parse_amc(path: str | os.PathLike, skeleton: Skeleton) -> Motion:
    """Read an AMC file and check every frame against ``skeleton``."""
    name, lines = read_lines(path)
    expected = {"root": skeleton.channels("root")}
    expected.update({b: len(bone.dofs) for b, bone in skeleton.bones.items() if bone.dofs})
    k, angle_unit = _read_header(name, lines)
    frames, rows = _read_frames(name, lines[k:], lines[-1].number, skeleton, expected)
    values = {
        b: np.array(r, dtype=np.float64).reshape(len(frames), expected[b]) for b, r in rows.items()
    }
    return Motion(name, np.array(frames, dtype=np.int64), values, angle_unit or skeleton.angle_unit)


def _read_header(name: str, lines: list[Line]) -> tuple[int, str | None]:
    """The index of the first frame line and the angle unit the header gives (None: none)."""
    angle_unit: str | None = None
    fully_specified = False
    k = 0
    while k < len(lines) and lines[k].tokens[0].startswith(":"):
        line = lines[k]
        keyword = line.tokens[0].upper()
        if len(line.tokens) != 1:
            raise MocapFormatError(name, line.number, f"expected {keyword} alone on its line")
        if keyword == ":FULLY-SPECIFIED":
            fully_specified = True
        elif keyword in (":DEGREES", ":RADIANS"):
            unit = "deg" if keyword == ":DEGREES" else "rad"
            if angle_unit is not None and angle_unit != unit:
                raise MocapFormatError(name, line.number, "both :DEGREES and :RADIANS given")
            angle_unit = unit
        else:
            raise MocapFormatError(
                name,
                line.number,
                f"unknown header keyword {line.tokens[0]!r}"
                ", expected :FULLY-SPECIFIED, :DEGREES or "
                ":RADIANS",
            )
        k += 1
    if not fully_specified:
        where = lines[k].number if k < len(lines) else (lines[-1].number if lines else 1)
        raise MocapFormatError(
            name,
            where,
            "expected the header :FULLY-SPECIFIED before the "
            "first frame (only fully specified motions are read)",
        )
    return k, angle_unit


def _read_frames(
    name: str, lines: list[Line], last: int, skeleton: Skeleton, expected: dict[str, int]
) -> tuple[list[int], dict[str, list[list[float]]]]:
    """Frame numbers and, per bone, its rows of values; ``last`` is the file's last line."""
    frames: list[int] = []
    rows: dict[str, list[list[float]]] = {b: [] for b in expected}
    seen: dict[str, int] = {}  # bone -> its line in the current frame
    frame_line = 0
    for line in lines:
        head = line.tokens[0]
        if len(line.tokens) == 1 and head.isascii() and head.isdigit():
            number = int(head)
            if frames:
                _check_frame_complete(name, line.number, frames[-1], frame_line, expected, seen)
                if number != frames[-1] + 1:
                    raise MocapFormatError(
                        name,
                        line.number,
                        f"frame number {number} after {frames[-1]}, expected {frames[-1] + 1}",
                    )
            frames.append(number)
            frame_line = line.number
            seen = {}
            continue
        values = _bone_values(name, line, frames, skeleton, expected, seen)
        rows[head].append(values)
        seen[head] = line.number
    if not frames:
        raise MocapFormatError(name, last, "no frames, expected a frame number")
    _check_frame_complete(name, last, frames[-1], frame_line, expected, seen)
    return frames, rows


def _check_frame_complete(
    name: str, at: int, frame: int, frame_line: int, expected: dict[str, int], seen: dict[str, int]
) -> None:
    """The frame begun on ``frame_line`` gave every bone; ``at`` is the line that ends it."""
    missing = [b for b in expected if b not in seen]
    if missing:
        raise MocapFormatError(
            name,
            at,
            f"frame {frame} (line {frame_line}) lacks bone(s) "
            f"{' '.join(missing[:6])}{' ...' if len(missing) > 6 else ''}",
        )


def _bone_values(
    name: str,
    line: Line,
    frames: list[int],
    skeleton: Skeleton,
    expected: dict[str, int],
    seen: dict[str, int],
) -> list[float]:
    """The values of a ``<bone> <values...>`` line, checked against the skeleton and the frame."""
    head = line.tokens[0]
    if head.startswith(":"):
        raise MocapFormatError(name, line.number, f"header keyword {head!r} after the frames began")
    if not frames:
        raise MocapFormatError(
            name, line.number, f"expected a frame number, got {' '.join(line.tokens)[:40]!r}"
        )
    if head not in expected:
        what = (
            "has no degrees of freedom in the skeleton"
            if head in skeleton.bones
            else f"is not a bone of {skeleton.path}"
        )
        raise MocapFormatError(name, line.number, f"frame {frames[-1]}: {head!r} {what}")
    if head in seen:
        raise MocapFormatError(
            name,
            line.number,
            f"frame {frames[-1]}: bone {head!r} given twice (first on line {seen[head]})",
        )
    values = line.tokens[1:]
    if len(values) != expected[head]:
        raise MocapFormatError(
            name,
            line.number,
            f"frame {frames[-1]}: {head} has {len(values)} values, expected {expected[head]}",
        )
    return [parse_number(name, line.number, v, f"{head} value") for v in values]
