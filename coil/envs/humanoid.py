"""The Humanoid task on the scalable body (Gymnasium's Humanoid-v5 definition).

At the default morphology this is Humanoid-v5 step for step: the same seed and actions give the
same observations, rewards and terminations.

Observation (348 dims): ``qpos[2:]``, ``qvel``, ``cinert[1:]``, ``cvel[1:]``,
``qfrc_actuator[6:]``, ``cfrc_ext[1:]``, the last after ``mj_rnePostConstraint`` as in Gymnasium.

Reward: ``healthy_reward · healthy + forward_reward_weight · v_x − ctrl_cost_weight · ‖a‖²
− clip(contact_cost_weight · ‖cfrc_ext‖², contact_cost_range)``. ``v_x`` is the x-velocity of
the centre of mass computed, like Gymnasium's ``mass_center``, from the body COMs (``xipos``)
MuJoCo leaves after the last substep (one substep behind ``qpos``); keeping that convention is
what makes the rewards identical.

Starting state: ``qpos0`` and zero velocity plus uniform noise ``±reset_noise_scale`` on both,
drawn positions first, as Gymnasium does.

Termination (when ``terminate_when_unhealthy``): the torso height ``qpos[2]`` leaves the open
interval ``healthy_z_range · h(ξ) / h(ξ₀)``, where ``h`` is the torso's standing height above
the soles at ``qpos0`` (:func:`coil.robots.humanoid.standing_height`, 1.293 m for Gymnasium's
body). Trunk and legs both change ``h``; the arms do not. At ξ₀ the range is Gymnasium's
``(1.0, 2.0)``. Episodes are truncated at 300 steps by the registration (``coil/Humanoid-v0``).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from coil.envs.base import MorphologyEnv
from coil.robots.humanoid import Humanoid, standing_height


@functools.cache
def _default_standing_height() -> float:
    return standing_height(Humanoid().build())


def mass_center(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Mass-weighted mean of the body COMs (``xipos``), x and y."""
    return (model.body_mass @ data.xipos / model.body_mass.sum())[:2].copy()


class HumanoidEnv(MorphologyEnv):
    """Humanoid-v5's walking task on :class:`~coil.robots.humanoid.Humanoid` at morphology ξ.

    Keyword arguments are Humanoid-v5's, with its defaults, plus ``morphology`` (``None``: the
    default body); ``healthy_z_range`` is given for the default body and scaled per body
    (``self.healthy_z_range`` holds the range in use).
    """

    def __init__(
        self,
        morphology=None,
        forward_reward_weight: float = 1.25,
        ctrl_cost_weight: float = 0.1,
        contact_cost_weight: float = 5e-7,
        contact_cost_range: tuple[float, float] = (-np.inf, 10.0),
        healthy_reward: float = 5.0,
        terminate_when_unhealthy: bool = True,
        healthy_z_range: tuple[float, float] = (1.0, 2.0),
        reset_noise_scale: float = 1e-2,
        **kwargs,
    ) -> None:
        self.forward_reward_weight = forward_reward_weight
        self.ctrl_cost_weight = ctrl_cost_weight
        self.contact_cost_weight = contact_cost_weight
        self.contact_cost_range = contact_cost_range
        self.healthy_reward = healthy_reward
        self.terminate_when_unhealthy = terminate_when_unhealthy
        self.base_healthy_z_range = tuple(float(z) for z in healthy_z_range)
        super().__init__(
            Humanoid(), morphology=morphology, reset_noise_scale=reset_noise_scale, **kwargs
        )

    def _load(self, xi: np.ndarray) -> None:
        super()._load(xi)
        ratio = standing_height(self.model, self.data) / _default_standing_height()
        self.healthy_z_range = tuple(z * ratio for z in self.base_healthy_z_range)
        self._com = np.zeros(2)  # set with the state by ``set_state`` at reset

    @property
    def is_healthy(self) -> bool:
        low, high = self.healthy_z_range
        return bool(low < self.data.qpos[2] < high)

    # ----- task hooks ----------------------------------------------------------------------
    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        super().set_state(qpos, qvel)
        self._com = mass_center(self.model, self.data)

    def _reset_state(self) -> None:
        s = self.reset_noise_scale
        qpos = self.init_qpos + self.np_random.uniform(low=-s, high=s, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.uniform(low=-s, high=s, size=self.model.nv)
        self.set_state(qpos, qvel)

    def _after_step(self) -> None:
        mujoco.mj_rnePostConstraint(self.model, self.data)  # fills cfrc_ext
        self._com = mass_center(self.model, self.data)  # before markers refresh xipos

    def _state_summary(self) -> dict[str, float]:
        return {"x": float(self._com[0]), "y": float(self._com[1])}

    def _get_obs(self) -> np.ndarray:
        d = self.data
        return np.concatenate(
            [
                d.qpos.flat[2:],
                d.qvel.flat,
                d.cinert[1:].flat,
                d.cvel[1:].flat,
                d.qfrc_actuator[6:].flat,
                d.cfrc_ext[1:].flat,
            ]
        )

    def _reward(self, state_before, action):
        x_velocity = (self._com[0] - state_before["x"]) / self.dt
        y_velocity = (self._com[1] - state_before["y"]) / self.dt
        forward = self.forward_reward_weight * x_velocity
        healthy = self.healthy_reward * self.is_healthy
        ctrl_cost = self.ctrl_cost_weight * float(np.sum(np.square(self.data.ctrl)))
        contact_cost = float(
            np.clip(
                self.contact_cost_weight * np.sum(np.square(self.data.cfrc_ext)),
                *self.contact_cost_range,
            )
        )
        reward = forward + healthy - ctrl_cost - contact_cost
        qpos = self.data.qpos
        return reward, {
            "x_position": float(qpos[0]),
            "y_position": float(qpos[1]),
            "tendon_length": self.data.ten_length.copy(),
            "tendon_velocity": self.data.ten_velocity.copy(),
            "distance_from_origin": float(np.linalg.norm(qpos[:2])),
            "x_velocity": x_velocity,
            "y_velocity": y_velocity,
            "reward_survive": healthy,
            "reward_forward": forward,
            "reward_ctrl": -ctrl_cost,
            "reward_contact": -contact_cost,
        }

    def _terminated(self) -> bool:
        return self.terminate_when_unhealthy and not self.is_healthy
