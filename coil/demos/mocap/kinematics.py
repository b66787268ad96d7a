"""Acclaim forward kinematics: bone end points in metres, in a z-up world frame, every frame.

For bone ``b`` with parent ``p`` (Acclaim's convention, as in the CMU viewer):

- ``C_b`` is the rotation of the bone's ``axis`` angles, ``M_b`` the rotation of its AMC dof
  values, both built from elementary rotations in the order they are listed (``axis ... XYZ`` and
  ``dof rx ry rz`` both mean: about X first, then Y, then Z, in fixed axes, i.e.
  ``Rz · Ry · Rx`` acting on column vectors);
- the local rotation is ``L_b = C_b · M_b · C_b⁻¹`` and the accumulated one ``G_b = G_p · L_b``
  (``G_root = C_root · M_root · C_root⁻¹`` from the root's ``orientation`` and RX/RY/RZ values in
  the root's ``axis`` order);
- the bone starts where its parent ends (the root's children at the root position, ASF
  ``position`` plus the AMC TX/TY/TZ) and ends at ``start + G_b · direction · length``.

Units: lengths are multiplied by :attr:`Skeleton.metres_per_unit` (``0.0254 / length``: the ASF
``length`` unit multiplies inches). Frame: CMU is y-up; the result is rotated by
:data:`CMU_TO_WORLD` (world x = CMU z, world y = CMU x, world z = CMU y — a proper rotation, so
left stays left), giving z up. Heading is left to :mod:`coil.demos.mocap.retarget`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from coil.demos.mocap.amc import Motion
from coil.demos.mocap.asf import Skeleton

CMU_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def axis_rotations(axis: str, angles: np.ndarray) -> np.ndarray:
    """Rotations by ``angles`` (radians, ``(T,)``) about ``x``, ``y`` or ``z``: ``(T, 3, 3)``."""
    c, s = np.cos(angles), np.sin(angles)
    one, zero = np.ones_like(angles), np.zeros_like(angles)
    i = "xyz".index(axis[-1].lower())  # "x", "X" or a dof name "rx"
    rows = {
        0: ((one, zero, zero), (zero, c, -s), (zero, s, c)),
        1: ((c, zero, s), (zero, one, zero), (-s, zero, c)),
        2: ((c, -s, zero), (s, c, zero), (zero, zero, one)),
    }[i]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_rotations(axes: Sequence[str], angles: np.ndarray) -> np.ndarray:
    """``R_{axes[-1]} ⋯ R_{axes[0]}``: rotate about ``axes[0]`` first. ``angles`` is ``(T, k)``."""
    angles = np.atleast_2d(np.asarray(angles, dtype=np.float64))
    rot = np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    for k, axis in enumerate(axes):
        rot = axis_rotations(axis, angles[:, k]) @ rot
    return rot


@dataclass(frozen=True)
class Pose:
    """Joint positions of a trial in metres, world frame (z up): each ``(T, 3)``.

    ``ends[bone]`` is the end of ``bone``; ``ends["root"]`` the root position. The start of a bone
    is its parent's end (:meth:`start`).
    """

    ends: dict[str, np.ndarray]
    parents: dict[str, str]

    def end(self, bone: str) -> np.ndarray:
        return self.ends[bone]

    def start(self, bone: str) -> np.ndarray:
        return self.ends["root"] if bone == "root" else self.ends[self.parents[bone]]

    @property
    def num_frames(self) -> int:
        return int(self.ends["root"].shape[0])


def forward_kinematics(skeleton: Skeleton, motion: Motion) -> Pose:
    """Every bone's end for every frame of ``motion``."""
    scale = np.pi / 180.0 if motion.angle_unit == "deg" else 1.0
    return _solve(skeleton, motion.values, scale, motion.num_frames)


def reference_pose(skeleton: Skeleton) -> Pose:
    """The skeleton at zero dof values and the root at its ASF position (one frame).

    Distances between markers at this pose are the limb lengths used for ``pos_norm``, as the
    environment measures its own at its reference pose.
    """
    values = {"root": np.zeros((1, len(skeleton.root_order)))}
    values.update({b: np.zeros((1, len(bone.dofs))) for b, bone in skeleton.bones.items()})
    return _solve(skeleton, values, 1.0, 1)


def _frame(order: str, angles_xyz: np.ndarray) -> np.ndarray:
    """``C`` from angles given as (x, y, z) and applied in ``order``: ``(1, 3, 3)``."""
    return euler_rotations(order, angles_xyz[None, ["XYZ".index(a) for a in order]])


def _solve(
    skeleton: Skeleton, values: Mapping[str, np.ndarray], angle_scale: float, frames: int
) -> Pose:
    unit = skeleton.metres_per_unit
    root = values["root"]
    channel = {c: root[:, k] for k, c in enumerate(skeleton.root_order)}
    zeros = np.zeros(frames)
    translation = np.stack([channel.get(f"T{a}", zeros) for a in "XYZ"], axis=-1)
    position = (skeleton.root_position + translation) * unit
    order = skeleton.root_axis_order
    c_root = _frame(order, skeleton.root_orientation)
    m_root = euler_rotations(
        order, np.stack([channel.get(f"R{a}", zeros) for a in order], axis=-1) * angle_scale
    )
    rotation = {"root": c_root @ m_root @ np.swapaxes(c_root, -1, -2)}
    ends = {"root": position}
    parents = {}
    for bone_name in skeleton.order():
        bone = skeleton.bones[bone_name]
        parent = skeleton.parent(bone_name)
        parents[bone_name] = parent
        c = _frame(bone.axis_order, bone.axis)
        if bone.dofs:
            m = euler_rotations(bone.dofs, values[bone_name] * angle_scale)
            local = c @ m @ np.swapaxes(c, -1, -2)
        else:
            local = np.broadcast_to(np.eye(3), (1, 3, 3))
        rotation[bone_name] = rotation[parent] @ local
        offset = bone.direction * (bone.length * unit)
        ends[bone_name] = ends[parent] + rotation[bone_name] @ offset
    world = {k: v @ CMU_TO_WORLD.T for k, v in ends.items()}
    world = {k: np.broadcast_to(v, (frames, 3)).copy() for k, v in world.items()}
    return Pose(world, parents)
