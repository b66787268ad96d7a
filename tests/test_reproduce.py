"""``coil reproduce``: figures-only mode, missing runs, claim verdicts, committing runs, the
recommended-body evaluation (issue 16)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import DEFAULT_2TO3, fake_run

from coil.errors import IntegrityError
from coil.io import sha256_file
from coil.reproduce import claims, collect, pipeline, recommend, report
from coil.reproduce import spec as rp
from coil.results.plots import load_run
from coil.runs.manifest import record_run_files
from coil.train.sweep import run_status


def shrunk(**zeros: float) -> dict[str, float]:
    return {**DEFAULT_2TO3, **zeros}


@pytest.fixture
def repro(tmp_path, monkeypatch):
    """OUT with 2to3 coil s0-s2, sail s0-s2 and 3to2 sail s0 finished; training and policy
    evaluation replaced by failures, so a test that triggers either fails."""
    out = tmp_path / "runs"
    coil_curves = ([1.2, 0.6, 0.30], [1.3, 0.5, 0.40], [1.1, 0.7, 0.50])
    bodies = (shrunk(bshin=1e-6, ffoot=0.001), shrunk(bfoot=0.01, fshin=1e-6), shrunk(bshin=0.0))
    for seed, (curve, body) in enumerate(zip(coil_curves, bodies, strict=True)):
        fake_run(out / f"cheetah-2to3/coil/s{seed}", "cheetah-2to3", "coil", seed, curve, body)
    for seed, final in enumerate((0.9, 1.0, 1.1)):
        fake_run(
            out / f"cheetah-2to3/sail/s{seed}", "cheetah-2to3", "sail", seed, [0.8, 0.8, final]
        )
    fake_run(out / "cheetah-3to2/sail/s0", "cheetah-3to2", "sail", 0, [0.5, 0.4, 0.3])

    def no_training(*args, **kwargs):
        raise AssertionError("figures-only mode trained")

    def no_evaluation(*args, **kwargs):
        raise AssertionError("figures-only mode evaluated a policy")

    monkeypatch.setattr(pipeline, "run_sweep", no_training)
    monkeypatch.setattr(recommend, "evaluate_recommendations", no_evaluation)
    return out


def test_figures_only_trains_nothing_and_writes_the_table(repro, tmp_path):
    docs = tmp_path / "docs" / "reproduction"
    result = pipeline.reproduce(
        "cheetah", out=repro, docs=docs, figures_only=True, log=lambda s: None
    )
    text = docs.with_suffix(".md").read_text()
    # coil finals 0.3, 0.4, 0.5: mean 0.4, population std 0.0816; sail 0.9, 1.0, 1.1
    assert "coil 0.400 ± 0.082 (n=3); sail 1.000 ± 0.082 (n=3)" in text
    claim = next(line for line in text.splitlines() if "coil ends well below sail" in line)
    assert claim.endswith("| holds |")
    assert "s0: back 0.00, front 0.01" in text
    assert "3to2: all methods end even (Fig. 5b) | coil —; sail 0.300 ± 0.000 (n=1)" in text
    # figures of what finished: Fig. 5a (2to3), Fig. 4 and 5b (3to2 sail only), Fig. 8 (2to3),
    # the checks of both tasks
    names = sorted(Path(p).name for p in result["figures"])
    assert names == [
        "checks_cheetah-2to3.png",
        "checks_cheetah-3to2.png",
        "fig4_3to2_gail_sail.png",
        "fig5a_2to3.png",
        "fig5b_3to2.png",
        "fig8_cheetah-2to3_morphology.png",
    ]
    assert all((docs / n).stat().st_size > 10_000 for n in names)
    assert not (repro / "schedule.json").exists()  # figures-only writes nothing under OUT
    assert "coil reproduce cheetah --figures-only" in text
    assert "| cheetah-2to3 coil s0 | 60000 | 35.0 | 0.300 |" in text


def test_missing_runs_are_reported(repro, tmp_path):
    docs = tmp_path / "docs" / "reproduction"
    result = pipeline.reproduce(
        "cheetah", out=repro, docs=docs, figures_only=True, log=lambda s: None
    )
    expected = [f"cheetah-3to2/{m}/s{s}" for m in ("coil", "sail", "gail") for s in (0, 1, 2)]
    expected.remove("cheetah-3to2/sail/s0")
    assert sorted(str(Path(p).relative_to(repro)) for p in result["missing"]) == sorted(expected)
    assert len(result["finished"]) == 7
    text = docs.with_suffix(".md").read_text()
    assert "Finished runs: 7 of 15. Missing (not finished): `cheetah-3to2/coil/s0`" in text
    claim = next(line for line in text.splitlines() if "sail beats gail" in line)
    assert claim.endswith("| not decidable yet (n < 3) |")


def test_crossover_over_steps(repro):
    runs, _ = collect.finished_runs(rp.plan_runs(rp.CHEETAH, repro))
    cross = claims.crossover(runs)
    # coil mean 1.2, 0.6, 0.4 against sail 0.8, 0.8, 1.0: below from 40k steps on
    assert (cross["first_below"], cross["below_from"], cross["last_step"]) == (
        40_000,
        40_000,
        60_000,
    )


def stat(*values: float) -> claims.Stat:
    return claims.Stat(list(values))


def test_claim_verdicts():
    assert claims.below_verdict(stat(0.1, 0.2), stat(1.0, 1.1, 1.2)) == "not decidable yet (n < 3)"
    assert claims.below_verdict(stat(0.3, 0.4, 0.5), stat(0.9, 1.0, 1.1)) == "holds"
    assert claims.below_verdict(stat(0.9, 1.0, 1.1), stat(0.3, 0.4, 0.5)) == "does not hold"
    overlap = claims.below_verdict(stat(0.2, 0.6, 1.0), stat(0.7, 0.8, 0.9))
    assert overlap == "not decidable at this budget (spreads overlap)"
    assert claims.even_verdict([stat(0.3, 0.4, 0.5), stat(0.35, 0.45, 0.4)]) == "holds"
    assert claims.even_verdict([stat(0.3, 0.31, 0.32), stat(0.9, 0.91, 0.92)]) == "does not hold"
    assert claims.even_verdict([stat(0.3, 0.4), stat(0.3, 0.4, 0.5)]).startswith("not decidable")
    both = {"b": 0.01, "f": 0.0}
    assert claims.shin_foot_verdict([both, both]) == "not decidable yet (n < 3)"
    assert claims.shin_foot_verdict([both, both, both]) == "holds"
    assert claims.shin_foot_verdict([both, both, {"b": 0.5, "f": 0.9}]) == "does not hold"
    assert claims.shin_foot_verdict([both, both, {"b": 0.5, "f": 0.1}]).startswith("not decidable")
    ratios = claims.near_zero_legs(shrunk(bshin=0.015, ffoot=0.035), DEFAULT_2TO3)
    assert ratios == pytest.approx({"b": 0.1, "f": 0.5})


def test_collect_leaves_out_checkpoints_and_stays_finished(tmp_path, monkeypatch):
    source, out = tmp_path / "src", tmp_path / "runs"
    run = fake_run(source / "cheetah-2to3/coil/s0", "cheetah-2to3", "coil", 0, [1.0, 0.5, 0.4])
    for folder in ("checkpoint", "checkpoint.old", "tensorboard"):
        (run / folder).mkdir()
        (run / folder / "big.bin").write_bytes(b"x" * 100)
    (run / "checkpoint" / "state.json").write_text("{}")
    (run / "policy.pt").write_bytes(b"p" * (collect.MAX_POLICY_BYTES + 1))
    (source / "cheetah-2to3/coil/.cache").mkdir()
    unfinished = source / "cheetah-2to3/sail/s0"
    unfinished.mkdir(parents=True)
    (unfinished / "checkpoint").mkdir()
    (unfinished / "checkpoint" / "state.json").write_text("{}")
    specs = rp.plan_runs(rp.CHEETAH, out)
    result = collect.collect_runs(specs, source, log=lambda s: None)
    dest = out / "cheetah-2to3/coil/s0"
    assert result["copied"] == [str(dest)]
    assert str(out / "cheetah-2to3/sail/s0") in result["unfinished"]
    assert sorted(p.name for p in dest.iterdir()) == [
        "config.json",
        "episodes.csv",
        "evaluations.csv",
        "manifest.json",
        "morphologies.csv",
        "recommendation.json",
        "summary.json",
    ]
    assert not (out / "cheetah-2to3/coil/.cache").exists()
    assert run_status(dest) == "done"  # the sweep skips it
    assert load_run(dest).summary["final_distance"] == 0.4  # the figures read it
    again = collect.collect_runs(specs, source, log=lambda s: None)
    assert again["kept"] == [str(dest)] and again["copied"] == []
    # a small policy is kept
    small = fake_run(source / "cheetah-2to3/sail/s1", "cheetah-2to3", "sail", 1, [1.0, 1.0, 1.0])
    (small / "policy.pt").write_bytes(b"p" * 1000)
    collect.collect_runs(specs, source, log=lambda s: None)
    assert (out / "cheetah-2to3/sail/s1/policy.pt").stat().st_size == 1000


def test_schedule_states_every_deviation():
    sched = rp.schedule(rp.CHEETAH)
    deviations = {d["setting"]: (d["here"], d["paper"]) for d in sched["deviations"]}
    assert deviations["schedule.total_steps"] == (60_000, 1_500_000)
    assert deviations["schedule.episodes_per_morphology"] == (5, 20)
    assert deviations["sac.batch_size"] == (256, 1024)
    assert "sac.hidden_sizes" not in deviations  # the paper's networks
    assert len(rp.plan_runs(rp.CHEETAH, "OUT")) == 15


def test_shipped_schedule_matches_the_docs_copy():
    docs = Path(__file__).resolve().parents[1] / "docs/results/reproduction/cheetah-config.json"
    assert json.loads(rp.CHEETAH.config.read_text()) == json.loads(docs.read_text())


def test_unknown_reproduction_names_the_valid_ones():
    with pytest.raises(ValueError, match="unknown reproduction 'walker'; valid: cheetah"):
        rp.get_reproduction("walker")


def test_recommendation_of_a_real_tiny_run(tmp_path, gait_demos, monkeypatch):
    """A finished tiny coil run (BO, 6 observations: the default auto rule reports the tried
    body): the box and the tried body, 1 episode each in W₁ and W₂², refitted on the exact
    history of its checkpoint, cached against the summary."""
    from helpers import tiny_run

    run_dir = tmp_path / "cheetah-2to3" / "coil" / "s0"
    summary = tiny_run(run_dir, "coil", 0, gait_demos)
    result = recommend.evaluate_recommendations(run_dir, episodes=1)
    bodies = result["bodies"]
    assert set(bodies) == {"box", "tried", "best_y", "default"}
    assert recommend.body_labels(run_dir) == tuple(recommend.recommended_bodies(run_dir))
    assert bodies["default"]["xi"] == DEFAULT_2TO3
    assert result["reported"] == "tried" and bodies["tried"]["reported"]
    assert result["history"] == "checkpoint/state.json"
    assert bodies["tried"]["xi"] == summary["best_morphology"]  # exact, from summary.json
    assert bodies["tried"]["refit_xi"] == summary["best_morphology"]  # the exact history's
    history, where = recommend.read_history(run_dir)
    assert where == "checkpoint/state.json" and len(history) == result["observations"]
    xi_tried = np.array(list(bodies["tried"]["xi"].values()))
    assert any(np.array_equal(x, xi_tried) for x, _ in history)  # a tried body, exactly
    for body in ("box", "tried"):
        w1, w2 = bodies[body]["W1"]["distance_stacked"], bodies[body]["W2sq"]["distance_stacked"]
        assert w1 > 0 and w2 > 0 and w1 != w2
    assert recommend.read_recommendation(run_dir) == json.loads(
        (run_dir / "recommendation.json").read_text()
    )
    # A cache from before the default body: only that body is evaluated, the rest kept.
    partial = json.loads((run_dir / "recommendation.json").read_text())
    del partial["bodies"]["default"]
    (run_dir / "recommendation.json").write_text(json.dumps(partial))
    cached = recommend.read_recommendation(run_dir)
    assert recommend.unevaluated_bodies(recommend.recommended_bodies(run_dir), cached) == [
        "default"
    ]
    evaluated = []
    original = recommend.PolicyOnProblem.evaluate

    def counting(self, xi, episodes, seed):
        evaluated.append(tuple(np.round(xi, 6)))
        return original(self, xi, episodes, seed)

    monkeypatch.setattr(recommend.PolicyOnProblem, "evaluate", counting)
    monkeypatch.setattr(recommend, "EVAL_EPISODES", 1)
    completed = recommend.ensure_recommendation(run_dir, log=lambda s: None)
    assert evaluated == [tuple(DEFAULT_2TO3.values())]  # the default body only, both grounds
    for body in ("box", "tried"):
        assert completed["bodies"][body] == bodies[body]
    assert completed["bodies"]["default"] == bodies["default"]  # same policy, seed: same numbers
    real_bodies = recommend.recommended_bodies
    refit = lambda d: pytest.fail("refitted a complete cache")  # noqa: E731
    monkeypatch.setattr(recommend, "recommended_bodies", refit)
    assert recommend.ensure_recommendation(run_dir, log=lambda s: None) == completed  # cached
    monkeypatch.setattr(recommend, "recommended_bodies", real_bodies)
    assert len(evaluated) == 1
    (run_dir / "summary.json").write_text((run_dir / "summary.json").read_text() + " ")
    with pytest.raises(IntegrityError, match="summary.json is damaged or was changed"):
        recommend.read_recommendation(run_dir)  # read through the run's manifest
    record_run_files(run_dir, {"summary.json": sha256_file(run_dir / "summary.json")})
    assert recommend.read_recommendation(run_dir) is None  # the run was redone: stale


def test_history_without_a_checkpoint_is_the_table_to_six_digits(tmp_path, gait_demos):
    """A committed run (no checkpoint) is refitted on ``morphologies.csv``; a run collected
    without its checkpoint, on its source's exact history."""
    from helpers import tiny_run

    source = tmp_path / "src"
    run_dir = source / "cheetah-2to3" / "coil" / "s0"
    tiny_run(run_dir, "coil", 0, gait_demos)
    exact, where = recommend.read_history(run_dir)
    assert where == "checkpoint/state.json"
    specs = [s for s in rp.plan_runs(rp.CHEETAH, tmp_path / "out") if s.method == "coil"]
    collect.collect_runs(specs, source, log=lambda s: None)
    copy = specs[0].dir
    assert not (copy / "checkpoint").exists()
    table, where = recommend.read_history(copy)
    assert where == "morphologies.csv" and len(table) == len(exact)
    for (x, y), (x_csv, y_csv) in zip(exact, table, strict=True):
        np.testing.assert_allclose(x_csv, x, rtol=1e-5)
        assert y_csv == pytest.approx(y, rel=1e-5)
    from_source, where = recommend.read_history(copy, source=run_dir)
    assert where == "checkpoint/state.json"
    assert len(from_source) == len(exact)
    for (x, y), (x_exact, y_exact) in zip(from_source, exact, strict=True):
        assert np.array_equal(x, x_exact) and y == y_exact
    other = tmp_path / "other" / "cheetah-2to3" / "coil" / "s0"  # another run: not the source
    tiny_run(other, "coil", 1, gait_demos)
    assert recommend.read_history(copy, source=other)[1] == "morphologies.csv"


def test_collect_evaluates_a_kept_run_from_the_sources_policy(tmp_path, monkeypatch):
    """A run copied without evaluation is evaluated later from the source's policy and history
    (the committed copy has neither)."""
    source, out = tmp_path / "src", tmp_path / "runs"
    run = fake_run(source / "cheetah-2to3/coil/s0", "cheetah-2to3", "coil", 0, [1.0, 0.5, 0.4])
    (run / "policy.pt").write_bytes(b"p" * (collect.MAX_POLICY_BYTES + 1))
    specs = rp.plan_runs(rp.CHEETAH, out)
    collect.collect_runs(specs, source, log=lambda s: None)
    calls = []
    monkeypatch.setattr(pipeline, "ensure_recommendation", lambda d, s, log: calls.append((d, s)))
    pipeline.collect_and_evaluate(specs, source, evaluate=True, log=lambda s: None)
    assert calls == [(out / "cheetah-2to3/coil/s0", run)]


def test_scores_in_grounds_match_each_ground_scored_alone():
    """The grounds are scored in parallel threads: each key keeps its own ground's number."""
    from coil.metrics.wasserstein import wasserstein

    rng = np.random.default_rng(0)
    demos = np.concatenate([rng.normal(size=(300, 4)) for _ in range(2)])

    class Toy:
        def evaluation_episodes(self, act, xi, episodes, seed):
            r = np.random.default_rng(seed)
            return [act(r.normal(size=(200, 4)), xi) for _ in range(episodes)], [1.0] * episodes

        def score(self, runs, returns, ground):
            return {"distance_stacked": wasserstein(np.concatenate(runs), demos, ground)}

    toy, xi = Toy(), np.full(4, 0.5)
    scores = recommend.scores_in_grounds(toy, lambda obs, x: obs + x, xi, episodes=2, seed=3)
    runs, returns = toy.evaluation_episodes(lambda obs, x: obs + x, xi, 2, 3)
    assert scores == {key: toy.score(runs, returns, g) for key, g in rp.GROUNDS.items()}
    assert scores["W1"] != scores["W2sq"]


def test_gail_discriminator_stats_from_losses(tmp_path):
    """A saturated GAIL discriminator is reported as such: accuracy from ``losses.csv`` and the
    mean reward beside the separated optimum log(0.2 / 0.8); other methods have none."""
    gail = fake_run(tmp_path / "g", "cheetah-3to2", "gail", 1, [0.9, 0.8, 0.7])
    rows = ["episode,steps,rewarder_disc_accuracy,sac_reward_mean"]
    rows += ["10,10000,1.0,", "11,11000,0.9,-1.30", "12,12000,1.0,-1.38"]  # warm-up: no SAC yet
    (gail / "losses.csv").write_text("\n".join(rows) + "\n")
    stats = claims.discriminator_stats(load_run(gail))
    assert stats["updates_logged"] == 3
    assert stats["accuracy_min"] == pytest.approx(0.9)
    assert stats["accuracy_mean"] == pytest.approx(2.9 / 3)
    assert stats["reward_mean"] == pytest.approx(-1.34)
    assert stats["separated_reward"] == pytest.approx(np.log(0.25))
    (line,) = [x for x in report._discriminator_lines([load_run(gail)]) if x]
    assert "cheetah-3to2 s1: accuracy min 0.900" in line and "-1.386" in line
    sail = fake_run(tmp_path / "s", "cheetah-3to2", "sail", 1, [0.9, 0.8, 0.7])
    (sail / "losses.csv").write_text("\n".join(rows) + "\n")
    assert claims.discriminator_stats(load_run(sail)) is None
    assert report._discriminator_lines([load_run(sail)]) == []


def test_body_labels_of_a_baseline_run(tmp_path):
    sail = fake_run(tmp_path / "s", "cheetah-3to2", "sail", 0, [0.9, 0.8, 0.7])
    assert recommend.body_labels(sail) == tuple(recommend.recommended_bodies(sail)) == ("default",)


def test_every_coil_run_is_scored_on_the_same_rule(repro):
    """A run that reported its box minimiser (its own rule) is compared on the body the
    default ``auto`` rule picks for its observation count, like every other run."""
    run_dir = repro / "cheetah-2to3/coil/s0"
    rec = json.loads((run_dir / "recommendation.json").read_text())
    rec["reported"] = "box"
    for n, rule in ((12, "tried"), (59, "tried"), (60, "box")):  # auto: 10 per parameter
        rec["observations"] = n
        (run_dir / "recommendation.json").write_text(json.dumps(rec))
        run = load_run(run_dir)
        assert claims.reported_key(run) == "box"
        assert claims.headline_key(run) == rule
    rec["observations"] = 12
    (run_dir / "recommendation.json").write_text(json.dumps(rec))
    runs = [load_run(repro / f"cheetah-2to3/coil/s{k}") for k in range(3)]
    assert claims.headline_stat(runs, "cheetah-2to3", "coil").values == pytest.approx(
        [0.3, 0.4, 0.5]
    )


def test_a_search_without_bo_reports_its_best_body(tmp_path):
    """Random search (or CMA-ES) reports its best body, not the default one: recommendation.json
    names it, so :func:`reported_key` scores that body."""
    run = tmp_path / "cheetah-2to3/coil-rs/s0"
    fake_run(run, "cheetah-2to3", "coil-rs", 0, [0.9, 0.5])
    bodies = recommend.recommended_bodies(run)
    assert set(bodies) == {"reported", "default"}
    assert bodies["reported"]["reported"] and not bodies["default"]["reported"]


def test_the_results_folder_is_an_argument(repro, tmp_path):
    """``results`` names the folder of every study (``coil reproduce --results``): the runs and
    the report are the reproduction's folders in it, and no checkout path is built in."""
    results = tmp_path / "elsewhere"
    (results / "reproduction").mkdir(parents=True)
    repro.rename(results / "reproduction" / "cheetah")
    result = pipeline.reproduce("cheetah", results=results, figures_only=True, log=lambda s: None)
    assert len(result["finished"]) == 7
    assert "coil 0.400 ± 0.082 (n=3)" in (results / "reproduction.md").read_text()
    assert (results / "reproduction" / "fig5a_2to3.png").is_file()
    for rep in rp.REPRODUCTIONS.values():
        assert not any(str(p).startswith("docs") for p in (rep.out, rep.docs, rep.checks or "."))
