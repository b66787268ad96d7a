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

from coil.demos.mocap.asf import MocapFormatError, Skeleton, parse_number, read_lines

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

    frames: list[int] = []
    rows: dict[str, list[list[float]]] = {b: [] for b in expected}
    seen: dict[str, int] = {}
    frame_line = 0

    def close_frame(at: int) -> None:
        missing = [b for b in expected if b not in seen]
        if missing:
            raise MocapFormatError(
                name,
                at,
                f"frame {frames[-1]} (line {frame_line}) lacks bone(s) "
                f"{' '.join(missing[:6])}{' ...' if len(missing) > 6 else ''}",
            )

    for line in lines[k:]:
        head = line.tokens[0]
        if len(line.tokens) == 1 and head.isascii() and head.isdigit():
            number = int(head)
            if frames:
                close_frame(line.number)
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
        if head.startswith(":"):
            raise MocapFormatError(
                name, line.number, f"header keyword {head!r} after the frames began"
            )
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
        rows[head].append([parse_number(name, line.number, v, f"{head} value") for v in values])
        seen[head] = line.number
    if not frames:
        raise MocapFormatError(
            name, lines[-1].number if lines else 1, "no frames, expected a frame number"
        )
    close_frame(lines[-1].number)
    values = {
        b: np.array(r, dtype=np.float64).reshape(len(frames), expected[b]) for b, r in rows.items()
    }
    return Motion(name, np.array(frames, dtype=np.int64), values, angle_unit or skeleton.angle_unit)
