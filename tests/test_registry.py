"""One robot registry (env ids, CLI choices, expert bodies), env registration on import, and the
one rollout behind recording, the rollout report and videos."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from coil.cli import build_parser, main
from coil.demos.recorder import record
from coil.envs import env_ids, make, register_envs
from coil.envs.rollout import UnitActions, rescale_action, rollout, unit_actions
from coil.imitation import REWARDERS
from coil.imitation.gail import GAIL
from coil.morpho import OPTIMIZERS
from coil.registry import Registry
from coil.robots import ROBOTS, RobotEntry, expert_bodies, get_robot
from coil.tasks import METHODS, TASKS, body_task_name, get_task

ROOT = Path(__file__).resolve().parents[1]
WALKER = ROOT / "examples" / "walker" / "walker.toml"


def test_importing_coil_registers_every_env_and_register_envs_is_idempotent():
    code = (
        "import gymnasium as gym, coil\n"
        "ids = sorted(i for i in gym.registry if i.startswith('coil/'))\n"
        "coil.envs.register_envs(); coil.envs.register_envs()\n"
        "assert sorted(i for i in gym.registry if i.startswith('coil/')) == ids\n"
        "print(ids)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(sorted([*env_ids().values(), "coil/Mjcf-v0"]))


def test_no_module_imports_coil_for_a_side_effect():
    offenders = [
        str(path.relative_to(ROOT))
        for folder in ("coil", "tests")
        for path in (ROOT / folder).rglob("*.py")
        if "import coil  " + "# noqa" in path.read_text()
    ]
    assert offenders == []


def test_registry_drives_env_ids_tasks_and_cli_choices():
    register_envs()
    for name, entry in ROBOTS.items():
        env = make(name)
        assert env.spec.id == entry.env_id and env.spec.max_episode_steps == entry.max_episode_steps
        assert env.unwrapped.robot.name == name == get_robot(name).name
        assert make(entry.env_id).unwrapped.robot.name == name
    assert {t.env_id for t in TASKS.values()} <= set(env_ids().values())
    assert expert_bodies() == ["cheetah3", "cheetah2"]
    parser = build_parser()
    expert = parser._subparsers._group_actions[0].choices["expert"]
    train = expert._subparsers._group_actions[0].choices["train"]
    body = next(a for a in train._actions if a.dest == "body")
    assert [name for name in ROBOTS if name in expert_bodies()] == expert_bodies()
    assert all(body.type(name) == name for name in expert_bodies())  # or a body file
    assert ", ".join(expert_bodies()) in body.help
    with pytest.raises(ValueError, match="unknown robot 'dog'"):
        get_robot("dog")


def test_make_a_robot_from_files_three_ways():
    by_body = make(WALKER)
    by_both = make("gymnasium:walker2d_v5.xml", body=WALKER, max_episode_steps=7)
    assert by_body.spec.id == "coil/Mjcf-v0" and by_body.spec.max_episode_steps == 1000
    assert by_both.spec.max_episode_steps == 7
    assert by_body.unwrapped.feature_names == by_both.unwrapped.feature_names
    assert get_robot(str(WALKER)).space == get_robot("gymnasium:walker2d_v5.xml", WALKER).space


def test_rescale_is_the_loops_and_unit_actions_wraps_only_other_boxes():
    low, high = np.array([-0.4, 0.0]), np.array([0.4, 2.0])
    a = np.array([-1.0, 0.5])
    np.testing.assert_array_equal(
        rescale_action(a, low, high), low + (a + 1.0) * 0.5 * (high - low)
    )
    humanoid, cheetah = make("humanoid"), make("cheetah3")
    assert isinstance(unit_actions(humanoid), UnitActions) and unit_actions(cheetah) is cheetah
    wrapped = UnitActions(humanoid)
    assert wrapped.action_space.low.min() == -1.0 and wrapped.action_space.high.max() == 1.0
    np.testing.assert_allclose(wrapped.action(np.ones(17)), humanoid.action_space.high)


def test_rollout_yields_reset_state_then_steps_with_reproducible_seeds():
    env = make("cheetah2", max_episode_steps=5)
    steps = list(rollout(env, lambda obs: np.zeros(4), episodes=2, seed=3))
    assert [(s.episode, s.t) for s in steps] == [(e, t) for e in range(2) for t in range(6)]
    assert steps[0].action is None and steps[-1].truncated
    again = list(rollout(env, lambda obs: np.zeros(4), episodes=2, seed=3))
    for s, r in zip(steps, again, strict=True):
        np.testing.assert_array_equal(s.info["features"], r.info["features"])
    demo = record(env, lambda obs: np.zeros(4), episodes=2, seed=3)
    np.testing.assert_array_equal(demo.episodes[1][-1], steps[-1].info["features"])
    assert len(demo.provenance["episode_returns"]) == 2
    walker = record(make(WALKER, max_episode_steps=3), lambda obs: np.zeros(6), 1)
    assert walker.provenance["body_file"] == str(WALKER) and walker.provenance["body"] == "walker"


def test_rollout_cli_takes_registered_robots_and_body_files(capsys):
    assert main(["rollout", "--robot", "cheetah2", "--steps", "20"]) == 0
    assert main(["rollout", "--body", str(WALKER), "--steps", "20"]) == 0
    out = capsys.readouterr().out
    assert "== cheetah2:" in out and "== walker: thigh_right=" in out
    assert main(["rollout", "--robot", "dog"]) == 2
    assert "unknown robot 'dog'" in capsys.readouterr().err


def test_train_cli_builds_a_task_from_a_robot_given_by_files(tmp_path, capsys):
    name = body_task_name(WALKER, "gymnasium:walker2d_v5.xml")
    task = get_task(name)
    assert task.absorbing and task.make_env().unwrapped.robot.name == "walker"
    assert get_task(str(WALKER)).env_kwargs == task.env_kwargs
    common = ["train", "--steps", "10", "--out", str(tmp_path / "r"), "--no-progress"]
    assert main([*common, "--body", str(WALKER)]) == 2
    assert "needs --demos" in capsys.readouterr().err
    assert main([*common, "--robot", "gymnasium:walker2d_v5.xml"]) == 2
    assert "needs --body" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(WALKER.read_text().replace('root = "torso"', 'root = "pelvis"'))
    assert main([*common, "--body", str(bad), "--demos", "x.npz"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: root: expected a body" in err and "'pelvis'" in err


def test_gym_make_still_works_after_register_envs():
    register_envs()
    assert gym.make("coil/Cheetah3-v0").unwrapped.robot.name == "cheetah3"


def test_every_registry_is_one_registry_keyed_by_its_entries_names():
    for registry in (REWARDERS, OPTIMIZERS, ROBOTS, TASKS, METHODS):
        assert isinstance(registry, Registry)
        assert all(entry.name == name for name, entry in registry.items())
    assert REWARDERS.register(GAIL) is GAIL  # the same class again (a module re-imported)
    with pytest.raises(ValueError, match="two rewarders named 'gail'"):

        class Other(GAIL):
            name = "gail"

    assert REWARDERS["gail"] is GAIL
    with pytest.raises(ValueError, match="two robots named 'cheetah3'"):
        Registry("robot", [ROBOTS["cheetah3"], RobotEntry("cheetah3", "m:C", "c/C-v0", "m:E", 9)])
