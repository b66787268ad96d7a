"""The demonstration format: round trip, provenance, and clear errors on bad files."""

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import coil
from coil.demos import DemonstrationFormatError, Demonstrations
from coil.demos.recorder import record
from coil.envs import register_envs

register_envs()  # the coil/... ids used by gym.make below

NAMES = ("leg/knee/pos_rel/x", "leg/knee/pos_rel/z", "leg/knee/vel_rel/x")


def _demo(n=3, t=10):
    rng = np.random.default_rng(0)
    return Demonstrations(
        [rng.normal(size=(t + i, 3)) for i in range(n)], NAMES, 0.05, {"source": "test", "seed": 0}
    )


def test_round_trip(tmp_path):
    demo = _demo()
    path = tmp_path / "d.npz"
    demo.save(path)
    back = Demonstrations.load(path)
    assert back.feature_names == NAMES and back.dt == 0.05
    assert back.provenance == {"source": "test", "seed": 0}
    for a, b in zip(demo.episodes, back.episodes, strict=True):
        np.testing.assert_array_equal(a, b)
    assert back.content_hash() == demo.content_hash()
    # No pickle anywhere: the archive loads with allow_pickle=False.
    with np.load(path, allow_pickle=False) as archive:
        assert json.loads(str(archive["metadata"][()]))["format_version"] == 1


def test_positions_and_select():
    demo = _demo()
    assert demo.positions().feature_names == NAMES[:2]
    assert demo.select([NAMES[2]]).episodes[0].shape == (10, 1)
    obs, nxt = demo.transitions()
    assert obs.shape == nxt.shape == (9 + 10 + 11, 3)


def test_invalid_objects():
    with pytest.raises(
        DemonstrationFormatError,
        match="episode_001 has a non-finite value at frame 2, feature 'leg/knee/pos_rel/z'",
    ):
        eps = _demo().episodes
        eps[1][2, 1] = np.nan
        Demonstrations(eps, NAMES, 0.05)
    with pytest.raises(DemonstrationFormatError, match="shape \\(10, 2\\), expected \\(T, 3\\)"):
        Demonstrations([np.zeros((10, 2))], NAMES, 0.05)


def _rewrite(path, out, drop=None, meta_edit=None):
    with np.load(path, allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files if k != drop}
    if meta_edit:
        meta = json.loads(str(arrays["metadata"][()]))
        meta_edit(meta)
        arrays["metadata"] = np.array(json.dumps(meta))
    np.savez(out, **arrays)


def test_bad_files_name_file_and_field(tmp_path):
    good = tmp_path / "good.npz"
    _demo().save(good)
    bad = tmp_path / "bad.npz"

    _rewrite(good, bad, meta_edit=lambda m: m.update(format_version=99))
    with pytest.raises(DemonstrationFormatError, match="bad.npz: metadata.format_version is 99"):
        Demonstrations.load(bad)

    _rewrite(good, bad, drop="episode_002")
    with pytest.raises(DemonstrationFormatError, match="field 'episode_002' is missing"):
        Demonstrations.load(bad)

    _rewrite(good, bad, meta_edit=lambda m: m["episode_lengths"].__setitem__(0, 50))
    with pytest.raises(
        DemonstrationFormatError, match="'episode_000' has 10 frames, metadata says 50"
    ):
        Demonstrations.load(bad)

    _rewrite(good, bad, meta_edit=lambda m: m["feature_names"].pop())
    with pytest.raises(DemonstrationFormatError, match="bad.npz: .*expected \\(T, 2\\)"):
        Demonstrations.load(bad)

    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(DemonstrationFormatError, match="truncated.npz: not a readable"):
        Demonstrations.load(truncated)


def test_pickled_arrays_are_refused(tmp_path):
    path = tmp_path / "pickled.npz"
    with zipfile.ZipFile(path, "w"):
        pass
    np.savez(path, metadata=np.array([{"evil": 1}], dtype=object))
    # Refused by np.load(allow_pickle=False), the file and field named: not by some later check
    # that happens to reject the unpickled object.
    with pytest.raises(
        DemonstrationFormatError,
        match=r"pickled\.npz: field 'metadata' is unreadable .*allow_pickle=False",
    ):
        Demonstrations.load(path)


def test_recorder_provenance_and_shapes():
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=25)
    demo = record(env, lambda obs: np.zeros(4), episodes=2, seed=5)
    assert len(demo) == 2 and demo.episodes[0].shape == (26, len(env.unwrapped.feature_names))
    assert demo.dt == pytest.approx(0.05)
    p = demo.provenance
    assert p["body"] == "cheetah2" and p["seed"] == 5 and p["tool_version"] == coil.__version__
    assert p["morphology"] == pytest.approx(list(env.unwrapped.robot.space.defaults))
    again = record(env, lambda obs: np.zeros(4), episodes=2, seed=5)
    assert again.content_hash() == demo.content_hash()
