"""SAC: learning, entropy tuning, checkpoints, input checks (its training loop: test_expert.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from coil.rl import SAC, ReplayBuffer, SACConfig

RNG = np.random.default_rng(0)
SMALL = SACConfig(batch_size=64, hidden_sizes=(32, 32), seed=0)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny networks gain nothing from a second thread, and on a shared machine a thread pool
    waiting for a descheduled worker makes every small op ten times slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _random_batch(n: int, obs_dim: int, act_dim: int, morph_dim: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(n, obs_dim, generator=g),
        "next_obs": torch.randn(n, obs_dim, generator=g),
        "xi": torch.rand(n, morph_dim, generator=g),
        "action": torch.rand(n, act_dim, generator=g) * 2 - 1,
        "reward": torch.randn(n, generator=g),
        "done": (torch.rand(n, generator=g) < 0.1).float(),
    }


def test_defaults_are_the_papers_appendix() -> None:
    cfg = SACConfig()
    assert (cfg.batch_size, cfg.gamma, cfg.hidden_sizes) == (1024, 0.97, (200, 200, 200))
    assert (cfg.lr, cfg.tau, cfg.critic_weight_decay) == (3e-4, 0.005, 1e-5)
    assert cfg.updates_per_step == 1 and cfg.learn_alpha
    agent = SAC(17, 6, 6)
    assert agent.target_entropy == -6.0
    assert agent.critic_optimizer.param_groups[0]["weight_decay"] == 1e-5
    assert agent.actor_optimizer.param_groups[0]["weight_decay"] == 0


def test_act_shapes_and_bounds() -> None:
    agent = SAC(5, 2, 3, SMALL)
    xi = np.array([0.1, 0.2, 0.3])
    single = agent.act(np.zeros(5), xi)
    assert single.shape == (2,) and single.dtype == np.float32
    batch = agent.act(RNG.standard_normal((7, 5)), xi)  # one ξ shared by the batch
    assert batch.shape == (7, 2) and np.all(np.abs(batch) <= 1)
    per_row = agent.act(RNG.standard_normal((7, 5)), RNG.random((7, 3)), deterministic=True)
    assert per_row.shape == (7, 2)
    assert SAC(3, 1, 0, SMALL).act(np.zeros(3)).shape == (1,)  # ξ optional without morphology


def test_act_rejects_bad_widths() -> None:
    agent = SAC(5, 2, 3, SMALL)
    with pytest.raises(ValueError, match=r"obs has shape \(4,\).*obs_dim=5"):
        agent.act(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match=r"xi has shape \(1, 2\).*morph_dim=3"):
        agent.act(np.zeros(5), np.zeros(2))
    with pytest.raises(ValueError, match="xi is required"):
        agent.act(np.zeros(5))
    with pytest.raises(ValueError, match="xi has 3 rows but obs has 2"):
        agent.act(np.zeros((2, 5)), np.zeros((3, 3)))
    batch = _random_batch(8, 5, 2, 3)
    batch["action"] = torch.zeros(8, 3)
    with pytest.raises(
        ValueError, match=r"batch\['action'\] has shape \(8, 3\), expected \(N, 2\)"
    ):
        agent.update(batch)


def test_update_reports_stats_and_changes_weights() -> None:
    agent = SAC(5, 2, 3, SMALL)
    target_before = [p.clone() for p in agent.critic_target.parameters()]
    actor_before = [p.clone() for p in agent.actor.parameters()]
    info = agent.update(_random_batch(64, 5, 2, 3))
    stats = dict(info)
    assert {"critic_loss", "actor_loss", "alpha", "alpha_loss", "entropy", "q_mean"} <= set(stats)
    assert all(isinstance(v, float) and np.isfinite(v) for v in stats.values())
    assert stats["alpha"] == pytest.approx(1.0)  # α used in this update: the initial one
    assert agent.alpha != 1.0
    assert all(
        not torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters(), strict=True)
    )
    for before, target, online in zip(
        target_before, agent.critic_target.parameters(), agent.critic.parameters(), strict=True
    ):  # Polyak: target moved by τ toward the new online weights
        torch.testing.assert_close(target, before + SMALL.tau * (online - before))


def test_q_value_is_the_min_of_the_twin_critics_at_the_mean_action() -> None:
    agent = SAC(5, 2, 3, SMALL)
    obs, xi = torch.randn(9, 5), torch.rand(9, 3)
    q = agent.q_value(obs, xi)
    assert q.shape == (9,) and not q.requires_grad
    x = torch.cat([obs, xi], dim=1)
    mean = torch.tanh(agent.actor.net(x)[:, :2])
    expected = agent.critic(torch.cat([x, mean], dim=1)).squeeze(-1).min(dim=0).values
    torch.testing.assert_close(q, expected.detach())
    assert agent.q_value(obs[0].numpy(), xi[0].numpy()).shape == (1,)


def test_actor_extra_loss_sees_the_mean_action_and_shapes_the_policy() -> None:
    agent = SAC(3, 2, 0, SACConfig(batch_size=64, hidden_sizes=(32, 32), lr=3e-3, seed=1))
    shapes = []

    def prior(batch, mean_action):
        shapes.append(tuple(mean_action.shape))
        return 100.0 * (mean_action - 0.5).square().sum(dim=1).mean()

    for i in range(150):
        info = agent.update(_random_batch(64, 3, 2, 0, seed=i), actor_extra_loss=prior)
    assert shapes[0] == (64, 2) and "actor_extra_loss" in info
    actions = agent.act(RNG.standard_normal((20, 3)), deterministic=True)
    np.testing.assert_allclose(actions, 0.5, atol=0.1)


def test_entropy_tuning_drives_entropy_to_its_target() -> None:
    """A one-step bandit, reward -10‖a - 0.3‖²: without tuning the entropy would settle where
    α balances the reward; with tuning α moves until the entropy equals the target."""
    torch.manual_seed(0)
    act_dim, target = 2, -2.0
    cfg = SACConfig(batch_size=256, hidden_sizes=(32, 32), lr=3e-3, init_alpha=1.0, seed=0)
    agent = SAC(1, act_dim, 0, cfg)
    assert agent.target_entropy == target
    entropies, alphas = [], []
    for _ in range(1500):
        action = torch.rand(256, act_dim) * 2 - 1
        batch = {
            "obs": torch.zeros(256, 1),
            "next_obs": torch.zeros(256, 1),
            "action": action,
            "reward": -10.0 * (action - 0.3).square().sum(dim=1),
            "done": torch.ones(256),
        }
        info = agent.update(batch)
        entropies.append(info["entropy"])
        alphas.append(info["alpha"])
    assert entropies[0] > target + 1.5  # starts near-uniform, far above the target
    assert abs(np.mean(entropies[-100:]) - target) < 0.35
    assert alphas[-1] < 0.2 * alphas[0]
    np.testing.assert_allclose(agent.act(np.zeros(1), deterministic=True), 0.3, atol=0.1)


def test_checkpoint_roundtrip_gives_identical_actions_and_updates(tmp_path) -> None:
    agent = SAC(5, 2, 3, SMALL)
    for i in range(3):
        agent.update(_random_batch(64, 5, 2, 3, seed=i))
    path = tmp_path / "sac.pt"
    agent.save(path)
    state = torch.load(path, weights_only=True)  # plain data only
    assert state["config"]["hidden_sizes"] == [32, 32]
    loaded = SAC.load(path)
    obs, xi = RNG.standard_normal((6, 5)), RNG.random((6, 3))
    np.testing.assert_array_equal(
        agent.act(obs, xi, deterministic=True), loaded.act(obs, xi, deterministic=True)
    )
    # The generator state travels with the checkpoint, and reseeding agrees too.
    np.testing.assert_array_equal(agent.act(obs, xi), loaded.act(obs, xi))
    agent.seed(123)
    loaded.seed(123)
    np.testing.assert_array_equal(agent.act(obs, xi), loaded.act(obs, xi))
    # Optimiser moments and log α were restored: the next update is identical as well.
    batch = _random_batch(64, 5, 2, 3, seed=10)
    assert dict(agent.update(batch)) == dict(loaded.update(batch))
    for a, b in zip(agent.critic.parameters(), loaded.critic.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert loaded.num_updates == agent.num_updates == 4


def test_loading_a_checkpoint_for_other_shapes_is_refused(tmp_path) -> None:
    path = tmp_path / "cheetah.pt"
    SAC(17, 6, 6, SMALL).save(path)
    other = SAC(13, 6, 6, SMALL)
    with pytest.raises(ValueError, match=r"checkpoint has obs_dim=17.*expects obs_dim=13"):
        other.load_state_dict(torch.load(path, weights_only=True))
    with pytest.raises(ValueError, match=r"morph_dim=6.*expects .*morph_dim=4"):
        SAC(17, 6, 4, SMALL).load_state_dict(torch.load(path, weights_only=True))


def test_absorbing_flag_adds_one_input() -> None:
    cfg = SACConfig(batch_size=32, hidden_sizes=(16,), absorbing=True)
    agent = SAC(4, 2, 1, cfg)
    assert agent.in_dim == 4 + 1 + 1
    assert agent.act(np.zeros(4), np.zeros(1), absorbing=1.0).shape == (2,)
    batch = _random_batch(32, 4, 2, 1)
    batch["next_absorbing"] = (torch.rand(32) < 0.5).float()
    assert np.isfinite(agent.update(batch)["critic_loss"])
    assert agent.q_value(torch.zeros(3, 4), torch.zeros(3, 1), torch.ones(3)).shape == (3,)


def test_bfloat16_hidden_layers_keep_float32_values_and_weights() -> None:
    cfg = SACConfig(batch_size=64, hidden_sizes=(32, 32), hidden_dtype="bfloat16")
    agent = SAC(5, 2, 3, cfg)
    info = agent.update(_random_batch(64, 5, 2, 3))
    assert np.isfinite(info["critic_loss"])
    assert agent.q_value(torch.zeros(4, 5), torch.zeros(4, 3)).dtype == torch.float32
    assert all(p.dtype == torch.float32 for p in agent.critic.parameters())
    assert agent.act(np.zeros(5), np.zeros(3)).dtype == np.float32
    with pytest.raises(ValueError, match="hidden_dtype"):
        SAC(5, 2, 3, SACConfig(hidden_dtype="float16"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_runs_on_cuda(tmp_path) -> None:
    agent = SAC(5, 2, 3, SACConfig(batch_size=64, hidden_sizes=(32, 32), device="cuda"))
    buf = ReplayBuffer(100, 5, 2, 3, seed=0)
    for _ in range(100):
        buf.add(RNG.standard_normal(5), np.zeros(2), RNG.standard_normal(5), np.ones(3), False, 1.0)
    info = agent.update(buf.sample(64, device="cuda"))
    assert np.isfinite(info["critic_loss"])
    assert agent.q_value(np.zeros((4, 5)), np.zeros(3)).device.type == "cuda"
    agent.save(tmp_path / "gpu.pt")
    cpu = SAC.load(tmp_path / "gpu.pt", device="cpu")
    obs = RNG.standard_normal((3, 5))
    np.testing.assert_allclose(
        cpu.act(obs, np.ones(3), True), agent.act(obs, np.ones(3), True), atol=1e-5
    )
