"""Gymnasium's Humanoid-v5 body with three scale factors: ``torso``, ``arms`` and ``legs``.

The body is Gymnasium's ``humanoid.xml`` parsed into an ``MjSpec`` and edited there; at the
default morphology ``[1, 1, 1]`` it compiles to exactly Gymnasium's model (plus marker sites).
Timestep 0.003 s × frame skip 5 = 0.015 s per control step, the paper's.

Morphology: one dimensionless factor per part, bounds ``[0.5, 2]``, default 1. The rule is the
paper authors' humanoid template's: a factor multiplies *segment lengths*, and every child body
moves by exactly the length its parent segment gained, so feet, hands, joint offsets and the
fixed gaps between segments keep their size.

==========  ===============================================  ====================================
factor      what it multiplies (Gymnasium's value)           what moves with it
==========  ===============================================  ====================================
``legs``    thigh capsule length (0.34), shin capsule        knee body (0.403 → 0.063 + 0.34·s),
            length (0.3), both legs                          foot body (0.45 → 0.15 + 0.3·s)
``arms``    upper-arm and lower-arm capsule lengths          lower-arm body and hand
            (0.16 per axis, 0.277 m), both arms              (0.18 → 0.02 + 0.16·s per axis)
``torso``   the radii of the ``torso1``, ``uwaist`` and      ``uwaist`` (−0.12·s), ``lwaist``
            ``lwaist`` capsules (0.07, 0.06, 0.06) and the   body (−0.26·s), ``pelvis`` body
            vertical offsets between them                    (−0.165·s), abdomen joints, head
                                                             (0.1·s + 0.09)
==========  ===============================================  ====================================

Capsule radii of the limbs, the head and butt radii, the hip and shoulder attachment points, joint
ranges, stiffness, damping, armature and actuator gears are unchanged. Hip to foot grows by
``0.64 (s − 1)`` m: ×1.75 at ``legs = 2`` (the feet keep their 0.075 m spheres).

Hip spacing: a guard kept from the earlier uniform rule. Should the legs ever overlap at rest,
both hips are moved outward, symmetrically, just far enough that the legs clear each other by
``LEG_GAP`` = 1 cm at ``qpos0``; within the bounds of this rule the legs keep Gymnasium's 3 cm
clearance and the guard does nothing.

Mass rule: as in Gymnasium's model (``inertiafromgeom``), masses and inertias follow the
geometry at MuJoCo's default density of 1000 kg/m³; no total-mass normalisation. Doubling the
legs roughly doubles the thigh and shin masses; doubling the torso roughly quadruples the
trunk capsules' (radius squared) and leaves the head and butt as they are.

Placement: the torso starts at the height that keeps the feet the same 0.107 m above the floor
as in Gymnasium's model (torso origin at 1.4 m for the default body), so a long-legged body
does not start inside the floor nor a short one in the air. :func:`standing_height` measures the
torso's height above the soles at ``qpos0``; the environment scales its healthy range by it.

Markers (sites): limbs ``left_leg``/``right_leg`` with ``hip`` (thigh body origin), ``knee``
(shin body origin) and ``foot`` (foot sphere centre); ``left_arm``/``right_arm`` with
``shoulder`` (upper-arm body origin), ``elbow`` (lower-arm body origin) and ``hand`` (hand
sphere centre). ``torso/root`` is the torso body origin and ``torso/head`` the head's centre.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from coil.robots.base import Limb, MarkerLayout, Robot
from coil.robots.mjcf import gymnasium_asset
from coil.robots.morphology import MorphologySpace

SIDES = ("left", "right")
# (body, its capsule geom, the child body it carries or None, geoms of the body that move with
# the capsule's end): the segments a limb factor lengthens, per side.
LEG_SEGMENTS = (("thigh", "thigh1", "shin", ()), ("shin", "shin1", "foot", ()))
ARM_SEGMENTS = (("upper_arm", "uarm1", "lower_arm", ()), ("lower_arm", "larm", None, ("hand",)))
TRUNK_CAPSULES = ("torso1", "uwaist", "lwaist")  # radii follow ``torso``
HEAD_RADIUS_OFFSET = 0.09  # head centre = 0.1·torso + 0.09 above the torso origin (0.19 at 1)
FOOT_GEOMS = ("left_foot", "right_foot")
MARKER_SIZE = 0.02  # sites get (MARKER_SIZE, 0, 0): MuJoCo 3.3-3.4 take no shorter size
LEG_GAP = 0.01  # least gap between the legs at rest (m); Gymnasium's body has 0.03

# marker -> (body, geom whose centre it marks or None for the body origin), per side.
_LEG_MARKERS = {
    "hip": ("{s}_thigh", None),
    "knee": ("{s}_shin", None),
    "foot": ("{s}_foot", "{s}_foot"),
}
_ARM_MARKERS = {
    "shoulder": ("{s}_upper_arm", None),
    "elbow": ("{s}_lower_arm", None),
    "hand": ("{s}_lower_arm", "{s}_hand"),
}


def humanoid_xml_path() -> str:
    return str(gymnasium_asset("humanoid.xml"))


@functools.cache
def _template() -> mujoco.MjSpec:
    with open(humanoid_xml_path()) as f:
        return mujoco.MjSpec.from_string(f.read())


def humanoid_spec() -> mujoco.MjSpec:
    """A fresh ``MjSpec`` of Gymnasium's Humanoid-v5 model, unedited.

    A copy of a template parsed once: copying is 20× cheaper than parsing the XML again.
    """
    return _template().copy()


def _is_fromto(geom: mujoco.MjsGeom) -> bool:
    return not math.isnan(geom.fromto[0])  # MuJoCo marks an unset ``fromto`` with NaN


def _lengthen(spec: mujoco.MjSpec, side: str, segment: tuple, s: float, info: str) -> None:
    """Multiply a capsule's length by ``s``; move what hangs at its end by the length gained."""
    body_name, geom_name, child_name, moved = segment
    geom = spec.geom(f"{side}_{geom_name}")
    start, end = np.asarray(geom.fromto, dtype=np.float64).reshape(2, 3)
    gained = (end - start) * (s - 1.0)
    geom.fromto = np.concatenate([start, end + gained])
    geom.info = info
    if child_name is not None:
        child = spec.body(f"{side}_{child_name}")
        child.pos = np.asarray(child.pos) + gained
    for name in moved:
        other = spec.geom(f"{side}_{name}")
        other.pos = np.asarray(other.pos) + gained
    spec.body(f"{side}_{body_name}").info = info


def _scale_trunk(spec: mujoco.MjSpec, s: float, info: str) -> None:
    """Trunk capsule radii and the vertical offsets between torso, waist and pelvis times ``s``."""
    for name in TRUNK_CAPSULES:
        geom = spec.geom(name)
        geom.size = np.asarray(geom.size) * np.array([s, 1.0, 1.0])
        geom.info = info
    uwaist = spec.geom("uwaist")
    fromto = np.asarray(uwaist.fromto, dtype=np.float64).copy()
    fromto[[2, 5]] *= s
    uwaist.fromto = fromto
    for body_name in ("lwaist", "pelvis"):
        body = spec.body(body_name)
        body.pos = np.asarray(body.pos) * np.array([1.0, 1.0, s])
        body.info = info
        for joint in body.joints:
            joint.pos = np.asarray(joint.pos) * np.array([1.0, 1.0, s])
    head = spec.geom("head")
    default_gap = float(head.pos[2]) - HEAD_RADIUS_OFFSET
    head.pos = [head.pos[0], head.pos[1], default_gap * s + HEAD_RADIUS_OFFSET]
    spec.body("torso").info = info


def _geom_centre(geom: mujoco.MjsGeom) -> np.ndarray:
    if _is_fromto(geom):
        ft = np.asarray(geom.fromto, dtype=np.float64)
        return (ft[:3] + ft[3:]) / 2
    return np.asarray(geom.pos, dtype=np.float64).copy()


def _rotate(quat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(vec, dtype=np.float64), quat)
    return out


def _frame_in(body: mujoco.MjsBody, ancestor: mujoco.MjsBody) -> tuple[np.ndarray, np.ndarray]:
    """Position and orientation of ``body`` in ``ancestor``'s frame at ``qpos0``."""
    chain = []
    while body.name != ancestor.name:
        chain.append(body)
        body = body.parent
    pos, quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    for link in reversed(chain):
        pos = pos + _rotate(quat, link.pos)
        local = np.asarray(link.quat, dtype=np.float64).copy()
        mujoco.mju_normalize4(local)
        mujoco.mju_mulQuat(quat, quat.copy(), local)
    return pos, quat


def _geom_points(geom: mujoco.MjsGeom) -> np.ndarray:
    """A capsule's two end points (from ``fromto``), or a geom's centre, in its body frame."""
    if _is_fromto(geom):
        return np.asarray(geom.fromto, dtype=np.float64).reshape(2, 3)
    return np.asarray(geom.pos, dtype=np.float64).reshape(1, 3)


def _sole_depth(spec: mujoco.MjSpec) -> float:
    """Depth of the lowest sole below the torso origin at ``qpos0``, from the spec's frames."""
    torso = spec.body("torso")
    depth = -np.inf
    for name in FOOT_GEOMS:
        geom = spec.geom(name)
        pos, quat = _frame_in(geom.parent, torso)
        centre = pos + _rotate(quat, _geom_centre(geom))
        depth = max(depth, float(geom.size[0]) - centre[2])
    return float(depth)


def _separate_legs(spec: mujoco.MjSpec) -> None:
    """Move the hips apart where the legs would overlap at rest (see the module docstring)."""
    for side in SIDES:
        hip = spec.body(f"{side}_thigh")
        pelvis = hip.parent
        outward = np.sign(hip.pos[1])
        clearance = np.inf  # distance of the leg's inner surface from the mid-plane y = 0
        for body in (spec.body(f"{side}_{b}") for b in ("thigh", "shin", "foot")):
            pos, quat = _frame_in(body, pelvis)
            for geom in body.geoms:
                lateral = [(pos + _rotate(quat, p))[1] for p in _geom_points(geom)]
                clearance = min(clearance, min(outward * y for y in lateral) - geom.size[0])
        if clearance < LEG_GAP / 2:
            hip.pos = np.asarray(hip.pos) + [0.0, outward * (LEG_GAP / 2 - clearance), 0.0]


@functools.cache
def _default_torso_height_and_depth() -> tuple[float, float]:
    spec = humanoid_spec()
    return float(spec.body("torso").pos[2]), _sole_depth(spec)


def standing_height(model: mujoco.MjModel, data: mujoco.MjData | None = None) -> float:
    """Height of the torso origin above the lowest sole at ``qpos0`` (compiled model).

    Gymnasium's body: 1.293 m. The environment's healthy torso-height range scales with it.
    ``data``, if given, must hold ``qpos0`` (a fresh ``MjData``); it saves allocating one.
    """
    data = mujoco.MjData(model) if data is None else data
    mujoco.mj_kinematics(model, data)
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    soles = [
        data.geom_xpos[g, 2] - model.geom_size[g, 0]
        for g in (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in FOOT_GEOMS)
    ]
    return float(data.xpos[torso, 2] - min(soles))


class Humanoid(Robot):
    """Gymnasium's Humanoid-v5 with ``torso``, ``arms`` and ``legs`` scale factors."""

    name = "humanoid"
    frame_skip = 5

    def __init__(self) -> None:
        self.space = MorphologySpace(
            names=("torso", "arms", "legs"),
            defaults=(1.0, 1.0, 1.0),
            lower=(0.5, 0.5, 0.5),
            upper=(2.0, 2.0, 2.0),
            units=("x", "x", "x"),
            descriptions=("torso scale", "arm length scale", "leg length scale"),
        )
        self.layout = MarkerLayout(
            limbs=tuple(Limb(f"{s}_leg", tuple(_LEG_MARKERS)) for s in SIDES)
            + tuple(Limb(f"{s}_arm", tuple(_ARM_MARKERS)) for s in SIDES),
            root_site="torso/root",
            head_site="torso/head",
        )

    def spec(self, xi: np.ndarray) -> mujoco.MjSpec:
        spec = humanoid_spec()
        torso, arms, legs = (float(v) for v in xi)
        _scale_trunk(spec, torso, f"coil: torso={torso:g}")
        for side in SIDES:
            for segment in LEG_SEGMENTS:
                _lengthen(spec, side, segment, legs, f"coil: legs={legs:g}")
            for segment in ARM_SEGMENTS:
                _lengthen(spec, side, segment, arms, f"coil: arms={arms:g}")
        _separate_legs(spec)
        height, depth = _default_torso_height_and_depth()
        torso = spec.body("torso")
        torso.pos = [torso.pos[0], torso.pos[1], height + (_sole_depth(spec) - depth)]
        self._add_markers(spec)
        return spec

    def _add_markers(self, spec: mujoco.MjSpec) -> None:
        for side in SIDES:
            for limb, markers in ((f"{side}_leg", _LEG_MARKERS), (f"{side}_arm", _ARM_MARKERS)):
                for marker, (body, geom) in markers.items():
                    pos = (
                        np.zeros(3)
                        if geom is None
                        else _geom_centre(spec.geom(geom.format(s=side)))
                    )
                    spec.body(body.format(s=side)).add_site(
                        name=f"{limb}/{marker}", pos=pos, size=[MARKER_SIZE, 0, 0]
                    )
        torso = spec.body("torso")
        torso.add_site(name="torso/root", pos=[0, 0, 0], size=[MARKER_SIZE, 0, 0])
        torso.add_site(
            name="torso/head", pos=_geom_centre(spec.geom("head")), size=[MARKER_SIZE, 0, 0]
        )
