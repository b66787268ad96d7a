"""Imitation rewarders: GAIL (AIRL reward), SAIL (critic, β-VAE, inverse dynamics, prior), PWIL,
the pre-training cache and the shared interface. Small synthetic problems, one CPU thread."""

from __future__ import annotations

import io
import math
import warnings

import numpy as np
import pytest
import torch
from torch import nn

import coil.io
from coil.demos.format import Demonstrations
from coil.imitation import (
    GAIL,
    SAIL,
    InverseDynamics,
    NextStateVAE,
    Rewarder,
    array_hash,
    cache_key,
    gradient_penalty,
    load_or_train,
    make_rewarder,
    pretrain_key_parts,
    pretrain_vae,
    rewarder_names,
)

torch.set_num_threads(1)

F = 4  # feature dimension of the toy problems
SMALL = (64, 64)  # hidden sizes that keep the tests fast


def gaussians(n: int, mean: float, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, F, generator=g) + mean


def train_adversary(rewarder: Rewarder, steps: int, batch: int = 64) -> None:
    """Demonstrations ~ N(+1.5, I), imitator ~ N(−1.5, I): separable up to tails."""
    for i in range(steps):
        e = gaussians(2 * batch, 1.5, 2 * i)
        a = gaussians(2 * batch, -1.5, 2 * i + 1)
        rewarder.update(e[:batch], e[batch:], a[:batch], a[batch:])


def roundtrip(state: dict) -> dict:
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


# ----- gradient penalty -------------------------------------------------------------------
def test_gradient_penalty_zero_for_unit_slope_linear_critic() -> None:
    critic = nn.Linear(F, 1)
    with torch.no_grad():
        critic.weight.copy_(torch.tensor([[1.0, -2.0, 0.5, 3.0]]))
        critic.weight.div_(critic.weight.norm())
    real, fake = gaussians(128, 1.0, 0), gaussians(128, -1.0, 1)
    assert gradient_penalty(critic, real, fake).item() < 1e-6
    with torch.no_grad():
        critic.weight.mul_(2.0)  # slope 2: (2 − 1)² = 1 everywhere
    gp = gradient_penalty(critic, real, fake)
    assert gp.item() == pytest.approx(1.0, abs=1e-5)
    assert gp.requires_grad  # usable inside a loss


# ----- GAIL -------------------------------------------------------------------------------
def test_airl_reward_is_the_log_odds_the_labels_pin_down() -> None:
    """reward = log ψ − log(1 − ψ), ψ = P(demonstrator), checked against a value the training
    fixes independently of the code that computes it: on separable data the cross-entropy with
    labels 0.8 / 0.2 is minimised by ψ = 0.8 on demonstrations and 0.2 on the imitator, so the
    AIRL reward tends to +log 4 and −log 4 (a GAIL reward log ψ would give −0.22 and −1.61, a
    sign flip the opposite, a probability 0.8 / 0.2). ``reward_scale`` multiplies it exactly."""
    rewards = {}
    for scale in (1.0, 2.0):
        gail = make_rewarder("gail", F, hidden=SMALL, dropout=0.0, reward_scale=scale, seed=0)
        train_adversary(gail, 200)
        demo_like = gail.reward(gaussians(512, 0.0, 70), gaussians(512, 1.5, 71))
        agent_like = gail.reward(gaussians(512, 0.0, 72), gaussians(512, -1.5, 73))
        rewards[scale] = demo_like, agent_like
    demo_like, agent_like = rewards[1.0]
    assert float(demo_like.median()) == pytest.approx(math.log(4), abs=0.15)
    assert float(agent_like.median()) == pytest.approx(-math.log(4), abs=0.15)
    for unscaled, scaled in zip(rewards[1.0], rewards[2.0], strict=True):
        torch.testing.assert_close(scaled, 2.0 * unscaled)


def test_gail_reward_is_deterministic_despite_dropout() -> None:
    gail = make_rewarder("gail", F, seed=0)  # dropout 0.5 in training
    train_adversary(gail, 5)
    feat, nxt = gaussians(32, 0.0, 7), gaussians(32, 0.5, 8)
    assert gail.disc.training
    assert torch.equal(gail.reward(feat, nxt), gail.reward(feat, nxt))
    assert gail.disc.training  # scoring does not leave the discriminator in eval mode


def test_gail_scores_demonstration_like_features_higher() -> None:
    gail = make_rewarder("gail", F, seed=1)
    train_adversary(gail, 150)
    demo_like = gail.reward(gaussians(512, 0, 50), gaussians(512, 1.5, 51)).mean()
    agent_like = gail.reward(gaussians(512, 0, 52), gaussians(512, -1.5, 53)).mean()
    # Labels 0.8/0.2 bound the optimal logits at ±log 4, a gap of at most 2.77.
    assert demo_like - agent_like > 1.5


def test_gail_transitions_and_gradient_penalty_option() -> None:
    gail = make_rewarder("gail", F, use_transitions=True, grad_penalty=10.0, hidden=SMALL, seed=2)
    assert gail.input_dim == 2 * F
    stats = gail.update(*(gaussians(16, m, s) for s, m in enumerate([1, 1, -1, -1])))
    assert stats["disc_gp"] > 0 and math.isfinite(stats["disc_loss"])
    assert gail.reward(gaussians(5, 0, 9), gaussians(5, 0, 10)).shape == (5,)


# ----- SAIL critic reward -----------------------------------------------------------------
def test_sail_critic_reward_higher_for_demo_like_features() -> None:
    sail = make_rewarder("sail", F, hidden=SMALL, seed=3)
    sail.set_demonstrations(gaussians(256, 1.5, 60), gaussians(256, 1.5, 61))
    train_adversary(sail, 150)
    demo_like, agent_like = gaussians(256, 1.5, 62), gaussians(256, -1.5, 63)
    nxt = torch.cat([demo_like, agent_like])
    reward = sail.reward(torch.zeros_like(nxt), nxt)
    assert reward[:256].mean() - reward[256:].mean() > 1.0

    # The documented formula: batch z-score of the critic, plus 1 (m_E cancels).
    with torch.no_grad():
        c = sail.critic_values(sail.inputs(None, nxt))
    expected = (c - c.mean()) / (c.std() + 1e-8) + 1
    assert torch.allclose(reward, expected, atol=1e-5)
    assert reward.mean().item() == pytest.approx(1.0, abs=1e-5)

    # "demo": demonstration-like states score about 1, imitator-like ones lower.
    sail.config.reward_standardize = "demo"
    demo_mode = sail.reward(torch.zeros_like(nxt), nxt)
    assert demo_mode[:256].mean().item() == pytest.approx(1.0, abs=0.3)
    assert demo_mode[256:].mean() < 0.0
    sail.config.reward_standardize = "none"
    raw = sail.reward(torch.zeros_like(nxt), nxt)
    assert torch.allclose(raw, c - sail.demo_critic_mean, atol=1e-5)


# ----- SAIL prior models ------------------------------------------------------------------
def rotating_point(episodes: int, steps: int, seed: int) -> list[np.ndarray]:
    """A point on a circle turning 0.1 rad per step; radius and phase vary per episode."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(episodes):
        r, th = rng.uniform(0.5, 1.5), rng.uniform(0, 2 * np.pi)
        angles = th + 0.1 * np.arange(steps)
        out.append(np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1))
    return out


def test_vae_predicts_next_state_better_than_mean_predictor() -> None:
    torch.manual_seed(0)
    train = Demonstrations(rotating_point(20, 100, 0), ("p/x", "p/z"), 0.05)
    test_feat, test_next = Demonstrations(
        rotating_point(5, 100, 1), ("p/x", "p/z"), 0.05
    ).transitions()
    vae = NextStateVAE(2)
    summary = pretrain_vae(vae, train, epochs=60, batch=128, patience=10)
    assert summary["best_epoch"] >= 0 and summary["best_val_mse"] < 1.0
    with torch.no_grad():
        pred = vae.predict(test_feat).numpy()
    mse_vae = np.mean((pred - test_next) ** 2)
    mse_mean = np.mean((train.transitions()[1].mean(0) - test_next) ** 2)
    assert mse_vae / mse_mean < 0.5


def linear_system(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """s' = A s + B a with a ~ U[−1, 1]² and an irrelevant ξ."""
    rng = np.random.default_rng(seed)
    a_mat = np.eye(F) + 0.1 * rng.standard_normal((F, F))
    b_mat = rng.standard_normal((F, 2))
    s = rng.standard_normal((n, F))
    act = rng.uniform(-1, 1, (n, 2))
    xi = rng.uniform(0.5, 2.0, (n, 1))
    return s, s @ a_mat.T + act @ b_mat.T, xi, act


def test_inverse_dynamics_recovers_actions_of_linear_system() -> None:
    torch.manual_seed(0)
    s, s2, xi, act = linear_system(3000, 0)
    model = InverseDynamics(F, 2, xi_dim=1, hidden=(128, 128), lr=1e-3)
    summary = model.fit(s[:2500], s2[:2500], xi[:2500], act[:2500], 40, 128)
    assert summary["loss"][-1] < summary["loss"][0]
    with torch.no_grad():
        pred = model(*(torch.as_tensor(x[2500:], dtype=torch.float32) for x in (s, s2, xi)))
    mse = np.mean((pred.numpy() - act[2500:]) ** 2)
    assert mse < 0.01 * act.var()
    batch = {
        k: torch.as_tensor(v[:64], dtype=torch.float32)
        for k, v in zip(["feat", "next_feat", "xi", "action"], (s, s2, xi, act), strict=True)
    }
    assert model.update(batch)["inv_dyn_loss"] < 0.01  # fmt: skip


def test_policy_prior_loss_moves_only_the_policy() -> None:
    # The reduction set explicitly: the test does not depend on which one is the default.
    sail = SAIL(F, make_rewarder("sail", F, prior_reduction="sum").config, act_dim=2, xi_dim=1)
    batch = {"feat": gaussians(8, 0, 1), "next_feat": gaussians(8, 0, 2), "xi": torch.ones(8, 1)}
    mean_action = torch.zeros(8, 2, requires_grad=True)
    loss_fn = sail.actor_extra_loss()
    assert loss_fn is not None
    loss = loss_fn(batch, mean_action)
    loss.backward()
    assert mean_action.grad is not None and mean_action.grad.abs().sum() > 0
    params = [*sail.vae.parameters(), *sail.g_inv.parameters(), *sail.critic.parameters()]
    assert all(p.grad is None for p in params)
    with torch.no_grad():
        target = sail.g_inv(batch["feat"], sail.vae.predict(batch["feat"]), batch["xi"])
    assert loss.item() == pytest.approx((target**2).sum(-1).mean().item(), rel=1e-5)
    assert sail.policy_prior_loss(batch, target).item() == pytest.approx(0.0, abs=1e-10)
    sail.config.prior_reduction, sail.config.vae_scaler = "mean", 3.0
    assert sail.policy_prior_loss(batch, mean_action).item() == pytest.approx(
        1.5 * loss.item(), rel=1e-5
    )
    assert "inv_dyn_loss" in sail.update_auxiliary({**batch, "action": torch.zeros(8, 2)})
    assert SAIL(F).actor_extra_loss() is None  # no act_dim: reward only


# ----- PWIL -------------------------------------------------------------------------------
def test_pwil_greedy_coupling_by_hand() -> None:
    pwil = make_rewarder("pwil", 1, normalize_features=False, episode_length=2)
    pwil.set_demonstrations(None, torch.tensor([[0.0], [10.0]]))
    # Step mass 1/2 goes to the atom at 0 (distance 1); the next one must travel to 10.
    r = pwil.episode_rewards(torch.tensor([[1.0], [1.0]]))
    assert r.tolist() == pytest.approx([5 * math.exp(-5 * 2 * 0.5), 5 * math.exp(-5 * 2 * 4.5)])
    # Four atoms of mass 1/4, steps of mass 1/2: each step takes its two nearest live atoms.
    pwil = make_rewarder("pwil", 1, normalize_features=False, episode_length=2)
    pwil.set_demonstrations(None, torch.tensor([[0.0], [2.0], [10.0], [12.0]]))
    r = pwil.episode_rewards(torch.tensor([[0.0], [0.0]]))
    assert r.tolist() == pytest.approx([5 * math.exp(-10 * 0.5), 5 * math.exp(-10 * 5.5)])
    with pytest.warns(UserWarning, match="used up"):
        assert pwil.step_reward(torch.tensor([0.0])) == 0.0


def test_pwil_rewards_states_near_the_demonstrations() -> None:
    demo = torch.from_numpy(np.concatenate(rotating_point(1, 201, 3))).float()
    demo = torch.cat([demo, demo.roll(1, 0)], dim=1)  # F = 4
    pwil = make_rewarder("pwil", F, episode_length=200)
    pwil.set_demonstrations(demo[:-1], demo[1:])
    exact = pwil.episode_rewards(demo[1:])
    assert torch.allclose(exact, torch.full_like(exact, 5.0))  # zero cost: α everywhere
    noise = 0.05 * torch.randn(200, F, generator=torch.Generator().manual_seed(0))
    near = pwil.episode_rewards(demo[1:] + noise).mean()
    far = pwil.episode_rewards(demo[1:] + 1.0).mean()
    assert near > far + 1.0
    # Stored, not recomputed: the sampling-time contract.
    assert not pwil.rewards_at_sampling_time and GAIL.rewards_at_sampling_time
    with pytest.raises(NotImplementedError, match="step_reward"):
        pwil.reward(demo[:2], demo[:2])
    stored = torch.tensor([1.0, 2.0])
    assert torch.equal(pwil.as_reward_fn()(demo[:2], demo[:2], {"step_reward": stored}), stored)


# ----- cache ------------------------------------------------------------------------------
def demos_with(values: list[np.ndarray]) -> Demonstrations:
    return Demonstrations(values, ("p/x", "p/z"), 0.05, provenance={"env": "Cheetah-v0"})


def test_cache_key_follows_demonstration_content(tmp_path) -> None:
    a, b = demos_with(rotating_point(3, 30, 0)), demos_with(rotating_point(3, 30, 1))
    settings = {"latent_dim": 64, "epochs": 5}
    key_a = cache_key(pretrain_key_parts("vae", a, "cheetah2", settings, seed=0))
    key_b = cache_key(pretrain_key_parts("vae", b, "cheetah2", settings, seed=0))
    assert key_a != key_b  # same env name, different demonstrations
    assert key_a != cache_key(pretrain_key_parts("vae", a, "cheetah3", settings, seed=0))
    assert key_a != cache_key(pretrain_key_parts("vae", a, "cheetah2", settings, seed=1))
    assert key_a == cache_key(pretrain_key_parts("vae", a, "cheetah2", dict(settings), seed=0))
    with pytest.raises(ValueError, match="demo_hash"):
        cache_key({"env": "Cheetah-v0"})
    assert array_hash(np.zeros(3)) != array_hash(np.zeros(4))

    calls = []

    def train() -> dict:
        calls.append(1)
        return {"w": torch.randn(3, 3), "n": 7}

    parts = pretrain_key_parts("vae", a, "cheetah2", settings, seed=0)
    first, hit1 = load_or_train(parts, train, tmp_path)
    second, hit2 = load_or_train(parts, train, tmp_path)
    assert (hit1, hit2) == (False, True) and len(calls) == 1
    assert torch.equal(first["w"], second["w"]) and second["n"] == 7


def test_an_interrupted_cache_write_leaves_the_previous_entry(tmp_path, monkeypatch) -> None:
    parts = pretrain_key_parts("vae", demos_with(rotating_point(3, 30, 0)), "b", {}, seed=0)
    load_or_train(parts, lambda: {"w": torch.zeros(2)}, tmp_path)
    entry = tmp_path / f"{cache_key(parts)}.pt"
    before = entry.read_bytes()
    (tmp_path / f"{cache_key(parts)}.sha256").unlink()  # unrecorded: rebuilt on the next load

    def killed(*args) -> None:
        raise OSError("killed mid-write")

    monkeypatch.setattr(coil.io.os, "replace", killed)
    with pytest.raises(OSError, match="killed"):
        load_or_train(parts, lambda: {"w": torch.ones(2)}, tmp_path)
    assert entry.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([entry.name, entry.stem + ".json"])


def test_sail_pretrained_vae_loads_back_identically(tmp_path) -> None:
    demos = demos_with(rotating_point(4, 40, 2))
    kw = dict(vae_hidden=(32,), vae_latent=8, hidden=SMALL)
    first, second = make_rewarder("sail", 2, seed=0, **kw), make_rewarder("sail", 2, seed=1, **kw)
    assert not first.pretrain_vae(demos, 3, 64, seed=0, cache_dir=str(tmp_path), body="b")
    assert second.pretrain_vae(demos, 3, 64, seed=0, cache_dir=str(tmp_path), body="b")
    x = torch.as_tensor(demos.transitions()[0], dtype=torch.float32)
    with torch.no_grad():
        assert torch.equal(first.vae.predict(x), second.vae.predict(x))


# ----- state, registry, options -----------------------------------------------------------
def test_state_dict_roundtrips_with_weights_only() -> None:
    demo_f, demo_n = gaussians(64, 1.5, 70), gaussians(64, 1.5, 71)
    builders = {
        "gail": lambda: make_rewarder("gail", F, hidden=SMALL, normalize_features=True, seed=4),
        "sail": lambda: make_rewarder("sail", F, hidden=SMALL, act_dim=2, xi_dim=1, seed=5),
    }
    feat, nxt = gaussians(16, 0, 72), gaussians(16, 0.5, 73)
    for name, build in builders.items():
        original = build()
        original.fit_normalizer(demo_f)
        original.set_demonstrations(demo_f, demo_n)
        train_adversary(original, 3, batch=16)
        restored = Rewarder.from_state_dict(roundtrip(original.state_dict()))
        assert type(restored) is type(original), name
        assert torch.equal(restored.reward(feat, nxt), original.reward(feat, nxt)), name
        # Optimiser moments and RNG came along: the next step is identical too.
        for r in (original, restored):
            torch.manual_seed(0)
            train_adversary(r, 1, batch=16)
        assert torch.equal(restored.reward(feat, nxt), original.reward(feat, nxt)), name

    pwil = make_rewarder("pwil", F, episode_length=64)
    pwil.set_demonstrations(demo_f, demo_n)
    pwil.step_reward(demo_n[0])
    clone = make_rewarder("pwil", F, episode_length=64)
    clone.load_state_dict(roundtrip(pwil.state_dict()))
    assert clone.step_reward(demo_n[1]) == pwil.step_reward(demo_n[1])


def test_registry_and_options() -> None:
    assert rewarder_names() == ("gail", "pwil", "sail")
    with pytest.raises(ValueError, match="gail, pwil, sail"):
        make_rewarder("airl", F)
    assert make_rewarder("GAIL", F, dropout=0.0, hidden=SMALL).config.dropout == 0.0
    with pytest.raises(TypeError, match="unexpected keyword argument 'not_an_option'"):
        make_rewarder("gail", F, not_an_option=1)
    with pytest.raises(ValueError, match="reward_standardize='median'; valid: .*'batch'"):
        make_rewarder("sail", F, reward_standardize="median")
    with pytest.raises(ValueError, match="shape"):
        make_rewarder("gail", F).reward(torch.zeros(3, F + 1), torch.zeros(3, F + 1))

    gail = make_rewarder("gail", F, normalize_features=True, hidden=SMALL)
    with pytest.raises(RuntimeError, match="fit_normalizer"):
        gail.reward(torch.zeros(2, F), torch.zeros(2, F))
    demo = gaussians(500, 3.0, 80) * 2.0
    gail.fit_normalizer(demo)
    z = gail.inputs(None, demo)
    assert z.mean(0).abs().max() < 1e-4 and (z.std(0, correction=0) - 1).abs().max() < 1e-4


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_rewarders_run_on_cuda() -> None:
    dev = "cuda"
    feats = [gaussians(32, m, s).to(dev) for s, m in enumerate([1, 1, -1, -1])]
    for name in ("gail", "sail"):
        r = make_rewarder(name, F, hidden=SMALL, normalize_features=True, device=dev,
                          **({"act_dim": 2, "xi_dim": 1} if name == "sail" else {}))  # fmt: skip
        r.fit_normalizer(feats[0])
        r.set_demonstrations(feats[0], feats[1])
        r.update(*feats)
        assert r.reward(feats[2], feats[3]).device.type == "cuda"
    batch = {"feat": feats[2], "next_feat": feats[3], "xi": torch.ones(32, 1, device=dev),
             "action": torch.zeros(32, 2, device=dev)}  # fmt: skip
    assert math.isfinite(r.update_auxiliary(batch)["inv_dyn_loss"])
    loss = r.policy_prior_loss(batch, torch.zeros(32, 2, device=dev, requires_grad=True))
    assert loss.device.type == "cuda"
    pwil = make_rewarder("pwil", F, episode_length=32, device=dev)
    pwil.set_demonstrations(feats[0], feats[1])
    assert pwil.step_reward(feats[1][0]) == pytest.approx(5.0, rel=1e-5)
    r.vae.fit(feats[0], feats[1], epochs=2, batch=16)
    r.g_inv.fit(feats[0], feats[1], torch.ones(32, 1, device=dev), torch.zeros(32, 2), 2, 16)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert r.vae.predict(feats[0]).device.type == "cuda"
