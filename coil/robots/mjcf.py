"""Bring your own robot: a body from an MJCF file plus a small declarative body file (TOML).

The MJCF file is the robot at its reference body; the body file says which parameters ξ the
body has and what each one edits, where the markers are, the mass rule and the task (reward,
termination, observation). No Python is needed: ``coil rollout --body my.toml``,
``coil train --robot my.xml --body my.toml --demos my.npz``. ``examples/walker/walker.toml``
is a complete example (Gymnasium's Walker2d-v5 with six leg lengths).

The body file's keys (every one, with its default), how it addresses unnamed elements and how
a parameter edits the model are in the documentation: ``docs/robots.md`` (the site's *Robots and
body files* page). A malformed body file raises :class:`BodyFileError` naming the file, the key
and what was expected.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium
import mujoco
import numpy as np

from coil.errors import CoilError
from coil.io import parse_toml_bounded, read_text_bounded
from coil.robots.base import Limb, MarkerLayout, Robot, set_total_mass
from coil.robots.morphology import MorphologySpace

GYMNASIUM_PREFIX = "gymnasium:"
MARKER_SIZE = 0.02  # sites get (MARKER_SIZE, 0, 0): MuJoCo 3.3-3.4 take no shorter size
_TOP_KEYS = {
    "name",
    "mjcf",
    "frame_skip",
    "max_episode_steps",
    "root",
    "head",
    "parameters",
    "limbs",
    "mass",
    "placement",
    "task",
    "imitation",
}
_PARAM_KEYS = {"lengthen", "scale", "bounds", "default", "unit", "move"}
_TASK_KEYS = {
    "forward_joint",
    "forward_reward_weight",
    "ctrl_cost_weight",
    "healthy_reward",
    "reset_noise_scale",
    "exclude_qpos",
    "clip_qvel",
    "healthy",
    "forward_body",
    "contact_cost_weight",
    "contact_force_range",
    "contact_forces_in_observation",
    "reset_noise_qpos",
    "reset_noise_qvel",
    "healthy_state",
    "start_in_joint_ranges",
    "lateral_joint",
}
_HEALTHY_KEYS = {"joint", "coordinate", "range", "closed", "scale_with_height"}
# qpos and qvel entries of each joint type (a free joint's qpos: x y z qw qx qy qz)
_JOINT_SIZES = {
    int(mujoco.mjtJoint.mjJNT_FREE): (7, 6),
    int(mujoco.mjtJoint.mjJNT_BALL): (4, 3),
    int(mujoco.mjtJoint.mjJNT_SLIDE): (1, 1),
    int(mujoco.mjtJoint.mjJNT_HINGE): (1, 1),
}
RESET_NOISE = ("uniform", "normal")
_LENGTH_TYPES = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER))


class BodyFileError(CoilError):
    """A body file (or the MJCF it names) is malformed; the message names file, key, fix."""


# ------------------------------------------------------------------------------ the spec
@dataclass(frozen=True)
class Parameter:
    """One morphology parameter and what it edits."""

    name: str
    kind: str  # "lengthen" or "scale"
    geoms: tuple[str, ...]
    move: tuple[tuple[str, ...], ...]  # per geom: the bodies that follow it
    lower: float
    upper: float
    default: float
    unit: str


@dataclass(frozen=True)
class HealthyRange:
    """Coordinate ``coordinate`` of ``joint``'s qpos must stay in (low, high), or [low, high]
    when ``closed``."""

    joint: str
    low: float
    high: float
    scale_with_height: bool = False
    coordinate: int = 0
    closed: bool = False


@dataclass(frozen=True)
class TaskSpec:
    """The locomotion task of a body file (see the module docstring).

    Exactly one of ``forward_joint`` and ``forward_body`` is set. ``healthy_state`` is
    ``(low, high, skip)``: every entry of ``(qpos, qvel)`` after the first ``skip`` in the open
    range (Hopper-v5's state range; Ant-v5's finite-state check is ``(-inf, inf)``).
    """

    forward_joint: str | None
    forward_reward_weight: float = 1.0
    ctrl_cost_weight: float = 1e-3
    healthy_reward: float = 0.0
    reset_noise_scale: float = 5e-3
    exclude_qpos: int = 1
    clip_qvel: float | None = None
    healthy: tuple[HealthyRange, ...] = ()
    forward_body: str | None = None
    contact_cost_weight: float = 0.0
    contact_force_range: tuple[float, float] = (-np.inf, np.inf)
    contact_forces_in_observation: bool = False
    reset_noise_qpos: str = "uniform"
    reset_noise_qvel: str = "uniform"
    healthy_state: tuple[float, float, int] | None = None
    start_in_joint_ranges: bool = False
    lateral_joint: str | None = None  # a slide joint whose coordinate is y (Swimmer's slider2)


@dataclass(frozen=True)
class BodySpec:
    """A parsed, checked body file."""

    body_file: str
    mjcf_file: str
    name: str
    frame_skip: int
    max_episode_steps: int
    root: str
    head: str | None
    parameters: tuple[Parameter, ...]
    limbs: tuple[tuple[str, tuple[tuple[str, str], ...]], ...]  # (limb, ((marker, ref), ...))
    mass_rule: str
    mass_total: float | str | None
    keep_clearance: bool
    task: TaskSpec
    markers: tuple[str, ...] | None = None
    absorbing: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


def gymnasium_asset(name: str) -> Path:
    """The file ``name`` among Gymnasium's MuJoCo assets (found without importing its MuJoCo
    environments, which load OpenGL)."""
    return Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / name


def resolve_mjcf(ref: str | os.PathLike, base: Path | None = None) -> Path:
    """The MJCF file ``ref`` names: ``gymnasium:FILE`` (Gymnasium's MuJoCo assets) or a path,
    relative to ``base`` (the body file's directory) when given, else to the working directory."""
    text = os.fspath(ref)
    if text.startswith(GYMNASIUM_PREFIX):
        return gymnasium_asset(text[len(GYMNASIUM_PREFIX) :])
    path = Path(text).expanduser()
    return path if path.is_absolute() or base is None else base / path


#: A parameter's upper bound may be at most this many times the MJCF's own length (or 1, for a
#: scale): beyond that a body is no longer a variation of the robot.
MAX_BODY_FACTOR = 100.0
#: MuJoCo steps per environment step, and environment steps per episode, at most (a step of
#: 10¹⁸ MuJoCo steps never returns).
MAX_FRAME_SKIP = 1000
MAX_EPISODE_STEPS = 1_000_000


class _Reader:
    """Typed access to one body file's TOML with errors that name the file and the key."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, expected: str, got: Any = None) -> BodyFileError:
        found = "" if got is None else f", got {got!r}"
        return BodyFileError(f"{self.path}: {key}: expected {expected}{found}")

    def table(self, data: dict, key: str, where: str, allowed: set[str] | None) -> dict:
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise self.fail(f"{where}{key}", "a table", value)
        if allowed is not None:
            unknown = sorted(set(value) - allowed)
            if unknown:
                raise self.fail(
                    f"{where}{key}.{unknown[0]}", f"one of the keys {sorted(allowed)}", None
                )
        return value

    def number(self, data: dict, key: str, where: str, default: Any = ..., positive=False):
        if key not in data:
            if default is ...:
                raise self.fail(f"{where}{key}", "a number (the key is missing)")
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(f"{where}{key}", "a number", value)
        if not np.isfinite(value) or (positive and value <= 0):
            raise self.fail(f"{where}{key}", "a positive number" if positive else "finite", value)
        return float(value)

    def integer(
        self,
        data: dict,
        key: str,
        where: str,
        default: Any = ...,
        minimum: int = 1,
        maximum: int | None = None,
    ):
        allowed = (
            f"an integer ≥ {minimum}"
            if maximum is None
            else f"an integer in [{minimum}, {maximum}]"
        )
        if key not in data:
            if default is ...:
                raise self.fail(f"{where}{key}", f"an integer ≥ {minimum} (the key is missing)")
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.fail(f"{where}{key}", allowed, value)
        if maximum is not None and value > maximum:
            raise self.fail(f"{where}{key}", allowed, value)
        return value

    def string(self, data: dict, key: str, where: str, default: Any = ...) -> str:
        if key not in data:
            if default is ...:
                raise self.fail(f"{where}{key}", "a string (the key is missing)")
            return default
        value = data[key]
        if not isinstance(value, str) or not value:
            raise self.fail(f"{where}{key}", "a non-empty string", value)
        return value

    def names(self, data: dict, key: str, where: str, default: Any = ...) -> tuple[str, ...]:
        if key not in data:
            if default is ...:
                raise self.fail(f"{where}{key}", "a list of names (the key is missing)")
            return default
        value = data[key]
        if (
            not isinstance(value, list)
            or not value
            or not all(isinstance(v, str) and v for v in value)
        ):
            raise self.fail(f"{where}{key}", "a non-empty list of names", value)
        return tuple(value)

    def pair(self, data: dict, key: str, where: str, finite: bool = False) -> tuple[float, float]:
        """``[low, high]`` with low < high; ``finite``: no ±inf (a parameter's bounds; a task's
        ranges may be open-ended, as Hopper-v5's ``[0.7, inf]`` and Ant-v5's ``[-inf, inf]``)."""
        value = data.get(key)
        if (
            not isinstance(value, list)
            or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or (finite and not all(np.isfinite(v) for v in value))
            or not value[0] < value[1]
        ):
            expected = "[low, high]" + (", finite," if finite else "") + " with low < high"
            raise self.fail(f"{where}{key}", expected, value)
        return float(value[0]), float(value[1])


# ------------------------------------------------------------------------------ addresses
# Every element a body file refers to goes through find_element: a name, or for an unnamed
# element a path from its nearest named ancestor body (see "Addresses" in the module docstring).
_MEMBERS = {"body": "bodies", "geom": "geoms", "joint": "joints", "site": "sites"}
_SHOWN = 12  # candidates an error lists


class _Unresolved(LookupError):
    """An address that resolves to no element, or to two; the message says what exists there."""


def _position(members: list, element: Any) -> int:
    return next(i for i, m in enumerate(members) if m == element)


def element_address(element: Any, kind: str) -> str:
    """The canonical address of a spec element of ``kind``: its name, else ``NAME/i/j`` (a body:
    child indices below the nearest named ancestor) or ``BODY#k`` (the body's k-th of its kind)."""
    if element.name:
        return element.name
    if kind != "body":
        body = element.parent
        index = _position(getattr(body, _MEMBERS[kind]), element)
        return f"{element_address(body, 'body')}#{index}"
    steps = []
    while not element.name:
        steps.append(_position(element.parent.bodies, element))
        element = element.parent
    return "/".join([element.name, *(str(i) for i in reversed(steps))])


def _listing(elements: list, kind: str) -> str:
    shown = [element_address(e, kind) for e in elements[:_SHOWN]]
    return ", ".join(shown) + (" ..." if len(elements) > _SHOWN else "") if shown else "none"


def _follow(spec: mujoco.MjSpec, kind: str, address: str) -> Any:
    """The element a path address leads to; None when ``address`` is no path."""
    if kind == "body":
        head, *steps = address.split("/")
        if not steps or not all(s.isdecimal() for s in steps):
            return None
        element = spec.body(head) if head else None
        if element is None:
            raise _Unresolved(
                f"a body path from a named body, NAME/INDEX/... (no body named {head!r}; "
                f"named bodies: {_listing([b for b in spec.bodies if b.name], 'body')})"
            )
        for step in steps:
            children = element.bodies
            if int(step) >= len(children):
                raise _Unresolved(
                    f"a child index below body {element_address(element, 'body')!r} "
                    f"(its {len(children)} child bodies: {_listing(children, 'body')})"
                )
            element = children[int(step)]
        return element
    head, sep, index = address.rpartition("#")
    if not sep or not index.isdecimal():
        return None
    body = find_element(spec, "body", head)
    members = getattr(body, _MEMBERS[kind])
    if int(index) >= len(members):
        raise _Unresolved(
            f"a {kind} index of body {element_address(body, 'body')!r} "
            f"(its {len(members)} {kind}s: {_listing(members, kind)})"
        )
    return members[int(index)]


def find_element(spec: mujoco.MjSpec, kind: str, address: str) -> Any:
    """The one element of ``kind`` ("body", "geom", "joint", "site") at ``address`` in ``spec``.

    Raises LookupError (its message: what was expected and what exists there) when the address
    resolves to nothing, or to two elements (a name that is also another element's path).
    """
    named = getattr(spec, kind)(address) if address else None
    try:
        by_path = _follow(spec, kind, address)
    except _Unresolved:
        if named is None:
            raise
        return named
    if by_path is None:
        if named is None:
            every = list(getattr(spec, _MEMBERS[kind]))
            raise _Unresolved(
                f"a {kind} of the MJCF: its name, or for an unnamed one "
                f"{'NAME/INDEX/...' if kind == 'body' else 'BODY#INDEX'} "
                f"({kind} addresses: {_listing(every, kind)})"
            )
        return named
    if named is not None and named != by_path:
        raise _Unresolved(
            f"one {kind}, not two: the {kind} named {address!r} and the {kind} at the path "
            f"{address!r} differ (rename one)"
        )
    return by_path


def _check_name(r: _Reader, spec: mujoco.MjSpec, kind: str, address: Any, key: str) -> str:
    """The canonical address of the one ``kind`` element ``address`` names (see
    :func:`find_element`); a body-file error naming ``key`` when there is none or two."""
    if not isinstance(address, str) or not address:
        raise r.fail(key, f"a {kind} name or address (a non-empty string)", address)
    try:
        return element_address(find_element(spec, kind, address), kind)
    except _Unresolved as exc:
        raise r.fail(key, str(exc), address) from None


def _parse_ref(r: _Reader, spec: mujoco.MjSpec, ref: Any, key: str) -> str:
    """A marker reference (``joint:ADDRESS``, ``geom:ADDRESS:end`` ...), canonical."""
    expected = (
        "body:NAME, joint:NAME, site:NAME, geom:NAME, geom:NAME:start or geom:NAME:end "
        "(NAME: a name, or an unnamed element's address)"
    )
    if not isinstance(ref, str):
        raise r.fail(key, expected, ref)
    parts = ref.split(":")
    if parts[0] not in _MEMBERS or len(parts) not in (2, 3):
        raise r.fail(key, expected, ref)
    if len(parts) == 3 and (parts[0] != "geom" or parts[2] not in ("start", "end")):
        raise r.fail(key, expected, ref)
    parts[1] = _check_name(r, spec, parts[0], parts[1], key)
    if len(parts) == 3 and int(find_element(spec, "geom", parts[1]).type) not in _LENGTH_TYPES:
        raise r.fail(key, f"a capsule or cylinder geom for geom:NAME:{parts[2]}", ref)
    return ":".join(parts)


def load_body(path: str | os.PathLike, mjcf: str | os.PathLike | None = None) -> BodySpec:
    """Parse and check the body file at ``path`` (its MJCF: ``mjcf``, else its ``mjcf`` key)."""
    file = Path(path).expanduser().resolve()
    if not file.is_file():
        raise BodyFileError(f"{file}: no such body file")
    stat = file.stat()
    return _load_body(str(file), stat.st_mtime_ns, None if mjcf is None else os.fspath(mjcf))


@functools.lru_cache(maxsize=32)
def _load_body(path: str, _mtime: int, mjcf: str | None) -> BodySpec:
    file = Path(path)
    r = _Reader(file)
    data = _read_toml(r)
    model_file, spec = _load_mjcf(r, data, mjcf)
    root = _check_name(r, spec, "body", r.string(data, "root", ""), "root")
    head = data.get("head")
    if head is not None:
        head = _parse_ref(r, spec, head, "head")

    params_table = r.table(data, "parameters", "", None)
    if not params_table:
        raise r.fail("parameters", "at least one [parameters.NAME] table")
    edited: dict[str, str] = {}
    parameters = [_parse_parameter(r, spec, n, p, edited) for n, p in params_table.items()]
    limbs = _parse_limbs(r, spec, r.table(data, "limbs", "", None))
    rule, total = _parse_mass(r, r.table(data, "mass", "", {"rule", "total"}))
    placement = r.table(data, "placement", "", {"keep_clearance"})
    keep = placement.get("keep_clearance", False)
    if not isinstance(keep, bool):
        raise r.fail("placement.keep_clearance", "true or false", keep)

    task = _parse_task(r, spec, r.table(data, "task", "", _TASK_KEYS))
    imitation = r.table(data, "imitation", "", {"markers", "absorbing"})
    markers = r.names(imitation, "markers", "imitation.", None)
    absorbing = imitation.get("absorbing", bool(task.healthy))
    if not isinstance(absorbing, bool):
        raise r.fail("imitation.absorbing", "true or false", absorbing)
    name = r.string(data, "name", "", file.stem)
    return BodySpec(
        body_file=str(file),
        mjcf_file=str(model_file),
        name=name,
        frame_skip=r.integer(data, "frame_skip", "", maximum=MAX_FRAME_SKIP),
        max_episode_steps=r.integer(data, "max_episode_steps", "", maximum=MAX_EPISODE_STEPS),
        root=root,
        head=head,
        parameters=tuple(parameters),
        limbs=limbs,
        mass_rule=rule,
        mass_total=total,
        keep_clearance=keep,
        task=task,
        markers=markers,
        absorbing=absorbing,
    )


def _read_toml(r: _Reader) -> dict[str, Any]:
    """The body file's TOML, with no key outside :data:`_TOP_KEYS`."""
    try:  # coil.io's limits: size, nesting, integer range
        data = parse_toml_bounded(read_text_bounded(r.path, "body file"), str(r.path))
    except CoilError as exc:
        raise BodyFileError(str(exc)) from None
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise r.fail(unknown[0], f"one of the keys {sorted(_TOP_KEYS)}")
    return data


def _load_mjcf(r: _Reader, data: dict[str, Any], mjcf: str | None) -> tuple[Path, mujoco.MjSpec]:
    """The MJCF file (``mjcf`` if given, else the body file's ``mjcf`` key) and its spec,
    checked to compile."""
    if mjcf is None and "mjcf" not in data:
        raise r.fail("mjcf", "the MJCF model file (or give it on the command line, --robot)")
    model_ref = mjcf if mjcf is not None else r.string(data, "mjcf", "")
    model_file = resolve_mjcf(model_ref, None if mjcf is not None else r.path.parent).resolve()
    if not model_file.is_file():
        if mjcf is not None:  # given in place of the body file's key (coil's --robot)
            raise BodyFileError(
                f"no such MJCF file {model_ref!r} ({model_file}), given for body file {r.path}"
            )
        raise r.fail("mjcf", "an MJCF file that exists", str(model_file))
    try:
        spec = mujoco.MjSpec.from_file(str(model_file))
        spec.compile()
    except Exception as exc:  # MuJoCo's parser and compiler errors
        raise BodyFileError(f"{model_file}: MuJoCo cannot load this MJCF ({exc})") from None
    return model_file, spec


def _parse_limbs(
    r: _Reader, spec: mujoco.MjSpec, table: dict
) -> tuple[tuple[str, tuple[tuple[str, str], ...]], ...]:
    """Each ``[limbs.NAME]`` table as ``(NAME, ((marker, reference), ...))``, base first."""
    if not table:
        raise r.fail("limbs", "at least one [limbs.NAME] table of markers")
    limbs = []
    for lname, markers in table.items():
        if not isinstance(markers, dict) or len(markers) < 2:
            raise r.fail(f"limbs.{lname}", "a table of at least two markers, the base first")
        refs = tuple(
            (m, _parse_ref(r, spec, ref, f"limbs.{lname}.{m}")) for m, ref in markers.items()
        )
        limbs.append((lname, refs))
    return tuple(limbs)


def _parse_mass(r: _Reader, mass: dict) -> tuple[str, float | str | None]:
    """The ``[mass]`` rule and, for ``total``, the total mass (a number or ``"default"``)."""
    rule = mass.get("rule", "density")
    if rule not in ("density", "total"):
        raise r.fail("mass.rule", "'density' or 'total'", rule)
    total: float | str | None = None
    if rule == "total":
        total = mass.get("total")
        if total != "default":
            total = r.number(mass, "total", "mass.", positive=True)
    return rule, total


def _parse_move(
    r: _Reader, spec: mujoco.MjSpec, p: dict, where: str, geoms: tuple[str, ...]
) -> tuple[tuple[str, ...], ...]:
    """Per geom, the canonical addresses of the bodies that follow it: its body's children
    (every child, or those ``move`` lists; each listed body must be a child of one of them)."""
    if p.get("move") == []:  # nothing follows: a free end (Swimmer's front segment)
        return tuple(() for _ in geoms)
    if "move" in p and (
        not isinstance(p["move"], list) or not all(isinstance(b, str) and b for b in p["move"])
    ):
        raise r.fail(
            f"{where}move", 'a list of child body names, or [] for none (move = ["leg"])', p["move"]
        )
    explicit = r.names(p, "move", where, None)
    children = [find_element(spec, "geom", g).parent.bodies for g in geoms]
    if explicit is None:
        return tuple(tuple(element_address(c, "body") for c in kids) for kids in children)
    chosen = [
        find_element(spec, "body", _check_name(r, spec, "body", b, f"{where}move"))
        for b in explicit
    ]
    for b, body in zip(explicit, chosen, strict=True):
        if not any(body in kids for kids in children):
            there = _listing([c for kids in children for c in kids], "body")
            raise r.fail(
                f"{where}move", f"child bodies of the bodies of {list(geoms)} ({there})", b
            )
    return tuple(
        tuple(element_address(b, "body") for b in chosen if b in kids) for kids in children
    )


def _parse_parameter(
    r: _Reader,
    spec: mujoco.MjSpec,
    pname: str,
    p: Any,
    edited: dict[str, str],
) -> Parameter:
    where = f"parameters.{pname}."
    if not isinstance(p, dict):
        raise r.fail(f"parameters.{pname}", "a table", p)
    unknown = sorted(set(p) - _PARAM_KEYS)
    if unknown:
        raise r.fail(f"{where}{unknown[0]}", f"one of the keys {sorted(_PARAM_KEYS)}")
    kinds = [k for k in ("lengthen", "scale") if k in p]
    if len(kinds) != 1:
        raise r.fail(f"parameters.{pname}", "exactly one of 'lengthen' or 'scale' (geom names)")
    kind = kinds[0]
    geoms = tuple(
        _check_name(r, spec, "geom", g, f"{where}{kind}") for g in r.names(p, kind, where)
    )
    for g in geoms:
        if g in edited:
            raise r.fail(f"{where}{kind}", f"a geom no other parameter edits ({edited[g]} does)", g)
        edited[g] = pname
        if kind == "lengthen" and int(find_element(spec, "geom", g).type) not in _LENGTH_TYPES:
            raise r.fail(f"{where}lengthen", "capsule or cylinder geoms", g)
    move = _parse_move(r, spec, p, where, geoms)
    lower, upper = r.pair(p, "bounds", where, finite=True)
    if kind == "lengthen":
        model = spec.compile()
        natural = 2.0 * float(model.geom_size[find_element(spec, "geom", geoms[0]).id, 1])
        if lower <= 0:
            raise r.fail(f"{where}bounds", "a positive lower bound (a length)", [lower, upper])
    else:
        natural = 1.0
        if lower <= 0:
            raise r.fail(f"{where}bounds", "a positive lower bound (a factor)", [lower, upper])
    if upper > MAX_BODY_FACTOR * natural:  # MuJoCo would build it; no simulation is sensible
        raise r.fail(
            f"{where}bounds",
            f"an upper bound at most {MAX_BODY_FACTOR:g} times the MJCF's ({natural:g})",
            [lower, upper],
        )
    default = r.number(p, "default", where, natural, positive=True)
    if not lower <= default <= upper:
        raise r.fail(f"{where}default", f"a value inside bounds [{lower}, {upper}]", default)
    unit = r.string(p, "unit", where, "m" if kind == "lengthen" else "x")
    return Parameter(pname, kind, geoms, tuple(move), lower, upper, default, unit)


def _joint_kind(spec: mujoco.MjSpec, address: str) -> tuple[int, str]:
    """The type of the joint at ``address``: an int and a word (free, ball, slide, hinge)."""
    kind = int(find_element(spec, "joint", address).type)
    return kind, mujoco.mjtJoint(kind).name.removeprefix("mjJNT_").lower()


def _parse_forward(r: _Reader, spec: mujoco.MjSpec, t: dict) -> tuple[str | None, str | None]:
    """``(forward_joint, forward_body)``, exactly one given: a slide joint (its coordinate is
    the forward motion) or a free joint (its x), or a body (its position's x)."""
    given = [k for k in ("forward_joint", "forward_body") if k in t]
    if len(given) != 1:
        raise r.fail(
            "task.forward_joint",
            "exactly one of forward_joint (a slide or free joint) and forward_body (a body)",
            given or None,
        )
    if given[0] == "forward_body":
        body = r.string(t, "forward_body", "task.")
        return None, _check_name(r, spec, "body", body, "task.forward_body")
    joint = _check_name(
        r, spec, "joint", r.string(t, "forward_joint", "task."), "task.forward_joint"
    )
    kind, word = _joint_kind(spec, joint)
    if kind not in (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_FREE)):
        raise r.fail(
            "task.forward_joint",
            f"a slide or free joint (the forward motion is its coordinate, or a free joint's x; "
            f"{joint!r} is a {word} joint; or give forward_body)",
            joint,
        )
    return joint, None


def _parse_healthy(r: _Reader, spec: mujoco.MjSpec, i: int, h: Any) -> HealthyRange:
    """One ``[[task.healthy]]`` entry; a joint with several coordinates (free: x y z qw qx qy
    qz, ball: qw qx qy qz) needs ``coordinate``, the index of the one checked."""
    where = f"task.healthy[{i}]."
    if not isinstance(h, dict) or set(h) - _HEALTHY_KEYS:
        raise r.fail(
            f"task.healthy[{i}]",
            "a table of joint, range, [coordinate], [closed], [scale_with_height]",
        )
    name = _check_name(r, spec, "joint", r.string(h, "joint", where), f"{where}joint")
    kind, word = _joint_kind(spec, name)
    size = _JOINT_SIZES[kind][0]
    if size > 1 and "coordinate" not in h:
        raise r.fail(
            f"{where}coordinate",
            f"the index 0 to {size - 1} of the coordinate checked ({name!r} is a {word} joint "
            f"with {size} qpos coordinates; a free joint's height is 2)",
        )
    coordinate = r.integer(h, "coordinate", where, 0, minimum=0)
    if coordinate >= size:
        raise r.fail(
            f"{where}coordinate",
            f"an integer 0 to {size - 1} ({name!r} is a {word} joint with {size} qpos coordinates)",
            coordinate,
        )
    low, high = r.pair(h, "range", where)
    flags = {k: h.get(k, False) for k in ("closed", "scale_with_height")}
    for key, value in flags.items():
        if not isinstance(value, bool):
            raise r.fail(f"{where}{key}", "true or false", value)
    return HealthyRange(name, low, high, flags["scale_with_height"], coordinate, flags["closed"])


def _parse_healthy_state(
    r: _Reader, spec: mujoco.MjSpec, t: dict
) -> tuple[float, float, int] | None:
    """``[task.healthy_state]`` as ``(low, high, skip)``, or ``None`` when absent."""
    if "healthy_state" not in t:
        return None
    table = r.table(t, "healthy_state", "task.", {"range", "skip"})
    low, high = r.pair(table, "range", "task.healthy_state.")
    skip = r.integer(table, "skip", "task.healthy_state.", 0, minimum=0)
    size = sum(sum(_JOINT_SIZES[int(j.type)]) for j in spec.joints)
    if skip >= size:
        raise r.fail(
            "task.healthy_state.skip",
            f"an integer below {size} (the model's qpos and qvel entries)",
            skip,
        )
    return low, high, skip


def _parse_noise(r: _Reader, t: dict) -> dict[str, str]:
    """``reset_noise_qpos`` and ``reset_noise_qvel``: each ``uniform`` (the default) or
    ``normal``."""
    noise = {
        k: r.string(t, k, "task.", "uniform") for k in ("reset_noise_qpos", "reset_noise_qvel")
    }
    for key, value in noise.items():
        if value not in RESET_NOISE:
            raise r.fail(
                f"task.{key}",
                "'uniform' (± reset_noise_scale) or 'normal' (reset_noise_scale × N(0, 1))",
                value,
            )
    return noise


def _parse_task(r: _Reader, spec: mujoco.MjSpec, t: dict) -> TaskSpec:
    joint, body = _parse_forward(r, spec, t)
    entries = t.get("healthy", [])
    if not isinstance(entries, list):
        raise r.fail("task.healthy", "[[task.healthy]] tables", entries)
    observe, in_ranges = (
        t.get(k, False) for k in ("contact_forces_in_observation", "start_in_joint_ranges")
    )
    for key, value in (
        ("contact_forces_in_observation", observe),
        ("start_in_joint_ranges", in_ranges),
    ):
        if not isinstance(value, bool):
            raise r.fail(f"task.{key}", "true or false", value)
    forces = (
        r.pair(t, "contact_force_range", "task.")
        if "contact_force_range" in t
        else (-np.inf, np.inf)
    )
    noise = _parse_noise(r, t)
    clip = _parse_clip(r, t)
    return TaskSpec(
        forward_joint=joint,
        forward_reward_weight=r.number(t, "forward_reward_weight", "task.", 1.0),
        ctrl_cost_weight=r.number(t, "ctrl_cost_weight", "task.", 1e-3),
        healthy_reward=r.number(t, "healthy_reward", "task.", 0.0),
        reset_noise_scale=r.number(t, "reset_noise_scale", "task.", 5e-3),
        exclude_qpos=r.integer(t, "exclude_qpos", "task.", 1, minimum=0),
        clip_qvel=clip,
        healthy=tuple(_parse_healthy(r, spec, i, h) for i, h in enumerate(entries)),
        forward_body=body,
        contact_cost_weight=r.number(t, "contact_cost_weight", "task.", 0.0),
        contact_force_range=forces,
        contact_forces_in_observation=observe,
        reset_noise_qpos=noise["reset_noise_qpos"],
        reset_noise_qvel=noise["reset_noise_qvel"],
        healthy_state=_parse_healthy_state(r, spec, t),
        start_in_joint_ranges=in_ranges,
        lateral_joint=_parse_lateral(r, spec, t),
    )


def _parse_clip(r: _Reader, t: dict) -> float | None:
    """``clip_qvel``: a positive bound, or ``inf`` (as no key) for no clipping."""
    clip = t.get("clip_qvel")
    if clip is None or (isinstance(clip, float) and clip == np.inf):
        return None
    if isinstance(clip, bool) or not isinstance(clip, int | float) or not 0 < clip < np.inf:
        raise r.fail(
            "task.clip_qvel", "a positive number, or inf (or no key) for no clipping", clip
        )
    return float(clip)


def _parse_lateral(r: _Reader, spec: mujoco.MjSpec, t: dict) -> str | None:
    """``lateral_joint``: a slide joint whose coordinate is the robot's y (the infos then hold
    ``y_position``, ``y_velocity`` and ``distance_from_origin``, as Swimmer-v5's)."""
    if "lateral_joint" not in t:
        return None
    where = "task.lateral_joint"
    joint = _check_name(r, spec, "joint", r.string(t, "lateral_joint", "task."), where)
    kind, word = _joint_kind(spec, joint)
    if kind != int(mujoco.mjtJoint.mjJNT_SLIDE):
        raise r.fail(
            where, f"a slide joint (its coordinate is y; {joint!r} is a {word} joint)", joint
        )
    return joint


# ------------------------------------------------------------------------------ the robot
def _lowest_point(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Height of the body's lowest point (geoms of bodies other than the world)."""
    lowest = np.inf
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:
            continue
        z, kind = data.geom_xpos[g, 2], int(model.geom_type[g])
        size = model.geom_size[g]
        if kind in _LENGTH_TYPES:
            axis_z = abs(data.geom_xmat[g].reshape(3, 3)[2, 2])
            reach = size[1] * axis_z + size[0]
        elif kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            reach = size[0]
        else:
            reach = model.geom_rbound[g]
        lowest = min(lowest, z - reach)
    return float(lowest)


class MjcfRobot(Robot):
    """A robot from an MJCF file and a body file (see the module docstring)."""

    def __init__(self, body: BodySpec) -> None:
        self.body = body
        self.name = body.name
        self.frame_skip = body.frame_skip
        ps = body.parameters
        self.space = MorphologySpace(
            names=tuple(p.name for p in ps),
            defaults=tuple(p.default for p in ps),
            lower=tuple(p.lower for p in ps),
            upper=tuple(p.upper for p in ps),
            units=tuple(p.unit for p in ps),
        )
        self.layout = MarkerLayout(
            limbs=tuple(Limb(name, tuple(m for m, _ in markers)) for name, markers in body.limbs),
            root_site="torso/root",
            head_site=None if body.head is None else "torso/head",
        )
        self._template = mujoco.MjSpec.from_file(body.mjcf_file)
        indexed = self._template.copy()
        reference = indexed.compile()
        self._reference = reference
        self._far = self._far_directions(indexed, reference)
        self._marked: mujoco.MjSpec | None = None  # the default body's compiled spec, for ids
        self._default_total = float(reference.body_mass.sum())
        data = mujoco.MjData(reference)
        mujoco.mj_kinematics(reference, data)
        self._default_clearance = _lowest_point(reference, data)
        self._default_height = self.standing_height(reference)

    @classmethod
    def from_files(
        cls, body: str | os.PathLike, mjcf: str | os.PathLike | None = None
    ) -> MjcfRobot:
        """The robot of body file ``body`` on MJCF ``mjcf`` (default: the file's ``mjcf``)."""
        return cls(load_body(body, mjcf=mjcf))

    def element_id(self, kind: str, address: str) -> int:
        """The id, in every model this robot builds, of the element at canonical ``address``
        (as the body spec holds it). The same for every ξ: edits move elements, never add,
        remove or reorder them, and the marker sites are added the same way each time."""
        if self._marked is None:
            self._marked = self.spec(self.space.default)
            self._marked.compile()
        return int(find_element(self._marked, kind, address).id)

    @staticmethod
    def _far_directions(spec: mujoco.MjSpec, model: mujoco.MjModel) -> dict[str, np.ndarray]:
        """Unit vector from the near to the far end of every capsule, in its body's frame, by
        geom address (``model`` is ``spec`` compiled).

        The near end is the one closer to the body's first joint anchor (its origin when the
        body has no joint): the end the segment hangs from.
        """
        out = {}
        for geom in spec.geoms:
            g = geom.id
            if int(model.geom_type[g]) not in _LENGTH_TYPES:
                continue
            name = element_address(geom, "geom")
            body = model.geom_bodyid[g]
            anchor = (
                model.jnt_pos[model.body_jntadr[body]]
                if model.body_jntnum[body] > 0
                else np.zeros(3)
            )
            axis = np.zeros(3)
            mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), model.geom_quat[g])
            centre = model.geom_pos[g]
            out[name] = (
                axis
                if np.linalg.norm(centre + axis - anchor) >= np.linalg.norm(centre - axis - anchor)
                else -axis
            )
        return out

    # ----- geometry of a spec's geoms -----
    @staticmethod
    def _centre_half(geom: mujoco.MjsGeom) -> tuple[np.ndarray, float]:
        ft = np.asarray(geom.fromto, dtype=np.float64)
        if not np.isnan(ft[0]):
            return (ft[:3] + ft[3:]) / 2, float(np.linalg.norm(ft[3:] - ft[:3]) / 2)
        return np.asarray(geom.pos, dtype=np.float64).copy(), float(geom.size[1])

    def _end(self, geom: mujoco.MjsGeom, which: str) -> np.ndarray:
        centre, half = self._centre_half(geom)
        address = element_address(geom, "geom")
        if address not in self._far:
            raise BodyFileError(
                f"{self.body.body_file}: geom {address!r} is not a capsule or cylinder; "
                f"expected one for geom:{address}:{which}"
            )
        sign = 1.0 if which == "end" else -1.0
        return centre + sign * half * self._far[address]

    def _lengthen(self, spec: mujoco.MjSpec, p: Parameter, value: float) -> None:
        s = value / p.default
        for address, moved in zip(p.geoms, p.move, strict=True):
            geom = find_element(spec, "geom", address)
            near, far = self._end(geom, "start"), self._end(geom, "end")
            gained = (far - near) * (s - 1.0)
            new_far = far + gained
            if not np.isnan(np.asarray(geom.fromto)[0]):
                ft = np.asarray(geom.fromto, dtype=np.float64)
                start_is_near = np.allclose(ft[:3], near)
                geom.fromto = (
                    np.concatenate([near, new_far]) if start_is_near else np.r_[new_far, near]
                )
            else:
                geom.pos = (near + new_far) / 2
                size = np.asarray(geom.size, dtype=np.float64).copy()
                size[1] = np.linalg.norm(new_far - near) / 2
                geom.size = size
            for body in moved:
                child = find_element(spec, "body", body)
                child.pos = np.asarray(child.pos) + gained

    @staticmethod
    def _scale(spec: mujoco.MjSpec, p: Parameter, value: float) -> None:
        for address, moved in zip(p.geoms, p.move, strict=True):
            geom = find_element(spec, "geom", address)
            geom.size = np.asarray(geom.size) * value
            geom.pos = np.asarray(geom.pos) * value
            ft = np.asarray(geom.fromto, dtype=np.float64)
            if not np.isnan(ft[0]):
                geom.fromto = ft * value
            for body in moved:
                child = find_element(spec, "body", body)
                child.pos = np.asarray(child.pos) * value

    def _marker_pos(self, spec: mujoco.MjSpec, ref: str) -> tuple[mujoco.MjsBody, np.ndarray]:
        kind, address, *end = ref.split(":")
        element = find_element(spec, kind, address)
        if kind == "body":
            return element, np.zeros(3)
        if kind in ("joint", "site"):
            return element.parent, np.asarray(element.pos, dtype=np.float64).copy()
        geom = element
        pos = self._centre_half(geom)[0] if not end else self._end(geom, end[0])
        return geom.parent, pos

    def spec(self, xi: np.ndarray) -> mujoco.MjSpec:
        spec = self._template.copy()
        for p, value in zip(self.body.parameters, xi, strict=True):
            if float(value) == p.default:
                continue  # the MJCF's own geometry, untouched
            if p.kind == "lengthen":
                self._lengthen(spec, p, float(value))
            else:
                self._scale(spec, p, float(value) / p.default)
        for limb, markers in self.body.limbs:
            for marker, ref in markers:
                body, pos = self._marker_pos(spec, ref)
                body.add_site(name=f"{limb}/{marker}", pos=pos, size=[MARKER_SIZE, 0, 0])
        find_element(spec, "body", self.body.root).add_site(
            name="torso/root", pos=[0, 0, 0], size=[MARKER_SIZE, 0, 0]
        )
        if self.body.head is not None:
            body, pos = self._marker_pos(spec, self.body.head)
            body.add_site(name="torso/head", pos=pos, size=[MARKER_SIZE, 0, 0])
        return spec

    def build(self, xi: np.ndarray | None = None) -> mujoco.MjModel:
        xi = (
            self.space.default if xi is None else self.space.validate(xi, f"{self.name} morphology")
        )
        spec = self.spec(xi)
        model = spec.compile()
        if self.body.keep_clearance and not np.array_equal(xi, self.space.default):
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            dz = self._default_clearance - _lowest_point(model, data)
            if abs(dz) > 1e-12:
                self._raise_root(spec, dz)
                model = spec.compile()
        self.finalize(model, xi)
        return model

    def _raise_root(self, spec: mujoco.MjSpec, dz: float) -> None:
        """Move the root body up by ``dz``; a vertical slide joint's reference moves with it,
        so its coordinate still reads the root's height."""
        root = find_element(spec, "body", self.body.root)
        while root.parent is not None and root.parent.name != "world":
            root = root.parent
        root.pos = np.asarray(root.pos) + [0.0, 0.0, dz]
        for joint in root.joints:
            axis = np.asarray(joint.axis, dtype=np.float64)
            if joint.type == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(
                axis / np.linalg.norm(axis), [0, 0, 1]
            ):
                joint.ref = joint.ref + dz

    def finalize(self, model: mujoco.MjModel, xi: np.ndarray) -> None:
        if self.body.mass_rule == "total":
            total = self.body.mass_total
            set_total_mass(model, self._default_total if total == "default" else float(total))

    def standing_height(self, model: mujoco.MjModel) -> float:
        """Height of the root body's origin above the body's lowest point at ``qpos0``."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        root = self.element_id("body", self.body.root)
        return float(data.xpos[root, 2] - _lowest_point(model, data))

    def height_ratio(self, model: mujoco.MjModel) -> float:
        """Standing height of ``model`` over the reference body's (healthy ranges scale by it)."""
        return self.standing_height(model) / self._default_height
