"""The Python API as the documentation shows it (the getting-started page's examples run as
written), the public names, the versions a run records, the demo preset outside the CLI, and
YAML settings files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import coil
from coil.config import RunConfig, read_config_file
from coil.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


GUIDE = "docs/getting-started.md"


def readme_block(marker: str, page: str = GUIDE) -> str:
    """The fenced Python block right after ``<!-- marker -->`` in ``page``."""
    text = (ROOT / page).read_text()
    found = re.search(rf"<!-- {marker} -->\n```python\n(.*?)```\n", text, re.DOTALL)
    assert found, f"{page} has no python block after <!-- {marker} -->"
    return found.group(1)


def test_readme_python_example_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_block("python-api-example"), GUIDE, "exec"), {})
    out = capsys.readouterr()
    assert len(re.findall(r"^y\(ξ\) = \d\.\d{3} for bthigh=", out.out, re.M)) == 3
    assert "final distance" in out.out
    assert "step 300/300 (100.0 %)" in out.err  # a plain progress line: stderr is no terminal
    summary = json.loads((tmp_path / "runs/api-example/summary.json").read_text())
    assert summary["steps"] == 300 and summary["versions"] == coil.versions()
    assert coil.RunDir(tmp_path / "runs/api-example").finished


def test_readme_sb3_example_runs_as_written_at_a_tiny_budget(monkeypatch):
    pytest.importorskip("stable_baselines3")
    code = readme_block("sb3-example")
    assert "learn(10_000)" in code
    namespace: dict = {}
    exec(compile(code.replace("learn(10_000)", "learn(64)"), GUIDE, "exec"), namespace)
    env = namespace["env"]
    assert env.observation_space.shape == (23,)
    assert env.get_attr("morphology", indices=[1])[0].tolist() == [0.2, 0.1, 0.1, 0.2, 0.1, 0.1]


def test_public_names_are_imported_on_first_use():
    code = (
        "import sys, coil, gymnasium as gym\n"
        "heavy = [m for m in ('torch', 'botorch', 'ot') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert 'coil/Cheetah3-v0' in gym.registry\n"
        "from coil.train.loop import CoImitation\n"
        "assert coil.CoImitation is CoImitation and 'CoImitation' in dir(coil)\n"
        "print(sorted(coil.__all__))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert set(eval(out.stdout)) >= {
        "RunConfig", "CoImitation", "Callback", "make", "Demonstrations", "RunDir",
        "MorphologyObservation", "demo_config", "versions", "__version__",
    }  # fmt: skip
    from coil.demos import Demonstrations
    from coil.envs import MorphologyObservation, make
    from coil.runs.rundir import RunDir
    from coil.train.callbacks import Callback

    assert (coil.RunConfig, coil.Callback, coil.RunDir) == (RunConfig, Callback, RunDir)
    assert (coil.Demonstrations, coil.make) == (Demonstrations, make)
    assert coil.MorphologyObservation is MorphologyObservation
    with pytest.raises(AttributeError, match="module 'coil' has no attribute 'Runconfig'"):
        _ = coil.Runconfig


def test_versions_name_what_is_imported():
    import botorch
    import gymnasium
    import mujoco
    import numpy
    import ot
    import torch

    assert coil.versions() == {
        "coil": coil.__version__,
        "torch": str(torch.__version__),
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": numpy.__version__,
        "ot": ot.__version__,
        "botorch": botorch.__version__,
    }


def test_demo_preset_lives_outside_the_cli():
    from coil.cli import demo as cli
    from coil.config import presets

    assert coil.demo_config is presets.demo_config is cli.demo_config
    config = coil.demo_config(steps=500, method="sail", seed=2)
    assert (config.schedule.total_steps, config.method, config.seed) == (500, "sail", 2)


# --------------------------------------------------------------------------------- YAML files
YAML = """\
# the same settings as the JSON below
task: cheetah-3to2
method: sail
compile: off          # YAML 1.1 would read a bool here
sac:
  batch_size: 64
  lr: 1e-3            # and a string here
  hidden_sizes: [32, 32]
schedule:
  total_steps: 1_000
"""
JSON = {
    "task": "cheetah-3to2",
    "method": "sail",
    "compile": "off",
    "sac": {"batch_size": 64, "lr": 0.001, "hidden_sizes": [32, 32]},
    "schedule": {"total_steps": 1000},
}


@pytest.mark.parametrize("suffix", [".yaml", ".yml"])
def test_a_yaml_config_reads_as_its_json_twin(tmp_path, suffix):
    (tmp_path / f"c{suffix}").write_text(YAML)
    (tmp_path / "c.json").write_text(json.dumps(JSON))
    data = read_config_file(tmp_path / f"c{suffix}")
    assert data == JSON and type(data["sac"]["batch_size"]) is int  # 64, not 64.0
    assert RunConfig.load(tmp_path / f"c{suffix}") == RunConfig.load(tmp_path / "c.json")


def test_the_cli_takes_a_yaml_config_and_says_so(tmp_path, capsys):
    from coil.cli import build_parser, main
    from coil.cli.settings import build_config

    (tmp_path / "c.yaml").write_text(YAML)
    args = build_parser().parse_args(["train", "--config", str(tmp_path / "c.yaml")])
    config = build_config(args, args.method)
    assert (config.task, config.method, config.sac.lr, config.compile) == (
        "cheetah-3to2", "sail", 0.001, "off",
    )  # fmt: skip
    assert main(["train", "--help"]) == 0
    assert "JSON, TOML or YAML file of settings" in " ".join(capsys.readouterr().out.split())


def test_a_broken_yaml_config_is_one_line_naming_the_file(tmp_path):
    (tmp_path / "bad.yaml").write_text("sac:\n  batch_size: [64\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML") as error:
        read_config_file(tmp_path / "bad.yaml")
    assert "\n" not in str(error.value)
    (tmp_path / "list.yml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"list.yml: expected a YAML mapping .* got a list"):
        read_config_file(tmp_path / "list.yml")
