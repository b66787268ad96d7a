"""The robot contract: a morphology space, an ``MjSpec`` builder and a marker layout.

A robot is one file: it says which parameters its body has, how a morphology edits the MuJoCo
specification, and where its markers sit. Environments, optimisers and the feature map only see
this interface, so adding a body never touches them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np

from coil.robots.morphology import MorphologySpace


@dataclass(frozen=True)
class Limb:
    """A chain of markers: ``markers[0]`` is the limb's base (hip or shoulder).

    Features of the other markers are taken relative to the base. Marker ``m`` of limb ``l`` is
    the MuJoCo site ``f"{l}/{m}"``.
    """

    name: str
    markers: tuple[str, ...]

    @property
    def base(self) -> str:
        return self.markers[0]

    def site(self, marker: str) -> str:
        return f"{self.name}/{marker}"


@dataclass(frozen=True)
class MarkerLayout:
    """Where a body's markers are and which global extras it reports.

    Attributes:
        limbs: the limbs, each a base marker followed by its other markers, in order along the
            chain (the order defines the cumulative segment lengths used by ``pos_norm``).
        root_site: a site on the torso; its absolute velocity is the ``torso/vel_abs`` feature.
        head_site: optional; reported relative to ``root_site`` as ``head/pos_rel``.
    """

    limbs: tuple[Limb, ...]
    root_site: str
    head_site: str | None = None


class Robot(ABC):
    """A parametric MuJoCo body.

    Subclasses define ``name``, ``space``, ``frame_skip``, ``layout`` and :meth:`spec`.
    :meth:`build` compiles the spec and applies the robot's mass rule.
    """

    name: str
    space: MorphologySpace
    frame_skip: int
    layout: MarkerLayout

    @abstractmethod
    def spec(self, xi: np.ndarray) -> mujoco.MjSpec:
        """A fresh specification of the body at morphology ``xi`` (already validated)."""

    def finalize(self, model: mujoco.MjModel, xi: np.ndarray) -> None:  # noqa: B027
        """Adjust the compiled model in place (mass rules). Default: nothing."""

    def build(self, xi: np.ndarray | None = None) -> mujoco.MjModel:
        """Compile the body at ``xi`` (default morphology when ``None``)."""
        xi = (
            self.space.default if xi is None else self.space.validate(xi, f"{self.name} morphology")
        )
        model = self.spec(xi).compile()
        self.finalize(model, xi)
        return model

    @property
    def control_dt(self) -> float:
        """Seconds per environment step, for the default model (timestep × frame skip)."""
        return float(self.build().opt.timestep * self.frame_skip)


def set_total_mass(model: mujoco.MjModel, total: float) -> None:
    """Scale all masses and inertias so they sum to ``total`` (MuJoCo's ``settotalmass``).

    The compiler attribute is deprecated in MuJoCo 4; this is the replacement it recommends:
    ``mj_setTotalmass`` then ``mj_setConst`` to refresh the quantities derived from masses.
    """
    mujoco.mj_setTotalmass(model, total)
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)


def capsule_far_end(geom: mujoco.MjsGeom) -> np.ndarray:
    """The end point of a capsule ``geom`` farther from its body's origin (its local frame).

    Used for the tip marker of a limb's last segment.
    """
    quat = np.zeros(4)
    axisangle = np.asarray(geom.alt.axisangle, dtype=np.float64)
    if np.all(np.isfinite(axisangle)) and np.linalg.norm(axisangle[:3]) > 0:
        axis = axisangle[:3] / np.linalg.norm(axisangle[:3])
        mujoco.mju_axisAngle2Quat(quat, axis, axisangle[3])
    else:
        quat[:] = geom.quat
    direction = np.zeros(3)
    mujoco.mju_rotVecQuat(direction, np.array([0.0, 0.0, 1.0]), quat)
    center = np.asarray(geom.pos, dtype=np.float64)
    half = float(geom.size[1])
    ends = (center + half * direction, center - half * direction)
    return max(ends, key=lambda p: float(np.linalg.norm(p)))
