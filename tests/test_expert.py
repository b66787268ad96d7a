"""Expert training, coil's plain-SAC trainer: what it stores, how it resumes, that it learns."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from coil.envs.rollout import unit_actions
from coil.rl import SACConfig
from coil.runs.logger import read_table
from coil.train.expert import ExpertTraining

TINY = SACConfig(batch_size=8, hidden_sizes=(8,), seed=0)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks gain nothing from a second thread (see tests/test_sac.py)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


class _CountdownEnv(gym.Env):
    """Terminates after ``horizon`` steps when ``terminate`` else truncates; acts in [-2, 2]."""

    def __init__(self, horizon: int, terminate: bool) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.horizon, self.terminate = horizon, terminate
        self.t = 0
        self.actions: list[float] = []

    def _obs(self) -> np.ndarray:
        return np.array([self.t, -self.t], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.actions.append(float(action[0]))
        self.t += 1
        end = self.t >= self.horizon
        return self._obs(), 1.0, end and self.terminate, end and not self.terminate, {}


def _training(out, total: int, terminate: bool = False, **options) -> ExpertTraining:
    env = unit_actions(_CountdownEnv(horizon=5, terminate=terminate))
    options = {"config": TINY, "start_steps": 10, "progress": False, **options}
    return ExpertTraining(env, "countdown", out, total, **options)


@pytest.mark.parametrize("terminate", [True, False])
def test_terminal_steps_are_stored_as_done_and_truncated_ones_are_not(tmp_path, terminate):
    training = _training(tmp_path / "run", 23, terminate)
    run = training.run()
    # the budget: the fifth episode ends at step 23, as a time limit ends one
    assert (run.steps, run.episodes, run.returns) == (23, 5, [5.0] * 4 + [3.0])
    assert training.agent.num_updates == 23 - 10 + 1  # one per step from start_steps on
    replay = training.replay
    obs, done = replay.field("obs"), replay.field("done")
    assert done.tolist() == [float(terminate and t == 4) for t in obs[:, 0]]
    assert max(abs(a) for a in training.env.unwrapped.actions) > 1.0  # the env's [-2, 2] box
    assert np.all(np.abs(replay.field("action")) <= 1.0)  # the replay keeps SAC's [-1, 1]
    rows = read_table(tmp_path / "run" / "episodes.csv")
    assert [(r["episode"], r["steps"], r["return"], r["length"]) for r in rows] == [
        *((str(i), str(5 * i), "5.00", "5") for i in range(1, 5)),
        ("5", "23", "3.00", "3"),
    ]
    assert (tmp_path / "run" / "expert_countdown.pt").exists()
    assert not (tmp_path / "run" / ".coil.lock").exists()  # released


def _tables(run_dir) -> list[dict]:
    return [
        {k: v for k, v in r.items() if k != "wall_s"} for r in read_table(run_dir / "episodes.csv")
    ]


def test_a_run_killed_after_its_checkpoint_resumes_to_the_uninterrupted_run(tmp_path, monkeypatch):
    """Checkpoints every 2 episodes; a kill in the checkpoint of episode 4 leaves episode 2's
    checkpoint and rows of episodes 3 and 4; resumed, the rows and the agent are those of the
    run that was never stopped."""
    full = _training(tmp_path / "full", 30, checkpoint_every=2)
    full.run()
    cut = _training(tmp_path / "cut", 30, checkpoint_every=2)
    calls, save = [0], ExpertTraining.save_checkpoint

    def killed_at_the_second(self):
        calls[0] += 1
        if calls[0] == 2:
            raise KeyboardInterrupt
        save(self)

    monkeypatch.setattr(ExpertTraining, "save_checkpoint", killed_at_the_second)
    with pytest.raises(KeyboardInterrupt):
        cut.run()
    assert len(read_table(tmp_path / "cut" / "episodes.csv")) == 4
    monkeypatch.setattr(ExpertTraining, "save_checkpoint", save)
    resumed = _training(tmp_path / "cut", 30, checkpoint_every=2)
    assert resumed.run(resume=True).returns == full.state.returns
    assert _tables(tmp_path / "cut") == _tables(tmp_path / "full")
    ours, theirs = resumed.agent.state_dict(), full.agent.state_dict()
    for key in ("actor", "critic", "critic_target"):
        for name, tensor in theirs[key].items():
            assert torch.equal(ours[key][name], tensor), (key, name)


def test_resume_refuses_another_body_and_a_directory_without_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="no state.json"):
        _training(tmp_path / "none", 10).run(resume=True)
    _training(tmp_path / "run", 10).run()
    other = ExpertTraining(unit_actions(_CountdownEnv(5, False)), "other", tmp_path / "run", 10)
    with pytest.raises(ValueError, match="trains body 'countdown', not 'other'"):
        other.run(resume=True)


@pytest.mark.slow
def test_sac_learns_pendulum(tmp_path) -> None:
    """Random actions score about -1200 on Pendulum-v1; 5 000 steps of SAC reach about -150."""
    env = unit_actions(gym.make("Pendulum-v1"))
    cfg = SACConfig(
        batch_size=256, gamma=0.99, hidden_sizes=(64, 64), lr=1e-3, init_alpha=0.2, seed=0
    )
    training = ExpertTraining(env, "pendulum", tmp_path, 5_000, config=cfg, start_steps=1_000,
                              progress=False)  # fmt: skip
    assert np.mean(training.run().returns[-5:]) > -400
    returns = []
    for i in range(5):
        obs, _ = env.reset(seed=1_000 + i)
        done, ret = False, 0.0
        while not done:
            obs, r, terminated, truncated, _ = env.step(training.agent.act(obs, deterministic=True))
            ret += float(r)
            done = terminated or truncated
        returns.append(ret)
    assert np.mean(returns) > -400, returns
