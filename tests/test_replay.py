"""Replay buffer: storage layout, ring behaviour, rewards at sampling time, checkpoints."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from coil.io import load_npz, npz_bytes
from coil.rl.replay import ReplayBuffer

OBS, ACT, MORPH, FEAT = 4, 2, 3, 5


def _fill(buf: ReplayBuffer, n: int, start: int = 0) -> None:
    """Transitions whose every field is a known function of their index ``i``."""
    for i in range(start, start + n):
        obs = np.full(OBS, i, np.float32)
        buf.add(
            obs=obs,
            action=np.full(ACT, -i, np.float32),
            next_obs=obs + 1,
            xi=np.full(MORPH, 10 * i, np.float32),
            done=i % 3 == 0,
            env_reward=float(i) / 2,
            feat=np.full(FEAT, 2 * i, np.float32),
            next_feat=np.full(FEAT, 3 * i, np.float32),
            absorbing=i % 5 == 0,
        )


def test_sample_shapes_and_env_reward_fallback() -> None:
    buf = ReplayBuffer(100, OBS, ACT, MORPH, FEAT, seed=0)
    _fill(buf, 20)
    batch = buf.sample(16)
    assert batch["obs"].shape == (16, OBS) and batch["next_obs"].shape == (16, OBS)
    assert batch["action"].shape == (16, ACT) and batch["xi"].shape == (16, MORPH)
    assert batch["feat"].shape == (16, FEAT) and batch["next_feat"].shape == (16, FEAT)
    for key in ("reward", "env_reward", "done", "absorbing", "next_absorbing"):
        assert batch[key].shape == (16,)
    assert all(t.dtype == torch.float32 for t in batch.values())
    i = batch["obs"][:, 0]  # each row is transition i: check every field came from the same row
    torch.testing.assert_close(batch["next_obs"][:, 0], i + 1)
    torch.testing.assert_close(batch["xi"][:, 0], 10 * i)
    torch.testing.assert_close(batch["done"], (i % 3 == 0).float())
    torch.testing.assert_close(batch["absorbing"], (i % 5 == 0).float())
    torch.testing.assert_close(batch["reward"], i / 2)
    torch.testing.assert_close(batch["reward"], batch["env_reward"])


def test_reward_fn_is_applied_to_exactly_the_sampled_features() -> None:
    buf = ReplayBuffer(100, OBS, ACT, MORPH, FEAT, seed=1)
    _fill(buf, 50)
    seen = {}

    def reward_fn(feat, next_feat, batch):
        seen["feat"], seen["next_feat"] = feat.clone(), next_feat.clone()
        return feat.sum(dim=1) - 0.5 * next_feat[:, 0]

    batch = buf.sample(32, reward_fn=reward_fn)
    torch.testing.assert_close(seen["feat"], batch["feat"])
    torch.testing.assert_close(seen["next_feat"], batch["next_feat"])
    i = batch["obs"][:, 0]
    torch.testing.assert_close(batch["feat"][:, 0], 2 * i)  # features of these transitions
    torch.testing.assert_close(batch["next_feat"][:, 0], 3 * i)
    torch.testing.assert_close(batch["reward"], FEAT * 2 * i - 1.5 * i)
    torch.testing.assert_close(batch["env_reward"], i / 2)  # stored reward still available


def test_reward_fn_with_wrong_shape_is_refused() -> None:
    buf = ReplayBuffer(10, OBS, ACT, MORPH, FEAT, seed=0)
    _fill(buf, 5)
    with pytest.raises(ValueError, match="reward_fn returned shape"):
        buf.sample(4, reward_fn=lambda f, nf, b: torch.zeros(4, 2))


def test_ring_buffer_keeps_the_newest_transitions() -> None:
    buf = ReplayBuffer(5, OBS, ACT, MORPH, FEAT, seed=0)
    _fill(buf, 7)
    assert len(buf) == 5 and buf.pos == 2
    assert sorted(buf.field("obs")[:, 0].tolist()) == [2, 3, 4, 5, 6]
    n = 8  # add_batch across the wrap point
    buf.add_batch(
        obs=np.arange(n, dtype=np.float32)[:, None].repeat(OBS, 1) + 100,
        action=np.zeros((n, ACT)),
        next_obs=np.zeros((n, OBS)),
        xi=np.zeros((n, MORPH)),
        done=np.zeros(n),
        env_reward=np.zeros(n),
        feat=np.zeros((n, FEAT)),
        next_feat=np.zeros((n, FEAT)),
    )
    assert len(buf) == 5
    assert sorted(buf.field("obs")[:, 0].tolist()) == [103, 104, 105, 106, 107]


def test_zero_width_fields_and_bad_widths() -> None:
    buf = ReplayBuffer(10, obs_dim=3, act_dim=1, seed=0)  # no ξ, no features
    buf.add(np.zeros(3), np.zeros(1), np.ones(3), None, False, 1.0)
    batch = buf.sample(2)
    assert batch["xi"].shape == (2, 0) and batch["feat"].shape == (2, 0)
    with pytest.raises(ValueError, match="'obs' has width 4, buffer expects 3"):
        buf.add(np.zeros(4), np.zeros(1), np.ones(3), None, False, 1.0)
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(10, 3, 1).sample(1)


def test_bytes_per_transition_for_the_cheetah() -> None:
    buf = ReplayBuffer(1000, obs_dim=17, act_dim=6, morph_dim=6, feat_dim=24)
    # 17 + 6 + 17 + 6 + 24 + 24 + 5 scalars = 99 float32.
    assert buf.bytes_per_transition == 396
    assert buf.nbytes == 396 * 1000  # 1.5 M transitions: 594 MB


def test_state_dict_roundtrip_through_npz_without_pickle(tmp_path) -> None:
    buf = ReplayBuffer(8, OBS, ACT, MORPH, FEAT, seed=3)
    _fill(buf, 11)  # wrapped
    buf.sample(4)  # advance the RNG
    path = tmp_path / "replay.npz"
    path.write_bytes(npz_bytes(buf.state_dict()))  # as checkpoints write it
    other = ReplayBuffer(8, OBS, ACT, MORPH, FEAT, seed=99)
    other.load_state_dict(load_npz(path))
    assert (other.size, other.pos) == (buf.size, buf.pos)
    for a, b in zip(buf.sample(6).values(), other.sample(6).values(), strict=True):
        torch.testing.assert_close(a, b)  # same storage and same RNG stream
    with np.load(path, allow_pickle=False) as data:
        assert {"obs", "feat", "rng_state", "pos"} <= set(data.files)


def test_load_into_a_larger_buffer_keeps_insertion_order() -> None:
    buf = ReplayBuffer(4, OBS, ACT, MORPH, FEAT, seed=0)
    _fill(buf, 6)  # holds 2..5, stored as [4, 5, 2, 3]
    big = ReplayBuffer(10, OBS, ACT, MORPH, FEAT, seed=0)
    big.load_state_dict(buf.state_dict())
    assert big.field("obs")[:, 0].tolist() == [2, 3, 4, 5] and big.pos == 4
    with pytest.raises(ValueError, match="field widths"):
        ReplayBuffer(10, OBS + 1, ACT, MORPH, FEAT).load_state_dict(buf.state_dict())


def test_checkpoint_from_before_the_step_reward_column_loads_with_zeros() -> None:
    """A replay saved before ``step_reward`` existed (older coil) resumes; the column is 0."""
    buf = ReplayBuffer(50, obs_dim=3, act_dim=2, morph_dim=1, feat_dim=2, seed=0)
    for i in range(10):
        buf.add(np.full(3, i), np.zeros(2), np.full(3, i + 1), np.zeros(1), False, float(i),
                np.zeros(2), np.ones(2), step_reward=7.0)  # fmt: skip
    old = buf.state_dict()
    del old["step_reward"]
    dims = json.loads(str(old["dims"]))
    del dims["step_reward"]
    old["dims"] = np.array(json.dumps(dims))
    fresh = ReplayBuffer(50, obs_dim=3, act_dim=2, morph_dim=1, feat_dim=2, seed=1)
    fresh.load_state_dict(old)
    np.testing.assert_array_equal(fresh.field("env_reward"), np.arange(10.0))
    np.testing.assert_array_equal(fresh.field("step_reward"), np.zeros(10))
    np.testing.assert_array_equal(buf.field("step_reward"), np.full(10, 7.0))
