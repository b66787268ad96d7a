"""Probe episodes (issue 23): candidate bodies scored with the current policy between blocks.

What must hold (besides tests/test_same_behaviour.py: without probes a run is the one recorded
before probes existed, and runs no probe code): probes never reach the replay, the rewarder or
SAC (networks bit-identical when the training bodies are forced equal); probe observations are
in BO's history with their flag; a run SIGKILLed during a probe resumes to the uninterrupted
run's tables.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import (
    EPISODE,
    assert_same_outputs,
    assert_same_tree,
    csv_without_wall,
    tensorboard_scalars,
    tiny_config,
    train_cmd,
)

from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.errors import ConfigError
from coil.morpho import CMAES, BayesianOptimizer, HillClimb, RandomSearch
from coil.morpho.base import PROBE, validate_observations
from coil.tasks import get_task
from coil.train.loop import CoImitation

SPACE = get_task("cheetah-2to3").space


# ------------------------------------------------------------------ probes leave training alone
def _scripted_bodies(loop: CoImitation, seen: list) -> None:
    """Make the optimiser's proposals a fixed sequence (the k-th proposal after k blocks), so
    runs with and without probes train on the same bodies; keep the histories it was given."""

    def propose(history, ctx=None):
        seen.append(list(history))
        blocks = sum(len(entry) == 2 for entry in history)
        return SPACE.sample(np.random.default_rng(1000 + blocks))

    loop.optimizer.propose = propose


def _state_arrays(loop: CoImitation) -> dict:
    return {
        "agent": loop.agent.state_dict(),
        "rewarder": loop.rewarder.state_dict(),
        "replay": dict(loop.replay.state_dict()),
        "loop_rng": json.dumps(loop.rng.bit_generator.state),
        "torch_rng": torch.get_rng_state(),
    }


def test_probes_leave_the_replay_the_rewarder_and_sac_untouched(tmp_path, gait_demos):
    demos = Demonstrations.load(gait_demos)
    config = tiny_config("coil", 8 * EPISODE)
    runs, seen = {}, {}
    for bodies in (0, 2):
        cfg = config.with_overrides({"probe.bodies": bodies})
        # own parents: SAIL's pre-training cache (beside the run) would make the runs differ
        loop = CoImitation(cfg, tmp_path / f"p{bodies}" / "run", demos, progress=False)
        seen[bodies] = []
        _scripted_bodies(loop, seen[bodies])
        loop.run()
        runs[bodies] = loop
    off, on = runs[0], runs[2]
    probe_rows = _rows(tmp_path / "p2" / "run" / "probes.csv")
    assert len(probe_rows) == 2 * 5  # rounds after blocks 3..7 (none after the last block)
    assert len(on.state.probes) == 10 and not off.state.probes
    assert on.clock.seconds["probe"] > 0 and "probe" not in off.clock.seconds
    sections = {b: json.loads((tmp_path / f"p{b}" / "run" / "summary.json").read_text())
                for b in (0, 2)}  # fmt: skip
    assert sections[2]["section_s"]["probe"] > 0 and "probe" not in sections[0]["section_s"]
    for summary in sections.values():  # the sections are parts of the run's wall time
        assert {"act", "env", "learn"} <= summary["section_s"].keys()
        assert sum(summary["section_s"].values()) <= summary["wall_s"] + 0.2
    # the optimiser saw the probes (and the run without them saw none) ...
    assert any(len(e) == 3 for h in seen[2] for e in h)
    assert not any(len(e) == 3 for h in seen[0] for e in h)
    # ... but the bodies trained on, the replay, the rewarder, SAC and the RNG streams are equal
    for name in ("episodes", "losses"):
        assert csv_without_wall(tmp_path / "p0" / "run" / f"{name}.csv") == csv_without_wall(
            tmp_path / "p2" / "run" / f"{name}.csv"
        ), name
    assert len(off.replay) == len(on.replay) == 8 * EPISODE
    assert_same_tree(_state_arrays(off), _state_arrays(on), "state")


# ------------------------------------------------------------------ BO's history
def test_probe_observations_are_in_bos_history_with_their_flag(tmp_path, gait_demos, monkeypatch):
    given: list[list] = []
    fitted: list[torch.Tensor] = []
    propose, fit_kinds = BayesianOptimizer.propose, BayesianOptimizer.fit_kinds

    def spy_propose(self, history, ctx=None):
        given.append(list(history))
        return propose(self, history, ctx)

    def spy_fit(self, x, y, probe):
        model = fit_kinds(self, x, y, probe)
        fitted.append(model.train_inputs[0].clone())
        return model

    monkeypatch.setattr(BayesianOptimizer, "propose", spy_propose)
    monkeypatch.setattr(BayesianOptimizer, "fit_kinds", spy_fit)
    config = tiny_config("coil-probe", 6 * EPISODE).with_overrides({"probe.bodies": 2})
    assert config.probe_bodies() == 2 and tiny_config("coil-probe").probe_bodies() == 4
    loop = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    loop.run()
    rows = _rows(tmp_path / "run" / "probes.csv")
    assert [(int(r["episode"]), int(r["probe"])) for r in rows] == [
        (3, 0), (3, 1), (4, 0), (4, 1), (5, 0), (5, 1)
    ]  # fmt: skip
    last = given[-1]  # the proposal after block 6: blocks 2..6 (block 1 acted randomly) + probes
    kinds = ["p" if len(e) == 3 else "b" for e in last]
    assert kinds == list("bbppbppbppb")
    for entry, row in zip([e for e in last if len(e) == 3], rows, strict=True):
        assert entry[2] == PROBE
        np.testing.assert_allclose(entry[0], [float(row[f"xi_{n}"]) for n in SPACE.names], 1e-5)
        assert abs(entry[1] - float(row["y"])) < 1e-5 * abs(entry[1])
    # the GP was fitted on the flag: its last input is 1 exactly at the probes
    flags = fitted[-1][:, -1].numpy()
    assert fitted[-1].shape[1] == SPACE.dim + 1
    np.testing.assert_array_equal(flags, [k == "p" for k in kinds])


# ------------------------------------------------------------------ SIGKILL during a probe
DIE_DURING_PROBE = """
import os, signal, sys
import coil.train.probes as probes
kill_at, calls, original = int(os.environ["KILL_AT_PROBE"]), [0], probes.run_probe
def run_probe(loop, xi):
    calls[0] += 1
    if calls[0] == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)
    return original(loop, xi)
probes.run_probe = run_probe
from coil.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_sigkill_during_a_probe_resumes_to_the_uninterrupted_runs_tables(tmp_path, gait_demos):
    """Probe rounds after blocks 3..7 (2 bodies each), checkpoints every 2 episodes: the run
    dies inside the 2nd probe of the round after block 6, so its last checkpoint is episode
    4's and probes.csv already holds round 5's rows; resumed, every table (probes.csv too),
    the TensorBoard scalars and the policy equal the uninterrupted run's."""
    config = tiny_config("coil-probe", 8 * EPISODE).with_overrides(
        {"probe.bodies": 2, "schedule.checkpoint_every_episodes": 2}
    )
    config_file = tmp_path / "tiny.json"
    config.save(config_file)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run(
        train_cmd(gait_demos, config_file, full, "coil-probe"), check=True, env=env,
        capture_output=True,
    )  # fmt: skip
    killed = subprocess.run(
        [sys.executable, "-c", DIE_DURING_PROBE, *train_cmd(gait_demos, config_file, cut,
                                                             "coil-probe")[3:]],
        env={**env, "KILL_AT_PROBE": "8"}, capture_output=True,
    )  # fmt: skip
    assert killed.returncode == -9, killed.stderr.decode()[-2000:]
    state = json.loads((cut / "checkpoint" / "state.json").read_text())["loop"]
    assert state["episodes"] == 4 and len(state["probes"]) == 4  # rounds 3 and 4
    assert [int(r["episode"]) for r in _rows(cut / "probes.csv")] == [3, 3, 4, 4, 5, 5]
    subprocess.run(
        train_cmd(gait_demos, config_file, cut, "coil-probe", resume=True), check=True,
        env=env, capture_output=True,
    )  # fmt: skip
    assert_same_outputs(full, cut, n_episodes=8)
    assert _rows(full / "probes.csv") == _rows(cut / "probes.csv")
    # the time per section counts both legs (the killed one up to its checkpoint)
    sections = [json.loads((run / "summary.json").read_text()) for run in (full, cut)]
    assert sections[0]["section_s"].keys() == sections[1]["section_s"].keys()
    assert sections[1]["section_s"]["probe"] > 0
    assert sum(sections[1]["section_s"].values()) <= sections[1]["wall_s"] + 0.2
    assert len(_rows(cut / "probes.csv")) == 10
    ta, tb = tensorboard_scalars(full / "tensorboard"), tensorboard_scalars(cut / "tensorboard")
    assert {"probe/y_0", "probe/y_1"} <= {tag for tag, _ in ta}
    assert ta.keys() == tb.keys()
    for key in ta:  # NaN (a diverged episode's distance) equals NaN here
        assert ta[key] == tb[key] or (np.isnan(ta[key]) and np.isnan(tb[key])), key


# ------------------------------------------------------------------ optimisers
def _history(n_blocks: int = 6, n_probes: int = 0, gap: float = 0.0, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)

    def f(x):
        return float(np.sum((SPACE.to_unit(x) - 0.3) ** 2))

    history: list = [(x, f(x)) for x in (SPACE.sample(rng) for _ in range(n_blocks))]
    history += [(x, f(x) + gap, PROBE) for x in (SPACE.sample(rng) for _ in range(n_probes))]
    return history


def _fast_bo(seed: int = 0) -> BayesianOptimizer:
    return BayesianOptimizer(SPACE, seed=seed, num_restarts=2, raw_samples=32, maxiter=30)


def test_history_entries_carry_their_kind_and_a_bad_kind_is_one_line():
    history = [*_history(2), (SPACE.default, 0.5, "block"), (SPACE.default, 0.4, PROBE)]
    x, y, probe = validate_observations(SPACE, history)
    assert x.shape == (4, SPACE.dim) and y[-1] == 0.4
    assert probe.tolist() == [False, False, False, True]
    with pytest.raises(ValueError, match="history entry 1: kind 'trial' is not 'block' or 'probe'"):
        validate_observations(SPACE, [history[0], (SPACE.default, 0.5, "trial")])
    with pytest.raises(ValueError, match=r"history entry 0 is not an \(xi, y\) pair or an"):
        validate_observations(SPACE, [(SPACE.default, 0.5, 1.0)])


def test_bo_probe_candidates_are_q_bodies_and_leave_its_proposals_alone():
    history = _history(6)
    bo, twin = _fast_bo(), _fast_bo()
    cands = bo.probe_candidates(history, 3, seed=11)
    assert cands.shape == (3, SPACE.dim)
    assert np.all(cands >= SPACE.lower) and np.all(cands <= SPACE.upper)
    assert len({tuple(np.round(c, 6)) for c in cands}) == 3
    np.testing.assert_array_equal(cands, _fast_bo().probe_candidates(history, 3, seed=11))
    # the optimiser's own generator is untouched: the next proposal is the twin's
    np.testing.assert_array_equal(bo.propose(history), twin.propose(history))
    with pytest.raises(ValueError, match="q must be >= 1"):
        bo.probe_candidates(history, 0)


def test_bo_learns_the_gap_between_probes_and_blocks():
    """Probes of the same y(ξ) shifted by +0.5: the kinds GP puts the gap in the probe slice,
    so its block slice still predicts the blocks' values."""
    history = _history(12, 12, gap=0.5, seed=3)
    x, y, probe = validate_observations(SPACE, history)
    model = _fast_bo().fit_kinds(x, y, probe)
    test = torch.as_tensor(SPACE.to_unit(np.stack([SPACE.sample(np.random.default_rng(9))
                                                   for _ in range(20)])))  # fmt: skip
    rows = [torch.cat([test, torch.full((20, 1), k, dtype=test.dtype)], 1) for k in (0.0, 1.0)]
    with torch.no_grad():
        block, probe_mean = (model.posterior(r).mean.squeeze(-1).numpy() for r in rows)
    assert np.mean(probe_mean - block) == pytest.approx(0.5, abs=0.1)


def test_bo_proposes_from_the_enlarged_history_and_its_plain_gp_without_probes():
    blocks = _history(6)
    plain = _fast_bo().propose(blocks)
    np.testing.assert_array_equal(plain, _fast_bo().propose(list(blocks)))
    with_probes = blocks + [(x, 0.0, PROBE) for x in (np.full(SPACE.dim, 0.5) * SPACE.upper,)]
    assert not np.allclose(_fast_bo().propose(with_probes), plain)
    # probes that fell out of the window leave the plain GP
    bo = BayesianOptimizer(SPACE, seed=0, window=6, num_restarts=2, raw_samples=32, maxiter=30)
    old = [(SPACE.default, 0.1, PROBE), *blocks]
    twin = BayesianOptimizer(SPACE, seed=0, window=6, num_restarts=2, raw_samples=32, maxiter=30)
    np.testing.assert_array_equal(bo.propose(old), twin.propose(blocks))
    best = _fast_bo().best(with_probes)
    assert any(np.array_equal(best, np.asarray(e[0])) for e in with_probes)  # a tried body


def test_random_search_trains_on_the_best_probed_body_of_the_latest_round():
    history = _history(3)
    round_ = [(SPACE.sample(np.random.default_rng(k)), y, PROBE) for k, y in enumerate([3, 1, 2])]
    rs = RandomSearch(SPACE, seed=0)
    np.testing.assert_array_equal(rs.propose([*history, *round_]), round_[1][0])
    # a block after the round: no round is the latest, the usual uniform draw
    after = [*history, *round_, (SPACE.default, 5.0)]
    np.testing.assert_array_equal(
        RandomSearch(SPACE, seed=0).propose(after), RandomSearch(SPACE, seed=0).propose(history)
    )
    assert RandomSearch(SPACE, seed=0).probe_candidates(history, 4, seed=5).shape == (4, SPACE.dim)


@pytest.mark.parametrize("cls", [HillClimb, CMAES])
def test_an_optimiser_that_does_not_model_probes_proposes_as_without_them(cls):
    history = _history(6)
    probed = [*history[:3], (SPACE.default, 0.0, PROBE), *history[3:], (SPACE.upper, 0.0, PROBE)]
    for ask in ("propose", "best"):
        with_probes = getattr(cls(SPACE, seed=4), ask)(probed)
        np.testing.assert_array_equal(with_probes, getattr(cls(SPACE, seed=4), ask)(history))


# ------------------------------------------------------------------ configuration
def test_probe_settings_are_checked_and_only_coil_probe_turns_them_on():
    assert RunConfig().probe_bodies() == 0
    assert RunConfig(method="coil-probe").probe_bodies() == 4
    assert RunConfig(method="coil-probe").with_overrides({"probe.bodies": "0"}).probe_bodies() == 0
    assert RunConfig(method="coil-rs").with_overrides({"probe.bodies": 3}).probe_bodies() == 3
    with pytest.raises(ConfigError, match=r"probe.episodes = 0 is not allowed; expected an int"):
        RunConfig().with_overrides({"probe.episodes": 0})
    with pytest.raises(ConfigError, match="probe.every"):
        RunConfig().with_overrides({"probe.every": -1})
    with pytest.raises(ConfigError, match="method 'sail' keeps one body"):
        RunConfig(method="sail").with_overrides({"probe.bodies": 2}).validate(check_device=False)


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))
