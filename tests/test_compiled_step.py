"""The fused learning step (coil/train/compiled_step.py) against the eager reference path.

Same state, same replay draw, same generators: the losses, rewards and every updated weight of
the functional step (run eagerly, and compiled) match the eager ``Rewarder.update`` →
``update_auxiliary`` → ``reward`` → ``SAC.update`` sequence to float tolerance.
"""

from __future__ import annotations

import pytest
import torch

from coil.imitation import make_rewarder
from coil.rl.sac import SAC, SACConfig
from coil.train.compiled_step import LearningStep, compiler_missing

torch.set_num_threads(1)

OBS, ACT, XI, FEAT = 5, 2, 3, 4
HIDDEN = (32, 32)
SB, RB = 16, 24  # SAC and rewarder batches differ: the draw is max(SB, RB) long


def build(absorbing: bool, rewarder: str | None = "sail"):
    agent = SAC(OBS, ACT, XI, SACConfig(hidden_sizes=HIDDEN, absorbing=absorbing, seed=3))
    r = None
    if rewarder is not None:
        r = make_rewarder(rewarder, FEAT, act_dim=ACT, xi_dim=XI, hidden=HIDDEN,
                          inv_hidden=HIDDEN, vae_hidden=(16,), vae_latent=4, seed=5)  # fmt: skip
    return agent, r


def draw(seed: int, absorbing: bool) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    n = max(SB, RB)
    b = {
        "obs": torch.randn(n, OBS, generator=g),
        "action": torch.rand(n, ACT, generator=g) * 2 - 1,
        "next_obs": torch.randn(n, OBS, generator=g),
        "xi": torch.rand(n, XI, generator=g),
        "feat": torch.randn(n, FEAT, generator=g),
        "next_feat": torch.randn(n, FEAT, generator=g),
        "env_reward": torch.randn(n, generator=g),
        "done": (torch.rand(n, generator=g) < 0.1).float(),
        "absorbing": torch.zeros(n),
        "next_absorbing": torch.zeros(n),
    }
    if absorbing:
        b["next_absorbing"] = (torch.rand(n, generator=g) < 0.2).float()
        b["absorbing"] = b["next_absorbing"] * (torch.rand(n, generator=g) < 0.5).float()
    b["step_reward"] = b["env_reward"].clone()  # what PWIL stores; the fused step reads it
    b["reward"] = b["env_reward"]
    return b


DEMO_F = torch.randn(200, FEAT, generator=torch.Generator().manual_seed(11)) + 1.0
DEMO_N = DEMO_F + 0.1


def eager_step(agent, rewarder, drawn):
    """The loop's eager ``_learn`` body for one step (one update of each)."""
    r_stats = {}
    if rewarder is not None:
        idx = torch.randint(0, len(DEMO_F), (RB,))
        r_stats = dict(rewarder.update(DEMO_F[idx], DEMO_N[idx], drawn["feat"][:RB],
                                       drawn["next_feat"][:RB]))  # fmt: skip
        r_stats.update(rewarder.update_auxiliary(drawn))
    batch = {k: v[:SB] for k, v in drawn.items()}
    if rewarder is not None:
        batch["reward"] = rewarder.reward(batch["feat"], batch["next_feat"]).reshape(-1)
        extra = rewarder.actor_extra_loss()
    else:
        batch["reward"], extra = batch["step_reward"], None
    info = agent.update(batch, actor_extra_loss=extra)
    return r_stats, dict(info), batch["reward"]


def weights(agent, rewarder):
    out = [p.detach().clone() for p in agent.actor.parameters()]
    out += [p.detach().clone() for p in agent.critic.parameters()]
    out += [p.detach().clone() for p in agent.critic_target.parameters()]
    out.append(agent.log_alpha.detach().clone())
    if rewarder is not None:
        out += [p.detach().clone() for p in rewarder.critic.parameters()]
        out += [p.detach().clone() for p in rewarder.g_inv.parameters()]
    return out


def compare(mode, absorbing, rewarder_name, steps=3):
    torch.manual_seed(0)
    ref_agent, ref_r = build(absorbing, rewarder_name)
    torch.manual_seed(0)
    agent, r = build(absorbing, rewarder_name)
    step = LearningStep(agent, r, DEMO_F, DEMO_N, SB, RB, mode=mode)
    for i in range(steps):
        drawn = draw(i, absorbing)
        torch.manual_seed(100 + i)
        ref_r_stats, ref_info, ref_reward = eager_step(ref_agent, ref_r, drawn)
        torch.manual_seed(100 + i)
        r_info, info, reward = step(drawn)
        torch.testing.assert_close(reward, ref_reward, rtol=1e-4, atol=1e-5)
        got = dict(info)
        assert got.keys() == ref_info.keys()
        for k in ref_info:
            assert got[k] == pytest.approx(ref_info[k], rel=1e-4, abs=1e-5), k
        if r is not None:
            got_r = dict(r_info)
            assert got_r.keys() == ref_r_stats.keys()
            for k in ref_r_stats:
                assert got_r[k] == pytest.approx(ref_r_stats[k], rel=1e-4, abs=1e-5), k
        for a, b in zip(weights(agent, r), weights(ref_agent, ref_r), strict=True):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    # same RNG streams consumed, same bookkeeping
    assert torch.equal(agent.generator.get_state(), ref_agent.generator.get_state())
    assert agent.num_updates == ref_agent.num_updates
    if r is not None:
        assert torch.equal(r.generator.get_state(), ref_r.generator.get_state())
        torch.testing.assert_close(r._last_expert_in, ref_r._last_expert_in)
        mine, ref = agent.actor_optimizer.state_dict(), ref_agent.actor_optimizer.state_dict()
        assert mine["state"].keys() == ref["state"].keys()


@pytest.mark.parametrize("absorbing", [False, True])
@pytest.mark.parametrize("rewarder", ["sail", None])
def test_functional_step_matches_eager(absorbing, rewarder):
    compare(None, absorbing, rewarder)


@pytest.mark.slow  # one compilation: tens of seconds on a loaded 2-core machine
@pytest.mark.skipif(bool(compiler_missing()), reason=compiler_missing() or "ok")
def test_compiled_step_matches_eager():
    compare("default", True, "sail")


@pytest.mark.slow
@pytest.mark.skipif(bool(compiler_missing()), reason=compiler_missing() or "ok")
def test_compiled_run_reproduces_itself_after_sigkill_and_resume(gait_demos, tmp_path):
    """A ``compile: on`` run (SAIL, fixed body) SIGKILLed after its 4th checkpoint and resumed
    writes the same outputs as the same run uninterrupted (the pattern of test_experiment)."""
    import json
    import os
    import subprocess

    from helpers import EPISODE, assert_same_outputs, kill_after_checkpoint, tiny_config, train_cmd

    config = tiny_config("sail", steps=8 * EPISODE)
    config = config.replace(compile="on")
    config_file = tmp_path / "tiny.json"
    config.save(config_file)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    full, cut = tmp_path / "full", tmp_path / "cut"
    proc = subprocess.Popen(
        train_cmd(gait_demos, config_file, cut, "sail"),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    reference = subprocess.Popen(
        train_cmd(gait_demos, config_file, full, "sail"),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    # each process compiles the step once (tens of seconds)
    kill_after_checkpoint(proc, cut, episodes=4, timeout_s=900)
    assert not (cut / "summary.json").exists(), "the run finished before it was killed"
    subprocess.run(
        train_cmd(gait_demos, config_file, cut, "sail", resume=True),
        check=True,
        env=env,
        capture_output=True,
    )
    _, err = reference.communicate(timeout=900)
    assert reference.returncode == 0, err.decode()[-2000:]
    assert_same_outputs(full, cut, n_episodes=8)
    assert json.loads((full / "config.json").read_text())["compile"] == "on"
