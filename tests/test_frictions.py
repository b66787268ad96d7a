"""The small frictions of issue 26: the walker example's settings work for every method, a
fixed-body run says it trained one body, a missing ``--robot`` file is named as the option, and
a TOML syntax error names the line tomllib stopped on (with that line's text)."""

from __future__ import annotations

import importlib.util
import json
import re
import tomllib
from pathlib import Path

import pytest

from coil.cli import build_parser, main
from coil.cli.report import bodies_text
from coil.cli.settings import build_config
from coil.config.files import read_config_file
from coil.envs import make
from coil.errors import ConfigError
from coil.robots.mjcf import BodyFileError, load_body
from coil.tasks import METHODS

ROOT = Path(__file__).resolve().parents[1]
WALKER = ROOT / "examples/walker"
TRAIN_JSON = WALKER / "train.json"


def _args(*argv: str):
    return build_parser().parse_args(["train", *argv])


@pytest.mark.parametrize("method", list(METHODS))
def test_the_walker_settings_build_for_every_method(method):
    config = build_config(
        _args("--config", str(TRAIN_JSON), "--method", method, "--steps", "300"), method
    )
    assert config.method == method and config.schedule.total_steps == 300
    assert config.bo.num_restarts == 2 and config.bo.raw_samples == 64  # read by BO methods only
    assert config.sac.batch_size == 128 and config.schedule.max_episode_steps == 300


def test_an_old_optimizer_key_names_the_section_that_takes_it(tmp_path):
    old = {**json.loads(TRAIN_JSON.read_text()), "optimizer": {"num_restarts": 2}}
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    with pytest.raises(ConfigError) as err:
        build_config(_args("--config", str(path), "--method", "sail"), "sail")
    text = str(err.value)
    assert "optimizer.num_restarts is not an option of the 'fixed' optimiser" in text
    assert "(the optimiser of method 'sail')" in text
    assert "bo.num_restarts" in text
    # the old key still means the method's optimiser where it has the option
    assert (
        build_config(_args("--config", str(path), "--method", "coil"), "coil").bo.num_restarts == 2
    )


@pytest.fixture(scope="module")
def walker_demos(tmp_path_factory) -> Path:
    """Two 300-step episodes of the walker example's stepping gait on its long-legged body."""
    spec = importlib.util.spec_from_file_location("walker_demos", WALKER / "record_demos.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    env = make(module.BODY, morphology=module.LONG_LEGS, max_episode_steps=300)
    path = tmp_path_factory.mktemp("walker") / "walker_demos.npz"
    module.record(env, module.stepping_gait(env), 2, seed=0, source="stepping gait").save(path)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("method", list(METHODS))
def test_the_walker_example_trains_with_every_method(method, walker_demos, tmp_path, capsys):
    """``coil train --body walker.toml --demos ... --config train.json --method M --steps 300``."""
    out = tmp_path / method
    argv = ["train", "--body", str(WALKER / "walker.toml"), "--demos", str(walker_demos),
            "--config", str(TRAIN_JSON), "--method", method, "--steps", "300",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == method and summary["steps"] >= 300
    assert "padded to 301 frames" in summary["distance_rule"]  # the walker ends when it falls
    printed = capsys.readouterr().out
    if METHODS[method].adapts_morphology:
        assert f"{summary['morphologies']} morphologies scored" in printed
    else:
        assert f"one body, fixed by method {method}" in printed


def test_a_fixed_body_run_reports_one_body():
    assert bodies_text({"method": "sail", "morphologies": 71}) == (
        "one body, fixed by method sail (71 blocks scored on it)"
    )
    assert bodies_text({"method": "coil", "morphologies": 12}) == "12 morphologies scored"


def test_a_missing_robot_file_is_named_as_the_option(capsys, tmp_path):
    argv = ["train", "--robot", "nothere.xml", "--body", str(WALKER / "walker.toml"),
            "--demos", "x.npz", "--out", str(tmp_path / "run")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("coil train: error: argument --robot: no such MJCF file 'nothere.xml'")
    assert "mjcf:" not in err
    with pytest.raises(BodyFileError) as failed:  # the API: the model given, not the key
        load_body(WALKER / "walker.toml", mjcf=tmp_path / "nothere.xml")
    assert "no such MJCF file" in str(failed.value) and "mjcf:" not in str(failed.value)


def _tomllib_line(text: str) -> int:
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        return int(re.search(r"at line (\d+)", str(exc)).group(1))
    raise AssertionError("valid TOML")


BAD_LINE = 7  # the line of the error in each file below (1-based, as editors count)


@pytest.mark.parametrize(
    "broken",
    ["frame_skip = ", 'name = "walker', "frame_skip = 4 4", "[parameters.thigh_right"],
)
def test_a_toml_syntax_error_names_its_line(tmp_path, broken):
    lines = WALKER.joinpath("walker.toml").read_text().split("\n")
    lines[BAD_LINE - 1] = broken
    text = "\n".join(lines)
    assert _tomllib_line(text) == BAD_LINE
    body, config = tmp_path / "body.toml", tmp_path / "settings.toml"
    body.write_text(text)
    config.write_text(text)
    with pytest.raises(BodyFileError) as in_body:
        load_body(body)
    with pytest.raises(ConfigError) as in_config:
        read_config_file(config)
    for err in (str(in_body.value), str(in_config.value)):
        assert f"not valid TOML: line {BAD_LINE}, column " in err
        assert f"(line {BAD_LINE}: {broken.strip()!r})" in err


def test_an_error_found_on_the_next_line_names_the_line_before(tmp_path):
    text = "seed = 1\n\n[sac]\nhidden_sizes = [\n  64,\n  64\n  64,\n]\n"  # comma missing on 6
    assert _tomllib_line(text) == 7  # where tomllib finds out
    path = tmp_path / "settings.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        read_config_file(path)
    assert "line 7, column 3: Unclosed array (line 7: '64,'), right after line 6: '64'" in str(
        err.value
    )
