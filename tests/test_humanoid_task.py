"""The humanoid tasks through the real loop: shipped CMU demonstrations, the paper's φ (with the
head marker), DAC absorbing states in the replay, and SAIL's pre-trained policy prior."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.runs.logger import read_table
from coil.tasks import SHIPPED_DEMOS, TASKS
from coil.train.loop import CoImitation

EPISODE = 40  # random actions topple the humanoid in ~20-30 steps: most episodes terminate


def humanoid_config(method: str = "coil", steps: int = 6 * EPISODE) -> RunConfig:
    config = RunConfig(task="humanoid-jog", method=method, seed=1)
    bo = {"bo.num_restarts": 2, "bo.raw_samples": 16, "bo.maxiter": 20}
    return config.with_overrides(
        {
            **(bo if method == "coil" else {}),
            "schedule.total_steps": steps,
            "schedule.max_episode_steps": EPISODE,
            "schedule.random_action_steps": EPISODE,
            "schedule.rewarder_warmup_steps": 2 * EPISODE,
            "schedule.morphology_warmup_steps": 2 * EPISODE,
            "schedule.episodes_per_morphology": 2,
            "schedule.eval_every_episodes": 4,
            "schedule.eval_episodes": 1,
            "schedule.checkpoint_every_episodes": 4,
            "sac.batch_size": 32,
            "sac.hidden_sizes": "16,16",
            "rewarder.batch_size": 32,
            "prior.pretrain_steps": 200,
            "prior.vae_epochs": 2,
            "prior.inverse_epochs": 2,
            "prior.policy_epochs": 20,
            "prior.policy_batch_size": 64,
            "sail.hidden": "[16, 16]",
        }
    )


@pytest.mark.parametrize("preset", ["walk", "jog", "soccer"])
def test_shipped_cmu_sets_carry_their_provenance(preset):
    demos = Demonstrations.load(SHIPPED_DEMOS / f"cmu_{preset}.npz")
    prov = demos.provenance
    assert prov["preset"] == preset and prov["source"] == "cmu-mocap"
    assert len(demos.episodes) == len(prov["trials"]) >= 6
    assert all(len(h) == 64 for h in prov["files"].values())  # sha256 of every source file
    assert prov["tool_version"]
    assert not any(demos.terminated)  # clips end by truncation, not by a fall
    assert demos.dt == pytest.approx(0.015)


def test_humanoid_features_include_the_head(monkeypatch):
    monkeypatch.delenv("COIL_CMU_DIR", raising=False)  # the shipped files, no raw data
    run = CoImitation(humanoid_config(), "unused", progress=False)
    head = [n for n in run.phi_names if n.startswith("torso/head/")]
    assert head == [f"torso/head/pos_rel/{a}" for a in "xyz"]
    assert any(n.startswith("torso/root/vel_abs/") for n in run.phi_names)
    # the head is a position: it enters the distance, and demonstrations carry it
    assert {run.phi_names[i] for i in run.pos_cols} >= set(head)
    assert run.demo_feat.shape[1] == len(run.phi_names) + 1  # + the absorbing indicator
    for task in ("humanoid-walk", "humanoid-jog", "humanoid-soccer"):
        assert TASKS[task].head and TASKS[task].absorbing


@pytest.fixture(scope="module")
def humanoid_run(tmp_path_factory) -> CoImitation:
    run = CoImitation(humanoid_config(), tmp_path_factory.mktemp("hum") / "run", progress=False)
    run.run()
    return run


def test_loop_stores_the_absorbing_chain(humanoid_run):
    run = humanoid_run
    episodes = read_table(run.dir / "episodes.csv")
    # falls: episodes shorter than the cap, but for a last one cut at the step budget (a time
    # limit, which enters no absorbing chain)
    cut = int(float(episodes[-1]["steps"])) == run.config.schedule.total_steps
    ended_early = sum(int(float(e["length"])) < EPISODE for e in episodes[: -1 if cut else None])
    assert ended_early >= 3  # random and early policies fall
    replay = run.replay
    flags, next_flags = replay.field("absorbing"), replay.field("next_absorbing")
    entering = np.flatnonzero((flags == 0) & (next_flags == 1))
    loops = np.flatnonzero((flags == 1) & (next_flags == 1))
    assert len(entering) == len(loops) == ended_early
    np.testing.assert_array_equal(loops, entering + 1)
    assert not replay.field("done").any()
    absorbing_feat = np.zeros(run.replay.feat_dim)
    absorbing_feat[-1] = 1.0
    np.testing.assert_array_equal(
        replay.field("next_feat")[entering], [absorbing_feat] * len(entering)
    )
    np.testing.assert_array_equal(replay.field("feat")[loops], [absorbing_feat] * len(loops))
    np.testing.assert_array_equal(replay.field("obs")[loops], 0.0)
    # the rewarder scores s_abs, and the run learnt and evaluated on the humanoid
    with torch.no_grad():
        r = run.rewarder.reward(
            torch.as_tensor(replay.field("feat")[: 2 * len(loops)]),
            torch.as_tensor(replay.field("next_feat")[: 2 * len(loops)]),
        )
    assert torch.isfinite(r).all()
    assert (run.dir / "evaluations.csv").exists() and run.agent.num_updates > 0
    assert len(run.state.history) >= 2  # bodies scored by y(ξ)


def test_policy_prior_pretraining_pulls_the_mean_toward_the_prior(tmp_path, monkeypatch):
    monkeypatch.delenv("COIL_CMU_DIR", raising=False)
    config = humanoid_config("sail")
    run = CoImitation(config, tmp_path / "run", progress=False)
    obs, feats, _, xis, _ = run._random_transitions(config.prior.pretrain_steps)
    # first the prior alone, to measure the policy before
    run.config = run.config.with_overrides({"prior.policy_epochs": 0})
    run.pretrain()
    targets = run.rewarder.prior_actions(feats, torch.as_tensor(xis))

    def gap() -> float:
        x = run.agent._input(torch.as_tensor(obs), torch.as_tensor(xis), torch.zeros(len(obs)))
        with torch.no_grad():
            _, _, mean = run.agent.actor(x, deterministic=True, with_log_prob=False)
        return float((mean - targets).square().mean())

    before = gap()
    run.agent.fit_mean(
        torch.as_tensor(obs), torch.as_tensor(xis), targets, epochs=40, batch_size=64
    )
    assert gap() < 0.3 * before


def test_plot_shows_whether_the_humanoid_stays_up(humanoid_run, tmp_path):
    from coil.results.plots import episode_length_figure, load_run, moving_mean, plot_runs

    written = plot_runs([humanoid_run.dir], tmp_path / "hum")
    assert tmp_path / "hum_episode_length.png" in written
    run = load_run(humanoid_run.dir)
    fig = episode_length_figure([run], window=3, max_length=EPISODE)
    line, limit = fig.axes[0].get_lines()
    lengths = run.episodes["length"]
    np.testing.assert_allclose(line.get_ydata(), moving_mean(lengths, 3))
    np.testing.assert_allclose(line.get_xdata(), run.episodes["steps"])
    assert list(limit.get_ydata()) == [EPISODE, EPISODE]
    assert moving_mean(np.array([1.0, 3.0, 5.0, 7.0]), 2).tolist() == [1.0, 2.0, 4.0, 6.0]
