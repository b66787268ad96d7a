"""Morphology optimisers: interface contract, checkpoints, PSO, and BO against random search."""

from __future__ import annotations

import functools
import json
import warnings

import numpy as np
import pytest
import torch

from coil.morpho import (
    CMAES,
    OPTIMIZERS,
    BayesianOptimizer,
    QFunctionOptimizer,
    RandomSearch,
    make_optimizer,
    pso,
)
from coil.morpho.synthetic import Objective, box, objective, run

# Reduced multi-start and hyper-parameter iterations so BO runs fit the test budget; the
# optimiser itself is unchanged (same GP, same LCB, same fitting objective).
FAST_BO = {"num_restarts": 2, "raw_samples": 64, "maxiter": 50, "fit_maxiter": 50}

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def toy_q(obs: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
    """Critic whose mean over states peaks at ξ = 0.6 × upper bound of ``box(3)``."""
    target = torch.as_tensor(box(3).bounds[1] * 0.6, dtype=xi.dtype)
    return -((xi - target) ** 2).sum(dim=1) * 100 + obs.sum(dim=1)


def build(name: str, space, seed: int = 0):
    kw: dict = {}
    if name == "bo":
        kw = dict(FAST_BO)
    if name == "qfunction":
        kw = {"q_fn": toy_q, "n_particles": 20, "n_iters": 15, "epsilon_steps": 100}
    opt = make_optimizer(name, space, seed=seed, **kw)
    if name == "qfunction":
        opt.set_initial_states(np.random.default_rng(0).normal(size=(4, 2)))
        opt.set_env_steps(50)  # ε = 0.5: both branches get exercised
    return opt


def to_json(state: dict) -> str:
    """Checkpoint round trip: numpy arrays become lists, everything else must be JSON-able."""
    return json.dumps(state, default=lambda o: o.tolist())


def from_json(text: str) -> dict:
    state = json.loads(text)
    if state.get("initial_states") is not None:
        state["initial_states"] = np.asarray(state["initial_states"])
    return state


def corner_objective() -> Objective:
    """Minimum outside the box, so optimisers push against the bounds."""
    return Objective("corner", box(3), "quadratic", np.array([1.3, -0.4, 0.5]), 0.01)


# -- interface ----------------------------------------------------------------------------
def test_registry_names_and_unknown():
    assert set(OPTIMIZERS) == {"bo", "random", "hillclimb", "cmaes", "qfunction", "fixed"}
    for name in OPTIMIZERS:
        assert make_optimizer(name, box(2)).name == name
    with pytest.raises(ValueError, match="valid names: bo, cmaes, fixed, hillclimb"):
        make_optimizer("gradient-descent", box(2))


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_empty_history_proposes_default(name):
    space = box(3)
    opt = build(name, space)
    np.testing.assert_array_equal(opt.propose([]), space.default)
    np.testing.assert_array_equal(opt.best([]), space.default)


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_history_validation_names_the_entry(name):
    space = box(3)
    opt = build(name, space)
    good = (space.default, 1.0)
    with pytest.raises(ValueError, match="history entry 1: y = nan"):
        opt.propose([good, (space.default, float("nan"))])
    with pytest.raises(ValueError, match="history entry 2: y = inf"):
        opt.best([good, good, (space.default, np.inf)])
    outside = space.default.copy()
    outside[1] = space.upper[1] * 1.5
    with pytest.raises(ValueError, match="history entry 1: parameter 'len1'.*outside its bounds"):
        opt.propose([good, (outside, 0.5)])
    with pytest.raises(ValueError, match="history entry 0 has shape"):
        opt.propose([(np.zeros(2), 0.5)])
    with pytest.raises(ValueError, match="history entry 0 is not an"):
        opt.propose([space.default])


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_every_proposal_is_inside_the_bounds(name):
    obj = corner_objective()
    lo, hi = obj.space.bounds
    opt = build(name, obj.space, seed=3)
    rng = np.random.default_rng(0)
    history = []
    for _ in range(12):
        xi = opt.propose(history)
        assert xi.shape == (3,)
        assert np.all(xi >= lo) and np.all(xi <= hi), (name, xi)
        history.append((xi, obj.noisy(xi, rng)))
    best = opt.best(history)
    assert np.all(best >= lo) and np.all(best <= hi)


@pytest.mark.parametrize("name", sorted(OPTIMIZERS))
def test_state_dict_resume_proposes_the_same(name):
    obj = objective("quadratic", 3, seed=1)
    rng = np.random.default_rng(5)
    opt = build(name, obj.space, seed=7)
    history = []
    for _ in range(7):
        xi = opt.propose(history)
        history.append((xi, obj.noisy(xi, rng)))
    saved = to_json(opt.state_dict())
    resumed = build(name, obj.space, seed=999)  # seed comes from the checkpoint
    resumed.load_state_dict(from_json(saved))
    for _ in range(4):
        a, b = opt.propose(history), resumed.propose(history)
        np.testing.assert_array_equal(a, b)
        history.append((a, obj.noisy(a, rng)))
    np.testing.assert_array_equal(opt.best(history), resumed.best(history))


def test_load_state_dict_rejects_other_optimiser():
    state = make_optimizer("random", box(2)).state_dict()
    with pytest.raises(ValueError, match="not 'cmaes'"):
        make_optimizer("cmaes", box(2)).load_state_dict(state)


# -- individual optimisers ----------------------------------------------------------------
def test_random_search_is_uniform_and_hillclimb_is_local():
    space = box(2)
    lo, hi = space.bounds
    history = [(space.default, 1.0)]
    rs = make_optimizer("random", space, seed=0)
    u = np.array([space.to_unit(rs.propose(history)) for _ in range(2000)])
    np.testing.assert_allclose(u.mean(0), 0.5, atol=0.03)
    np.testing.assert_allclose(u.std(0), np.sqrt(1 / 12), atol=0.02)
    best = space.from_unit(np.array([0.2, 0.7]))
    history = [(space.default, 1.0), (best, 0.1)]
    hc = make_optimizer("hillclimb", space, seed=0, step=0.05)
    steps = np.array([space.to_unit(hc.propose(history)) for _ in range(500)]) - [0.2, 0.7]
    np.testing.assert_allclose(steps.std(0), 0.05, rtol=0.15)
    np.testing.assert_array_equal(rs.best(history), best)
    np.testing.assert_array_equal(hc.best(history), best)
    assert np.all(lo <= best) and np.all(best <= hi)


def test_fixed_never_moves():
    space = box(3)
    opt = make_optimizer("fixed", space)
    history = [(space.sample(np.random.default_rng(i)), float(i)) for i in range(3)]
    np.testing.assert_array_equal(opt.propose(history), space.default)
    np.testing.assert_array_equal(opt.best(history), space.default)


def test_cmaes_buffers_a_population_and_tells_when_complete():
    obj = objective("quadratic", 3, seed=2)
    opt = CMAES(obj.space, seed=0)
    history = [(obj.space.default, obj.true(obj.space.default))]
    # Asked again before evaluating: the other members go out (parallel evaluation is fine) ...
    population = [opt.propose(history) for _ in range(5)]
    assert len({tuple(x) for x in population}) == 5
    # ... and once all are out, the oldest unevaluated one is handed out again.
    np.testing.assert_array_equal(opt.propose(history), population[0])
    history.append((obj.space.default, 5.0))  # a foreign entry CMA did not ask for
    for xi in population[:4]:
        history.append((xi, obj.true(xi)))
        opt.propose(history)
    assert opt._es.countiter == 0  # one member still unevaluated
    np.testing.assert_array_equal(opt.propose(history), population[4])
    history.append((population[4], obj.true(population[4])))
    nxt = opt.propose(history)  # all five evaluated: told, next population asked
    assert opt._es.countiter == 1
    assert opt._generations[0]["f"] == [obj.true(x) for x in population]
    assert not any(np.array_equal(nxt, x) for x in population)


def test_cmaes_improves_on_quadratic():
    obj = objective("quadratic", 3, seed=4)
    _, best = run(CMAES(obj.space, seed=0), obj, 60, seed=0)
    assert obj.true(best) < obj.true(obj.space.default) / 4


def test_pso_finds_known_minimum_with_one_batch_per_iteration():
    centre = torch.tensor([0.3, -1.2, 2.0, 0.7], dtype=torch.float64)
    calls: list[int] = []

    def sphere_plus_ripples(x: torch.Tensor) -> torch.Tensor:
        calls.append(x.shape[0])
        z = x - centre
        return (z**2).sum(1) + 0.1 * (1 - torch.cos(4 * z)).sum(1)

    res = pso(sphere_plus_ripples, [-3.0] * 4, [3.0] * 4, n_particles=60, n_iters=120, seed=1)
    assert calls == [60] * 120 and res.n_evals == 60 * 120
    np.testing.assert_allclose(res.x, centre.numpy(), atol=1e-3)
    assert res.value == pytest.approx(0.0, abs=1e-5)
    top = pso(lambda x: -((x - 0.25) ** 2).sum(1), [0.0, 0.0], [1.0, 1.0], 30, 60, maximize=True)
    np.testing.assert_allclose(top.x, [0.25, 0.25], atol=1e-3)
    # A minimiser outside the box ends on the boundary, never beyond it.
    edge = pso(lambda x: ((x - 5.0) ** 2).sum(1), [0.0], [1.0], 20, 30)
    assert edge.x[0] == pytest.approx(1.0)


def test_pso_rejects_bad_output():
    with pytest.raises(ValueError, match="values for 10 particles"):
        pso(lambda x: x.sum(), [0.0], [1.0], n_particles=10, n_iters=2)


def test_qfunction_epsilon_schedule_and_exploitation():
    space = box(3)
    batches: list[int] = []

    def q(obs, xi):
        batches.append(obs.shape[0])
        return toy_q(obs, xi)

    opt = QFunctionOptimizer(space, seed=0, q_fn=q, n_particles=40, n_iters=50)
    opt.set_initial_states(np.random.default_rng(1).normal(size=(6, 2)))
    assert opt.epsilon == 1.0
    opt.set_env_steps(250_000)
    assert opt.epsilon == pytest.approx(0.75)
    opt.set_env_steps(2_000_000)
    assert opt.epsilon == 0.0
    history = [(space.default, 1.0)]
    xi = opt.propose(history)
    assert batches == [40 * 6] * 50  # particles × states in one batch per PSO iteration
    np.testing.assert_allclose(xi, space.bounds[1] * 0.6, rtol=1e-3)
    np.testing.assert_allclose(opt.best(history), xi, rtol=1e-3)
    opt.set_env_steps(0)  # ε = 1: pure uniform exploration, q_fn never called
    batches.clear()
    proposals = np.array([space.to_unit(opt.propose(history)) for _ in range(300)])
    assert batches == []
    np.testing.assert_allclose(proposals.mean(0), 0.5, atol=0.06)


def test_qfunction_needs_a_critic_and_states():
    space = box(2)
    opt = QFunctionOptimizer(space, n_particles=5, n_iters=2)
    opt.set_env_steps(10**7)
    history = [(space.default, 1.0)]
    with pytest.raises(RuntimeError, match="no q_fn"):
        opt.propose(history)
    opt.set_q_function(lambda obs, xi: xi.sum(1))
    with pytest.raises(RuntimeError, match="no initial states"):
        opt.propose(history)
    with pytest.raises(ValueError, match="shape"):
        opt.set_initial_states(np.zeros(3))


def test_bo_lcb_uses_beta_two():
    """The proposal minimises μ − 2σ: check against a dense grid on a 1-D problem."""
    space = box(1)
    opt = BayesianOptimizer(space, seed=0, num_restarts=8, raw_samples=256)
    xs = space.from_unit(np.array([[0.1], [0.35], [0.5], [0.9]]))
    history = [(x, float(v)) for x, v in zip(xs, [0.8, 0.2, 0.3, 0.9], strict=True)]
    xi = opt.propose(history)
    model = opt.fit(*[np.asarray(a) for a in zip(*history, strict=True)])
    grid = torch.linspace(0, 1, 2001, dtype=torch.float64).unsqueeze(-1)
    with torch.no_grad():
        post = model.posterior(grid)
        lcb = post.mean.squeeze(-1) - 2.0 * post.variance.clamp_min(0).sqrt().squeeze(-1)
    at = float(space.to_unit(xi)[0])
    assert abs(at - float(grid[int(torch.argmin(lcb))])) < 0.01


# -- BO versus random search on synthetic objectives (the paper's claim, in miniature) ------
# Credited the same way: after N_EVALS noisy evaluations every arm is scored by the true value
# at the point BO's own recommender (the GP posterior-mean minimiser, observed points included)
# picks from that arm's history. Random points through that recommender already do well on an
# easy bowl, so only the proposals (the acquisition) can make BO's arm better. The control arm
# is a useless acquisition -- BO's recommender fed uniformly random points, an independent
# stream, the same number of seeds as BO -- and must fail the same margin.
#
# Measured (median over 8 seeds of true f after 30 evaluations, the settings below):
#                        BO       random   control   BO / random   control / random
#   quad-6d              0.0020   0.055    0.067     0.04          1.21
#   multimodal-6d        1.12     2.11     1.81      0.53          0.86
# and (earlier settings) in five further independent 8-seed control draws 0.80 - 2.2.
# Left out: quad-3d (random points + the GP recommender match BO: nothing to separate) and
# multimodal-3d (one control draw in five reached 0.51 of random: too noisy at 8 seeds).
BO_CASES = {  # objective: largest median(arm) / median(random) that counts as beating it
    ("quadratic", 6): 0.3,
    ("multimodal", 6): 0.7,
}
BO_SEEDS, RANDOM_SEEDS, N_EVALS = 8, 8, 30
CONTROL_STREAM = 1_000  # proposal seeds of the control arm: seed + CONTROL_STREAM
# Reduced multi-start and iteration counts (the GP, LCB and fitting objective are unchanged).
# The box minimiser for every arm: the test compares where the proposals lead, judged the same way.
BO_RECOMMENDER = {
    "num_restarts": 2,
    "raw_samples": 32,
    "maxiter": 30,
    "fit_maxiter": 30,
    "recommend": "box",
}
BO_PROPOSER = {"num_restarts": 1, "raw_samples": 32, "maxiter": 20, "fit_maxiter": 20}


def _credit(obj: Objective, history: list, seed: int) -> tuple[float, float]:
    """(true f, unit-cube distance to the minimiser) at the recommended point of ``history``."""
    best = BayesianOptimizer(obj.space, seed=seed, **BO_RECOMMENDER).best(history)
    return obj.true(best), float(np.linalg.norm(obj.space.to_unit(best) - obj.optimum_unit))


@functools.cache
def arm_medians(kind: str, dim: int) -> dict[str, tuple[float, float]]:
    """Median (true f, distance to the minimiser) per arm: bo, random, control.

    Cached per process; under xdist every case is an ``xdist_group`` of its own, so each
    worker computes the cases it was given once."""
    arms: dict[str, list[tuple[float, float]]] = {"bo": [], "random": [], "control": []}
    for seed in range(RANDOM_SEEDS):
        obj = objective(kind, dim, seed)
        runs = {"random": RandomSearch(obj.space, seed=seed)}
        if seed < BO_SEEDS:
            runs["bo"] = BayesianOptimizer(obj.space, seed=seed, **BO_PROPOSER)
            runs["control"] = RandomSearch(obj.space, seed=seed + CONTROL_STREAM)
        for arm, opt in runs.items():
            history, _ = run(opt, obj, N_EVALS, seed)  # same observation noise for every arm
            arms[arm].append(_credit(obj, history, seed))
    return {arm: tuple(np.median(np.array(v), axis=0)) for arm, v in arms.items()}


def _case(kind, dim):
    return pytest.param(kind, dim, marks=pytest.mark.xdist_group(f"bo-{kind}-{dim}"))


BO_PARAMS = [_case(kind, dim) for kind, dim in BO_CASES]


@pytest.mark.slow
@pytest.mark.parametrize("kind,dim", BO_PARAMS)
def test_bo_beats_random_search_by_a_margin(kind, dim):
    medians = arm_medians(kind, dim)
    (bo, _), (rs, _) = medians["bo"], medians["random"]
    assert bo < BO_CASES[kind, dim] * rs, (kind, dim, medians)


@pytest.mark.slow
@pytest.mark.parametrize("kind,dim", BO_PARAMS)
def test_a_useless_acquisition_fails_the_same_margin(kind, dim):
    """The control: random proposals through BO's recommender do not pass the test above, so
    passing it takes an acquisition that works."""
    medians = arm_medians(kind, dim)
    (control, _), (rs, _) = medians["control"], medians["random"]
    assert not control < BO_CASES[kind, dim] * rs, (kind, dim, medians)


@pytest.mark.slow
@pytest.mark.parametrize("kind,dim", [_case("quadratic", 6)])
def test_bo_finds_the_quadratic_minimiser(kind, dim):
    """Median unit-cube distance from BO's recommendation to the true minimiser, against the
    same recommender on random points."""
    medians = arm_medians(kind, dim)
    (_, bo), (_, rs) = medians["bo"], medians["random"]
    assert bo < 0.1 and bo < rs / 3, medians
