"""Algorithm 1 end to end at toy budgets: every method, run files, resume, divergence, config."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    EPISODE,
    assert_same_outputs,
    kill_after_checkpoint,
    read_rows,
    tensorboard_scalars,
    tiny_config,
    train_cmd,
)

from coil.config import RunConfig, parse_set_arguments
from coil.tasks import METHODS
from coil.train.loop import CoImitation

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


@pytest.fixture
def demo_file(gait_demos) -> Path:
    """Demonstrations of a 2-segment cheetah driven by a fixed open-loop gait (session-wide)."""
    return gait_demos


WARMUP_EPISODES = 3  # tiny_config: morphology_warmup_steps = 3 episodes of random bodies


@pytest.mark.slow
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_completes_with_finite_metrics(method, demo_file, tmp_path):
    from coil.demos.format import Demonstrations

    run = CoImitation(
        tiny_config(method), tmp_path / method, Demonstrations.load(demo_file), progress=False
    )
    proposed: list[np.ndarray] = []
    propose = run.optimizer.propose

    def recording_propose(history, ctx=None):
        xi = propose(history, ctx)
        proposed.append(np.array(xi, dtype=np.float64))
        return xi

    run.optimizer.propose = recording_propose
    summary = run.run()
    for name in RUN_FILES:
        assert (tmp_path / method / name).exists(), name
    assert (tmp_path / method / "tensorboard").is_dir()
    episodes = read_rows(tmp_path / method / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == list(range(1, 7))
    assert all(np.isfinite(float(r["distance"])) for r in episodes)
    assert np.isfinite(summary["final_distance"]) and summary["steps"] == 6 * EPISODE
    xis = np.array([[float(r[k]) for k in r if k.startswith("xi_")] for r in episodes])
    space = run.space
    assert np.all(xis >= space.bounds[0] - 1e-12) and np.all(xis <= space.bounds[1] + 1e-12)
    if METHODS[method].adapts_morphology:
        # After the random warm-up every body is the optimiser's proposal (BO's LCB minimiser,
        # CMA-ES's population member, the Q-function's PSO argmax, ...), in order, and the
        # optimiser moved: random warm-up draws alone no longer pass.
        after = xis[WARMUP_EPISODES:]
        assert len(proposed) >= len(after), "the optimiser was never asked after the warm-up"
        # (the CSV keeps 6 significant digits)
        np.testing.assert_allclose(after, np.array(proposed[: len(after)]), rtol=1e-5)
        assert not np.allclose(after, space.default), "the optimiser only proposed the default"
    else:
        assert proposed == []
        np.testing.assert_allclose(xis, np.tile(space.default, (len(xis), 1)))
    losses = read_rows(tmp_path / method / "losses.csv")
    assert losses and all(np.isfinite(float(r["sac_critic_loss"])) for r in losses)


@pytest.fixture(
    scope="module",
    params=[  # SAIL + BO; SAIL on the fixed body. One worker per pair under xdist.
        pytest.param("coil", marks=pytest.mark.xdist_group("resume-coil")),
        pytest.param("sail", marks=pytest.mark.xdist_group("resume-sail")),
    ],
)
def killed_and_resumed(request, gait_demos, tmp_path_factory) -> tuple[Path, Path]:
    """(uninterrupted run, run SIGKILLed after its 4th checkpoint and resumed), 8 episodes."""
    method = request.param
    root = tmp_path_factory.mktemp(f"resume-{method}")
    config = tiny_config(method, steps=8 * EPISODE)
    config_file = root / "tiny.json"
    config.save(config_file)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    full, cut = root / "full", root / "cut"
    proc = subprocess.Popen(
        train_cmd(gait_demos, config_file, cut, method),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # The uninterrupted run meanwhile, on the other core.
    reference = subprocess.Popen(
        train_cmd(gait_demos, config_file, full, method),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    kill_after_checkpoint(proc, cut, episodes=4, timeout_s=300)
    assert not (cut / "summary.json").exists(), "the run finished before it was killed"
    subprocess.run(
        train_cmd(gait_demos, config_file, cut, method, resume=True),
        check=True,
        env=env,
        capture_output=True,
    )
    _, err = reference.communicate(timeout=300)
    assert reference.returncode == 0, err.decode()[-2000:]
    return full, cut


@pytest.mark.slow
def test_sigkill_and_resume_reproduce_the_uninterrupted_run(killed_and_resumed):
    """Every output file of the killed-and-resumed run equals the uninterrupted run's:
    episodes, morphologies, evaluations and losses CSV, summary.json (wall time aside),
    final_morphology.json, config.json, every tensor of policy.pt and its bytes."""
    assert_same_outputs(*killed_and_resumed, n_episodes=8)


@pytest.mark.slow
def test_resumed_tensorboard_scalars_equal_the_uninterrupted_runs(killed_and_resumed):
    full, cut = killed_and_resumed
    ta, tb = tensorboard_scalars(full / "tensorboard"), tensorboard_scalars(cut / "tensorboard")
    assert {"episode/distance", "morphology/y", "train/sac/critic_loss"} <= {t for t, _ in ta}
    assert tb.keys() <= ta.keys()
    for key in tb:  # NaN (a diverged episode's distance) equals NaN here
        assert ta[key] == tb[key] or (np.isnan(ta[key]) and np.isnan(tb[key])), key
    assert ta.keys() == tb.keys()  # nothing the killed run checkpointed is hidden


def test_each_episode_simulates_the_body_it_logs(demo_file, tmp_path):
    """The MuJoCo model stepped in every training episode is the one built from the ξ that
    episodes.csv logs for it: capsule lengths, body positions, masses and inertias, not the
    default body's (coil-rs: a new random body every episode)."""
    from coil.demos.format import Demonstrations
    from coil.robots import get_robot

    run = CoImitation(
        tiny_config("coil-rs", steps=5 * EPISODE),
        tmp_path / "bodies",
        Demonstrations.load(demo_file),
        progress=False,
    )
    base = run.env.unwrapped
    models: list[list] = []
    original_reset, original_step = base.reset, base.step

    def reset(*args, **kwargs):
        out = original_reset(*args, **kwargs)
        models.append([])
        return out

    def step(action):
        models[-1].append(base.model)
        return original_step(action)

    base.reset, base.step = reset, step
    run.run()
    episodes = read_rows(tmp_path / "bodies" / "episodes.csv")
    assert len(models) == len(episodes) == 5
    robot = get_robot("cheetah3")
    default = robot.build(None)
    fields = ("geom_size", "geom_pos", "body_pos", "body_mass", "body_inertia")
    for row, stepped in zip(episodes, models, strict=True):
        assert len(stepped) == int(row["length"]) and all(m is stepped[0] for m in stepped)
        xi = np.array([float(row[f"xi_{n}"]) for n in robot.space.names])
        expected = robot.build(xi)
        for field in fields:  # the CSV keeps 6 significant digits of ξ
            np.testing.assert_allclose(
                getattr(stepped[0], field), getattr(expected, field), rtol=1e-4, atol=1e-9
            )
        if not np.allclose(xi, robot.space.default):
            assert not np.allclose(stepped[0].body_mass, default.body_mass)
            assert not np.allclose(stepped[0].geom_size, default.geom_size)
    assert not np.allclose(
        [float(episodes[-1][f"xi_{n}"]) for n in robot.space.names], robot.space.default
    )


def test_the_loop_rewards_sac_with_the_scaled_rewarder_output(demo_file, tmp_path):
    """Through the real loop (GAIL): every SAC update gets reward_scale × the discriminator's
    logit (the AIRL reward, positive where the batch looks like the demonstrations), computed
    after ``rewarder.updates_per_step`` discriminator updates on that step."""
    from coil.demos.format import Demonstrations

    config = tiny_config("gail", steps=4 * EPISODE).with_overrides(
        {"rewarder.reward_scale": 2.5, "rewarder.updates_per_step": 3}
    )
    run = CoImitation(config, tmp_path / "reward", Demonstrations.load(demo_file), progress=False)
    gail, agent = run.rewarder, run.agent
    log: list = []
    rewarder_update, agent_update = gail.update, agent.update

    def count_rewarder_update(*args, **kwargs):
        log.append("rewarder")
        return rewarder_update(*args, **kwargs)

    def check_agent_update(batch, *args, **kwargs):
        import torch

        was_training = gail.disc.training
        gail.disc.eval()  # scoring is dropout-free
        with torch.no_grad():
            logit = gail.logits(gail.inputs(batch["feat"], batch["next_feat"]))
            expert_prob = torch.sigmoid(logit.double())
        gail.disc.train(was_training)
        log.append(
            (
                batch["reward"].detach().clone(),
                2.5 * (expert_prob.log() - (1 - expert_prob).log()).float(),
            )
        )
        return agent_update(batch, *args, **kwargs)

    gail.update, agent.update = count_rewarder_update, check_agent_update
    run.run()
    sac_steps = [entry for entry in log if entry != "rewarder"]
    assert len(sac_steps) >= 2 * EPISODE
    for got, expected in sac_steps:
        assert got.shape == expected.shape
        assert got.std() > 0
        np.testing.assert_allclose(got.numpy(), expected.numpy(), rtol=1e-4, atol=1e-5)
    # Between two SAC updates: exactly updates_per_step rewarder updates.
    gaps, n = [], 0
    for entry in log:
        if entry == "rewarder":
            n += 1
        else:
            gaps.append(n)
            n = 0
    # (the first gap also holds the warm-up, when the rewarder trains before SAC starts)
    # (sac.updates_per_step > 1 would put gaps of 0 between the SAC updates of one step)
    assert gaps[0] % 3 == 0 and {g for g in gaps[1:] if g} == {3}, sorted(set(gaps))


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
    episodes = read_rows(tmp_path / "nan" / "episodes.csv")
    assert [int(r["diverged"]) for r in episodes][:2] == [0, 1]
    assert np.isnan(float(episodes[1]["distance"]))
    assert int(episodes[1]["length"]) == 9
    assert summary["steps"] >= 4 * EPISODE - 31


def test_configuration_errors_name_the_valid_choices():
    with pytest.raises(
        ValueError, match="unknown configuration key 'sac.batchsize'.*sac.batch_size"
    ):
        RunConfig().with_overrides({"sac.batchsize": "3"})
    with pytest.raises(ValueError, match="schedule.total_steps: expected int"):
        RunConfig().with_overrides({"schedule.total_steps": "many"})
    with pytest.raises(ValueError, match="expected true or false"):
        RunConfig().with_overrides({"rewarder.use_transitions": "maybe"})
    with pytest.raises(ValueError, match="key=value"):
        parse_set_arguments(["sac.batch_size"])
    config = RunConfig().with_overrides(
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


def test_humanoid_task_with_a_missing_mocap_dir_names_the_variable(monkeypatch, tmp_path):
    """Without ``COIL_CMU_DIR`` the shipped set is used (tests/test_humanoid_task.py); with it
    pointing nowhere, the error names the variable and the directory."""
    monkeypatch.setenv("COIL_CMU_DIR", str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match="COIL_CMU_DIR=.*nowhere"):
        CoImitation(RunConfig(task="humanoid-walk", method="sail"), tmp_path, progress=False)


@pytest.mark.xdist_group("tiny_runs")
def test_evaluate_command_reports_mean_and_spread(tiny_runs, gait_demos, capsys):
    """``coil evaluate`` on a finished run: mean and (population) std over its episodes, each
    episode's distance measured on its own, and the default body for a fixed-body method."""
    from coil.cli import main
    from coil.demos.format import Demonstrations
    from coil.rl.sac import SAC
    from coil.runs.rundir import RunDir

    run_dir = tiny_runs / "sail" / "s0"
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--seed", "11"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # The run's own demonstrations (the tiny runs were trained on ``gait_demos``).
    run = CoImitation(
        RunDir(run_dir).config(), run_dir, Demonstrations.load(gait_demos), progress=False
    )
    run.load_checkpoint()
    run.agent = SAC.load(run_dir / "policy.pt")
    each = [run.evaluate(run.space.default, 1, seed=11 + i)["distance_mean"] for i in range(2)]
    assert each[0] != each[1]
    assert report["distance_mean"] == pytest.approx(np.mean(each), rel=1e-9)
    assert report["distance_std"] == pytest.approx(np.std(each), rel=1e-9)
    assert report["xi"] == pytest.approx(list(run.space.defaults))
    summary = json.loads((run_dir / "summary.json").read_text())
    assert report["baseline"] == pytest.approx(summary["demonstrations_baseline"])
