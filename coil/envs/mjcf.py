"""The environment of a robot given by MJCF + body file (Gymnasium's locomotion tasks, 2-D and 3-D).

Observation: ``qpos[exclude_qpos:]``, ``qvel`` (clipped to ``± clip_qvel`` when set), then, when
the body file asks, the clipped contact forces ``cfrc_ext`` of every body but the world.
Reward: ``forward_reward_weight · v_x + healthy_reward · healthy − (ctrl_cost_weight · ‖a‖² +
contact_cost_weight · Σ clip(cfrc_ext)²)``, ``v_x`` from the forward joint's coordinate (or the
forward body's x position) before and after the step. Reset: ``qpos0`` and zero velocity plus
noise of scale ``reset_noise_scale`` on both, uniform or normal as the body file says.
Termination: a ``[[task.healthy]]`` joint coordinate left its range (scaled by the body's
standing height where the body file says so) or a ``[task.healthy_state]`` entry left its range.
With Gymnasium's ``walker2d_v5.xml`` and ``examples/walker/walker.toml`` this is Walker2d-v5 step
for step at the default body; likewise Hopper-v5 (``examples/hopper``), Ant-v5
(``examples/ant``) and Swimmer-v5 (``examples/swimmer``: its infos' ``y_position``,
``y_velocity`` and ``distance_from_origin`` from the body file's ``lateral_joint``).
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
        self._healthy_closed: list[bool] = []
        self._forward_adr: int | None = None
        self._forward_body: int | None = None
        self._lateral_adr: int | None = None  # the y coordinate's qpos address, where named
        self._xy = np.zeros(2)  # the forward body's (x, y) MuJoCo left after the last step
        self._forces = task.contact_cost_weight != 0 or task.contact_forces_in_observation
        kwargs.setdefault("reset_noise_scale", task.reset_noise_scale)
        super().__init__(robot, morphology=morphology, **kwargs)

    def _load(self, xi: np.ndarray) -> None:
        super()._load(xi)
        m, task, robot = self.model, self.task, self.robot
        if task.forward_body is not None:
            self._forward_body = robot.element_id("body", task.forward_body)
        else:
            self._forward_adr = int(m.jnt_qposadr[robot.element_id("joint", task.forward_joint)])
        if task.lateral_joint is not None:
            self._lateral_adr = int(m.jnt_qposadr[robot.element_id("joint", task.lateral_joint)])
        self._xy = np.zeros(2)
        ratio = robot.height_ratio(m) if any(h.scale_with_height for h in task.healthy) else 1
        self._healthy_ranges, self._healthy_closed = [], []
        for h in task.healthy:
            adr = int(m.jnt_qposadr[robot.element_id("joint", h.joint)]) + h.coordinate
            scale = ratio if h.scale_with_height else 1.0
            self._healthy_ranges.append((adr, h.low * scale, h.high * scale))
            self._healthy_closed.append(h.closed)

    @property
    def is_healthy(self) -> bool:
        q = self.data.qpos
        for (adr, low, high), closed in zip(
            self._healthy_ranges, self._healthy_closed, strict=True
        ):
            if not (low <= q[adr] <= high if closed else low < q[adr] < high):
                return False
        if self.task.healthy_state is None:
            return True
        low, high, skip = self.task.healthy_state
        state = np.concatenate((q, self.data.qvel))[skip:]
        return bool(np.all((low < state) & (state < high)))

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        super().set_state(qpos, qvel)
        self._keep_forward_position()

    def _keep_forward_position(self) -> None:
        """Remember the forward body's (x, y) as MuJoCo left it: after ``mj_step`` that is the
        position before the last substep's integration, what Ant-v5 differences (the markers'
        kinematics refresh overwrites it before the next step)."""
        if self._forward_body is not None:
            self._xy = self.data.xpos[self._forward_body, :2].copy()

    def _after_step(self) -> None:
        if self._forces:
            mujoco.mj_rnePostConstraint(self.model, self.data)  # fills cfrc_ext, as Gymnasium
        self._keep_forward_position()

    def _state_summary(self) -> dict[str, float]:
        if self._forward_body is not None:
            return {"x": float(self._xy[0]), "y": float(self._xy[1])}
        state = {"x": float(self.data.qpos[self._forward_adr])}
        if self._lateral_adr is not None:
            state["y"] = float(self.data.qpos[self._lateral_adr])
        return state

    def _noise(self, kind: str, size: int) -> np.ndarray:
        s = self.reset_noise_scale
        if kind == "normal":
            return s * self.np_random.standard_normal(size)
        return self.np_random.uniform(low=-s, high=s, size=size)

    def _reset_state(self) -> None:
        qpos = self.init_qpos + self._noise(self.task.reset_noise_qpos, self.model.nq)
        qvel = self.init_qvel + self._noise(self.task.reset_noise_qvel, self.model.nv)
        if self.task.start_in_joint_ranges:
            qpos = self._in_joint_ranges(qpos)
        self.set_state(qpos, qvel)

    def _in_joint_ranges(self, qpos: np.ndarray) -> np.ndarray:
        """``qpos`` with each limited hinge and slide joint clipped into its range: a start
        outside a range is kicked back by the limit at the first step (Ant-v5's ankles start
        at 0 rad, below their 30°, which throws a long-legged ant above its healthy height)."""
        m, qpos = self.model, qpos.copy()
        one_dof = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        for j in range(m.njnt):
            if m.jnt_limited[j] and int(m.jnt_type[j]) in one_dof:
                a = m.jnt_qposadr[j]
                qpos[a] = np.clip(qpos[a], *m.jnt_range[j])
        return qpos

    def _contact_forces(self) -> np.ndarray:
        return np.clip(self.data.cfrc_ext, *self.task.contact_force_range)

    def _get_obs(self) -> np.ndarray:
        task = self.task
        qvel = self.data.qvel.flatten()
        if task.clip_qvel is not None:
            qvel = np.clip(qvel, -task.clip_qvel, task.clip_qvel)
        parts = [self.data.qpos.flatten()[task.exclude_qpos :], qvel]
        if task.contact_forces_in_observation:
            parts.append(self._contact_forces()[1:].flatten())
        return np.concatenate(parts)

    def _reward(self, state_before, action):
        task = self.task
        qpos = self.data.qpos
        if self._forward_body is not None:
            # Ant-v5's terms: velocities from the body, positions the root's qpos[0] and qpos[1]
            # (what a reader of recorded infos puts back before qpos[exclude_qpos:])
            x_after, y_after = (float(v) for v in self._xy)
            terms = {
                "x_position": float(qpos[0]),
                "y_position": float(qpos[min(1, qpos.size - 1)]),
                "y_velocity": (y_after - state_before["y"]) / self.dt,
            }
        else:
            x_after = float(qpos[self._forward_adr])
            terms = {"x_position": x_after}
            if self._lateral_adr is not None:  # Swimmer-v5's terms: the position's (x, y)
                y_after = float(qpos[self._lateral_adr])
                terms.update(
                    y_position=y_after,
                    distance_from_origin=float(np.linalg.norm([x_after, y_after])),
                    y_velocity=(y_after - state_before["y"]) / self.dt,
                )
        x_velocity = (x_after - state_before["x"]) / self.dt
        forward = task.forward_reward_weight * x_velocity
        healthy = task.healthy_reward * self.is_healthy
        ctrl_cost = task.ctrl_cost_weight * float(np.sum(np.square(action)))
        terms.update(
            x_velocity=x_velocity,
            reward_forward=forward,
            reward_ctrl=-ctrl_cost,
            reward_survive=healthy,
        )
        costs = ctrl_cost
        if task.contact_cost_weight != 0:
            contact_cost = task.contact_cost_weight * float(
                np.sum(np.square(self._contact_forces()))
            )
            terms["reward_contact"] = -contact_cost
            costs = ctrl_cost + contact_cost
        return forward + healthy - costs, terms

    def _terminated(self) -> bool:
        return (bool(self._healthy_ranges) or self.task.healthy_state is not None) and (
            not self.is_healthy
        )
