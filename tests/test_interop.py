"""coil among the field's tools: Gymnasium registration that reaches spawned workers, one info
structure per episode (Minari), and ξ in the observation for Stable-Baselines3."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from coil.envs import MorphologyObservation, make

ROOT = Path(__file__).resolve().parents[1]
WALKER = ROOT / "examples" / "walker" / "walker.toml"


def _python(code: str, tmp_path: Path, timeout: float = 240) -> str:
    """Run ``code`` as a script file (spawned workers import it again as their main module)."""
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(code))
    out = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_gym_make_after_import_coil_and_with_the_module_in_the_id(tmp_path):
    out = _python(
        """
        import gymnasium as gym
        env = gym.make("coil:coil/Cheetah2-v0")  # Gymnasium imports coil: no import here
        assert env.unwrapped.robot.name == "cheetah2"
        import coil
        env = gym.make("coil/Cheetah3-v0")
        env.reset(seed=0)
        obs, *_ = env.step(env.action_space.sample())
        print(env.spec.max_episode_steps, obs.shape)
        """,
        tmp_path,
    )
    assert out.split() == ["1000", "(17,)"]


def test_async_vector_env_with_spawned_workers_steps_a_coil_env(tmp_path):
    out = _python(
        """
        import coil
        import gymnasium as gym

        if __name__ == "__main__":
            envs = gym.vector.AsyncVectorEnv(
                [lambda: gym.make("coil/Cheetah3-v0") for _ in range(2)], context="spawn"
            )
            obs, _ = envs.reset(seed=0)
            obs, reward, *_ = envs.step(envs.action_space.sample())
            envs.close()
            print(obs.shape, reward.shape)
        """,
        tmp_path,
    )
    assert out.strip() == "(2, 17) (2,)"


def test_sb3_subproc_vec_env_steps_a_coil_env_and_sees_the_body_it_sets(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = _python(
        """
        import coil
        import numpy as np

        if __name__ == "__main__":
            from stable_baselines3.common.env_util import make_vec_env
            from stable_baselines3.common.vec_env import SubprocVecEnv

            venv = make_vec_env("coil/Cheetah3-v0", n_envs=2, vec_env_cls=SubprocVecEnv)
            venv.reset()
            obs, reward, done, info = venv.step(np.stack([venv.action_space.sample()] * 2))
            print(obs.shape, reward.shape, sorted(info[0])[:2])
            venv.close()

            venv = make_vec_env(
                "coil/Cheetah3-v0", n_envs=2, vec_env_cls=SubprocVecEnv,
                wrapper_class=coil.MorphologyObservation,
            )
            xi = [0.2, 0.1, 0.1, 0.2, 0.1, 0.1]
            venv.env_method("set_morphology", xi, indices=[1])
            obs = venv.reset()
            print(obs.shape, np.round(obs[1, -6:], 3).tolist(), obs[0, -6:].tolist() != xi)
            venv.close()
        """,
        tmp_path,
    )
    lines = out.strip().splitlines()
    assert lines[0] == "(2, 17) (2,) ['TimeLimit.truncated', 'diverged']"
    assert lines[1] == "(2, 23) [0.2, 0.1, 0.1, 0.2, 0.1, 0.1] True"


ENVS = [("cheetah3", {}), ("cheetah2", {}), ("humanoid", {}), (str(WALKER), {})]


def _structure(info: dict) -> dict:
    """What a recorder fixes per key: the value's type, and an array's shape and dtype."""
    return {
        k: (type(v), getattr(v, "shape", None), getattr(v, "dtype", None)) for k, v in info.items()
    }


@pytest.mark.parametrize("robot", [name for name, _ in ENVS])
def test_reset_and_step_return_one_info_structure(robot):
    env = make(robot)
    _, start = env.reset(seed=1)
    x_start = float(env.unwrapped.data.qpos[0])
    _, _, _, _, step = env.step(env.action_space.sample())
    assert list(start) == list(step) and _structure(start) == _structure(step)
    assert {"features", "morphology", "diverged", "reward_forward", "x_position"} <= set(start)
    assert all(start[k] == 0.0 for k in start if k.startswith("reward_"))
    assert start["x_velocity"] == 0.0 and start["diverged"] is False
    np.testing.assert_array_equal(start["morphology"], env.unwrapped.morphology)
    np.testing.assert_array_equal(step["morphology"], env.unwrapped.morphology)
    assert start["x_position"] == x_start and step["x_position"] != x_start


def test_a_diverged_step_keeps_every_key_with_the_last_finite_features():
    env = make("cheetah3")
    env.reset(seed=0)
    _, _, _, _, last = env.step(env.action_space.sample())
    env.unwrapped.data.qvel[:] = np.nan
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert (reward, terminated, truncated, info["diverged"]) == (0.0, False, True, True)
    assert _structure(info) == _structure(last)
    np.testing.assert_array_equal(info["features"], last["features"])
    assert info["features"] is not last["features"] and np.isfinite(obs).all()
    assert all(info[k] == 0.0 for k in info if k.startswith("reward_"))


def test_minari_data_collector_records_coil_episodes_with_their_infos(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    pytest.importorskip("jax", reason="Minari's DataCollector needs minari[create] (jax)")
    pytest.importorskip("h5py", reason="Minari's dataset files need minari[hdf5]")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    from minari import DataCollector

    env = DataCollector(make("cheetah3", max_episode_steps=12), record_infos=True)
    lengths = []
    for episode in range(3):
        env.reset(seed=episode)
        for t in range(12):
            if episode == 2 and t == 5:  # the last episode diverges at its 6th step
                env.unwrapped.data.qvel[:] = np.nan
            *_, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                break
        lengths.append(t + 1)
    dataset = env.create_dataset(
        dataset_id="coil/cheetah3-random-v0", algorithm_name="random", eval_env="coil/Cheetah3-v0",
        description="random actions on the default 3-segment cheetah (a test)",
    )  # fmt: skip
    assert dataset.total_episodes == 3 and lengths == [12, 12, 6]
    episodes = list(dataset.iterate_episodes())
    features = env.unwrapped.feature_names
    for ep, n in zip(episodes, lengths, strict=True):
        assert ep.infos["features"].shape == (n + 1, len(features))
        assert ep.infos["morphology"].shape == (n + 1, 6)
    assert ep.infos["diverged"].tolist() == [False] * 6 + [True]
    np.testing.assert_array_equal(ep.infos["features"][-1], ep.infos["features"][-2])


def test_morphology_observation_appends_the_simulated_body():
    env = MorphologyObservation(make("cheetah3"))
    base = env.unwrapped
    low, high = base.robot.space.bounds
    assert env.observation_space.shape == (17 + 6,)
    np.testing.assert_array_equal(env.observation_space.low[17:], low)
    np.testing.assert_array_equal(env.observation_space.high[17:], high)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[17:], base.robot.space.default)
    xi = base.robot.space.default * 1.5
    base.set_morphology(xi)
    obs, *_ = env.step(env.action_space.sample())
    np.testing.assert_array_equal(obs[17:], base.robot.space.default)  # applies at reset
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs[17:], xi)
    assert obs in env.observation_space
    with pytest.raises(TypeError, match="needs a coil environment .* got PendulumEnv"):
        MorphologyObservation(gym.make("Pendulum-v1"))
