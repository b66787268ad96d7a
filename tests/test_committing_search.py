"""Searches that commit: CMA-ES on one-episode scores recommending its mean, BO with BoTorch's
default GP, and the loop's commit phase (``commit.*``) that trains on the recommended body to the
end, recorded in ``morphologies.csv`` and identical across a resume."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest
import torch
from helpers import (
    EPISODE,
    assert_same_outputs,
    kill_after_checkpoint,
    read_rows,
    tiny_config,
    train_cmd,
)

from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.morpho import make_optimizer
from coil.morpho.synthetic import objective, run
from coil.train.loop import COMMITTED, OPTIMISER, CoImitation


def _found(name: str, n_evals: int, seed: int, **options) -> float:
    """True objective value at the optimiser's recommendation after ``n_evals`` noisy scores
    of the 6-D quadratic (optimum off-centre, noise 0.01)."""
    obj = objective("quadratic", 6, seed=0)
    opt = make_optimizer(name, obj.space, seed=seed, **options)
    _, best = run(opt, obj, n_evals, seed)
    return obj.true(best)


# Measured with these seeds: CMA-ES's mean 0.003 / 0.012 / 0.006 after 300 scores, random
# search's best 0.158 / 0.109 / 0.091.
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cmaes_mean_finds_the_minimum_within_300_scores_where_random_search_does_not(seed):
    assert _found("cmaes", 300, seed, popsize=10, recommend="mean") < 0.03
    assert _found("random", 300, seed) > 0.06


def test_cmaes_spread_narrows_and_its_mean_is_the_recommendation():
    obj = objective("quadratic", 6, seed=0)
    opt = make_optimizer("cmaes", obj.space, seed=0, popsize=10, recommend="mean")
    assert opt.spread() is None  # nothing told yet
    history, _ = run(opt, obj, 11, seed=0)  # default body, then one generation of 10
    first = opt.spread()
    history, _ = run(opt, obj, 200, seed=0)
    assert opt.spread() is not None and opt.spread() < 0.5 * first
    mean = np.clip(np.asarray(opt._es.result.xfavorite), 0, 1)
    np.testing.assert_allclose(obj.space.to_unit(opt.best(history)), mean, atol=1e-12)
    assert not any(np.allclose(opt.best(history), xi) for xi, _ in history)  # not a tried body


def test_cmaes_recommend_mean_resumes_from_its_state():
    obj = objective("quadratic", 6, seed=0)
    opt = make_optimizer("cmaes", obj.space, seed=4, popsize=6, recommend="mean")
    history, _ = run(opt, obj, 40, seed=1)
    again = make_optimizer("cmaes", obj.space, seed=0)
    again.load_state_dict(json.loads(json.dumps(opt.state_dict())))
    assert again.recommend == "mean"
    np.testing.assert_array_equal(again.best(history), opt.best(history))
    np.testing.assert_array_equal(again.propose(history), opt.propose(history))


@pytest.mark.slow
def test_bo_with_the_default_gp_finds_the_minimum_within_25_scores_where_random_search_does_not():
    # Measured: 0.005 (30 scores, 0.04 from the optimum in every coordinate); random search's
    # best of 25 is 0.19.
    fast = {"num_restarts": 2, "raw_samples": 64, "maxiter": 30}
    torch.set_num_threads(1)
    assert _found("bo", 25, 0, gp="default", recommend="box", **fast) < 0.05
    assert _found("random", 25, 0) > 0.1


def test_bo_gp_option_is_checked_and_kept_in_its_state():
    obj = objective("quadratic", 3, seed=0)
    with pytest.raises(ValueError, match="gp is 'rbf'; expected one of matern, default"):
        make_optimizer("bo", obj.space, gp="rbf")
    opt = make_optimizer("bo", obj.space, gp="default")
    again = make_optimizer("bo", obj.space)
    again.load_state_dict(opt.state_dict())
    assert again.gp == "default"


# ---------------------------------------------------------------------------------- methods
def test_a_method_brings_its_settings_and_settings_given_beside_it_win():
    pop = RunConfig().with_overrides({"method": "coil-pop"})
    assert pop.schedule.episodes_per_morphology == 1
    assert (pop.commit.fraction, pop.cmaes.recommend, pop.commit.spread) == (0.6, "mean", 0.05)
    mine = RunConfig().with_overrides(
        {"method": "coil-pop", "schedule.episodes_per_morphology": 3, "commit.fraction": "none"}
    )
    assert mine.schedule.episodes_per_morphology == 3 and mine.commit.fraction is None
    bo = RunConfig().with_overrides({"method": "coil-commit"})
    assert (bo.bo.gp, bo.bo.recommend, bo.commit.fraction) == ("default", "box", 0.6)
    # a stored config keeps what it holds, and the paper's methods bring nothing
    assert RunConfig.from_dict(mine.to_dict()) == mine
    assert RunConfig().with_overrides({"method": "coil-rs"}).commit.enabled is False
    with pytest.raises(ValueError, match="commit.fraction"):
        RunConfig().with_overrides({"commit.fraction": 1.5})


# ------------------------------------------------------------------------------ the commit
def _commit_config(steps: int = 8 * EPISODE) -> RunConfig:
    """coil-pop at toy budgets: 3 random bodies, CMA-ES from episode 4, commit from episode 6."""
    config = tiny_config("coil-pop", steps)
    return config.with_overrides(
        {
            "cmaes.popsize": 2,
            "cmaes.recommend": "mean",
            "commit.step": 5 * EPISODE,
            "commit.fraction": "none",
            "commit.spread": "none",
        }  # fmt: skip
    )


def test_the_run_commits_at_the_step_and_trains_on_the_recommended_body_to_the_end(
    tmp_path, gait_demos
):
    config = _commit_config()
    loop = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    summary = loop.run()
    rows = read_rows(tmp_path / "run" / "morphologies.csv")
    assert [int(r["committed"]) for r in rows] == [0, 0, 0, 0, 0, 1, 1, 1]
    assert summary["committed_at_steps"] == 5 * EPISODE == loop.state.committed_at
    names = loop.space.names
    bodies = np.array([[float(r[f"xi_{n}"]) for n in names] for r in rows])
    committed = np.array([summary["best_morphology"][n] for n in names])
    np.testing.assert_allclose(bodies[5:], np.tile(committed, (3, 1)), rtol=1e-5)
    # the body is CMA-ES's mean when it committed (the optimiser is not asked after that)
    mean = np.clip(np.asarray(loop.optimizer._es.result.xfavorite), 0, 1)
    np.testing.assert_allclose(committed, loop.space.from_unit(mean), rtol=1e-12)
    assert loop.phases(5 * EPISODE)["body"] == COMMITTED
    assert loop.phases(4 * EPISODE)["body"] == OPTIMISER
    final = read_rows(tmp_path / "run" / "evaluations.csv")[-1]
    np.testing.assert_allclose([float(final[f"xi_{n}"]) for n in names], committed, rtol=1e-5)


def test_the_spread_rule_commits_once_the_distribution_is_narrow(tmp_path, gait_demos):
    config = _commit_config().with_overrides({"commit.step": "none", "commit.spread": 1.0})
    loop = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    loop.run()
    rows = read_rows(tmp_path / "run" / "morphologies.csv")
    # blocks 4 and 5 are the first generation (popsize 2); told at block 5's end, every
    # spread is under 1.0: committed from block 6 on
    assert [int(r["committed"]) for r in rows] == [0, 0, 0, 0, 0, 1, 1, 1]


def test_a_run_without_commit_settings_writes_no_committed_column(tmp_path, gait_demos):
    config = tiny_config("coil-cmaes", 4 * EPISODE)
    CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False).run()
    assert "committed" not in read_rows(tmp_path / "run" / "morphologies.csv")[0]
    assert "committed_at_steps" not in json.loads((tmp_path / "run" / "summary.json").read_text())


@pytest.mark.slow
def test_a_run_killed_before_its_commit_resumes_across_it_to_the_uninterrupted_run(
    tmp_path, gait_demos
):
    config_file = tmp_path / "tiny.json"
    _commit_config().save(config_file)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    full, cut = tmp_path / "full", tmp_path / "cut"
    proc = subprocess.Popen(
        train_cmd(gait_demos, config_file, cut, "coil-pop"), env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    reference = subprocess.Popen(  # the uninterrupted run meanwhile, on the other core
        train_cmd(gait_demos, config_file, full, "coil-pop"), env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    kill_after_checkpoint(proc, cut, episodes=3, timeout_s=300)
    state = json.loads((cut / "checkpoint" / "state.json").read_text())["loop"]
    assert state["episodes"] < 5 and state["committed"] is None  # before the commit
    subprocess.run(
        train_cmd(gait_demos, config_file, cut, "coil-pop", resume=True), check=True, env=env,
        capture_output=True,
    )  # fmt: skip
    _, err = reference.communicate(timeout=300)
    assert reference.returncode == 0, err.decode()[-2000:]
    assert_same_outputs(full, cut, n_episodes=8)
    assert [int(r["committed"]) for r in read_rows(cut / "morphologies.csv")][-3:] == [1, 1, 1]
