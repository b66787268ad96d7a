"""Demonstrations from a body file with no Python (issue 26): ``coil expert train|record --body
FILE.toml [--morphology ...]`` and ``coil rollout --morphology``."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

import coil.envs.rollout
from coil.cli import main
from coil.demos.format import Demonstrations
from coil.envs import make

pytestmark = pytest.mark.xdist_group("expert_cli_body")  # one trained walker expert per module

ROOT = Path(__file__).resolve().parent.parent
WALKER = str(ROOT / "examples" / "walker" / "walker.toml")
DEFAULT = [0.45, 0.5, 0.2, 0.45, 0.5, 0.2]  # the walker's thigh, leg, foot per side (Walker2d-v5)


def one_error_line(capsys, argv: list[str]) -> str:
    """Run ``coil ARGV``: it must fail with status 2 and exactly one line on stderr."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.fixture(scope="module")
def walker_expert(tmp_path_factory) -> Path:
    """``coil expert train --body examples/walker/walker.toml --steps 2000`` (the issue's
    command; 2 000 steps, under the 10 000 random ones before SAC acts: a policy file, not a
    gait)."""
    out = tmp_path_factory.mktemp("walker") / "run"
    argv = ["expert", "train", "--body", WALKER, "--steps", "2000", "--out", str(out)]
    assert main([*argv, "--threads", "1"]) == 0
    return out


def test_expert_train_on_a_body_file_writes_a_walker_run(walker_expert):
    config = json.loads((walker_expert / "config.json").read_text())
    assert config["body"] == "walker" and config["body_file"] == WALKER
    assert config["morphology"] == DEFAULT
    assert (walker_expert / "expert_walker.pt").is_file()
    state = json.loads((walker_expert / "state.json").read_text())
    assert state["steps"] >= 2000 and state["morphology"] == DEFAULT


@pytest.mark.parametrize(
    ("morphology", "thigh"), [(None, 0.45), ("thigh_right=0.6,foot_left=0.25", 0.6)]
)
def test_expert_record_writes_demonstrations_of_the_robot_and_body(
    walker_expert, tmp_path, capsys, morphology, thigh
):
    output = tmp_path / "walker_demos.npz"
    argv = ["expert", "record", "--body", WALKER, "--policy", str(walker_expert / "agent.pt")]
    argv += ["--episodes", "2", "-o", str(output)]
    argv += [] if morphology is None else ["--morphology", morphology]
    assert main(argv) == 0
    assert f"wrote {output}: walker at thigh_right={thigh}m" in capsys.readouterr().out
    demos = Demonstrations.load(output)
    body = DEFAULT if morphology is None else [0.6, 0.5, 0.2, 0.45, 0.5, 0.25]
    assert demos.provenance["body"] == "walker" and demos.provenance["body_file"] == WALKER
    assert demos.provenance["morphology"] == body
    assert demos.provenance["source"] == "sac-expert" and len(demos) == 2
    env = make(WALKER)
    assert demos.feature_names == env.unwrapped.feature_names
    assert demos.dt == pytest.approx(env.unwrapped.dt)
    # the body is the one simulated: at the start the knee hangs one thigh below the hip
    knee_z = demos.feature_names.index("right_leg/knee/pos_rel/z")
    for episode in demos.episodes:
        assert episode[0, knee_z] == pytest.approx(-thigh, abs=0.01)


def test_expert_record_in_the_heading_frame(walker_expert, tmp_path):
    """``--frame heading``: the heading table (a run with ``metric.frame=heading`` reads it); the
    walker pitches about y only, so its relative columns are the world recording's."""
    policy = str(walker_expert / "agent.pt")
    files = {frame: tmp_path / f"{frame}.npz" for frame in ("world", "heading")}
    for frame, output in files.items():
        argv = ["expert", "record", "--body", WALKER, "--policy", policy, "--episodes", "1"]
        assert main([*argv, "--frame", frame, "-o", str(output)]) == 0
    world, heading = (Demonstrations.load(files[f]) for f in ("world", "heading"))
    assert heading.feature_names == make(WALKER, feature_frame="heading").unwrapped.feature_names
    assert heading.feature_names == tuple(
        f"{n.rsplit('/', 1)[0]}/h{n.rsplit('/', 1)[1]}" for n in world.feature_names
    )
    rel = [i for i, n in enumerate(world.feature_names) if "_rel/" in n or "_norm/" in n]
    np.testing.assert_allclose(heading.episodes[0][:, rel], world.episodes[0][:, rel], atol=1e-12)


def test_a_resume_on_another_body_is_refused(walker_expert, capsys):
    argv = ["expert", "train", "--body", WALKER, "--steps", "2100", "--out", str(walker_expert)]
    line = one_error_line(capsys, [*argv, "--resume", "--morphology", "thigh_right=0.6"])
    assert line.startswith(f"coil expert: error: {walker_expert} trains walker at morphology")


def test_bad_bodies_and_morphologies_are_one_line(tmp_path, capsys):
    out = tmp_path / "never"
    line = one_error_line(
        capsys,
        ["expert", "train", "--body", WALKER, "--morphology", "leg=2", "--out", str(out)],
    )
    assert line == (
        "coil expert: error: --morphology: 'leg=2' is not NAME=VALUE with NAME one of "
        "thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left"
    )
    assert not out.exists()
    line = one_error_line(
        capsys,
        [
            "expert",
            "record",
            "--body",
            WALKER,
            "--morphology",
            "thigh_right=9",
            "--policy",
            "p.pt",
            "-o",
            str(tmp_path / "d.npz"),
        ],  # fmt: skip
    )
    assert line.startswith("coil expert: error: --morphology") and "thigh_right" in line
    line = one_error_line(capsys, ["expert", "train", "--body", "dog", "--out", str(out)])
    assert line.endswith(
        "'dog' is neither an expert body (cheetah3, cheetah2) nor a body file (.toml)"
    )
    line = one_error_line(capsys, ["rollout", "--morphology", "bthigh=0.2"])
    assert (
        line
        == "coil rollout: error: --morphology needs one robot: --robot NAME or --body FILE.toml"
    )
    line = one_error_line(capsys, ["rollout", "--robot", "cheetah3", "--morphology", "knee=1"])
    assert line.startswith("coil rollout: error: --morphology: 'knee=1' is not NAME=VALUE")


@pytest.mark.parametrize(
    ("argv", "geom", "half_length"),
    [
        (["--robot", "cheetah3", "--morphology", "bthigh=0.2"], "bthigh", 0.2),
        (["--body", WALKER, "--morphology", "thigh_right=0.6"], "thigh_geom", 0.3),
    ],
)
def test_rollout_builds_the_body_it_is_given(argv, geom, half_length, capsys, monkeypatch):
    built = []

    def keep(*args, **kwargs):
        built.append(make(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(coil.envs.rollout, "make", keep)
    assert main(["rollout", *argv, "--steps", "3"]) == 0
    assert "3 random steps" in capsys.readouterr().out
    model = built[0].unwrapped.model
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    assert model.geom_size[g, 1] == pytest.approx(half_length, abs=1e-12)
    np.testing.assert_array_equal(
        built[0].unwrapped.morphology,
        built[0].unwrapped.robot.space.parse(argv[-1]),  # the others at their default
    )
