"""The demonstrator's own policy driving the imitator: a check of the imitation problem itself.

Where the imitator's joints include all of the demonstrator's (``cheetah-2to3``: a 3-segment leg
is a 2-segment leg plus a shin), the imitator with the demonstrator's segment lengths and its
extra segments at ~0 is the demonstrator's body again, and the demonstrator's shipped expert can
drive it: its observation is read off the imitator's by joint name, its actions go to the
actuators of the same names, the extra joints get none. The distance of those episodes to the
demonstrations is then what a perfect co-imitation could reach on this imitator. Near the
demonstrations baseline, it shows that the imitator's markers, features and distance line up
with the demonstrator's, so a co-imitation that ends far above it is short of learning, not
measuring wrongly.

The mapping reads the observation as ``qpos[1:]`` then ``qvel`` (the cheetah environments').
``coil reproduce`` computes the check once per task into its run folder
(``OUT/demonstrator-on-imitator-TASK.json``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from coil.config import RunConfig
from coil.envs.registration import make
from coil.envs.rollout import EVAL_SEED
from coil.io import read_json_object, write_text_atomic
from coil.reproduce.recommend import scores_in_grounds
from coil.reproduce.spec import EVAL_EPISODES
from coil.results.video import ExpertReplay
from coil.rl.sac import SAC
from coil.robots.cheetah import MIN_LENGTH
from coil.train.problem import Problem


def _joint_names(model: mujoco.MjModel) -> list[str]:
    return [model.joint(j).name for j in range(model.njnt)]


def _observation_columns(model: mujoco.MjModel) -> dict[tuple[str, str], int]:
    """``(qpos|qvel, joint) -> column`` of an observation ``qpos[1:] ++ qvel`` (1-dof joints)."""
    if model.nq != model.nv or model.nq != model.njnt:
        raise ValueError("expected one degree of freedom per joint (hinges and slides only)")
    columns = {("qvel", model.joint(j).name): model.nq - 1 + j for j in range(model.njnt)}
    columns.update({("qpos", model.joint(j).name): j - 1 for j in range(1, model.njnt)})
    return columns


def demonstrator_body_on_imitator(
    imitator_names: list[str], demonstrator: dict[str, float]
) -> np.ndarray:
    """The imitator's ξ that is the demonstrator's body: its lengths where the names match, the
    imitator's extra segments at ~0."""
    return np.array([demonstrator.get(n, MIN_LENGTH) for n in imitator_names], dtype=float)


class DemonstratorOnImitator:
    """``act(obs, xi)`` for the imitator that runs the demonstrator's policy (see module text)."""

    def __init__(self, policy: SAC, demonstrator: mujoco.MjModel, imitator: mujoco.MjModel):
        missing = sorted(set(_joint_names(demonstrator)) - set(_joint_names(imitator)))
        if missing:
            raise ValueError(
                f"the imitator has no joint {', '.join(missing)} of the demonstrator's: its "
                "policy cannot drive the imitator (only where the demonstrator's joints are a "
                "subset of the imitator's, e.g. cheetah-2to3)"
            )
        theirs, ours = _observation_columns(demonstrator), _observation_columns(imitator)
        order = sorted(theirs, key=theirs.get)
        self.obs_index = np.array([ours[key] for key in order])
        ours_act = [imitator.actuator(a).name for a in range(imitator.nu)]
        theirs_act = [demonstrator.actuator(a).name for a in range(demonstrator.nu)]
        self.act_index = np.array([ours_act.index(name) for name in theirs_act])
        self.nu = imitator.nu
        self.policy = policy

    def __call__(self, obs: np.ndarray, xi: np.ndarray) -> np.ndarray:
        action = np.zeros(self.nu)
        action[self.act_index] = self.policy.act(obs[self.obs_index], deterministic=True)
        return action


def demonstrator_on_imitator(
    task: str, episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED
) -> dict[str, Any]:
    """``episodes`` deterministic episodes of the demonstrator's expert on the imitator of
    ``task``, with the demonstrator's body and with the imitator's default body (the extra
    joints passive in both); distances to the demonstrations in W₁ and W₂²."""
    problem = Problem(RunConfig(task=task, method="sail").validate())
    prov = problem.demos.provenance
    policy_file = ExpertReplay.policy_for(problem.demos)
    if policy_file is None:
        raise ValueError(f"{task}: its demonstrations were not recorded by a shipped expert")
    demonstrator = make(prov["env_id"]).unwrapped  # its joint and actuator names
    body = dict(zip(prov["morphology_names"], map(float, prov["morphology"]), strict=True))
    xi = demonstrator_body_on_imitator(list(problem.space.names), body)
    act = DemonstratorOnImitator(
        SAC.load(policy_file, device="cpu"), demonstrator.model, problem.eval_env.unwrapped.model
    )
    result: dict[str, Any] = {
        "format": "coil-demonstrator-on-imitator",
        "format_version": 1,
        "task": task,
        "policy": policy_file.name,
        "episodes": episodes,
        "eval_seed": seed,
        "baseline_W1": float(problem.baseline),
        "bodies": {},
    }
    bodies = {"demonstrator": xi, "default": np.asarray(problem.space.defaults, dtype=float)}
    names = problem.space.names
    for label, body_xi in bodies.items():
        result["bodies"][label] = {
            "xi": dict(zip(names, map(float, body_xi), strict=True)),
            **scores_in_grounds(problem, act, body_xi, episodes, seed),
        }
    return result


# ------------------------------------------------------------------------------- stored once
def demonstrator_check_path(out: Path, task: str) -> Path:
    return out / f"demonstrator-on-imitator-{task}.json"


def read_demonstrator_check(out: Path | None, task: str) -> dict[str, Any] | None:
    """The demonstrator check ``coil reproduce`` stored in ``out`` for ``task``, or None."""
    path = demonstrator_check_path(out, task) if out is not None else None
    return read_json_object(path, "demonstrator check") if path and path.exists() else None


def ensure_demonstrator_check(
    out: Path, task: str, log: Callable[[str], None] = print
) -> dict[str, Any] | None:
    """The demonstrator's policy on the imitator of ``task`` (:func:`demonstrator_on_imitator`),
    computed once into ``out``; None where its policy cannot drive the imitator."""
    cached = read_demonstrator_check(out, task)
    if cached is not None:
        return cached
    try:
        log(f"{task}: the demonstrator's policy on the imitator ({EVAL_EPISODES} episodes)")
        result = demonstrator_on_imitator(task, episodes=EVAL_EPISODES)
    except ValueError as exc:
        log(f"{task}: no demonstrator check ({exc})")
        return None
    write_text_atomic(demonstrator_check_path(out, task), json.dumps(result, indent=1) + "\n")
    return result
