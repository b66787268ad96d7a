"""Acclaim skeleton (``.asf``) reader.

The file is read line by line with ``#`` comments removed and either line end (LF or CRLF)
accepted. Everything the forward kinematics relies on is checked here, so that a bad file fails
with one error type, :class:`MocapFormatError`, whose message names the file, the line and what
was expected, instead of producing a silently wrong skeleton.

Sections: ``:version``, ``:name``, ``:documentation`` and ``:skin`` are optional; ``:units``
(``length`` and ``angle`` required, ``mass`` optional), ``:root``, ``:bonedata`` and
``:hierarchy`` are required. Bone degrees of freedom are rotations only (``rx ry rz``, as in
every CMU skeleton); translation and length dofs are rejected as unsupported.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

ROTATION_DOFS = ("rx", "ry", "rz")
ROOT_CHANNELS = ("TX", "TY", "TZ", "RX", "RY", "RZ")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_INFINITE = {"inf": np.inf, "+inf": np.inf, "-inf": -np.inf}


class MocapFormatError(ValueError):
    """A mocap file is malformed or does not fit its skeleton; names file, line and expectation."""

    def __init__(self, path: str, line: int | None, message: str) -> None:
        where = f"{path}:{line}" if line is not None else path
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line
        self.message = message

    def __reduce__(self):  # picklable across processes despite the 3-argument constructor
        return (type(self), (self.path, self.line, self.message))


@dataclass(frozen=True)
class Line:
    """One meaningful line of a text file: its 1-based number and its whitespace tokens."""

    number: int
    tokens: tuple[str, ...]


def read_lines(path: str | os.PathLike) -> tuple[str, list[Line]]:
    """Non-empty lines of ``path`` with comments removed (LF or CRLF line ends).

    Returns the path as text (for messages) and the lines. Bytes that are not ASCII/UTF-8 are a
    format error naming the line they are on.
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as f:
            raw = f.read()
    except IsADirectoryError as exc:
        raise MocapFormatError(name, None, "is a directory, expected a file") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise MocapFormatError(
            name, line, f"byte 0x{raw[exc.start]:02x} is not text (UTF-8)"
        ) from None
    lines = []
    for number, content in enumerate(text.split("\n"), start=1):
        content = content.split("#", 1)[0]
        tokens = tuple(content.split())
        if tokens:
            lines.append(Line(number, tokens))
    return name, lines


def parse_number(
    path: str, line: int, token: str, what: str, allow_infinite: bool = False
) -> float:
    """A decimal number (``nan`` and, unless allowed, infinities are errors)."""
    if allow_infinite and token.lower() in _INFINITE:
        return float(_INFINITE[token.lower()])
    if _NUMBER.fullmatch(token) is None:
        raise MocapFormatError(path, line, f"expected a number for {what}, got {token!r}")
    value = float(token)
    if not np.isfinite(value):
        raise MocapFormatError(
            path, line, f"{what} = {token} is out of range, expected a finite number"
        )
    return value


def _euler_order(path: str, line: int, token: str) -> str:
    if sorted(token.upper()) != ["X", "Y", "Z"]:
        raise MocapFormatError(
            path, line, f"expected a rotation order (a permutation of XYZ), got {token!r}"
        )
    return token.upper()


@dataclass(frozen=True)
class Bone:
    """One ASF bone, in file units (``length``) and radians (``axis``, ``limits``).

    Attributes:
        name: bone name (``lfemur`` ...).
        direction: unit vector (normalised on reading) in the skeleton's frame at zero pose.
        length: in file length units (see :attr:`Skeleton.metres_per_unit`).
        axis: Euler angles (radians) of the bone's local frame C, applied in ``axis_order``.
        axis_order: e.g. ``"XYZ"``: rotate about X first, then Y, then Z (fixed axes).
        dofs: rotation channels in AMC order, a subset of ``rx ry rz``.
        limits: ``(len(dofs), 2)`` lower/upper bounds in radians (``±inf`` allowed).
    """

    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dofs: tuple[str, ...]
    limits: np.ndarray


@dataclass(frozen=True)
class Skeleton:
    """An Acclaim skeleton: units, root, bones and hierarchy.

    Attributes:
        path: the file it came from.
        mass / length_unit: the ``:units`` values. ``length_unit`` multiplies inches: a length
            of ``v`` in the file is ``v / length_unit`` inches, i.e. ``v / length_unit * 0.0254``
            metres (CMU: ``length 0.45``, so one unit is 5.644 cm).
        angle_unit: ``"deg"`` or ``"rad"`` (angles here are already converted to radians).
        root_order: the AMC channels of the root, e.g. ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
        root_axis_order: rotation order of the root's RX/RY/RZ values and of ``orientation``.
        root_position: in file units; root_orientation: radians.
        bones: by name, in file order.
        children: parent name (``"root"`` or a bone) to child bone names, in file order.
    """

    path: str
    mass: float
    length_unit: float
    angle_unit: str
    root_order: tuple[str, ...]
    root_axis_order: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, Bone]
    children: dict[str, tuple[str, ...]]
    name: str | None = None  # the ``:name`` value (CMU files say "VICON")

    @property
    def metres_per_unit(self) -> float:
        """Metres per file length unit: ``0.0254 / length_unit`` (inches scaled by ``length``)."""
        return 0.0254 / self.length_unit

    def parent(self, bone: str) -> str:
        """The parent of ``bone`` (``"root"`` for the root's children)."""
        for parent, kids in self.children.items():
            if bone in kids:
                return parent
        raise KeyError(bone)

    def order(self) -> Iterator[str]:
        """Bone names parents-first (breadth-first from the root)."""
        queue = list(self.children.get("root", ()))
        while queue:
            bone = queue.pop(0)
            yield bone
            queue.extend(self.children.get(bone, ()))

    def channels(self, bone: str) -> int:
        """Number of AMC values on a line for ``bone`` (``"root"`` included)."""
        return len(self.root_order) if bone == "root" else len(self.bones[bone].dofs)


def parse_asf(path: str | os.PathLike) -> Skeleton:
    """Read an ASF file; every inconsistency raises :class:`MocapFormatError`."""
    name, lines = read_lines(path)
    return _AsfReader(name, lines).read()


class _AsfReader:
    """Section-by-section reader; ``self.i`` indexes the current line."""

    _TEXT_SECTIONS = (":documentation", ":skin")
    _REQUIRED = (":units", ":root", ":bonedata", ":hierarchy")
    _BONE_FIELDS = (
        "id",
        "name",
        "direction",
        "length",
        "axis",
        "dof",
        "limits",
        "bodymass",
        "cofmass",
    )

    def __init__(self, path: str, lines: list[Line]) -> None:
        self.path = path
        self.lines = lines
        self.i = 0

    def error(self, line: int | None, message: str) -> MocapFormatError:
        return MocapFormatError(self.path, line, message)

    def _end_line(self) -> int:
        return self.lines[-1].number if self.lines else 1

    def read(self) -> Skeleton:
        sections: dict[str, int] = {}  # keyword -> its line
        parsed: dict[str, Any] = {":name": None, ":units": {}, ":root": {}, ":bonedata": {}}
        while self.i < len(self.lines):
            line = self.lines[self.i]
            keyword = line.tokens[0].lower()
            if not keyword.startswith(":"):
                raise self.error(
                    line.number,
                    f"expected a section keyword (':units', ':root', ...), got {line.tokens[0]!r}",
                )
            if keyword in sections:
                raise self.error(
                    line.number,
                    f"section {keyword} appears twice (first on line {sections[keyword]})",
                )
            sections[keyword] = line.number
            self.i += 1
            parsed[keyword] = self._section(keyword, line, parsed)
        self._check_sections(sections)
        units, root, bones = parsed[":units"], parsed[":root"], parsed[":bonedata"]
        children = parsed[":hierarchy"]
        self._check_tree(bones, children, sections[":hierarchy"])
        scale = np.pi / 180.0 if units["angle"] == "deg" else 1.0
        return Skeleton(
            path=self.path,
            mass=float(units.get("mass", 1.0)),
            length_unit=float(units["length"]),
            angle_unit=str(units["angle"]),
            root_order=root["order"],
            root_axis_order=root["axis"],
            root_position=root["position"],
            root_orientation=root["orientation"] * scale,
            bones=bones,
            children=children,
            name=parsed[":name"],
        )

    def _section(self, keyword: str, header: Line, parsed: dict[str, Any]) -> Any:
        """What the section begun by ``header`` holds (:bonedata and :hierarchy read those
        before them in ``parsed``)."""
        if keyword in (":version", ":name"):
            if len(header.tokens) < 2:
                raise self.error(header.number, f"expected a value after {keyword}")
            return " ".join(header.tokens[1:])
        if keyword in self._TEXT_SECTIONS:
            self._skip_body()
            return None
        if keyword == ":units":
            return self._units(header)
        if keyword == ":root":
            return self._root(header)
        if keyword == ":bonedata":
            return self._bonedata(header, parsed[":units"])
        if keyword == ":hierarchy":
            return self._hierarchy(header, parsed[":bonedata"])
        raise self.error(
            header.number,
            f"unknown section {header.tokens[0]!r}, expected one "
            "of :version :name :units :documentation :root "
            ":bonedata :hierarchy :skin",
        )

    def _check_sections(self, sections: dict[str, int]) -> None:
        """Every required section present, in the order the later ones rely on."""
        missing = [s for s in self._REQUIRED if s not in sections]
        if missing:
            raise self.error(self._end_line(), f"missing section(s) {' '.join(missing)}")
        order_of = {s: sections[s] for s in self._REQUIRED}
        if not order_of[":units"] < order_of[":bonedata"] < order_of[":hierarchy"]:
            raise self.error(
                order_of[":hierarchy"], "expected :units, then :bonedata, then :hierarchy"
            )
        if order_of[":units"] > order_of[":root"]:
            raise self.error(order_of[":root"], "expected :units before :root")

    def _section_body(self) -> Iterator[Line]:
        """Lines up to the next section keyword."""
        while self.i < len(self.lines) and not self.lines[self.i].tokens[0].startswith(":"):
            yield self.lines[self.i]
            self.i += 1

    def _skip_body(self) -> None:
        for _ in self._section_body():
            pass

    def _units(self, header: Line) -> dict[str, object]:
        units: dict[str, object] = {}
        for line in self._section_body():
            key = line.tokens[0].lower()
            if len(line.tokens) != 2:
                raise self.error(
                    line.number,
                    f"expected '<unit> <value>' in :units, got {' '.join(line.tokens)!r}",
                )
            value = line.tokens[1]
            if key in units:
                raise self.error(line.number, f"unit {key!r} given twice")
            if key in ("mass", "length"):
                number = parse_number(self.path, line.number, value, f"units {key}")
                if number <= 0:
                    raise self.error(line.number, f"units {key} = {value}, expected > 0")
                units[key] = number
            elif key == "angle":
                if value.lower() not in ("deg", "rad"):
                    raise self.error(line.number, f"units angle is {value!r}, expected deg or rad")
                units[key] = value.lower()
            else:
                raise self.error(
                    line.number, f"unknown unit {line.tokens[0]!r}, expected mass, length or angle"
                )
        for key in ("length", "angle"):
            if key not in units:
                raise self.error(header.number, f":units has no '{key}' entry")
        return units

    def _root(self, header: Line) -> dict[str, object]:
        root: dict[str, object] = {}
        for line in self._section_body():
            key, values = line.tokens[0].lower(), line.tokens[1:]
            if key in root:
                raise self.error(line.number, f"root {key!r} given twice")
            if key == "order":
                order = tuple(v.upper() for v in values)
                bad = [v for v in order if v not in ROOT_CHANNELS]
                if not order or bad or len(set(order)) != len(order):
                    raise self.error(
                        line.number,
                        "expected root order channels, distinct, from "
                        f"{' '.join(ROOT_CHANNELS)}, got "
                        f"{' '.join(values)!r}",
                    )
                root[key] = order
            elif key == "axis":
                if len(values) != 1:
                    raise self.error(line.number, "expected one rotation order after 'axis'")
                root[key] = _euler_order(self.path, line.number, values[0])
            elif key in ("position", "orientation"):
                root[key] = self._vector(line, values, f"root {key}")
            else:
                raise self.error(
                    line.number,
                    f"unknown root entry {line.tokens[0]!r}, expected "
                    "order, axis, position or orientation",
                )
        for key in ("order", "axis", "position", "orientation"):
            if key not in root:
                raise self.error(header.number, f":root has no '{key}' entry")
        return root

    def _vector(self, line: Line, values: tuple[str, ...], what: str) -> np.ndarray:
        if len(values) != 3:
            raise self.error(line.number, f"expected 3 numbers for {what}, got {len(values)}")
        return np.array([parse_number(self.path, line.number, v, what) for v in values])

    def _bonedata(self, header: Line, units: dict[str, object]) -> dict[str, Bone]:
        if "angle" not in units:
            raise self.error(header.number, "expected :units (with 'angle') before :bonedata")
        scale = np.pi / 180.0 if units["angle"] == "deg" else 1.0
        bones: dict[str, Bone] = {}
        body = list(self._section_body())
        k = 0
        while k < len(body):
            line = body[k]
            if line.tokens != ("begin",):
                raise self.error(
                    line.number, f"expected 'begin' of a bone, got {' '.join(line.tokens)!r}"
                )
            start = k
            k += 1
            while k < len(body) and body[k].tokens[0].lower() not in ("end", "begin"):
                k += 1
            if k == len(body) or body[k].tokens != ("end",):
                where = body[k].number if k < len(body) else self._end_line()
                raise self.error(where, f"expected 'end' of the bone begun on line {line.number}")
            bone = self._bone(line, body[start + 1 : k], scale)
            if bone.name in bones or bone.name == "root":
                raise self.error(line.number, f"bone name {bone.name!r} is used twice")
            bones[bone.name] = bone
            k += 1
        if not bones:
            raise self.error(header.number, ":bonedata defines no bones")
        return bones

    def _bone(self, begin: Line, lines: list[Line], scale: float) -> Bone:
        fields, limit_lines = self._bone_fields(lines)
        for key in ("name", "direction", "length", "axis"):
            if key not in fields:
                raise self.error(begin.number, f"bone begun here has no '{key}'")
        name_line = fields["name"]
        if len(name_line.tokens) != 2:
            raise self.error(name_line.number, "expected one bone name after 'name'")
        name = name_line.tokens[1]
        direction = self._vector(
            fields["direction"], fields["direction"].tokens[1:], f"{name} direction"
        )
        length_line = fields["length"]
        if len(length_line.tokens) != 2:
            raise self.error(length_line.number, f"expected one number for {name} length")
        length = parse_number(
            self.path, length_line.number, length_line.tokens[1], f"{name} length"
        )
        if length < 0:
            raise self.error(length_line.number, f"{name} length = {length}, expected ≥ 0")
        norm = float(np.linalg.norm(direction))
        if norm < 1e-12:
            raise self.error(
                fields["direction"].number, f"{name} direction is zero, expected a unit vector"
            )
        axis_line = fields["axis"]
        if len(axis_line.tokens) != 5:
            raise self.error(axis_line.number, f"expected 'axis <3 angles> <order>' for {name}")
        axis = self._vector(axis_line, axis_line.tokens[1:4], f"{name} axis") * scale
        order = _euler_order(self.path, axis_line.number, axis_line.tokens[4])
        dofs = self._dofs(name, fields["dof"]) if "dof" in fields else ()
        limits = self._limits(name, dofs, limit_lines, scale)
        return Bone(name, direction / norm, length, axis, order, dofs, limits)

    def _bone_fields(self, lines: list[Line]) -> tuple[dict[str, Line], list[Line]]:
        """A bone's field lines by key, and its ``limits`` lines (continuations included)."""
        fields: dict[str, Line] = {}
        limit_lines: list[Line] = []
        previous = ""
        for line in lines:
            key = line.tokens[0].lower()
            if key.startswith("("):  # continuation of 'limits'
                if previous != "limits":
                    raise self.error(
                        line.number, "expected a bone field, got a limit outside 'limits'"
                    )
                limit_lines.append(line)
                continue
            previous = key
            if key in fields:
                raise self.error(line.number, f"bone field {key!r} given twice")
            if key not in self._BONE_FIELDS:
                raise self.error(line.number, f"unknown bone field {line.tokens[0]!r}")
            fields[key] = line
            if key == "limits":
                limit_lines.append(line)
        return fields, limit_lines

    def _dofs(self, name: str, dof_line: Line) -> tuple[str, ...]:
        dofs = tuple(t.lower() for t in dof_line.tokens[1:])
        unsupported = [d for d in dofs if d in ("tx", "ty", "tz", "l")]
        if unsupported:
            raise self.error(
                dof_line.number,
                f"{name} dof {' '.join(unsupported)}: only rotation dofs (rx ry rz) are supported",
            )
        if not dofs or any(d not in ROTATION_DOFS for d in dofs) or len(set(dofs)) != len(dofs):
            raise self.error(
                dof_line.number,
                f"expected distinct dofs from rx ry rz for "
                f"{name}, got {' '.join(dof_line.tokens[1:])!r}",
            )
        return dofs

    def _limits(
        self, name: str, dofs: tuple[str, ...], lines: list[Line], scale: float
    ) -> np.ndarray:
        if not lines:
            return np.tile([-np.inf, np.inf], (len(dofs), 1))
        if not dofs:
            raise self.error(lines[0].number, f"{name} has limits but no dof")
        first = lines[0]
        if len(first.tokens) == 1:  # 'limits' alone, the pairs on the following lines
            lines = lines[1:]
        pairs = []
        for line in lines:
            tokens = line.tokens[1:] if line.tokens[0].lower() == "limits" else line.tokens
            text = " ".join(tokens)
            match = re.fullmatch(r"\(\s*(\S+)\s+(\S+)\s*\)", text)
            if match is None:
                raise self.error(
                    line.number, f"expected a limit '(lower upper)' for {name}, got {text!r}"
                )
            lo, hi = (
                parse_number(self.path, line.number, v, f"{name} limit", allow_infinite=True)
                for v in match.groups()
            )
            if lo > hi:
                raise self.error(line.number, f"{name} limit ({lo} {hi}): lower > upper")
            pairs.append((lo * scale, hi * scale))
        if len(pairs) != len(dofs):
            where = (lines[-1] if lines else first).number
            raise self.error(
                where, f"{name} has {len(pairs)} limits for {len(dofs)} dofs, expected one per dof"
            )
        return np.array(pairs, dtype=np.float64)

    def _hierarchy(self, header: Line, bones: dict[str, Bone]) -> dict[str, tuple[str, ...]]:
        body = list(self._section_body())
        if not body or body[0].tokens != ("begin",):
            where = body[0].number if body else header.number
            raise self.error(where, "expected 'begin' after :hierarchy")
        if body[-1].tokens != ("end",):
            raise self.error(body[-1].number, "expected 'end' closing :hierarchy")
        children: dict[str, tuple[str, ...]] = {}
        parent_of: dict[str, str] = {}
        for line in body[1:-1]:
            parent, kids = line.tokens[0], line.tokens[1:]
            for bone in (parent, *kids):
                if bone != "root" and bone not in bones:
                    raise self.error(
                        line.number, f"unknown bone {bone!r} in :hierarchy (not in :bonedata)"
                    )
            if parent in children:
                raise self.error(line.number, f"{parent!r} lists its children twice")
            if not kids:
                raise self.error(line.number, f"expected children after {parent!r}")
            for kid in kids:
                if kid == "root":
                    raise self.error(line.number, "'root' cannot be a child")
                if kid in parent_of:
                    raise self.error(
                        line.number,
                        f"bone {kid!r} has two parents ({parent_of[kid]!r} and {parent!r})",
                    )
                parent_of[kid] = parent
            children[parent] = kids
        return children

    def _check_tree(
        self, bones: dict[str, Bone], children: dict[str, tuple[str, ...]], line: int
    ) -> None:
        reached: set[str] = set()
        queue = list(children.get("root", ()))
        while queue:
            bone = queue.pop()
            if bone in reached:
                raise self.error(line, f"the hierarchy has a cycle through {bone!r}")
            reached.add(bone)
            queue.extend(children.get(bone, ()))
        unreached = [b for b in bones if b not in reached]
        if unreached:
            raise self.error(
                line, f"bones not connected to the root in :hierarchy: {' '.join(unreached[:5])}"
            )
