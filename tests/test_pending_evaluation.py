"""Evaluation distances are computed beside the learner; a checkpoint written while one is still
being computed records it as pending, and a resumed run scores it again (same policy, same body):
the outputs equal an uninterrupted run's. The scoring is slowed so the checkpoint always finds
it pending, and the run is stopped right after that checkpoint."""

from __future__ import annotations

import json
import time

import pytest
from helpers import EPISODE, assert_same_outputs, tiny_config

from coil.demos.format import Demonstrations
from coil.train.callbacks import Callback
from coil.train.loop import CoImitation
from coil.train.problem import Problem


class Stopped(Exception):
    pass


class StopAfterCheckpoint(Callback):
    def __init__(self, episodes: int) -> None:
        self.episodes = episodes

    def on_checkpoint(self, loop) -> None:
        if loop.state.episodes == self.episodes:
            raise Stopped


@pytest.fixture
def slow_scores(monkeypatch):
    score = Problem.score

    def slow(self, runs, returns):
        time.sleep(1.0)  # longer than the rest of the episode end: the checkpoint finds it pending
        return score(self, runs, returns)

    monkeypatch.setattr(Problem, "score", slow)


def test_a_checkpoint_with_a_pending_evaluation_resumes_to_the_same_outputs(
    tmp_path, gait_demos, slow_scores
):
    config = tiny_config("coil", steps=8 * EPISODE).with_overrides(
        {"schedule.eval_every_episodes": 3, "schedule.checkpoint_every_episodes": 3}
    )
    demos = Demonstrations.load(gait_demos)
    CoImitation(config, tmp_path / "full", demos, progress=False).run()

    cut = tmp_path / "cut"
    with pytest.raises(Stopped):
        CoImitation(config, cut, demos, progress=False, callbacks=[StopAfterCheckpoint(6)]).run()
    state = json.loads((cut / "checkpoint" / "state.json").read_text())["loop"]
    assert [p["episode"] for p in state["pending_evaluations"]] == [6]  # scored after resuming
    assert [int(r["episode"]) for r in _rows(cut / "evaluations.csv")] == [3]

    CoImitation(config, cut, demos, progress=False).run(resume=True)
    assert_same_outputs(tmp_path / "full", cut, n_episodes=8)
    assert [int(r["episode"]) for r in _rows(cut / "evaluations.csv")] == [3, 6, 8]


def _rows(path):
    import csv

    with path.open() as f:
        return list(csv.DictReader(f))
