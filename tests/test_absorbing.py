"""DAC absorbing states (Kostrikov et al. 2019): the terminal step leads into ``s_abs``, which
loops on itself, and SAC learns the absorbing state's value ``r_abs / (1 − γ)``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC, SACConfig

GAMMA = 0.9
R_ABS = -0.5  # reward of every transition into (and inside) the absorbing state
FEAT_DIM = 2  # φ(s) = [x, absorbing indicator]


def absorbing_features() -> np.ndarray:
    feat = np.zeros(FEAT_DIM)
    feat[-1] = 1.0
    return feat


def fill_from_terminating_walk(replay: ReplayBuffer, steps: int, seed: int = 0) -> int:
    """A 1-D walk that ends (terminates) when ``|x| > 1``, stored as the loop stores it; returns
    the number of terminated episodes."""
    rng = np.random.default_rng(seed)
    x, terminated = 0.0, 0
    for _ in range(steps):
        a = rng.uniform(-1, 1, 1)
        nx = x + 0.5 * float(a[0])
        obs, next_obs = np.array([x]), np.array([nx])
        feat, next_feat = np.array([x, 0.0]), np.array([nx, 0.0])
        if abs(nx) > 1.0:
            replay.add_terminal(obs, a, None, 0.0, feat, absorbing_features(), R_ABS)
            terminated += 1
            x = 0.0
        else:
            replay.add(obs, a, next_obs, None, False, 0.0, feat, next_feat)
            x = nx
    return terminated


@pytest.fixture(scope="module")
def replay() -> tuple[ReplayBuffer, int]:
    buffer = ReplayBuffer(10_000, obs_dim=1, act_dim=1, feat_dim=FEAT_DIM, seed=0)
    return buffer, fill_from_terminating_walk(buffer, 3000)


def test_terminal_steps_lead_into_a_self_looping_absorbing_state(replay):
    buffer, terminated = replay
    assert terminated > 50
    absorbing = buffer.field("absorbing")
    next_absorbing = buffer.field("next_absorbing")
    entering = np.flatnonzero((absorbing == 0) & (next_absorbing == 1))
    loops = np.flatnonzero((absorbing == 1) & (next_absorbing == 1))
    assert len(entering) == len(loops) == terminated
    np.testing.assert_array_equal(loops, entering + 1)  # each entry is followed by its loop
    assert not buffer.field("done").any()  # nothing is "done": the value flows through s_abs
    # the transition into s_abs starts from the real last state and ends in s_abs
    assert np.all(np.abs(buffer.field("obs")[entering, 0]) <= 1.0)
    np.testing.assert_array_equal(buffer.field("next_obs")[entering], 0.0)
    np.testing.assert_array_equal(
        buffer.field("next_feat")[entering], [absorbing_features()] * terminated
    )
    # the self-loop: s_abs, zero action, s_abs, same features on both sides
    np.testing.assert_array_equal(buffer.field("obs")[loops], 0.0)
    np.testing.assert_array_equal(buffer.field("action")[loops], 0.0)
    np.testing.assert_array_equal(buffer.field("feat")[loops], buffer.field("next_feat")[loops])
    np.testing.assert_array_equal(buffer.field("env_reward")[loops], R_ABS)


def test_sac_learns_the_absorbing_value(replay):
    buffer, _ = replay
    config = SACConfig(
        gamma=GAMMA,
        tau=0.05,
        hidden_sizes=(64, 64),
        batch_size=256,
        learn_alpha=False,
        init_alpha=1e-5,
        absorbing=True,
        seed=0,
    )
    agent = SAC(1, 1, 0, config)
    for _ in range(1500):
        agent.update(buffer.sample(256))
    q_abs = float(agent.q_value(np.zeros((1, 1)), absorbing=torch.ones(1)))
    expected = R_ABS / (1 - GAMMA)  # -5
    assert q_abs == pytest.approx(expected, rel=0.05)
    # and the value reaches the steps that end an episode (target r_abs + γ Q(s_abs) = -5):
    # the critic blurs the sharp edge of |x + a/2| > 1 a little, so compare on average
    obs, actions = buffer.field("obs"), buffer.field("action")
    flags = buffer.field("absorbing")
    ending = buffer.field("next_absorbing") > flags
    ongoing = (buffer.field("next_absorbing") == 0) & (flags == 0)
    q_end, q_ongoing = (_critic(agent, obs[rows], actions[rows]) for rows in (ending, ongoing))
    assert q_end < 0.6 * (R_ABS + GAMMA * expected)
    assert q_ongoing > 0.25 * (R_ABS + GAMMA * expected)


def _critic(agent: SAC, obs: np.ndarray, actions: np.ndarray) -> float:
    """Mean clipped-double-Q value of stored (non-absorbing) state-action pairs."""
    n = len(obs)
    x = torch.cat([torch.as_tensor(obs), torch.zeros(n, 1)], dim=-1)  # [obs, absorbing flag]
    with torch.no_grad():
        q = agent.critic(torch.cat([x, torch.as_tensor(actions)], dim=-1)).min(dim=0).values
    return float(q.mean())
