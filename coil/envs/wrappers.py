"""Wrappers that let general-purpose RL libraries (Stable-Baselines3 and others) use coil's bodies.

coil's own SAC takes the morphology ξ as an input beside the observation (π(a | s, ξ)); a library
whose policy reads one observation vector needs ξ inside it, or a policy trained over many bodies
cannot tell them apart. :class:`MorphologyObservation` puts it there.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from coil.envs.base import MorphologyEnv


class MorphologyObservation(gym.ObservationWrapper):
    """The observation with the body being simulated appended: ``[obs, ξ]``.

    The observation space grows by ``dim ξ`` entries bounded by the robot's morphology box
    (``env.unwrapped.robot.space``), so a policy or SB3's ``VecNormalize`` can scale them. ξ is
    read from the environment at every observation, so a body set with
    ``set_morphology(xi)`` (``venv.env_method("set_morphology", xi)`` in SB3) shows up from the
    next reset on, exactly when the simulated body changes.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, MorphologyEnv):
            raise TypeError(
                f"MorphologyObservation needs a coil environment (a MorphologyEnv) underneath, "
                f"got {type(base).__name__}"
            )
        box = env.observation_space
        if not isinstance(box, gym.spaces.Box) or len(box.shape) != 1:
            raise TypeError(f"MorphologyObservation needs a 1-D Box observation space, got {box}")
        self._base = base
        low, high = base.robot.space.bounds
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([box.low, low]).astype(box.dtype),
            high=np.concatenate([box.high, high]).astype(box.dtype),
            dtype=box.dtype,
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([observation, self._base.morphology]).astype(
            self.observation_space.dtype, copy=False
        )
