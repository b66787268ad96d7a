"""Demonstrations that travel through Minari: coil → Minari → coil gives the same arrays, a
``DataCollector`` recording of a coil env imports with the features coil records, a foreign
dataset imports from its states, and every bad input is one line (status 2).

The round trip needs minari and h5py only (no jax: episodes are written from arrays); the
``DataCollector`` test needs jax as well (minari[create]) and skips without it.
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest
from helpers import one_line

from coil.cli import main
from coil.demos import Demonstrations
from coil.demos.recorder import record
from coil.envs import make

STEPS = 12


@pytest.fixture
def datasets(tmp_path, monkeypatch):
    """Minari's dataset folder, in the test's tmp dir."""
    pytest.importorskip("minari")
    pytest.importorskip("h5py", reason="Minari's dataset files need minari[hdf5]")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return tmp_path / "datasets"


def _actions(episodes: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, size=(STEPS, 6)).astype(np.float32) for _ in range(episodes)]


def _replaying(actions: list[np.ndarray]):
    """A policy giving episode after episode of ``actions`` (the same ones a test feeds another
    recorder), so two recorders see the same trajectories."""
    flat = iter([a for episode in actions for a in episode])
    return lambda obs: next(flat)


def _recording(path=None, episodes: int = 3) -> Demonstrations:
    env = make("cheetah3", max_episode_steps=STEPS)
    demos = record(env, _replaying(_actions(episodes)), episodes, seed=5)
    if path is not None:
        demos.save(path)
    return demos


def _assert_same(a: Demonstrations, b: Demonstrations) -> None:
    assert a.feature_names == b.feature_names and a.dt == b.dt and a.terminated == b.terminated
    assert len(a) == len(b) and sorted(a.recorded) == sorted(b.recorded)
    for x, y in zip(a.episodes, b.episodes, strict=True):
        np.testing.assert_array_equal(x, y)
    for key in a.recorded:
        for x, y in zip(a.recorded[key], b.recorded[key], strict=True):
            np.testing.assert_array_equal(x, y)


def test_round_trip_through_minari_gives_the_same_arrays(datasets, tmp_path, capsys):
    _recording(tmp_path / "rec.npz")
    original = Demonstrations.load(tmp_path / "rec.npz")
    assert sorted(original.recorded) == ["actions", "observations", "qpos", "qvel", "rewards"]
    assert main(["demos", "export", str(tmp_path / "rec.npz"), "--minari", "coil/c3-test-v0"]) == 0
    assert "3 episodes, 36 steps" in capsys.readouterr().out
    assert main(["demos", "import", "coil/c3-test-v0", "-o", str(tmp_path / "back.npz")]) == 0
    back = Demonstrations.load(tmp_path / "back.npz")
    _assert_same(original, back)
    assert back.provenance["minari_dataset"] == "coil/c3-test-v0"
    assert back.provenance["morphology"] == original.provenance["morphology"]

    # What another tool sees: Minari's own episodes hold the recording.
    import minari

    dataset = minari.load_dataset("coil/c3-test-v0")
    episode = list(dataset.iterate_episodes())[1]
    np.testing.assert_array_equal(episode.observations, original.recorded["observations"][1])
    np.testing.assert_array_equal(episode.actions, _actions(3)[1])
    np.testing.assert_array_equal(episode.rewards, original.recorded["rewards"][1])
    assert episode.truncations[-1] and not episode.terminations.any()
    env = dataset.recover_environment()
    np.testing.assert_array_equal(env.unwrapped.morphology, original.provenance["morphology"])


def test_features_rebuilt_from_the_exported_states_are_the_recorded_ones(datasets, tmp_path):
    from coil.demos.minari import export_minari, import_minari

    original = _recording()
    export_minari(original, "coil/states-v0")
    rebuilt = import_minari("coil/states-v0", from_states=True)
    assert rebuilt.provenance["features_from"] == ["states"]
    _assert_same(original, rebuilt)
    # The same states on a longer-legged body: the joint-space trajectory on that body.
    xi = np.array(original.provenance["morphology"]) * 1.5
    other = import_minari("coil/states-v0", robot="cheetah3", morphology=xi)
    assert other.provenance["features_from"] == ["states"]
    assert other.provenance["morphology"] == xi.tolist()
    height = original.feature_names.index("front/tip/pos_rel/z")
    assert other.episodes[0][0, height] < original.episodes[0][0, height] - 0.05


def test_a_data_collector_recording_of_a_coil_env_imports(datasets):
    pytest.importorskip("jax", reason="Minari's DataCollector needs minari[create] (jax)")
    from minari import DataCollector

    from coil.demos.minari import import_minari

    actions = _actions(3)
    env = DataCollector(make("cheetah3", max_episode_steps=STEPS), record_infos=True)
    for episode in range(3):
        env.reset(seed=5 + episode)
        for t in range(STEPS):
            if episode == 2 and t == 7:  # the last episode diverges at its 8th step
                env.unwrapped.data.qvel[:] = np.nan
            *_, terminated, truncated, _ = env.step(actions[episode][t])
            if terminated or truncated:
                break
    env.create_dataset(
        dataset_id="coil/collected-v0", algorithm_name="replayed actions", author="coil tests",
        author_email="-", code_permalink="-", description="a test", eval_env="coil/Cheetah3-v0",
    )  # fmt: skip
    imported = import_minari("coil/collected-v0")
    assert imported.provenance["features_from"] == ["infos"]
    assert [len(e) for e in imported.episodes] == [STEPS + 1, STEPS + 1, 8]  # diverged: cut
    # coil's own recorder, same seeds and actions: the same features and recorded arrays
    own = _recording()
    for key in ("observations", "actions", "rewards"):
        for a, b in zip(imported.recorded[key], own.recorded[key], strict=True):
            np.testing.assert_array_equal(a, b[: len(a)])
    for a, b in zip(imported.episodes, own.episodes, strict=True):
        np.testing.assert_array_equal(a, b[: len(a)])
    # rebuilt from its observations (qpos[1:], qvel) and infos['x_position']: the same
    rebuilt = import_minari("coil/collected-v0", from_states=True)
    assert rebuilt.provenance["features_from"] == ["states"]
    for a, b in zip(rebuilt.episodes, imported.episodes, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(rebuilt.recorded["qpos"][0], own.recorded["qpos"][0])


def _foreign(minari, dataset_id: str, demos: Demonstrations, infos: bool) -> None:
    """A dataset as a tool that knows nothing of coil writes one: HalfCheetah observations,
    actions, rewards, and (``infos``) Gymnasium's ``x_position``."""
    buffers = []
    for i, (obs, act, rew, qpos) in enumerate(
        zip(
            *(demos.recorded[k] for k in ("observations", "actions", "rewards", "qpos")),
            strict=True,
        )
    ):
        buffers.append(
            minari.data_collector.EpisodeBuffer(
                id=i,
                observations=obs,
                actions=act,
                rewards=list(rew),
                terminations=[False] * len(rew),
                truncations=[False] * (len(rew) - 1) + [True],
                infos={"x_position": qpos[:, 0]} if infos else None,
            )  # fmt: skip
        )
    box = gym.spaces.Box(-np.inf, np.inf, shape=(17,), dtype=np.float64)
    act = gym.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float64)
    with pytest.warns(UserWarning):  # no author, e-mail, ... : Minari warns
        minari.create_dataset_from_buffers(
            dataset_id, buffers, observation_space=box, action_space=act, description="a test"
        )


def test_a_foreign_dataset_imports_from_its_observations_onto_a_named_robot(
    datasets, tmp_path, capsys
):
    import minari

    original = _recording()
    _foreign(minari, "other/halfcheetah-v0", original, infos=True)
    one_line(
        capsys,
        ["demos", "import", "other/halfcheetah-v0", "-o", str(tmp_path / "x.npz")],
        "was recorded on no environment, not a coil environment",
        "--robot",
    )
    out = tmp_path / "imported.npz"
    argv = ["demos", "import", "other/halfcheetah-v0", "--robot", "cheetah3", "-o", str(out)]
    assert main(argv) == 0
    assert "features from states" in capsys.readouterr().out
    imported = Demonstrations.load(out)
    for a, b in zip(imported.episodes, original.episodes, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(imported.recorded["qvel"], original.recorded["qvel"], strict=True):
        np.testing.assert_array_equal(a, b)

    _foreign(minari, "other/no-root-v0", original, infos=False)
    argv = ["demos", "import", "other/no-root-v0", "--robot", "cheetah3", "-o", str(out)]
    one_line(
        capsys,
        argv,
        "rebuilding cheetah3's features needs its state",
        "infos 'qpos' (9 values) and 'qvel' (9)",
        "qpos[1:] and qvel (17 values) with infos 'x_position'",
        "it has observations of shape (13, 17) and infos []",
    )


def test_bad_inputs_are_one_line(datasets, tmp_path, capsys):
    features_only = Demonstrations([np.zeros((4, 2))] * 2, ("a/b/pos_rel/x", "a/b/pos_rel/z"), 0.05)
    features_only.save(tmp_path / "mocap.npz")
    one_line(
        capsys,
        ["demos", "export", str(tmp_path / "mocap.npz"), "--minari", "coil/x-v0"],
        "mocap.npz holds no observations, actions, rewards",
        "coil expert record",
    )
    _recording(tmp_path / "rec.npz", episodes=1)
    assert main(["demos", "export", str(tmp_path / "rec.npz"), "--minari", "coil/x-v0"]) == 0
    one_line(
        capsys,
        ["demos", "export", str(tmp_path / "rec.npz"), "--minari", "coil/x-v0"],
        "the Minari dataset 'coil/x-v0' exists already",
    )
    one_line(
        capsys,
        ["demos", "import", "coil/nothing-v0", "-o", str(tmp_path / "o.npz")],
        "no Minari dataset 'coil/nothing-v0' under",
        str(datasets),
        "local datasets: coil/x-v0",
    )
    one_line(
        capsys,
        ["demos", "import", "coil/x-v0", "--morphology", "bthigh=0.2", "-o", str(tmp_path / "o")],
        "--morphology needs --robot",
    )
    one_line(
        capsys,
        ["demos", "import", "coil/x-v0", "-o", str(tmp_path / "missing" / "o.npz")],
        "expected a .npz path in an existing directory",
    )


def test_without_minari_the_commands_name_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)  # as if not installed
    _recording(tmp_path / "rec.npz", episodes=1)
    for argv in (
        ["demos", "export", str(tmp_path / "rec.npz"), "--minari", "coil/x-v0"],
        ["demos", "import", "coil/x-v0", "-o", str(tmp_path / "o.npz")],
    ):
        one_line(
            capsys, argv, "needs the package 'minari'", 'pip install "coil-coimitation[minari]"'
        )


def test_a_heading_frame_recording_comes_back_in_its_frame(datasets):
    from coil.demos.minari import export_minari, import_minari

    env = make("cheetah3", max_episode_steps=STEPS, feature_frame="heading")
    original = record(env, _replaying(_actions(1)), 1, seed=5)
    assert original.feature_names[0].endswith("/hx")
    dataset = export_minari(original, "coil/heading-v0")
    assert dataset.recover_environment().unwrapped.feature_frame == "heading"
    _assert_same(original, import_minari("coil/heading-v0", from_states=True))
    world = import_minari("coil/heading-v0", frame="world")  # rebuilt from states, in world
    assert world.feature_names == make("cheetah3").unwrapped.feature_names
    assert world.provenance["features_from"] == ["states"]
    on_world = record(make("cheetah3", max_episode_steps=STEPS), _replaying(_actions(1)), 1, 5)
    np.testing.assert_array_equal(world.episodes[0], on_world.episodes[0])
