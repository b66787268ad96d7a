"""Minari export of a robot given by a body file: the exported dataset names the body file its
environment is built from, the round trip gives back the same arrays, and an export that fails
or is killed leaves nothing a later export or Minari trips on."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from coil.cli import main
from coil.demos import Demonstrations
from coil.demos.recorder import record
from coil.envs import make

ROOT = Path(__file__).resolve().parents[1]
HOPPER = str(ROOT / "examples" / "hopper" / "hopper.toml")
STEPS = 10


@pytest.fixture
def datasets(tmp_path, monkeypatch):
    """Minari's dataset folder, in the test's tmp dir."""
    pytest.importorskip("minari")
    pytest.importorskip("h5py", reason="Minari's dataset files need minari[hdf5]")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return tmp_path / "datasets"


@pytest.fixture
def body_demos(tmp_path) -> Path:
    """Two short random-action episodes of the hopper body file, saved as coil demonstrations."""
    env = make(HOPPER, max_episode_steps=STEPS)
    rng = np.random.default_rng(0)
    demos = record(env, lambda obs: rng.uniform(-1, 1, 3).astype(np.float32), 2, seed=1)
    path = tmp_path / "hopper_demos.npz"
    demos.save(path)
    return path


def test_export_and_import_of_a_body_file_robot_round_trip(datasets, body_demos, tmp_path, capsys):
    # the command, on a body-file robot
    assert main(["demos", "export", str(body_demos), "--minari", "coil/hopper-v0"]) == 0
    assert "2 episodes, 20 steps" in capsys.readouterr().out
    back_path = tmp_path / "back.npz"
    assert main(["demos", "import", "coil/hopper-v0", "-o", str(back_path)]) == 0
    original, back = Demonstrations.load(body_demos), Demonstrations.load(back_path)
    assert back.feature_names == original.feature_names and back.terminated == original.terminated
    for a, b in zip(original.episodes, back.episodes, strict=True):
        np.testing.assert_array_equal(a, b)
    for key in original.recorded:
        for a, b in zip(original.recorded[key], back.recorded[key], strict=True):
            np.testing.assert_array_equal(a, b)

    import minari

    # Minari's own reader rebuilds the environment from the body file
    env = minari.load_dataset("coil/hopper-v0").recover_environment()
    assert env.unwrapped.robot.name == "hopper"
    assert env.spec.max_episode_steps == 1000  # the body file's
    np.testing.assert_array_equal(env.unwrapped.morphology, original.provenance["morphology"])
    # and the features rebuilt from the exported states are the recorded ones
    from coil.demos.minari import import_minari

    rebuilt = import_minari("coil/hopper-v0", from_states=True)
    assert rebuilt.provenance["features_from"] == ["states"]
    for a, b in zip(original.episodes, rebuilt.episodes, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_a_failed_export_leaves_nothing_behind(datasets, body_demos, monkeypatch):
    import minari

    from coil.demos import minari as coil_minari

    written = minari.create_dataset_from_buffers

    def interrupted(*args, **kwargs):  # Ctrl-C once Minari has written every file
        written(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(minari, "create_dataset_from_buffers", interrupted)
    with pytest.raises(KeyboardInterrupt):
        coil_minari.export_minari(Demonstrations.load(body_demos), "coil/hopper-v0")
    assert list(datasets.iterdir()) == []  # the staging folder went with it
    assert minari.list_local_datasets() == {}


@pytest.mark.parametrize("when", ["writing", "written"])
def test_a_killed_export_leaves_no_dataset_and_the_name_free(datasets, body_demos, when):
    import minari

    # the exporting process dies (SIGKILL) while Minari writes the episodes, or once it has
    script = textwrap.dedent(f"""
        import os, signal
        import minari
        from coil.demos import Demonstrations
        from coil.demos.minari import export_minari

        written = minari.create_dataset_from_buffers

        def killed(*args, **kwargs):
            if {when!r} == "written":
                written(*args, **kwargs)
            else:
                from minari.dataset.minari_storage import MinariStorage

                def update(self, episodes):
                    os.kill(os.getpid(), signal.SIGKILL)

                for storage in MinariStorage.__subclasses__():
                    storage.update_episodes = update
                written(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGKILL)

        minari.create_dataset_from_buffers = killed
        export_minari(Demonstrations.load({str(body_demos)!r}), "coil/hopper-v0")
    """)
    done = subprocess.run([sys.executable, "-c", script], env=dict(os.environ), timeout=120)
    assert done.returncode == -9
    assert minari.list_local_datasets() == {}
    assert not (datasets / "coil" / "hopper-v0").exists()
    assert [p.name.startswith(".") for p in datasets.iterdir()] == [True]  # hidden: unlisted
    # the name is free: exporting again works, and the killed export's staging folder goes
    assert main(["demos", "export", str(body_demos), "--minari", "coil/hopper-v0"]) == 0
    assert list(minari.list_local_datasets()) == ["coil/hopper-v0"]
    assert [p.name for p in datasets.iterdir() if p.name.startswith(".")] == []


def test_export_of_a_body_file_that_is_gone_is_one_line(datasets, body_demos, tmp_path, capsys):
    demos = Demonstrations.load(body_demos)
    demos.provenance["body_file"] = str(tmp_path / "moved.toml")
    demos.save(tmp_path / "moved.npz")
    assert main(["demos", "export", str(tmp_path / "moved.npz"), "--minari", "coil/x-v0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "moved.toml" in err[0] and "not there" in err[0], err
    assert not datasets.exists() or not any(datasets.iterdir())
