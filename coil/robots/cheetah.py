"""HalfCheetah bodies with three (``cheetah3``) or two (``cheetah2``) segments per leg.

Both start from Gymnasium's ``HalfCheetah-v5`` model, parsed into an ``MjSpec`` and edited there.

Morphology: the capsule half-length of every leg segment (metres), bounds ``[1e-6, 2 × default]``.
Changing a length by the ratio ``s = new / default`` scales the segment's capsule centre and
half-length and the position of the child body by ``s``, so every child stays attached at the
segment's end and the segment keeps its direction. Radii are unchanged.

Mass rule: MuJoCo derives masses from the geometry (density 1000), then all masses and inertias
are scaled so the total stays 14 kg, as in Gymnasium's model and the paper authors' code. A longer
leg thus makes the rest of the body lighter.

``cheetah2`` derivation: each leg keeps its thigh and foot and drops its shin. The foot body, with
its joint (range, stiffness, damping, armature), geometry and actuator (gear) exactly as in
HalfCheetah-v5, is attached at the end of the thigh, where the shin used to start. The shin's
joint and actuator are removed, so the action space has 4 dimensions and the observation 13.
Total mass is held at 14 kg by the same rule.

Markers (sites): ``back/hip``, ``back/knee``, [``back/ankle``], ``back/tip`` and the same for
``front``; ``knee`` is the end of the thigh, ``ankle`` the end of the shin, ``tip`` the far end of
the foot capsule. A 3-segment leg with its shin at ~0 has knee and ankle at the same point, and
then reproduces a 2-segment leg's knee and tip.
"""

from __future__ import annotations

import functools
import warnings

import mujoco
import numpy as np

from coil.robots.base import Limb, MarkerLayout, Robot, capsule_far_end, set_total_mass
from coil.robots.mjcf import gymnasium_asset
from coil.robots.morphology import MorphologySpace

TOTAL_MASS = 14.0
MIN_LENGTH = 1e-6

# Capsule half-lengths of HalfCheetah-v5 (metres).
DEFAULT_HALF_LENGTHS = {
    "bthigh": 0.145,
    "bshin": 0.15,
    "bfoot": 0.094,
    "fthigh": 0.133,
    "fshin": 0.106,
    "ffoot": 0.07,
}
LEGS = {"back": ("bthigh", "bshin", "bfoot"), "front": ("fthigh", "fshin", "ffoot")}

_JOINT_ATTRS = (
    "type",
    "axis",
    "pos",
    "range",
    "limited",
    "stiffness",
    "damping",
    "armature",
    "solref_limit",
    "solimp_limit",
    "frictionloss",
    "margin",
    "springref",
    "ref",
)
_GEOM_ATTRS = (
    "type",
    "size",
    "pos",
    "quat",
    "rgba",
    "friction",
    "solimp",
    "solref",
    "contype",
    "conaffinity",
    "condim",
    "density",
    "margin",
    "gap",
    "priority",
    "solmix",
    "material",
    "group",
)


def half_cheetah_xml_path() -> str:
    return str(gymnasium_asset("half_cheetah.xml"))


@functools.cache
def _half_cheetah_xml() -> str:
    with open(half_cheetah_xml_path()) as f:
        return f.read()


def half_cheetah_spec() -> mujoco.MjSpec:
    """A fresh ``MjSpec`` of Gymnasium's HalfCheetah-v5, mass rule moved out of the compiler."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*settotalmass.*")
        spec = mujoco.MjSpec.from_string(_half_cheetah_xml())
    spec.compiler.settotalmass = -1  # applied after compilation by ``set_total_mass``
    return spec


def _length_space(segments: tuple[str, ...]) -> MorphologySpace:
    defaults = tuple(DEFAULT_HALF_LENGTHS[s] for s in segments)
    return MorphologySpace(
        names=segments,
        defaults=defaults,
        lower=tuple(MIN_LENGTH for _ in segments),
        upper=tuple(2 * d for d in defaults),
        units=tuple("m" for _ in segments),
        descriptions=tuple(_describe(s) for s in segments),
    )


def _describe(segment: str) -> str:
    """``bthigh`` → ``back thigh half-length``: what a figure calls the parameter."""
    leg = {"b": "back", "f": "front"}[segment[0]]
    return f"{leg} {segment[1:]} half-length"


def _scale_segment(spec: mujoco.MjSpec, segment: str, length: float, child: str | None) -> None:
    """Set a segment's half-length, moving its capsule centre and its child body with it."""
    ratio = length / DEFAULT_HALF_LENGTHS[segment]
    geom = spec.geom(segment)
    geom.pos = np.asarray(geom.pos) * ratio
    geom.size = [geom.size[0], length, geom.size[2]]
    if child is not None:
        body = spec.body(child)
        body.pos = np.asarray(body.pos) * ratio


def _copy_attrs(src, dst, names: tuple[str, ...]) -> None:
    """Copy the named spec attributes; one this MuJoCo lacks (``solmix`` from 4.0 on) is skipped."""
    for name in names:
        if not hasattr(src, name):
            continue
        value = getattr(src, name)
        setattr(dst, name, value.copy() if isinstance(value, np.ndarray) else value)


def _drop_shin(spec: mujoco.MjSpec, thigh: str, shin: str, foot: str) -> None:
    """Re-attach ``foot`` at the end of ``thigh`` and remove ``shin`` (joint and motor too).

    Deleting a body deletes the motors of its joints, so the caller re-creates the motors.
    """
    joint_src, geom_src = spec.joint(foot), spec.geom(foot)
    new_foot = spec.body(thigh).add_body(name=foot + "_", pos=np.asarray(spec.body(shin).pos))
    new_joint = new_foot.add_joint(name=foot + "_")
    _copy_attrs(joint_src, new_joint, _JOINT_ATTRS)
    new_geom = new_foot.add_geom(name=foot + "_")
    _copy_attrs(geom_src, new_geom, _GEOM_ATTRS)
    new_geom.alt.axisangle = np.asarray(geom_src.alt.axisangle).copy()
    spec.delete(spec.body(shin))  # removes the old foot with it
    for element in (new_foot, new_joint, new_geom):
        element.name = foot


class _Cheetah(Robot):
    """Shared builder; ``segments_per_leg`` picks which segments exist."""

    frame_skip = 5
    segments_per_leg: tuple[int, ...]  # indices into LEGS[...] tuples

    def __init__(self) -> None:
        kept = tuple(LEGS[leg][i] for leg in LEGS for i in self.segments_per_leg)
        self.space = _length_space(kept)
        marker_names = (
            ("hip", "knee", "ankle", "tip")
            if len(self.segments_per_leg) == 3
            else ("hip", "knee", "tip")
        )
        self.layout = MarkerLayout(
            limbs=tuple(Limb(leg, marker_names) for leg in LEGS), root_site="torso/root"
        )

    def _leg_segments(self, leg: str) -> tuple[str, ...]:
        return tuple(LEGS[leg][i] for i in self.segments_per_leg)

    def spec(self, xi: np.ndarray) -> mujoco.MjSpec:
        spec = half_cheetah_spec()
        if len(self.segments_per_leg) == 2:
            motors = [
                (m.name, m.gear.copy(), m.ctrlrange.copy())
                for m in spec.actuators
                if m.name in self.space.names
            ]
            for motor in list(spec.actuators):
                spec.delete(motor)
            for thigh, shin, foot in LEGS.values():
                _drop_shin(spec, thigh, shin, foot)
            for name, gear, ctrlrange in motors:  # same order and settings as HalfCheetah-v5
                spec.add_actuator(
                    name=name,
                    target=name,
                    trntype=mujoco.mjtTrn.mjTRN_JOINT,
                    gear=gear,
                    ctrlrange=ctrlrange,
                    ctrllimited=True,
                )
        lengths = dict(zip(self.space.names, xi, strict=True))
        spec.body("torso").add_site(name="torso/root", pos=[0, 0, 0])
        for leg in LEGS:
            segments = self._leg_segments(leg)
            for i, segment in enumerate(segments):
                child = segments[i + 1] if i + 1 < len(segments) else None
                _scale_segment(spec, segment, float(lengths[segment]), child)
            markers = self.layout.limbs[list(LEGS).index(leg)].markers
            # Base and joint markers sit at the origin of each segment's body; the tip at the
            # far end of the last capsule. Sizes are 3-vectors (MuJoCo 3.3-3.4 take no shorter).
            for marker, segment in zip(markers[:-1], segments, strict=True):
                spec.body(segment).add_site(
                    name=f"{leg}/{marker}", pos=[0, 0, 0], size=[0.02, 0, 0]
                )
            last = segments[-1]
            spec.body(last).add_site(
                name=f"{leg}/{markers[-1]}", pos=capsule_far_end(spec.geom(last)), size=[0.02, 0, 0]
            )
        return spec

    def finalize(self, model: mujoco.MjModel, xi: np.ndarray) -> None:
        set_total_mass(model, TOTAL_MASS)


class Cheetah3(_Cheetah):
    """HalfCheetah-v5 itself: thigh, shin and foot on each leg (6 lengths)."""

    name = "cheetah3"
    segments_per_leg = (0, 1, 2)


class Cheetah2(_Cheetah):
    """HalfCheetah with thigh and foot only (4 lengths); see the module docstring."""

    name = "cheetah2"
    segments_per_leg = (0, 2)
