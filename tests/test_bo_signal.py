"""BO learns only from blocks that measured their body: a block with random actions (or an
untrained policy) is logged in ``morphologies.csv`` with ``measured`` 0 and kept out of the GP."""

from __future__ import annotations

import csv

import numpy as np
from helpers import EPISODE, tiny_config

from coil.demos.format import Demonstrations
from coil.morpho.bo import BayesianOptimizer
from coil.train.loop import CoImitation


def test_random_action_block_is_logged_but_not_in_the_gp(tmp_path, gait_demos, monkeypatch):
    fits: list[np.ndarray] = []
    original = BayesianOptimizer.propose

    def spy(self, history, context=None):
        fits.append(np.array([y for _, y in history]))
        return original(self, history, context)

    monkeypatch.setattr(BayesianOptimizer, "propose", spy)
    config = tiny_config("coil", 6 * EPISODE)  # block 1 (episode 1) acts randomly
    loop = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    loop.run()
    with (tmp_path / "run" / "morphologies.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["measured"] for r in rows] == ["0"] + ["1"] * (len(rows) - 1)
    random_y = loop.state.history[0][1]  # exact (the CSV rounds to 6 digits)
    assert abs(float(rows[0]["y"]) - random_y) < 1e-5
    assert [h[2] for h in loop.state.history] == [False] + [True] * (len(rows) - 1)
    assert fits, "BO proposed nothing"
    for ys in fits:  # every GP fit: the measured blocks so far, never the random-action one
        assert random_y not in ys
        assert len(ys) >= 1
    assert len(fits[-1]) == len(rows) - 1  # after the last block: every measured block
    assert random_y not in [y for _, y in loop._history()]


def test_policy_trained_by_the_prior_measures_from_the_first_policy_step(tmp_path, gait_demos):
    config = tiny_config("coil", 2 * EPISODE)
    loop = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    loop.pretrain()
    assert loop.state.policy_pretrained  # SAIL's prior fits the policy's mean
    loop.state.steps = config.schedule.random_action_steps
    assert loop.episode_measures_body()
    loop.state.steps -= 1
    assert not loop.episode_measures_body()
    loop.state.policy_pretrained = False  # no prior: measured once SAC updates
    loop.state.steps = config.schedule.random_action_steps
    assert not loop.episode_measures_body()
    loop.state.steps = config.schedule.rewarder_warmup_steps
    assert loop.episode_measures_body()
