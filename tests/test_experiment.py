"""Algorithm 1 end to end at toy budgets: every method, run files, resume, divergence, config."""

import csv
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

import coil  # noqa: F401
from coil.demos.recorder import record
from coil.experiment.coimitation import CoImitation
from coil.experiment.config import RunConfig, apply_overrides, parse_set_arguments
from coil.experiment.tasks import METHODS

EPISODE = 40
RUN_FILES = [
    "config.json",
    "summary.json",
    "episodes.csv",
    "morphologies.csv",
    "evaluations.csv",
    "losses.csv",
    "policy.pt",
    "final_morphology.json",
]


def tiny_config(method: str, steps: int = 6 * EPISODE) -> RunConfig:
    config = RunConfig(task="cheetah-2to3", method=method, seed=3)
    overrides = {
        "schedule.total_steps": steps,
        "schedule.max_episode_steps": EPISODE,
        "schedule.random_action_steps": EPISODE,
        "schedule.rewarder_warmup_steps": 2 * EPISODE,
        "schedule.morphology_warmup_steps": 3 * EPISODE,
        "schedule.episodes_per_morphology": 1,
        "schedule.eval_every_episodes": 3,
        "schedule.eval_episodes": 1,
        "schedule.checkpoint_every_episodes": 1,
        "sac.batch_size": 32,
        "sac.hidden_sizes": "16,16",
        "rewarder.batch_size": 32,
        "prior.pretrain_steps": 80,
        "prior.vae_epochs": 2,
        "prior.inverse_epochs": 1,
        "rewarder.extra.hidden": "[16, 16]",
    }
    if METHODS[method].optimizer == "bo":
        overrides["optimizer"] = '{"num_restarts": 2, "raw_samples": 16, "maxiter": 20}'
    if METHODS[method].optimizer == "qfunction":
        overrides["optimizer"] = '{"n_particles": 8, "n_iters": 4, "epsilon_steps": 100}'
    if METHODS[method].rewarder == "pwil":
        overrides.pop("rewarder.extra.hidden")
        overrides["rewarder.extra.episode_length"] = EPISODE
    return apply_overrides(config, overrides)


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory) -> Path:
    """Demonstrations of a 2-segment cheetah driven by a fixed open-loop gait."""
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=EPISODE)
    phase = {"t": 0}

    def gait(obs):
        phase["t"] += 1
        return np.sin(0.3 * phase["t"] + np.arange(4))

    demo = record(env, gait, episodes=3, seed=0)
    path = tmp_path_factory.mktemp("demos") / "cheetah2_gait.npz"
    demo.save(path)
    return path


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_completes_with_finite_metrics(method, demo_file, tmp_path):
    from coil.demos.format import Demonstrations

    run = CoImitation(
        tiny_config(method), tmp_path / method, Demonstrations.load(demo_file), progress=False
    )
    summary = run.run()
    for name in RUN_FILES:
        assert (tmp_path / method / name).exists(), name
    assert (tmp_path / method / "tensorboard").is_dir()
    episodes = _rows(tmp_path / method / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == list(range(1, 7))
    assert all(np.isfinite(float(r["distance"])) for r in episodes)
    assert np.isfinite(summary["final_distance"]) and summary["steps"] == 6 * EPISODE
    xis = np.array([[float(r[k]) for k in r if k.startswith("xi_")] for r in episodes])
    space = run.space
    assert np.all(xis >= space.bounds[0] - 1e-12) and np.all(xis <= space.bounds[1] + 1e-12)
    if METHODS[method].adapts_morphology:
        assert len({tuple(x) for x in xis}) > 1, "the morphology never changed"
    else:
        np.testing.assert_allclose(xis, np.tile(space.default, (len(xis), 1)))
    losses = _rows(tmp_path / method / "losses.csv")
    assert losses and all(np.isfinite(float(r["sac_critic_loss"])) for r in losses)


COMPARED = ["episode", "steps", "morphology", "distance", "env_return", "length"]


def _train_cmd(demo_file: Path, config_file: Path, out: Path, resume: bool = False):
    cmd = [sys.executable, "-m", "coil.cli", "train", "--no-progress"]
    if resume:
        return [*cmd, "--resume", str(out), "--demos", str(demo_file)]
    return [
        *cmd,
        "--config",
        str(config_file),
        "--task",
        "cheetah-2to3",
        "--method",
        "coil",
        "--seed",
        "3",
        "--demos",
        str(demo_file),
        "--out",
        str(out),
    ]


@pytest.mark.slow
def test_sigkill_and_resume_reproduce_the_uninterrupted_run(demo_file, tmp_path):
    config = tiny_config("coil", steps=8 * EPISODE)
    config_file = tmp_path / "tiny.json"
    config.save(config_file)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

    full = tmp_path / "full"
    subprocess.run(
        _train_cmd(demo_file, config_file, full), check=True, env=env, capture_output=True
    )

    cut = tmp_path / "cut"
    proc = subprocess.Popen(
        _train_cmd(demo_file, config_file, cut),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 300
    while time.time() < deadline:  # kill once a mid-run checkpoint exists
        state = cut / "checkpoint" / "state.json"
        if state.exists():
            try:
                episodes = json.loads(state.read_text())["loop"]["episodes"]
            except (json.JSONDecodeError, KeyError):
                episodes = 0
            if episodes >= 4:
                break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (cut / "summary.json").exists(), "the run finished before it was killed"
    subprocess.run(
        _train_cmd(demo_file, config_file, cut, resume=True),
        check=True,
        env=env,
        capture_output=True,
    )

    a, b = _rows(full / "episodes.csv"), _rows(cut / "episodes.csv")
    assert [int(r["episode"]) for r in b] == list(range(1, 9)), "lost or duplicated episodes"
    assert [{k: r[k] for k in COMPARED} for r in a] == [{k: r[k] for k in COMPARED} for r in b]
    ma, mb = _rows(full / "morphologies.csv"), _rows(cut / "morphologies.csv")
    assert ma == mb


def test_diverging_simulation_ends_the_episode_not_the_run(demo_file, tmp_path):
    from coil.demos.format import Demonstrations

    config = tiny_config("sail", steps=4 * EPISODE)
    run = CoImitation(config, tmp_path / "nan", Demonstrations.load(demo_file), progress=False)
    base = run.env.unwrapped
    original_step = base.step
    calls = {"n": 0}

    def poisoned_step(action):
        calls["n"] += 1
        if calls["n"] == EPISODE + 10:  # in the second episode
            base.data.qvel[:] = np.nan
        return original_step(action)

    base.step = poisoned_step
    summary = run.run()
    assert summary["diverged_episodes"] == 1
    episodes = _rows(tmp_path / "nan" / "episodes.csv")
    assert [int(r["diverged"]) for r in episodes][:2] == [0, 1]
    assert np.isnan(float(episodes[1]["distance"]))
    assert int(episodes[1]["length"]) == 9
    assert summary["steps"] >= 4 * EPISODE - 31


def test_configuration_errors_name_the_valid_choices():
    with pytest.raises(
        ValueError, match="unknown configuration key 'sac.batchsize'.*sac.batch_size"
    ):
        apply_overrides(RunConfig(), {"sac.batchsize": "3"})
    with pytest.raises(ValueError, match="schedule.total_steps: expected int"):
        apply_overrides(RunConfig(), {"schedule.total_steps": "many"})
    with pytest.raises(ValueError, match="expected true or false"):
        apply_overrides(RunConfig(), {"rewarder.use_transitions": "maybe"})
    with pytest.raises(ValueError, match="key=value"):
        parse_set_arguments(["sac.batch_size"])
    config = apply_overrides(
        RunConfig(),
        {
            "sac.hidden_sizes": "64,64",
            "schedule.total_steps": "1e5",
            "rewarder.use_transitions": "true",
        },
    )
    assert config.sac.hidden_sizes == (64, 64) and config.schedule.total_steps == 100_000
    assert config.rewarder.use_transitions is True
    assert RunConfig.from_dict(config.to_dict()).to_dict() == config.to_dict()


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["train", "--task", "cheetah-9to1"], "valid tasks: cheetah-2to3"),
        (["train", "--method", "magic"], "valid methods: coil"),
        (["train", "--set", "nope=1"], "unknown configuration key 'nope'"),
    ],
)
def test_cli_errors(argv, fragment, capsys):
    from coil.cli import main

    assert main(argv) == 2
    assert fragment in capsys.readouterr().err


def test_humanoid_task_without_mocap_names_the_variable(monkeypatch, tmp_path):
    monkeypatch.delenv("COIL_CMU_DIR", raising=False)
    with pytest.raises(FileNotFoundError, match="COIL_CMU_DIR"):
        CoImitation(RunConfig(task="humanoid-walk", method="sail"), tmp_path, progress=False)


def test_evaluate_command_reports_mean_and_spread(demo_file, tmp_path, capsys):
    from coil.cli import main
    from coil.demos.format import Demonstrations

    run = CoImitation(
        tiny_config("sail", steps=2 * EPISODE),
        tmp_path / "ev",
        Demonstrations.load(demo_file),
        progress=False,
    )
    run.run()
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "ev"), "--episodes", "2"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert np.isfinite(report["distance_mean"]) and report["distance_std"] >= 0
    assert report["xi"] == pytest.approx(list(run.space.defaults))
