"""Shared helpers for tests that need tiny finished runs (plots, videos, sweeps), and for the
tests that install coil into a fresh venv (the wheel, the dependency floors).

``tiny_config`` and ``EPISODE`` come from ``test_experiment`` so every test's "tiny run" means
the same schedule.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from test_experiment import EPISODE, tiny_config

from coil.cli import main
from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import register_envs
from coil.train.loop import CoImitation

register_envs()  # the coil/... ids used by gym.make below

__all__ = [
    "EPISODE",
    "ROOT",
    "TINY_TRAIN_SETS",
    "build_wheel",
    "fresh_venv",
    "record_gait_demos",
    "run_clean",
    "tiny_config",
    "tiny_run",
]

ROOT = Path(__file__).resolve().parents[1]

#: ``coil train --set`` arguments for a run of a couple of hundred steps that still passes every
#: stage (warm-ups, BO, evaluation, checkpoints): the wheel and the dependency-floor tests.
TINY_TRAIN = {
    "schedule.max_episode_steps": 40, "schedule.random_action_steps": 40,
    "schedule.rewarder_warmup_steps": 80, "schedule.morphology_warmup_steps": 120,
    "schedule.episodes_per_morphology": 1, "schedule.eval_every_episodes": 3,
    "schedule.eval_episodes": 1, "schedule.checkpoint_every_episodes": 1,
    "sac.batch_size": 32, "sac.hidden_sizes": "16,16", "rewarder.batch_size": 32,
    "sail.hidden": "[16, 16]", "prior.pretrain_steps": 80, "prior.vae_epochs": 2,
    "prior.inverse_epochs": 1, "bo.num_restarts": 2, "bo.raw_samples": 16, "bo.maxiter": 20,
}  # fmt: skip
TINY_TRAIN_SETS = [arg for key, value in TINY_TRAIN.items() for arg in ("--set", f"{key}={value}")]


def record_gait_demos(path: Path) -> Path:
    """Demonstrations of a 2-segment cheetah driven by a fixed open-loop gait (3 short
    episodes), the same as ``test_experiment``'s ``demo_file`` fixture."""
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=EPISODE)
    phase = {"t": 0}

    def gait(obs):
        phase["t"] += 1
        return np.sin(0.3 * phase["t"] + np.arange(4))

    record(env, gait, episodes=3, seed=0).save(path)
    return path


def tiny_run(run_dir: Path, method: str, seed: int, demos: Path, steps: int | None = None) -> dict:
    """A finished tiny run of ``method`` in ``run_dir``; returns its summary."""
    config = tiny_config(method) if steps is None else tiny_config(method, steps)
    config = config.replace(seed=seed)
    return CoImitation(config, run_dir, Demonstrations.load(demos), progress=False).run()


def run_clean(argv: list[str], cwd: Path, timeout: float = 600) -> str:
    """Run ``argv`` outside this venv (no PYTHONPATH, no VIRTUAL_ENV), so a fresh venv sees only
    what was installed into it; fails with the output's tail, returns stdout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{argv[:3]}: {out.stdout[-4000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def build_wheel(tmp_path: Path) -> Path:
    """Build coil's wheel from a copy of the sources, so the build leaves nothing in the
    checkout."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "coil", src / "coil", ignore=ignore)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    wheels = tmp_path / "wheels"
    run_clean([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
               str(src), "-w", str(wheels)], cwd=tmp_path)  # fmt: skip
    (wheel,) = wheels.glob("*.whl")
    return wheel


def fresh_venv(venv: Path) -> Path:
    """An empty venv (no pip: this venv's pip installs into it with ``--python``); returns its
    python."""
    run_clean([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=venv.parent)
    return venv / "bin" / "python"


def one_line(capsys, argv: list[str], *fragments: str) -> str:
    """``coil argv`` in this process: status 2, exactly one stderr line (no blank ones either)
    holding ``fragments``, of a readable length."""
    capsys.readouterr()
    status = main(argv)
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    assert status == 2 and len(lines) == 1, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert len(lines[0]) <= 1100, len(lines[0])
    return lines[0]
