"""The shared feature space φ: marker positions and velocities with stable names.

Every feature is named ``limb/marker/quantity/axis``:

- ``limb`` and ``marker`` come from the robot's :class:`~coil.robots.base.MarkerLayout`
  (``back/knee``, ``left_leg/foot`` ...); the torso extras use ``torso/root`` and ``torso/head``.
- ``quantity`` is one of
  ``pos_abs`` (world position), ``pos_rel`` (minus the limb base), ``pos_norm`` (``pos_rel``
  divided by the limb's cumulative segment length from the base up to that marker, measured at the
  body's reference pose), ``vel_abs`` (world linear velocity) and ``vel_rel`` (minus the base's
  velocity).
- ``axis`` is ``x``, ``y`` or ``z`` of the world frame (x forward, z up), or, in the heading
  frame, ``hx``, ``hy`` or ``hz`` (below).

**Frames.** In the world frame (the default) a robot that turns changes its features by turning:
the distance then measures its heading, not its gait. The heading frame takes that out: every
site position and velocity is first expressed in the root's yaw frame, whose origin is the root
marker's ground point (its x and y, height 0) and whose axes are the root's heading ``hx`` (along
the ground), ``hy`` (left of it) and ``hz`` (the world's z: heights stay heights). The yaw is the
rotation about world z that, after a tilt about a horizontal axis, makes the root body's
orientation, ``q = q_z(yaw) · q_tilt``: ``yaw = 2·atan2(q_z, q_w)``; a planar robot that pitches
about y (the cheetahs, the walker) has yaw 0, so its relative features are the world frame's
under other names. A state rotated about world z has the same heading-frame table (tested).
The axis names differ between frames, so demonstrations recorded in one frame are refused, by
name, by a run that compares features in the other.

The full table of a body holds every quantity of every non-base marker, then
``torso/root/vel_abs/*`` (the torso's absolute velocity, the forward motion) and, where the body
has a head, ``torso/head/pos_rel/*``. A :class:`FeatureSelection` picks columns by name, so a
2-segment demonstrator and a 3-segment imitator line up key by key when both select the markers
they share.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from coil.robots.base import MarkerLayout

AXES = ("x", "y", "z")
HEADING_AXES = ("hx", "hy", "hz")
FRAMES = ("world", "heading")
QUANTITIES = ("pos_abs", "pos_rel", "pos_norm", "vel_abs", "vel_rel")
_P1 = np.array([1, 2, 0])  # index permutations for a vectorised cross product
_P2 = np.array([2, 0, 1])
POSITION_FLAVOURS = ("abs", "rel", "norm")
VELOCITY_FLAVOURS = ("abs", "rel")


def frame_axes(frame: str) -> tuple[str, str, str]:
    """The axis names of ``frame`` (``world``: x, y, z; ``heading``: hx, hy, hz)."""
    if frame not in FRAMES:
        raise ValueError(f"feature frame {frame!r} is not one of {FRAMES}")
    return AXES if frame == "world" else HEADING_AXES


def feature_names(layout: MarkerLayout, frame: str = "world") -> tuple[str, ...]:
    """The full, ordered feature table of a body with this marker layout, in ``frame``."""
    axes = frame_axes(frame)
    names = []
    for limb in layout.limbs:
        for marker in limb.markers[1:]:
            for quantity in QUANTITIES:
                names.extend(f"{limb.name}/{marker}/{quantity}/{a}" for a in axes)
    names.extend(f"torso/root/vel_abs/{a}" for a in axes)
    if layout.head_site is not None:
        names.extend(f"torso/head/pos_rel/{a}" for a in axes)
    return tuple(names)


def is_position(name: str) -> bool:
    """Whether ``name`` is a position feature, ``limb/marker/pos_*/axis``: the columns y(ξ) and
    every evaluation measure (:mod:`coil.metrics`). A name of any other shape is not one."""
    parts = name.split("/")
    return len(parts) == 4 and parts[2].startswith("pos")


@dataclass(frozen=True)
class FeatureSelection:
    """Which columns of the feature table form φ.

    Defaults follow the paper authors' choice: normalised positions and relative velocities of
    each limb's markers; no torso velocity (the humanoid tasks switch it on).

    Attributes:
        markers: per-limb marker names to keep (``None``: every non-base marker). Markers a body
            lacks are an error, so a mismatch between demonstrator and imitator is caught early.
        limbs: limb names to keep (``None``: all).
        positions / velocities: flavour of each, or ``None`` to leave that quantity out.
        torso_velocity: include ``torso/root/vel_abs``.
        head: include ``torso/head/pos_rel``.
        frame: ``world`` (x, y, z) or ``heading`` (hx, hy, hz: the root's yaw frame, for a
            robot that turns; see the module's docstring). The environment must compute its
            table in the same frame (``feature_frame``).
    """

    markers: tuple[str, ...] | None = None
    limbs: tuple[str, ...] | None = None
    positions: str | None = "norm"
    velocities: str | None = "rel"
    torso_velocity: bool = False
    head: bool = False
    frame: str = "world"

    def __post_init__(self) -> None:
        frame_axes(self.frame)  # the error names the frames
        if self.positions is not None and self.positions not in POSITION_FLAVOURS:
            raise ValueError(
                f"positions flavour {self.positions!r} is not one of {POSITION_FLAVOURS} (or None)"
            )
        if self.velocities is not None and self.velocities not in VELOCITY_FLAVOURS:
            raise ValueError(
                f"velocities flavour {self.velocities!r} is not one of "
                f"{VELOCITY_FLAVOURS} (or None)"
            )

    def names(self, layout: MarkerLayout) -> tuple[str, ...]:
        """The selected feature names for a body with ``layout``, in table order."""
        limbs = layout.limbs
        if self.limbs is not None:
            known = {limb.name for limb in limbs}
            missing = [name for name in self.limbs if name not in known]
            if missing:
                raise ValueError(f"limbs {missing} are not in this body's layout {sorted(known)}")
            limbs = tuple(limb for limb in limbs if limb.name in self.limbs)
        axes = frame_axes(self.frame)
        quantities = []
        if self.positions is not None:
            quantities.append(f"pos_{self.positions}")
        if self.velocities is not None:
            quantities.append(f"vel_{self.velocities}")
        names = []
        for limb in limbs:
            markers = limb.markers[1:] if self.markers is None else self.markers
            for marker in markers:
                if marker not in limb.markers[1:]:
                    raise ValueError(
                        f"marker {marker!r} is not on limb {limb.name!r} "
                        f"(its markers: {limb.markers[1:]})"
                    )
                for quantity in quantities:
                    names.extend(f"{limb.name}/{marker}/{quantity}/{a}" for a in axes)
        if self.torso_velocity:
            names.extend(f"torso/root/vel_abs/{a}" for a in axes)
        if self.head:
            if layout.head_site is None:
                raise ValueError("head features requested but this body has no head marker")
            names.extend(f"torso/head/pos_rel/{a}" for a in axes)
        table = feature_names(layout, self.frame)
        return tuple(n for n in table if n in set(names))

    def to_json(self) -> dict:
        return {
            "markers": None if self.markers is None else list(self.markers),
            "limbs": None if self.limbs is None else list(self.limbs),
            "positions": self.positions,
            "velocities": self.velocities,
            "torso_velocity": self.torso_velocity,
            "head": self.head,
            "frame": self.frame,
        }


def column_indices(table: Sequence[str], wanted: Sequence[str]) -> np.ndarray:
    """Indices of ``wanted`` names in ``table``; the error lists what is missing."""
    index = {name: i for i, name in enumerate(table)}
    missing = [name for name in wanted if name not in index]
    if missing:
        raise KeyError(
            f"features {missing[:5]}{' ...' if len(missing) > 5 else ''} are not in "
            f"the feature table ({len(table)} names)"
        )
    return np.array([index[name] for name in wanted], dtype=np.int64)


class MarkerReader:
    """Reads the full feature table from a compiled model's sites, vectorised.

    Built once per model (cheap); :meth:`read` costs a few microseconds. The caller must have
    refreshed kinematics and body velocities for the current state (``mj_kinematics``,
    ``mj_comPos``, ``mj_comVel`` — see :func:`refresh_kinematics`). ``frame``: ``world`` or
    ``heading`` (the module's docstring); the heading frame costs one small rotation per read.
    """

    def __init__(self, model: mujoco.MjModel, layout: MarkerLayout, frame: str = "world") -> None:
        self.layout = layout
        self.frame = frame
        self.names = feature_names(layout, frame)

        def site_id(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            if i < 0:
                raise ValueError(f"the model has no marker site {name!r}")
            return i

        marker_sites, base_sites = [], []
        for limb in layout.limbs:
            for marker in limb.markers[1:]:
                marker_sites.append(site_id(limb.site(marker)))
                base_sites.append(site_id(limb.site(limb.base)))
        self._markers = np.array(marker_sites)
        self._bases = np.array(base_sites)
        self._root = site_id(layout.root_site)
        self._root_body = int(model.site_bodyid[self._root])
        self._head = None if layout.head_site is None else site_id(layout.head_site)
        sites = np.unique(
            np.concatenate(
                [self._markers, self._bases, [self._root]]
                + ([[self._head]] if self._head is not None else [])
            )
        )
        self._sites = sites
        self._bodies = model.site_bodyid[sites]
        self._roots = model.body_rootid[self._bodies]
        slot = {int(s): i for i, s in enumerate(sites)}
        self._marker_slots = np.array([slot[int(s)] for s in self._markers])
        self._base_slots = np.array([slot[int(s)] for s in self._bases])
        self._root_slot = slot[self._root]
        self._head_slot = None if self._head is None else slot[self._head]
        self._cum_length = self._reference_lengths(model)
        self._map = self._linear_map()

    def _linear_map(self) -> np.ndarray:
        """The matrix taking ``[site positions, site velocities]`` (flattened) to the table.

        Every feature is a fixed linear combination of site positions and velocities (a
        difference, scaled by a constant length for ``pos_norm``), so one matrix-vector product
        computes the whole table.
        """
        n_sites = len(self._sites)
        rows: list[np.ndarray] = []

        def unit(slot: int, axis: int, block: int) -> np.ndarray:
            v = np.zeros(6 * n_sites)
            v[block * 3 * n_sites + 3 * slot + axis] = 1.0
            return v

        for i, (m, b) in enumerate(zip(self._marker_slots, self._base_slots, strict=True)):
            inv = 1.0 / self._cum_length[i]
            for quantity in QUANTITIES:
                for axis in range(3):
                    block = 0 if quantity.startswith("pos") else 1
                    row = unit(m, axis, block)
                    if quantity.endswith(("rel", "norm")):
                        row = row - unit(b, axis, block)
                    if quantity == "pos_norm":
                        row = row * inv
                    rows.append(row)
        rows.extend(unit(self._root_slot, axis, 1) for axis in range(3))
        if self._head_slot is not None:
            rows.extend(
                unit(self._head_slot, axis, 0) - unit(self._root_slot, axis, 0) for axis in range(3)
            )
        return np.array(rows)

    def _reference_lengths(self, model: mujoco.MjModel) -> np.ndarray:
        """Cumulative segment length from the base to each marker, at the reference pose."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        lengths = []
        for limb in self.layout.limbs:
            ids = [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, limb.site(m))
                for m in limb.markers
            ]
            pos = data.site_xpos[ids]
            cumulative = np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))
            lengths.extend(cumulative)
        return np.maximum(np.array(lengths), 1e-6)

    def read(self, data: mujoco.MjData) -> np.ndarray:
        """The full feature vector (float64, ordered as :attr:`names`).

        On bodies this small NumPy's per-call overhead, not arithmetic, is the cost of this
        per-step function, hence few calls: gathers, one cross product, one matrix product.
        """
        pos = data.site_xpos[self._sites]
        cvel = data.cvel[self._bodies]
        off = pos - data.subtree_com[self._roots]
        # Linear velocity of each site: v + ω × offset (what mj_objectVelocity computes).
        w = cvel[:, :3]
        vel = cvel[:, 3:] + w[:, _P1] * off[:, _P2] - w[:, _P2] * off[:, _P1]
        if self.frame == "heading":
            pos, vel = self._to_heading(data, pos, vel)
        return self._map @ np.concatenate((pos.ravel(), vel.ravel()))

    def _to_heading(
        self, data: mujoco.MjData, pos: np.ndarray, vel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Site positions and velocities (rows) in the root's yaw frame: positions from the
        root marker's ground point, both rotated by minus the root's yaw about world z."""
        q = data.xquat[self._root_body]
        yaw = 2.0 * math.atan2(q[3], q[0])  # the twist about z of q = q_z(yaw) · q_tilt
        c, s = math.cos(yaw), math.sin(yaw)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # R_z(yaw)
        ground = pos[self._root_slot] * np.array([1.0, 1.0, 0.0])
        return (pos - ground) @ rotation, vel @ rotation  # rows times R: R^T applied to each


def refresh_kinematics(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Bring positions and body velocities in ``data`` up to date with ``qpos``/``qvel``.

    After ``mj_step`` MuJoCo's derived quantities describe the state *before* integration; the
    markers must describe the state the agent observes.
    """
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_comVel(model, data)
