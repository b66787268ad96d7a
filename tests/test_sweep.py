"""``coil sweep`` on a local Ray: runs complete, the table is written, interrupted sweeps resume
without repeating finished runs."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import EPISODE, record_gait_demos, tiny_config

from coil.cli import main
from coil.demos.format import Demonstrations
from coil.results.plots import plot_runs
from coil.train.loop import CoImitation
from coil.train.sweep import WORKER_ENV, plan, run_sweep

ray = pytest.importorskip("ray", reason="sweeps need the 'ray' extra")
TASK = "cheetah-2to3"


@pytest.fixture(scope="module")
def ray_session():
    """One local Ray for the module (start-up takes seconds): 2 CPUs, one thread per run."""
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": dict(WORKER_ENV)},
    )
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    return record_gait_demos(tmp_path_factory.mktemp("sweep_demos") / "demos.npz")


def _specs(out: Path, seeds, demos: Path):
    return plan([TASK], ["sail"], seeds, out, base=tiny_config("sail"), demos={TASK: str(demos)})


@pytest.fixture(scope="module")
def finished(ray_session, demos, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("sweep") / "out"
    return out, run_sweep(_specs(out, [0, 1], demos), log=lambda _: None, plot=plot_runs)


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_two_run_sweep_completes_and_writes_the_table(finished):
    out, result = finished
    assert not result["failed"] and not result["skipped"]
    assert sorted(result["ran"]) == [str(out / TASK / "sail" / f"s{s}") for s in (0, 1)]
    for seed in (0, 1):
        assert (out / TASK / "sail" / f"s{seed}" / "summary.json").exists()
    (row,) = _rows(out / "results.csv")
    assert (row["task"], row["method"], row["seeds"]) == (TASK, "sail", "2")
    finals = [
        json.loads((out / TASK / "sail" / f"s{s}" / "summary.json").read_text())["final_distance"]
        for s in (0, 1)
    ]
    assert finals[0] != finals[1]  # two seeds, two outcomes: the spread is not trivially 0
    assert float(row["final_distance_mean"]) == pytest.approx(np.mean(finals), rel=1e-9)
    assert float(row["final_distance_std"]) == pytest.approx(np.std(finals), rel=1e-9)
    md = (out / "results.md").read_text()
    assert "| task | method | seeds | final distance (mean ± std)" in md
    assert f"| {TASK} | sail | 2/2 |" in md
    assert (out / "figures" / f"{TASK}_distance.png").stat().st_size > 1000
    assert (out / "figures" / f"{TASK}_distance.pdf").exists()


class _Interrupted(Exception):
    pass


@pytest.mark.slow
def test_interrupted_sweep_resumes_without_repeating_finished_runs(finished, demos, tmp_path):
    out = tmp_path / "out"
    base = out / TASK / "sail"
    shutil.copytree(finished[0] / TASK / "sail" / "s0", base / "s0")  # finished before
    before = {p: p.stat().st_mtime_ns for p in (base / "s0").rglob("*") if p.is_file()}

    config = tiny_config("sail").replace(seed=1)  # s1: interrupted after its third checkpoint
    run = CoImitation(config, base / "s1", Demonstrations.load(demos), progress=False)
    save = run.save_checkpoint

    def save_then_stop() -> None:
        save()
        if run.state.episodes >= 3:
            raise _Interrupted

    run.save_checkpoint = save_then_stop
    with pytest.raises(_Interrupted):
        run.run()
    assert not (base / "s1" / "summary.json").exists()
    (base / "s2").mkdir()  # s2: started, killed before any checkpoint
    (base / "s2" / "episodes.csv").write_text("episode,steps\n1,40\n")
    (base / "s2" / "notes.txt").write_text("a user's file: never deleted")

    specs = _specs(out, [0, 1, 2], demos)
    assert [s.status for s in specs] == ["done", "resume", "new"]
    assert (
        main(
            [
                "sweep",
                "--tasks",
                TASK,
                "--methods",
                "sail",
                "--seeds",
                "0",
                "1",
                "2",
                "--out",
                str(out),
                "--dry-run",
            ]
        )
        == 0
    )
    result = run_sweep(specs, log=lambda _: None)

    assert result["skipped"] == [str(base / "s0")] and not result["failed"]
    assert sorted(result["ran"]) == [str(base / "s1"), str(base / "s2")]
    after = {p: p.stat().st_mtime_ns for p in (base / "s0").rglob("*") if p.is_file()}
    assert after == before, "a finished run was touched"
    for seed in (1, 2):
        episodes = _rows(base / f"s{seed}" / "episodes.csv")
        assert [int(r["episode"]) for r in episodes] == list(range(1, 7)), seed
        assert int(episodes[-1]["steps"]) == 6 * EPISODE
    assert "resume: cheetah-2to3 sail s1" in (base / "s1" / "sweep.log").read_text()
    assert (base / "s2" / "notes.txt").read_text() == "a user's file: never deleted"
    (row,) = _rows(out / "results.csv")
    assert row["seeds"] == "3"


def test_plan_rejects_bad_names_before_running(tmp_path):
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        plan([TASK], ["nope"], [0], tmp_path)
    with pytest.raises(ValueError, match="unknown configuration key"):
        plan([TASK], ["sail"], [0], tmp_path, overrides={"sac.nope": "1"})
    (spec,) = plan([TASK], ["sail"], [4], tmp_path, steps=123, overrides={"sac.batch_size": "64"})
    assert spec.dir == tmp_path / TASK / "sail" / "s4"
    assert spec.config["schedule"]["total_steps"] == 123 and spec.config["threads"] == 1
    assert spec.config["sac"]["batch_size"] == 64 and spec.status == "new"
