"""The environment of a robot given by MJCF + body file (Gymnasium's planar locomotion task).

Observation: ``qpos[exclude_qpos:]`` then ``qvel`` (clipped to ``± clip_qvel`` when set).
Reward: ``forward_reward_weight · v_x + healthy_reward · healthy − ctrl_cost_weight · ‖a‖²``,
``v_x`` from the forward joint's coordinate before and after the step. Reset: ``qpos0`` and zero
velocity plus uniform noise ``± reset_noise_scale`` on both. Termination: a ``[[task.healthy]]``
joint left its open range (scaled by the body's standing height where the body file says so).
With Gymnasium's ``walker2d_v5.xml`` and ``examples/walker/walker.toml`` this is Walker2d-v5
step for step at the default body.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from coil.envs.base import MorphologyEnv
from coil.robots.mjcf import MjcfRobot


class MjcfEnv(MorphologyEnv):
    """A body file's task on its robot at morphology ξ (``body``: the TOML, ``mjcf``: the model,
    default the body file's own)."""

    def __init__(
        self,
        body: str | os.PathLike,
        mjcf: str | os.PathLike | None = None,
        morphology=None,
        **kwargs,
    ) -> None:
        robot = MjcfRobot.from_files(body, mjcf=mjcf)
        self.task = task = robot.body.task
        self.body_file, self.mjcf_file = robot.body.body_file, robot.body.mjcf_file
        self._healthy_ranges: list[tuple[int, float, float]] = []
        self._forward_adr = 0
        kwargs.setdefault("reset_noise_scale", task.reset_noise_scale)
        super().__init__(robot, morphology=morphology, **kwargs)

    def _load(self, xi: np.ndarray) -> None:
        super()._load(xi)
        m, task = self.model, self.task
        joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, task.forward_joint)
        self._forward_adr = int(m.jnt_qposadr[joint])
        ratio = self.robot.height_ratio(m) if any(h.scale_with_height for h in task.healthy) else 1
        self._healthy_ranges = []
        for h in task.healthy:
            adr = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, h.joint)])
            scale = ratio if h.scale_with_height else 1.0
            self._healthy_ranges.append((adr, h.low * scale, h.high * scale))

    @property
    def is_healthy(self) -> bool:
        q = self.data.qpos
        return all(low < q[adr] < high for adr, low, high in self._healthy_ranges)

    def _state_summary(self) -> dict[str, float]:
        return {"x": float(self.data.qpos[self._forward_adr])}

    def _reset_state(self) -> None:
        s = self.reset_noise_scale
        qpos = self.init_qpos + self.np_random.uniform(low=-s, high=s, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.uniform(low=-s, high=s, size=self.model.nv)
        self.set_state(qpos, qvel)

    def _get_obs(self) -> np.ndarray:
        qvel = self.data.qvel.flatten()
        if self.task.clip_qvel is not None:
            qvel = np.clip(qvel, -self.task.clip_qvel, self.task.clip_qvel)
        return np.concatenate((self.data.qpos.flatten()[self.task.exclude_qpos :], qvel))

    def _reward(self, state_before, action):
        task = self.task
        x_after = float(self.data.qpos[self._forward_adr])
        x_velocity = (x_after - state_before["x"]) / self.dt
        forward = task.forward_reward_weight * x_velocity
        healthy = task.healthy_reward * self.is_healthy
        ctrl_cost = task.ctrl_cost_weight * float(np.sum(np.square(action)))
        return forward + healthy - ctrl_cost, {
            "x_position": x_after,
            "x_velocity": x_velocity,
            "reward_forward": forward,
            "reward_ctrl": -ctrl_cost,
            "reward_survive": healthy,
        }

    def _terminated(self) -> bool:
        return bool(self._healthy_ranges) and not self.is_healthy
