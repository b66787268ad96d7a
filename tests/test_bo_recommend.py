"""BO's recommended body: the box minimiser of the GP mean, or the best tried body (issue 16).

With a handful of observations the GP mean's minimiser over the box can lie in a corner no
episode ever ran on; ``recommend="tried"`` picks among the bodies actually tried instead. A refit
of the recommendation from a run's files (``coil reproduce``) sees the history the run's GP saw,
probe observations included (issue 23).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from helpers import EPISODE, tiny_config

from coil.demos.format import Demonstrations
from coil.morpho import make_optimizer
from coil.morpho.bo import AUTO_PER_DIM, BayesianOptimizer
from coil.morpho.synthetic import box
from coil.reproduce import recommend
from coil.train.loop import CoImitation

FAST = {"num_restarts": 4, "raw_samples": 64}


def sloped_history(n: int = 6, seed: int = 0):
    """Bodies tried in the middle of a 2-D box; y falls toward the untried (0, 0) corner."""
    space = box(2)
    rng = np.random.default_rng(seed)
    u = 0.4 + 0.2 * rng.random((n, 2))
    y = 3.0 * (u[:, 0] + u[:, 1])
    return space, space.from_unit(u), y


def tried_index(xi: np.ndarray, x: np.ndarray) -> int | None:
    hits = [i for i, row in enumerate(x) if np.array_equal(row, xi)]
    return hits[0] if hits else None


def test_box_lies_in_an_untried_corner_tried_returns_a_tried_body():
    space, x, y = sloped_history()
    history = list(zip(x, y, strict=True))
    xi_box = BayesianOptimizer(space, recommend="box", **FAST).best(history)
    xi_tried = BayesianOptimizer(space, recommend="tried", **FAST).best(history)
    # the box minimiser: the (0, 0) corner, far from every tried body (all in [0.4, 0.6]²)
    np.testing.assert_allclose(space.to_unit(xi_box), [0.0, 0.0], atol=1e-6)
    assert tried_index(xi_box, x) is None
    # the tried minimiser: a tried body, here the one with the lowest y (2.435, index 1)
    assert tried_index(xi_tried, x) == 1 == int(np.argmin(y))
    np.testing.assert_allclose(y.min(), 2.4346, atol=1e-4)


def test_tried_is_the_lowest_posterior_mean_not_the_lowest_y():
    """Under noise the tried minimiser follows the GP mean: one lucky low y among high
    neighbours does not win."""
    space = box(2)
    rng = np.random.default_rng(3)
    u = rng.random((12, 2))
    y = (u[:, 0] - 0.3) ** 2 + (u[:, 1] - 0.7) ** 2 + 0.3 * rng.standard_normal(12)
    x = space.from_unit(u)
    opt = BayesianOptimizer(space, recommend="tried", **FAST)
    xi = opt.best(list(zip(x, y, strict=True)))
    model = opt.fit(x, y)
    with torch.no_grad():
        mean = model.posterior(torch.as_tensor(u, dtype=torch.float64)).mean.squeeze(-1)
    assert tried_index(xi, x) == int(torch.argmin(mean))


def test_default_is_auto_and_box_is_the_papers_minimiser():
    """The default recommendation is ``auto``; ``box`` gives the numbers of ``best_box``."""
    space, x, y = sloped_history()
    assert BayesianOptimizer(space, **FAST).recommend == "auto"
    opt = BayesianOptimizer(space, recommend="box", **FAST)
    history = list(zip(x, y, strict=True))
    np.testing.assert_array_equal(opt.best(history), opt._inside(opt.best_box(x, y)))


def test_auto_uses_ten_observations_per_parameter():
    """``auto`` (the rule issue 16's evidence supports): tried bodies below 10 observations
    per parameter (here 6 observations in 2 dimensions), the box minimiser from there on."""
    space, x, y = sloped_history()
    opt = BayesianOptimizer(space, recommend="auto", **FAST)
    assert opt.rule(6) == "tried" and opt.rule(20) == "box"
    assert tried_index(opt.best(list(zip(x, y, strict=True))), x) == 1


def test_auto_switches_on_the_number_of_observations():
    space, x, y = sloped_history(n=6)
    history = list(zip(x, y, strict=True))
    below = BayesianOptimizer(space, recommend="auto", auto_threshold=7, **FAST)
    at = BayesianOptimizer(space, recommend="auto", auto_threshold=6, **FAST)
    assert below.rule(6) == "tried" and at.rule(6) == "box"
    assert tried_index(below.best(history), x) == 1
    assert tried_index(at.best(history), x) is None
    auto = BayesianOptimizer(space, recommend="auto")  # 10 observations per dimension
    assert (auto.rule(2 * AUTO_PER_DIM - 1), auto.rule(2 * AUTO_PER_DIM)) == ("tried", "box")
    # only the window counts: 500 observations in a window of 10 are 10 for the GP
    assert BayesianOptimizer(space, recommend="auto", window=10).rule(500) == "tried"


def test_unknown_rule_names_the_valid_ones():
    space = box(2)
    with pytest.raises(ValueError, match=r"recommend is 'best'; expected one of box, tried, auto"):
        BayesianOptimizer(space, recommend="best")
    with pytest.raises(ValueError, match="recommend is 'x'"):
        make_optimizer("bo", space, recommend="x")
    with pytest.raises(ValueError, match="auto_threshold is 0"):
        BayesianOptimizer(space, auto_threshold=0)


def test_state_dict_keeps_the_rule_and_old_states_mean_box():
    space, x, y = sloped_history()
    opt = BayesianOptimizer(space, recommend="auto", auto_threshold=9, **FAST)
    state = json.loads(json.dumps(opt.state_dict()))
    resumed = BayesianOptimizer(space, **FAST)
    resumed.load_state_dict(state)
    assert (resumed.recommend, resumed.auto_threshold) == ("auto", 9)
    history = list(zip(x, y, strict=True))
    np.testing.assert_array_equal(resumed.best(history), opt.best(history))
    # a checkpoint from before the option: recommends like the box rule
    for key in ("recommend", "auto_threshold"):
        state.pop(key)
    old = BayesianOptimizer(space, recommend="tried", **FAST)
    old.load_state_dict(state)
    assert (old.recommend, old.auto_threshold) == ("box", None)


# ------------------------------------------------------------- refits of a probe run (issue 23)
def _same_history(a: list, b: list, rtol: float) -> None:
    """Entry by entry: the same kind (block or probe) and ξ, y within ``rtol``."""
    assert [len(e) for e in a] == [len(e) for e in b]
    for left, right in zip(a, b, strict=True):
        np.testing.assert_allclose(left[0], right[0], rtol=rtol, atol=0)
        np.testing.assert_allclose(left[1], right[1], rtol=rtol, atol=0)
        assert left[2:] == right[2:]


@pytest.mark.slow
def test_a_refit_from_a_probe_runs_files_has_the_live_gps_inputs(tmp_path, gait_demos, monkeypatch):
    """A coil-probe run's recommendation, refitted from its files (the checkpoint's state.json,
    or, as a committed run, morphologies.csv and probes.csv alone), is fitted on the inputs the
    live run's GP had at its end: the probes in their places, with the kind flag."""
    fitted = []
    fit_kinds = BayesianOptimizer.fit_kinds

    def spy(self, x, y, probe):
        model = fit_kinds(self, x, y, probe)
        fitted.append((model.train_inputs[0].clone(), model.train_targets.clone()))
        return model

    monkeypatch.setattr(BayesianOptimizer, "fit_kinds", spy)
    config = tiny_config("coil-probe", 6 * EPISODE).with_overrides({"probe.bodies": 2})
    run = tmp_path / "run"
    loop = CoImitation(config, run, Demonstrations.load(gait_demos), progress=False)
    summary = loop.run()
    live, (live_x, live_y) = loop.optimizer_history(), fitted[-1]  # the reported body's fit
    assert "".join("p" if len(e) == 3 else "b" for e in live) == "bbppbppbppb"

    exact, where = recommend.read_history(run)
    assert where == "checkpoint/state.json"
    _same_history(exact, live, rtol=0)
    committed = tmp_path / "committed"  # what a committed run keeps: no checkpoint
    shutil.copytree(run, committed, ignore=shutil.ignore_patterns("checkpoint*", "tensorboard"))
    tables, where = recommend.read_history(committed)
    assert where == "morphologies.csv and probes.csv"
    _same_history(tables, live, rtol=1e-5)  # 6 significant digits

    for source in (run, committed):
        fitted.clear()
        bodies = recommend.recommended_bodies(source)
        x, y = fitted[0]  # the refit's GP: blocks and probes, flag last
        assert x.shape == live_x.shape == (len(live), SPACE_DIM + 1)
        np.testing.assert_array_equal(x[:, -1].numpy(), [len(e) == 3 for e in live])
        np.testing.assert_allclose(x.numpy(), live_x.numpy(), rtol=0, atol=1e-5)
        np.testing.assert_allclose(y.numpy(), live_y.numpy(), rtol=0, atol=1e-4)
    reported = np.array(list(summary["best_morphology"].values()))
    assert bodies["tried"]["reported"] and np.array_equal(bodies["tried"]["xi"], reported)
    np.testing.assert_allclose(bodies["tried"]["refit_xi"], reported, rtol=1e-5)
    assert bodies["best_y"]["index"] - 1 in [i for i, e in enumerate(live) if len(e) == 2]


SPACE_DIM = 6  # cheetah-2to3's ξ
