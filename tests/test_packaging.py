"""The wheel is what a user installs: it carries the data the tasks need, its metadata names the
distribution and its licence, and coil runs from it alone (not from this checkout)."""

from __future__ import annotations

import email
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

import coil

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("coil/data/demos", "coil/data/experts", "coil/data/reproduce")


def _run(argv: list[str], cwd: Path, timeout: float = 600) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{argv[:3]}: {out.stdout[-1500:]}\n{out.stderr[-3000:]}"
    return out.stdout


def _build_wheel(tmp_path: Path) -> Path:
    """Build from a copy of the sources, so the build leaves nothing in the checkout."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "coil", src / "coil", ignore=ignore)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          str(src), "-w", str(wheels)], cwd=tmp_path)  # fmt: skip
    (wheel,) = wheels.glob("*.whl")
    return wheel


@pytest.mark.slow
def test_the_wheel_ships_the_data_and_runs_coil_on_its_own(tmp_path, gait_demos):
    wheel = _build_wheel(tmp_path)
    assert wheel.name == f"coil_coimitation-{coil.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = email.message_from_bytes(z.read(metadata))
    shipped = {
        str(p.relative_to(ROOT)) for d in SHIPPED for p in (ROOT / d).iterdir() if p.is_file()
    }
    assert {p for p in shipped if p.endswith(".npz")} and shipped <= names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert (meta["Name"], meta["License-Expression"]) == ("coil-coimitation", "MIT")
    assert "Programming Language :: Python :: 3.11" in meta.get_all("Classifier")

    # a fresh venv holding only the wheel; the dependencies come from this venv's site-packages
    # through a plain path line, which does not run that site's .pth files (its editable coil)
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
          str(wheel)], cwd=tmp_path)  # fmt: skip
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=tmp_path).strip())  # fmt: skip
    (site / "main_venv_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")

    work = tmp_path / "work"
    work.mkdir()
    where = _run([str(python), "-c", "import coil; print(coil.__file__)"], cwd=work).strip()
    assert Path(where).is_relative_to(venv), where
    assert _run([str(venv / "bin" / "coil"), "--version"], cwd=work).strip() == (
        f"coil {coil.__version__}"
    )
    tiny = {
        "schedule.max_episode_steps": 40, "schedule.random_action_steps": 40,
        "schedule.rewarder_warmup_steps": 80, "schedule.morphology_warmup_steps": 120,
        "schedule.episodes_per_morphology": 1, "schedule.eval_every_episodes": 3,
        "schedule.eval_episodes": 1, "schedule.checkpoint_every_episodes": 1,
        "sac.batch_size": 32, "sac.hidden_sizes": "16,16", "rewarder.batch_size": 32,
        "sail.hidden": "[16, 16]", "prior.pretrain_steps": 80, "prior.vae_epochs": 2,
        "prior.inverse_epochs": 1, "bo.num_restarts": 2, "bo.raw_samples": 16, "bo.maxiter": 20,
    }  # fmt: skip
    sets = [arg for key, value in tiny.items() for arg in ("--set", f"{key}={value}")]
    out = _run([str(venv / "bin" / "coil"), "train", "--task", "cheetah-2to3", "--method", "coil",
                "--steps", "200", "--demos", str(gait_demos), "--out", "run", "--no-progress",
                *sets], cwd=work)  # fmt: skip
    assert "results: run/summary.json" in out
    assert (work / "run" / "summary.json").is_file()
