"""A Gymnasium environment over a parametric robot, with markers every step.

The body is rebuilt from its ``MjSpec`` when the morphology changes; the change is applied at the
next ``reset()`` so an episode never switches bodies half way. Subclasses give the task: its
observation, reward and termination (Gymnasium's HalfCheetah-v5 and Humanoid-v5 definitions for
the built-in robots).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from coil.markers import MarkerReader, frame_axes, refresh_kinematics
from coil.robots.base import Robot

_INSTABILITY_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
)
DEFAULT_CAMERA = {"distance": 4.0, "elevation": -10.0, "azimuth": 90.0}
# A start whose geoms reach deeper than this into the floor is lifted clear of it (metres). Deeper
# than HalfCheetah-v5's start for reset seeds 0-9 (1.25 cm at seed 0), so the shipped cheetah3
# demonstrations (recorded from those seeds) start exactly as they were recorded.
FLOOR_TOLERANCE = 0.015


def root_height_dof(model: mujoco.MjModel) -> int | None:
    """``qpos`` index of the root body's vertical degree of freedom: the z of a free joint or a
    slide joint along z on a child of the world; ``None`` when the root has neither."""
    for joint in range(model.njnt):
        if model.body_parentid[model.jnt_bodyid[joint]] != 0:
            continue
        address = int(model.jnt_qposadr[joint])
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
            return address + 2
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(
            model.jnt_axis[joint], (0.0, 0.0, 1.0)
        ):
            return address
    return None


def floor_penetration(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """How deep (metres, ≥ 0) the body's geoms reach into the world's geoms (the floor), from
    the contacts of the last ``mj_forward``: minus the most negative contact ``dist``."""
    n = data.ncon
    if n == 0:
        return 0.0
    on_world = model.geom_bodyid[data.contact.geom[:n]] == 0
    with_floor = on_world[:, 0] != on_world[:, 1]
    if not with_floor.any():
        return 0.0
    return max(0.0, -float(data.contact.dist[:n][with_floor].min()))


def _unrewarded(terms: dict[str, Any]) -> dict[str, Any]:
    """``terms`` with every ``reward_*`` entry 0.0: the info of a step that earned nothing."""
    return {k: 0.0 if k.startswith("reward_") else v for k, v in terms.items()}


class SimulationDiverged(RuntimeError):
    """The physics produced a non-finite state (the episode cannot continue)."""


class MorphologyEnv(gym.Env):
    """Base class: a robot at a morphology, stepped with MuJoCo.

    ``info`` has one key set after ``reset`` and after every ``step`` (recorders such as Minari's
    ``DataCollector`` need one structure per episode):

    - ``features``: the full marker feature table (see :mod:`coil.markers`); ``feature_names``
      names its columns; ``feature_frame="heading"`` computes it in the root's yaw frame (axes
      ``hx``, ``hy``, ``hz``), the same for a state rotated about world z;
    - ``morphology``: ξ of the body being simulated (a copy);
    - ``diverged``: whether this step's state went non-finite (always ``False`` at ``reset``);
    - the task's terms (``x_position``, ``x_velocity``, ``reward_forward``, ...): at ``reset``
      those of the start state, with every ``reward_*`` term 0.0 (no step was rewarded) and
      velocities 0.0 (no time has passed).

    Scalar terms are Python floats. When the state becomes non-finite the step returns reward
    0.0, ``truncated=True``, the last finite observation and the last finite ``info`` with
    ``diverged=True`` and its ``reward_*`` terms 0.0, so a training loop can drop the episode
    and go on (its features are the last finite ones, not the diverged state's).

    Start (``reset``): Gymnasium's reset noise on the robot's initial pose, then, where a geom
    reaches more than :data:`FLOOR_TOLERANCE` into the floor, the root is lifted along its vertical
    degree of freedom until it only touches. Without this a long-legged body starts inside the
    floor and is thrown upward by the contact solver (the authors' environments drop every body
    from 2 m and let it settle instead; lifting keeps Gymnasium's start for the default bodies and
    costs one extra ``mj_forward``, only for a body that needs it).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        robot: Robot,
        morphology=None,
        render_mode: str | None = None,
        reset_noise_scale: float = 0.1,
        width: int = 480,
        height: int = 480,
        feature_frame: str = "world",
    ) -> None:
        self.robot = robot
        frame_axes(feature_frame)  # an unknown frame is one line naming the frames
        self.feature_frame = feature_frame
        self._morphology = (
            robot.space.default
            if morphology is None
            else robot.space.validate(morphology, f"{robot.name} morphology")
        )
        self._pending: np.ndarray | None = None
        self.render_mode = render_mode
        self.reset_noise_scale = reset_noise_scale
        self._width, self._height = width, height
        self._renderer: mujoco.Renderer | None = None
        self._load(self._morphology)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self.action_space = gym.spaces.Box(
            low=self.model.actuator_ctrlrange[:, 0].astype(np.float32),
            high=self.model.actuator_ctrlrange[:, 1].astype(np.float32),
            dtype=np.float32,
        )
        obs = self._get_obs()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=obs.shape, dtype=np.float64)
        self._last_obs = obs
        self._last_info = self._info(self._start_terms())  # replaced at every reset and step

    # ----- morphology ---------------------------------------------------------------------
    @property
    def morphology(self) -> np.ndarray:
        """The morphology of the body being simulated now (a copy)."""
        return self._morphology.copy()

    def set_morphology(self, xi) -> None:
        """Validate ``xi`` and use it from the next ``reset()`` on."""
        self._pending = self.robot.space.validate(xi, f"{self.robot.name} morphology")

    def _load(self, xi: np.ndarray) -> None:
        self.model = self.robot.build(xi)
        self.data = mujoco.MjData(self.model)
        self.markers = MarkerReader(self.model, self.robot.layout, self.feature_frame)
        self.init_qpos = self.data.qpos.copy()
        self.init_qvel = self.data.qvel.copy()
        self._height_dof = root_height_dof(self.model)
        self._morphology = xi.copy()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def feature_names(self) -> tuple[str, ...]:
        return self.markers.names

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep * self.robot.frame_skip)

    # ----- task hooks ----------------------------------------------------------------------
    @abstractmethod
    def _get_obs(self) -> np.ndarray: ...

    @abstractmethod
    def _reward(
        self, state_before: dict[str, Any], action: np.ndarray
    ) -> tuple[float, dict[str, float]]:
        """Reward of the step just taken and its terms for ``info``."""

    def _terminated(self) -> bool:
        return False

    def _state_summary(self) -> dict[str, Any]:
        """Whatever the reward needs from before the step (default: the torso's x)."""
        return {"x": float(self.data.qpos[0])}

    def _reset_state(self) -> None:
        """Gymnasium's reset noise: uniform on positions, Gaussian on velocities."""
        s = self.reset_noise_scale
        qpos = self.init_qpos + self.np_random.uniform(low=-s, high=s, size=self.model.nq)
        qvel = self.init_qvel + s * self.np_random.standard_normal(self.model.nv)
        self.set_state(qpos, qvel)

    def _lift_clear_of_floor(self) -> None:
        """Raise the root so that no geom starts deeper than :data:`FLOOR_TOLERANCE` in the
        floor (it then just touches); a robot without a vertical root DOF starts as built."""
        if self._height_dof is None:
            return
        depth = floor_penetration(self.model, self.data)
        if depth > FLOOR_TOLERANCE:
            qpos = self.data.qpos.copy()
            qpos[self._height_dof] += depth
            self.set_state(qpos, self.data.qvel.copy())

    def _after_step(self) -> None:
        """Hook after ``mj_step`` and before the observation (Humanoid: contact forces)."""

    # ----- Gymnasium API -------------------------------------------------------------------
    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        if self.model.na == 0:
            self.data.act[:] = None
        mujoco.mj_forward(self.model, self.data)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "morphology" in options:
            self.set_morphology(options["morphology"])
        if self._pending is not None:
            if not np.array_equal(self._pending, self._morphology):
                self._load(self._pending)
            self._pending = None
        mujoco.mj_resetData(self.model, self.data)
        self._reset_state()
        self._lift_clear_of_floor()
        obs = self._get_obs()
        self._last_obs = obs
        terms = self._start_terms()
        refresh_kinematics(self.model, self.data)
        self._last_info = self._info(terms)
        return obs, self._last_info

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {action.shape}, expected "
                f"{self.action_space.shape} for {self.robot.name}"
            )
        if not math.isfinite(action.sum()):
            raise ValueError(f"action contains non-finite values: {action}")
        before = self._state_summary()
        self.data.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, nstep=self.robot.frame_skip)
        # A sum is finite only if every term is: one cheap check for the whole state. MuJoCo
        # itself resets a simulation whose state went bad and counts a warning: that counts too.
        if not math.isfinite(self.data.qpos.sum() + self.data.qvel.sum()) or any(
            self.data.warning[w].number for w in _INSTABILITY_WARNINGS
        ):
            info = _unrewarded(self._last_info)
            info["features"] = info["features"].copy()  # the last finite ones
            info["diverged"] = True
            return self._last_obs, 0.0, False, True, info
        self._after_step()
        obs = self._get_obs()
        reward, terms = self._reward(before, action)
        terminated = self._terminated()
        refresh_kinematics(self.model, self.data)
        self._last_obs = obs
        self._last_info = self._info(terms)
        return obs, float(reward), bool(terminated), False, self._last_info

    def _start_terms(self) -> dict[str, Any]:
        """The step's task terms at the start state, so ``reset``'s info has ``step``'s keys:
        ``_reward`` of a step that has not moved (velocities 0.0) with a zero action, every
        ``reward_*`` term then 0.0. Override it if a task's ``_reward`` is not a pure read."""
        _, terms = self._reward(self._state_summary(), np.zeros(self.action_space.shape))
        return _unrewarded(terms)

    def _info(self, terms: dict[str, Any]) -> dict[str, Any]:
        """One step's (or the reset's) info: the task's terms (NumPy scalars as floats), then
        the features after ``refresh_kinematics``, the body and ``diverged=False``."""
        info = {k: float(v) if isinstance(v, np.generic) else v for k, v in terms.items()}
        info["features"] = self.markers.read(self.data)
        info["morphology"] = self.morphology
        info["diverged"] = False
        return info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self._height, width=self._width)
            self._camera = mujoco.MjvCamera()
            self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._camera.trackbodyid = 1
            for key, value in DEFAULT_CAMERA.items():
                setattr(self._camera, key, value)
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
