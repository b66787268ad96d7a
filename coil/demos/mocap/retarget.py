"""CMU skeleton → the MuJoCo humanoid's marker features (the shared feature space φ).

Bone → marker correspondence (a point is the start or end of an ASF bone), chosen so that each
human point sits where the humanoid's site sits on its body:

==================  ==========================  ===============================================
humanoid site       CMU point                   why
==================  ==========================  ===============================================
``*_leg/hip``       start of ``l/rfemur``       the hip joint
``*_leg/knee``      end of ``l/rfemur``         the knee (= start of the tibia)
``*_leg/foot``      end of ``l/rtibia``         the ankle: the humanoid's foot marker is the
                                                foot sphere's centre, just above the sole, at
                                                the end of the shin; the CMU foot bone instead
                                                runs forward to the toes
``*_arm/shoulder``  start of ``l/rhumerus``     the shoulder joint
``*_arm/elbow``     end of ``l/rhumerus``       the elbow
``*_arm/hand``      end of ``l/rhand``          the palm's centre (radius + wrist-twist bone
                                                reach the wrist, ``hand`` adds 4–5 cm): the
                                                humanoid's hand sphere centre is a fist's centre
``torso/root``      end of ``thorax``           the base of the neck, between the shoulders
                                                and ~5 cm below them — where the humanoid's
                                                torso origin is relative to its shoulders
``torso/head``      end of ``head``             the head (reported relative to ``torso/root``)
==================  ==========================  ===============================================

Frame: z up (see :mod:`.kinematics`); each trial is then turned about z so that the subject's
mean facing direction is +x (facing = the hip axis, left hip minus right hip, turned -90°: that
way y is the subject's left), and shifted so that the torso root starts above the origin. Heights
are the capture's own (its floor is z ≈ 0).

Scaling: none by default — the human keeps its measured size, so ``pos_abs``/``pos_rel`` say how
big the demonstrator is, which is what the morphology optimiser should recover. ``scale``
multiplies every position (and so every velocity) uniformly if wanted; ``pos_norm`` divides by the
human's own limb lengths (cumulative distances base → knee → foot, shoulder → elbow → hand at the
skeleton's zero pose, as the environment measures its own at its reference pose), so it does not
depend on scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coil.demos.mocap.amc import CMU_FPS, Motion
from coil.demos.mocap.asf import Skeleton
from coil.demos.mocap.kinematics import Pose, forward_kinematics, reference_pose
from coil.demos.mocap.resample import DEFAULT_CUTOFF_HZ, lowpass, resample
from coil.markers import AXES, feature_names
from coil.robots.base import MarkerLayout
from coil.robots.humanoid import Humanoid

HUMANOID_DT = 0.015


@dataclass(frozen=True)
class BonePoint:
    """The start or the end of an ASF bone."""

    bone: str
    end: bool = True

    def track(self, pose: Pose) -> np.ndarray:
        return pose.end(self.bone) if self.end else pose.start(self.bone)

    def __str__(self) -> str:
        return f"{'end' if self.end else 'start'} of {self.bone}"


# limb -> marker -> (CMU bone, "l"/"r" prefix left out; its end, not its start): per side.
_LIMB_POINTS = {
    "leg": {"hip": ("femur", False), "knee": ("femur", True), "foot": ("tibia", True)},
    "arm": {"shoulder": ("humerus", False), "elbow": ("humerus", True), "hand": ("hand", True)},
}
CMU_MARKERS: dict[str, BonePoint] = {
    **{
        f"{side}_{limb}/{marker}": BonePoint(side[0] + bone, end)
        for limb, points in _LIMB_POINTS.items()
        for side in ("right", "left")
        for marker, (bone, end) in points.items()
    },
    "torso/root": BonePoint("thorax"),
    "torso/head": BonePoint("head"),
}


def humanoid_layout() -> MarkerLayout:
    """The MuJoCo humanoid's marker layout: the features a demonstration must line up with."""
    return Humanoid().layout


def layout_sites(layout: MarkerLayout) -> list[str]:
    """Every site the features of ``layout`` read: limb markers, torso root, head."""
    sites = [limb.site(m) for limb in layout.limbs for m in limb.markers]
    sites.append(layout.root_site)
    if layout.head_site is not None:
        sites.append(layout.head_site)
    return sites


def _points(layout: MarkerLayout, skeleton: Skeleton) -> dict[str, BonePoint]:
    """The CMU point of every site of ``layout``; the skeleton must have the bones they use."""
    missing = [s for s in layout_sites(layout) if s not in CMU_MARKERS]
    if missing:
        raise ValueError(
            f"no CMU point is defined for the marker site(s) {missing}; known: "
            f"{sorted(CMU_MARKERS)}"
        )
    points = {s: CMU_MARKERS[s] for s in layout_sites(layout)}
    needed = {p.bone for p in points.values()} | {"lfemur", "rfemur"}  # heading uses the hips
    absent = sorted(needed - set(skeleton.bones))
    if absent:
        raise ValueError(f"{skeleton.path} lacks the CMU bone(s) {absent} the markers need")
    return points


def heading_angle(pose: Pose) -> float:
    """Mean facing direction (radians about z) of the subject, from the hip axis."""
    left = pose.start("lfemur") - pose.start("rfemur")
    facing = np.stack([left[:, 1], -left[:, 0]], axis=-1)  # left × up
    norms = np.linalg.norm(facing, axis=-1, keepdims=True)
    mean = np.mean(facing / np.maximum(norms, 1e-12), axis=0)
    return float(np.arctan2(mean[1], mean[0]))


def marker_tracks(
    skeleton: Skeleton, motion: Motion, layout: MarkerLayout | None = None, scale: float = 1.0
) -> dict[str, np.ndarray]:
    """Capture-rate world positions ``(T, 3)`` of every site of ``layout``, aligned (see above)."""
    layout = layout or humanoid_layout()
    points = _points(layout, skeleton)
    pose = forward_kinematics(skeleton, motion)
    angle = heading_angle(pose)
    c, s = np.cos(-angle), np.sin(-angle)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    raw = {site: p.track(pose) for site, p in points.items()}
    origin = raw[layout.root_site][0] @ turn.T * np.array([1.0, 1.0, 0.0])
    return {site: (track @ turn.T - origin) * scale for site, track in raw.items()}


def limb_lengths(
    skeleton: Skeleton, layout: MarkerLayout | None = None, scale: float = 1.0
) -> dict[str, float]:
    """Cumulative length from each limb's base to each of its markers, at the zero pose.

    Keys are marker sites (``left_leg/foot`` ...); the same quantity the environment divides
    ``pos_rel`` by to get ``pos_norm``.
    """
    layout = layout or humanoid_layout()
    points = _points(layout, skeleton)
    pose = reference_pose(skeleton)
    lengths = {}
    for limb in layout.limbs:
        chain = np.concatenate([points[limb.site(m)].track(pose) for m in limb.markers])
        cumulative = np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1)) * scale
        for marker, length in zip(limb.markers[1:], cumulative, strict=True):
            lengths[limb.site(marker)] = float(max(length, 1e-6))
    return lengths


def assemble_features(
    layout: MarkerLayout,
    positions: dict[str, np.ndarray],
    velocities: dict[str, np.ndarray],
    lengths: dict[str, float],
) -> np.ndarray:
    """The full feature table ``(T, F)`` of ``layout`` from site positions and velocities.

    Columns are laid out by :func:`coil.markers.feature_names`, so the demonstration lines up key
    by key with what the environment's marker reader produces.
    """
    vectors = {}
    for limb in layout.limbs:
        base = limb.site(limb.base)
        for marker in limb.markers[1:]:
            site = limb.site(marker)
            rel = positions[site] - positions[base]
            vectors[f"{site}/pos_abs"] = positions[site]
            vectors[f"{site}/pos_rel"] = rel
            vectors[f"{site}/pos_norm"] = rel / lengths[site]
            vectors[f"{site}/vel_abs"] = velocities[site]
            vectors[f"{site}/vel_rel"] = velocities[site] - velocities[base]
    vectors["torso/root/vel_abs"] = velocities[layout.root_site]
    if layout.head_site is not None:
        vectors["torso/head/pos_rel"] = positions[layout.head_site] - positions[layout.root_site]
    columns = []
    for name in feature_names(layout):
        key, axis = name.rsplit("/", 1)
        columns.append(vectors[key][:, AXES.index(axis)])
    return np.stack(columns, axis=1)


def retarget(
    skeleton: Skeleton,
    motion: Motion,
    layout: MarkerLayout | None = None,
    dt: float = HUMANOID_DT,
    scale: float = 1.0,
    fps: float = CMU_FPS,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
) -> np.ndarray:
    """One trial's full feature table ``(T', F)`` at the control step ``dt``.

    Marker tracks are low-passed at ``cutoff_hz`` (``None``: raw) and resampled by PCHIP; see
    :mod:`.resample`.
    """
    layout = layout or humanoid_layout()
    tracks = marker_tracks(skeleton, motion, layout, scale)
    sites = list(tracks)
    stacked = np.stack([tracks[s] for s in sites], axis=1)
    if cutoff_hz is not None:
        stacked = lowpass(stacked, fps, cutoff_hz)
    pos, vel = resample(stacked, 1.0 / fps, dt)
    positions = {s: pos[:, k] for k, s in enumerate(sites)}
    velocities = {s: vel[:, k] for k, s in enumerate(sites)}
    return assemble_features(layout, positions, velocities, limb_lengths(skeleton, layout, scale))
