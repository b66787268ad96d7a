"""HalfCheetah tasks on the 3- and 2-segment bodies (Gymnasium's HalfCheetah-v5 definition).

Observation: ``qpos[1:]`` then ``qvel`` (the torso's x is left out). Reward: forward velocity of
the torso minus ``0.1 · ‖a‖²``. No early termination; episodes end at 1000 steps (registration).
"""

from __future__ import annotations

import numpy as np

from coil.envs.base import MorphologyEnv
from coil.robots.cheetah import Cheetah2, Cheetah3


class CheetahEnv(MorphologyEnv):
    def __init__(
        self,
        body: str = "cheetah3",
        morphology=None,
        forward_reward_weight: float = 1.0,
        ctrl_cost_weight: float = 0.1,
        **kwargs,
    ) -> None:
        robots = {r.name: r for r in (Cheetah3, Cheetah2)}
        if body not in robots:
            raise ValueError(f"unknown cheetah body {body!r}; expected one of {sorted(robots)}")
        self.forward_reward_weight = forward_reward_weight
        self.ctrl_cost_weight = ctrl_cost_weight
        super().__init__(robots[body](), morphology=morphology, **kwargs)

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos.flat[1:], self.data.qvel.flat])

    def _reward(self, state_before, action):
        x_after = float(self.data.qpos[0])
        x_velocity = (x_after - state_before["x"]) / self.dt
        forward = self.forward_reward_weight * x_velocity
        ctrl_cost = self.ctrl_cost_weight * float(action @ action)
        return forward - ctrl_cost, {
            "x_position": x_after,
            "x_velocity": x_velocity,
            "reward_forward": forward,
            "reward_ctrl": -ctrl_cost,
        }


class Cheetah3Env(CheetahEnv):
    def __init__(self, morphology=None, **kwargs) -> None:
        super().__init__("cheetah3", morphology=morphology, **kwargs)


class Cheetah2Env(CheetahEnv):
    def __init__(self, morphology=None, **kwargs) -> None:
        super().__init__("cheetah2", morphology=morphology, **kwargs)
