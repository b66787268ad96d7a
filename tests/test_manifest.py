"""A run's manifest: every file coil trusts is recorded with its sha256 and still verifies after a
resume, including one after a SIGKILL in the middle of training."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from coil.cli import main
from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import register_envs
from coil.errors import RunDirectoryError
from coil.io import sha256_file
from coil.runs.manifest import (
    CHECKPOINT_FORMAT,
    Manifest,
    portable_path,
    record_run_start,
    resolve_recorded_path,
    run_demonstrations,
)
from coil.tasks import SHIPPED_DEMOS

register_envs()  # the coil/... ids used by gym.make below

EPISODE = 40
TINY = {
    "task": "cheetah-2to3",
    "method": "coil-rs",
    "seed": 5,
    "replay_capacity": 2000,
    "schedule": {
        "total_steps": 2 * EPISODE,
        "max_episode_steps": EPISODE,
        "random_action_steps": EPISODE,
        "rewarder_warmup_steps": EPISODE,
        "morphology_warmup_steps": 2 * EPISODE,
        "episodes_per_morphology": 1,
        "eval_every_episodes": 3,
        "eval_episodes": 1,
        "checkpoint_every_episodes": 1,
    },
    "sac": {"batch_size": 32, "hidden_sizes": [16, 16]},
    "rewarder": {"batch_size": 32, "extra": {"hidden": [16, 16]}},
    "prior": {"pretrain_steps": 80, "vae_epochs": 2, "inverse_epochs": 1},
}
CHECKPOINT_FILES = {"agent.pt", "rewarder.pt", "replay.npz", "state.json"}


@pytest.fixture
def setup(tmp_path) -> Path:
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=EPISODE)
    t = {"t": 0}

    def gait(obs):
        t["t"] += 1
        return np.sin(0.3 * t["t"] + np.arange(4))

    record(env, gait, episodes=3, seed=0).save(tmp_path / "demos.npz")
    (tmp_path / "tiny.json").write_text(json.dumps(TINY))
    return tmp_path


def _train_argv(root: Path, steps: int) -> list[str]:
    return [
        "train",
        "--config",
        str(root / "tiny.json"),
        "--demos",
        str(root / "demos.npz"),
        "--out",
        str(root / "run"),
        "--steps",
        str(steps),
        "--no-progress",
    ]


def assert_manifest_verifies(run: Path, demos: Path) -> None:
    manifest = Manifest.read(run)
    verified = set(manifest.verify_all())
    assert {"config.json", "policy.pt", "summary.json", "final_morphology.json"} <= verified
    record = manifest.data["demonstrations"]
    assert record["path"] == os.path.relpath(demos, run)  # relative: the two move together
    assert resolve_recorded_path(run, record["path"]).resolve() == demos.resolve()
    assert record["sha256"] == sha256_file(demos)
    checkpoint = Manifest.read(run / "checkpoint", CHECKPOINT_FORMAT)
    assert set(checkpoint.verify_all()) == CHECKPOINT_FILES


def test_manifest_verifies_after_a_resume_to_a_longer_budget(setup, capsys):
    assert main(_train_argv(setup, 2 * EPISODE)) == 0
    first = Manifest.read(setup / "run").files["policy.pt"]["sha256"]
    capsys.readouterr()
    argv = ["train", "--resume", str(setup / "run"), "--steps", str(3 * EPISODE), "--no-progress"]
    assert main(argv) == 0
    assert f"applying --steps {3 * EPISODE} (was {2 * EPISODE})" in capsys.readouterr().out
    assert_manifest_verifies(setup / "run", setup / "demos.npz")
    assert Manifest.read(setup / "run").files["policy.pt"]["sha256"] != first
    summary = json.loads((setup / "run" / "summary.json").read_text())
    assert summary["steps"] == 3 * EPISODE and summary["episodes"] == 3


@pytest.mark.slow
def test_manifest_verifies_after_sigkill_and_resume(setup):
    steps = 6 * EPISODE
    cmd = [sys.executable, "-m", "coil.cli", *_train_argv(setup, steps)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    episodes = setup / "run" / "episodes.csv"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if episodes.exists() and len(episodes.read_text().splitlines()) >= 3:
                break  # two episodes done and checkpointed: kill it inside the third
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert not (setup / "run" / "summary.json").exists()
    resumed = subprocess.run(
        [
            sys.executable,
            "-m",
            "coil.cli",
            "train",
            "--resume",
            str(setup / "run"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert_manifest_verifies(setup / "run", setup / "demos.npz")
    summary = json.loads((setup / "run" / "summary.json").read_text())
    assert summary["steps"] == steps


# ------------------------------------------------------------- where the demonstrations are
def _started_run(run: Path, demos_path: Path) -> Demonstrations:
    """A run directory whose manifest records ``demos_path`` as a fresh run would."""
    demos = Demonstrations.load(demos_path)
    run.mkdir(parents=True)
    record_run_start(run, demos, b"{}")
    return demos


def test_a_shipped_file_is_recorded_relative_to_the_package(tmp_path):
    shipped = SHIPPED_DEMOS / "cheetah2_expert.npz"
    assert portable_path(shipped, tmp_path) == "package:demos/cheetah2_expert.npz"
    demos = _started_run(tmp_path / "run", shipped)
    record = Manifest.read(tmp_path / "run").data["demonstrations"]
    assert record["path"] == "package:demos/cheetah2_expert.npz"
    loaded = run_demonstrations(tmp_path / "run")
    assert loaded.content_hash() == demos.content_hash()
    assert Path(loaded.source["path"]) == shipped


def test_a_run_moved_with_its_demonstrations_still_finds_them(tmp_path):
    """Another file is recorded relative to the run: a folder moved (or committed and cloned)
    whole keeps working, where an absolute path would point at the old place."""
    (tmp_path / "a").mkdir()
    record(gym.make("coil/Cheetah2-v0", max_episode_steps=5), lambda o: np.zeros(4), 1).save(
        tmp_path / "a" / "demos.npz"
    )
    demos = _started_run(tmp_path / "a" / "runs" / "r", tmp_path / "a" / "demos.npz")
    assert Manifest.read(tmp_path / "a" / "runs" / "r").data["demonstrations"]["path"] == (
        "../../demos.npz"
    )
    (tmp_path / "a").rename(tmp_path / "b")
    loaded = run_demonstrations(tmp_path / "b" / "runs" / "r")
    assert loaded.content_hash() == demos.content_hash()
    assert Path(loaded.source["path"]) == (tmp_path / "b" / "demos.npz").resolve()


def test_a_run_copied_without_its_demonstrations_finds_them_where_they_were(tmp_path):
    """The relative path breaks when the run alone is copied elsewhere (a results folder, a
    test's copy); the absolute path recorded beside it still finds the file, with no note."""
    (tmp_path / "a").mkdir()
    record(gym.make("coil/Cheetah2-v0", max_episode_steps=5), lambda o: np.zeros(4), 1).save(
        tmp_path / "a" / "demos.npz"
    )
    demos = _started_run(tmp_path / "a" / "runs" / "r", tmp_path / "a" / "demos.npz")
    kept = Manifest.read(tmp_path / "a" / "runs" / "r").data["demonstrations"]
    assert kept["absolute_path"] == str((tmp_path / "a" / "demos.npz").absolute())
    (tmp_path / "a" / "runs" / "r").rename(tmp_path / "r")
    loaded = run_demonstrations(tmp_path / "r")
    assert loaded.content_hash() == demos.content_hash()
    assert Path(loaded.source["path"]) == tmp_path / "a" / "demos.npz"


def _with_recorded_path(run: Path, path: str) -> None:
    manifest = Manifest.read(run)
    manifest.data["demonstrations"]["path"] = path  # as an older coil wrote it
    manifest.write()


def test_an_old_absolute_path_falls_back_to_the_shipped_file_with_a_note(tmp_path, capsys):
    """Older manifests hold the absolute path of the machine that made the run; where that is
    gone, the shipped file with the same content is used, and a line says so."""
    demos = _started_run(tmp_path / "run", SHIPPED_DEMOS / "cmu_jog.npz")
    _with_recorded_path(tmp_path / "run", "/elsewhere/coil/data/demos/cmu_jog.npz")
    capsys.readouterr()
    loaded = run_demonstrations(tmp_path / "run")
    assert loaded.content_hash() == demos.content_hash()
    note = capsys.readouterr().err.strip()
    assert len(note.splitlines()) == 1
    assert "/elsewhere/coil/data/demos/cmu_jog.npz, which is not there" in note
    assert f"shipped {SHIPPED_DEMOS / 'cmu_jog.npz'}" in note
    # a renamed file: found by its content among the shipped ones
    _with_recorded_path(tmp_path / "run", "/elsewhere/jog-copy.npz")
    assert run_demonstrations(tmp_path / "run").content_hash() == demos.content_hash()


def test_a_missing_file_that_is_not_shipped_names_demos(tmp_path):
    (tmp_path / "d").mkdir()
    record(gym.make("coil/Cheetah2-v0", max_episode_steps=5), lambda o: np.ones(4), 1).save(
        tmp_path / "d" / "cmu_jog.npz"  # a shipped file's name, another content
    )
    _started_run(tmp_path / "run", tmp_path / "d" / "cmu_jog.npz")
    (tmp_path / "d" / "cmu_jog.npz").unlink()
    with pytest.raises(RunDirectoryError, match=r"cmu_jog.npz, which no longer exists.*--demos"):
        run_demonstrations(tmp_path / "run")
