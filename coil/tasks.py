"""The paper's tasks and methods, by name.

A *task* says which body imitates whom: the imitator's environment, where the demonstrations come
from and which features φ the two share. A *method* says how behaviour and body are learnt: an
imitation rewarder and a morphology optimiser.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from coil.demos.format import Demonstrations
from coil.envs import make
from coil.errors import ConfigError
from coil.markers import FeatureSelection
from coil.registry import Registry
from coil.robots import ROBOTS
from coil.robots.mjcf import GYMNASIUM_PREFIX, load_body
from coil.robots.morphology import MorphologySpace

SHIPPED_DEMOS = Path(__file__).resolve().parent / "data" / "demos"


@dataclass(frozen=True)
class Task:
    """One imitation problem.

    Attributes:
        env_id: the imitator's Gymnasium id, or a robot for :func:`coil.envs.make` (a body file
            of a robot given by MJCF + TOML, with ``env_kwargs`` naming its MJCF).
        demonstrator: what produced the demonstrations (a body name or ``cmu-human``).
        markers: the markers both bodies share, per limb (``None``: all of the imitator's).
        torso_velocity: include the torso's absolute velocity in φ (the humanoid tasks).
        absorbing: DAC absorbing states (terminating tasks).
        demos: loads the demonstration set.
        head: include the head marker (relative to the torso) in φ — the paper's humanoid
            features: "markers at each joint of each limb, with an additional marker in the head".
    """

    name: str
    env_id: str
    demonstrator: str
    markers: tuple[str, ...] | None
    torso_velocity: bool
    absorbing: bool
    demos: Callable[[], Demonstrations]
    head: bool = False
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def make_env(self, **kwargs: Any):
        """The imitator's environment (``kwargs`` go to ``gym.make``: ``max_episode_steps``)."""
        return make(self.env_id, **{**self.env_kwargs, **kwargs})

    @property
    def space(self):
        """The imitator's morphology space (names, units, bounds, defaults)."""
        env = self.make_env()
        try:
            return env.unwrapped.robot.space
        finally:
            env.close()

    def selection(
        self, positions: str = "norm", velocities: str | None = "rel", frame: str = "world"
    ) -> FeatureSelection:
        """φ of this task with the position and velocity flavours and the frame a run sets
        (``metric.*``; the environment must compute its table in ``frame``)."""
        return FeatureSelection(
            markers=self.markers,
            positions=positions,
            velocities=velocities,
            torso_velocity=self.torso_velocity,
            head=self.head,
            frame=frame,
        )


def _shipped(body: str) -> Callable[[], Demonstrations]:
    def load() -> Demonstrations:
        path = SHIPPED_DEMOS / f"{body}_expert.npz"
        if not path.exists():
            raise FileNotFoundError(
                f"shipped demonstrations {path} are missing; regenerate them with "
                f"`coil expert train --body {body} --out runs/experts/{body}` then "
                f"`coil expert record --body {body} --policy runs/experts/{body}/agent.pt "
                f"-o {path}` (see README)"
            )
        return Demonstrations.load(path)

    return load


def _mocap(preset: str) -> Callable[[], Demonstrations]:
    """The shipped CMU set ``cmu_<preset>.npz``, or one rebuilt from ``$COIL_CMU_DIR``.

    The shipped sets were built by ``coil demos preset <preset>`` from the raw CMU files (their
    provenance lists the trials and the sha256 of every source file); setting ``COIL_CMU_DIR``
    rebuilds the set from the files in that directory instead (other trials, other filtering).
    """

    def load() -> Demonstrations:
        directory = os.environ.get("COIL_CMU_DIR")
        if directory:
            # only a rebuild from raw CMU files needs the mocap pipeline (SciPy's filters)
            from coil.demos.mocap.presets import build_preset

            return build_preset(preset)  # reads COIL_CMU_DIR itself: errors name it
        path = SHIPPED_DEMOS / f"cmu_{preset}.npz"
        if not path.exists():
            raise FileNotFoundError(
                f"shipped demonstrations {path} are missing; rebuild them with `coil demos preset "
                f"{preset} --dir CMU_DIR -o {path}` or set COIL_CMU_DIR (see README, 'Human "
                "demonstrations')"
            )
        return Demonstrations.load(path)

    return load


def _cheetah(name: str, imitator: str, demonstrator: str) -> Task:
    """One cheetah imitating the other's shipped expert on the markers both legs have."""
    return Task(
        name,
        ROBOTS[imitator].env_id,
        demonstrator,
        markers=("knee", "tip"),
        torso_velocity=False,
        absorbing=False,
        demos=_shipped(demonstrator),
    )


def _humanoid(preset: str) -> Task:
    """The humanoid imitating CMU motion capture (``preset``: walk, jog, soccer) on every limb
    marker, the head and the torso's velocity; a fall ends the episode (absorbing states)."""
    return Task(
        f"humanoid-{preset}",
        ROBOTS["humanoid"].env_id,
        "cmu-human",
        markers=None,
        torso_velocity=True,
        absorbing=True,
        demos=_mocap(preset),
        head=True,
    )


#: Every built-in task by name (:mod:`coil.registry`: the one style of every registry).
TASKS: Registry[Task] = Registry(
    "task",
    (
        _cheetah("cheetah-2to3", "cheetah3", demonstrator="cheetah2"),
        _cheetah("cheetah-3to2", "cheetah2", demonstrator="cheetah3"),
        *(_humanoid(preset) for preset in ("walk", "jog", "soccer")),
    ),
)


@dataclass(frozen=True)
class Method:
    """An imitation rewarder paired with a morphology optimiser.

    ``probe_bodies``: candidate bodies the loop probes with the current policy between training
    blocks unless ``probe.bodies`` says otherwise (0: none; see ``ProbeSettings``).
    ``settings``: the run settings (dotted keys) the method is designed with; a config that
    switches to the method takes them, and settings given beside the method win.
    """

    name: str
    rewarder: str
    optimizer: str
    description: str
    probe_bodies: int = 0
    settings: Mapping[str, Any] = field(default_factory=dict, hash=False)

    @property
    def adapts_morphology(self) -> bool:
        return self.optimizer != "fixed"


#: ``coil-pop``: a population search that meets a new body every episode and scores it by that
#: episode, narrows, then trains on the distribution's mean for the last 40 % of the run.
POPULATION_SEARCH = {
    "schedule.episodes_per_morphology": 1,
    "cmaes.recommend": "mean",
    "commit.fraction": 0.6,
    "commit.spread": 0.05,
}
#: ``coil-commit``: BO on one-episode scores with BoTorch's default GP (lengthscale priors scaled
#: with the dimension), recommending the posterior-mean minimiser, committing at 60 % of the run.
COMMITTING_BO = {
    "schedule.episodes_per_morphology": 1,
    "bo.gp": "default",
    "bo.recommend": "box",
    "commit.fraction": 0.6,
}

#: Every named method (the paper's pairs; any other pair is ``REWARDER+OPTIMISER``).
METHODS: Registry[Method] = Registry(
    "method",
    (
        Method("coil", "sail", "bo", "SAIL + Bayesian optimisation (the paper's method)"),
        Method("coil-gail", "gail", "bo", "GAIL (AIRL reward) + Bayesian optimisation"),
        Method("coil-pwil", "pwil", "bo", "PWIL + Bayesian optimisation"),
        Method("coil-rs", "sail", "random", "SAIL + random search"),
        Method("coil-cmaes", "sail", "cmaes", "SAIL + CMA-ES"),
        Method("qfunc", "sail", "qfunction", "SAIL + Q-function/PSO (Luck et al. 2020)"),
        Method("sail", "sail", "fixed", "SAIL, default morphology (no adaptation)"),
        Method("gail", "gail", "fixed", "GAIL, default morphology (no adaptation)"),
        Method("pwil", "pwil", "fixed", "PWIL, default morphology (no adaptation)"),
        # last, so the colours of the methods before it stay as in the recorded figures
        Method(
            "coil-probe",
            "sail",
            "bo",
            "SAIL + BO, candidate bodies probed with the current policy between blocks",
            probe_bodies=4,
        ),
        Method(
            "coil-pop",
            "sail",
            "cmaes",
            "SAIL + CMA-ES, one episode per body, then commits to the distribution's mean",
            settings=MappingProxyType(POPULATION_SEARCH),
        ),
        Method(
            "coil-commit",
            "sail",
            "bo",
            "SAIL + BO (BoTorch's default GP), one episode per body, then commits to the "
            "posterior-mean minimiser",
            settings=MappingProxyType(COMMITTING_BO),
        ),
    ),
)


# A robot given by files is the task ``MJCF::BODY.toml`` (what ``coil train --robot MJCF --body
# BODY.toml`` stores in config.json); its demonstrations come with ``--demos``.
BODY_TASK_SEPARATOR = "::"


def body_task_name(body: str | os.PathLike, robot: str | os.PathLike | None = None) -> str:
    """The task name of the robot in body file ``body`` on MJCF ``robot`` (absolute paths, so a
    run resumes from any directory); checks the files."""
    spec = load_body(body, mjcf=robot)
    mjcf = os.fspath(robot) if robot is not None else None
    if mjcf is not None and not mjcf.startswith(GYMNASIUM_PREFIX):
        mjcf = spec.mjcf_file
    return f"{mjcf or ''}{BODY_TASK_SEPARATOR}{spec.body_file}"


def _no_demos(name: str) -> Callable[[], Demonstrations]:
    def load() -> Demonstrations:
        raise FileNotFoundError(
            f"task {name!r} is a robot given by files: it has no demonstrations of its own; "
            "give them with --demos FILE.npz"
        )

    return load


def body_task(name: str) -> Task:
    """The task of a robot given by MJCF + body file (``MJCF::BODY.toml`` or ``BODY.toml``):
    φ and absorbing states as the body file's ``[imitation]`` table says."""
    mjcf, _, body = name.rpartition(BODY_TASK_SEPARATOR)
    spec = load_body(body, mjcf=mjcf or None)
    return Task(
        name,
        spec.mjcf_file,
        "demonstrations",
        spec.markers,
        False,
        spec.absorbing,
        _no_demos(name),
        env_kwargs={"body": spec.body_file},
    )


def get_task(name: str) -> Task:
    """A registered task, or the task of a robot given by files (see :func:`body_task`)."""
    if BODY_TASK_SEPARATOR in name or name.endswith(".toml"):
        return body_task(name)
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(
            f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}, or MJCF::BODY.toml "
            "(coil train --robot MJCF --body BODY.toml)"
        ) from None


@functools.lru_cache(maxsize=8)
def task_space(task: str) -> MorphologySpace:
    """The imitator's morphology space of ``task`` (names, units, bounds, defaults), built once
    per task: :attr:`Task.space` makes an environment to read it."""
    return get_task(task).space


#: A method not in :data:`METHODS` may be named ``REWARDER+OPTIMISER`` (``gail+cmaes``): any pair
#: from the two registries, so a new rewarder or optimiser needs no entry here.
METHOD_SEPARATOR = "+"


def get_method(name: str) -> Method:
    """A named method, or the pair ``REWARDER+OPTIMISER`` of registered components."""
    if name in METHODS:
        return METHODS[name]
    # the rewarder and optimiser registries import torch and BoTorch: only a pair needs them
    from coil.imitation import rewarder_names
    from coil.morpho import OPTIMIZERS

    rewarder, sep, optimizer = name.partition(METHOD_SEPARATOR)
    if sep and rewarder in rewarder_names() and optimizer in OPTIMIZERS:
        return Method(name, rewarder, optimizer, f"{rewarder} rewards, {optimizer} bodies")
    raise ConfigError(
        f"unknown method {name!r}; valid methods: {', '.join(METHODS)}, or REWARDER+OPTIMISER "
        f"with a rewarder in {{{', '.join(rewarder_names())}}} and an optimiser in "
        f"{{{', '.join(sorted(OPTIMIZERS))}}}"
    )
