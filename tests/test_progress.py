"""Progress draws only where it can redraw: a run's tqdm bar and a sweep's block on a terminal,
plain lines elsewhere (a log, a pipe); ``coil reproduce`` and ``coil sweep`` fail in one line
where there is nothing to do or a package is missing."""

from __future__ import annotations

import io
import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from coil.cli import main
from coil.train.callbacks import ProgressBar
from coil.train.sweep import RunProgress, SweepProgress, plan, run_progress, run_sweep


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    """A clock the test moves: ``now`` seconds."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _loop(total: int = 1000, title: str = "coil cheetah-2to3") -> SimpleNamespace:
    """What the bar reads of a loop (coil.train.callbacks.Loop)."""
    return SimpleNamespace(
        title=title,
        total_steps=total,
        state=SimpleNamespace(steps=0, episodes=0),
        episode_note=lambda row: f"ep {row['episode']}",
    )


def _steps(bar: ProgressBar, loop: SimpleNamespace, n: int, clock: Clock, dt: float) -> None:
    for _ in range(n):
        loop.state.steps += 1
        clock.now += dt
        bar.on_step(loop)


def test_not_a_terminal_gets_a_plain_line_at_most_every_interval_and_one_at_the_end():
    stream, clock, loop = io.StringIO(), Clock(), _loop()
    bar = ProgressBar(stream=stream, interval_s=10.0, clock=clock)
    bar.on_run_start(loop)
    _steps(bar, loop, 79, clock, 0.125)
    assert stream.getvalue() == ""  # 9.875 s: not yet
    _steps(bar, loop, 1, clock, 0.125)
    loop.state.episodes = 1
    bar.on_episode(loop, {"episode": 1, "distance": 0.51234})
    _steps(bar, loop, 40, clock, 0.125)  # 5 s more: no line
    bar.on_close(loop)
    lines = stream.getvalue().splitlines()
    assert lines == [
        "coil cheetah-2to3: step 80/1000 (8.0 %), episode 0, last training episode's distance "
        "none yet, 8.0 steps/s, ETA 0:01:55",
        "coil cheetah-2to3: step 120/1000 (12.0 %), episode 1, last training episode's distance "
        "0.512, 8.0 steps/s, ETA 0:01:50",
    ]
    assert "\r" not in stream.getvalue()


def test_the_plain_line_names_the_loops_headline():
    """An expert's training shows its last return where the co-imitation loop shows a
    distance."""
    stream, clock, loop = io.StringIO(), Clock(), _loop(total=2000, title="expert cheetah2")
    bar = ProgressBar(stream=stream, interval_s=10.0, clock=clock, headline="return")
    bar.on_run_start(loop)
    _steps(bar, loop, 1000, clock, 0.001)
    loop.state.episodes = 1
    bar.on_episode(loop, {"episode": 1, "return": "-103.32"})
    bar.on_close(loop)
    assert stream.getvalue() == (
        "expert cheetah2: step 1000/2000 (50.0 %), episode 1, last training episode's return "
        "-103.320, 1000.0 steps/s, ETA 0:00:01\n"
    )


def test_a_long_run_to_a_file_stays_small():
    stream, clock, loop = io.StringIO(), Clock(), _loop(total=20_000)
    bar = ProgressBar(stream=stream, interval_s=60.0, clock=clock)
    bar.on_run_start(loop)
    for episode in range(1, 21):  # 20 000 steps at 7.5 steps/s: about 44 minutes
        _steps(bar, loop, 1000, clock, 1 / 7.5)
        loop.state.episodes = episode
        bar.on_episode(loop, {"episode": episode, "distance": 0.6})
    bar.on_close(loop)
    assert 44 <= len(stream.getvalue().splitlines()) <= 46
    assert len(stream.getvalue()) < 6_000


def test_a_terminal_gets_the_tqdm_bar():
    stream, loop = Terminal(), _loop()
    bar = ProgressBar(stream=stream)
    bar.on_run_start(loop)
    for _ in range(10):
        loop.state.steps += 1
        bar.on_step(loop)
    bar.on_episode(loop, {"episode": 1, "distance": 0.5})
    bar.on_close(loop)
    text = stream.getvalue()
    assert "\r" in text and "coil cheetah-2to3" in text and "10/1000" in text
    assert "last distance" not in text


def test_disabled_writes_nothing_anywhere():
    for stream in (io.StringIO(), Terminal()):
        loop = _loop()
        bar = ProgressBar(enabled=False, stream=stream)
        bar.on_run_start(loop)
        loop.state.steps += 1
        bar.on_step(loop)
        bar.on_episode(loop, {"episode": 1, "distance": 0.5})
        bar.on_close(loop)
        assert stream.getvalue() == ""


# ----------------------------------------------------------------------- sweeps and reproduce
def _sweep_specs(out: Path):
    """Three planned runs of 1000 steps (nothing trained: the tests write their tables)."""
    return plan(["cheetah-2to3"], ["sail", "coil"], [0], out, steps=1000) + plan(
        ["cheetah-2to3"], ["coil-rs"], [0], out, steps=1000
    )


def _write_tables(run: Path, steps: list[int], distances: list[float]) -> None:
    """``episodes.csv`` and ``evaluations.csv`` as a live run appends them, and its start line
    in ``sweep.log``."""
    run.mkdir(parents=True, exist_ok=True)
    (run / "sweep.log").write_text("[…] new: cheetah-2to3\n")
    rows = "".join(f"{i + 1},{s},0,0.9,1.0\n" for i, s in enumerate(steps))
    (run / "episodes.csv").write_text("episode,steps,morphology,distance,env_return\n" + rows)
    evals = "".join(f"{5 * (i + 1)},{100 * (i + 1)},{d}\n" for i, d in enumerate(distances))
    (run / "evaluations.csv").write_text("episode,steps,distance_stacked\n" + evals)


def test_sweep_progress_off_a_terminal_is_plain_lines_of_runs_steps_distance_and_eta(tmp_path):
    specs = _sweep_specs(tmp_path / "out")
    stream, clock = io.StringIO(), Clock()
    progress = SweepProgress(specs, finished_before=1, stream=stream, interval_s=60, clock=clock)
    progress.update()  # nothing started: no run running, no rate yet
    _write_tables(specs[0].dir, [100, 200, 300], [0.812, 0.61234])
    _write_tables(specs[1].dir, [50, 100], [])
    clock.now = 30.0
    progress.update()  # within the interval: no line
    clock.now = 80.0
    progress.update()
    progress.ended(specs[0], ok=True)
    clock.now = 100.0
    progress.say(stream.write, "done: the first run\n")
    text = stream.getvalue()
    assert "\r" not in text and "\x1b" not in text
    assert text.splitlines() == [
        "sweep: 1 done, 0 running, 3 left of 4; ETA unknown (no steps yet)",
        # 400 steps in 80 s: 5 steps/s; 700 + 900 + the third run's 1000 to go
        "sweep: 1 done, 2 running, 1 left of 4; 5.0 steps/s, ETA 0:08:40",
        "  cheetah-2to3/sail/s0: step 300/1000 (30.0 %), last W₁ 0.612",
        "  cheetah-2to3/coil/s0: step 100/1000 (10.0 %), last W₁ none yet",
        "done: the first run",
        # the first run's 1000 steps and the second's 100 in 100 s: 11 steps/s, 1900 to go
        "sweep: 2 done, 1 running, 1 left of 4; 11.0 steps/s, ETA 0:02:53",
        "  cheetah-2to3/coil/s0: step 100/1000 (10.0 %), last W₁ none yet",
    ]


def test_a_resumed_run_counts_from_where_it_was_and_runs_only_once_it_writes(tmp_path):
    """A run resumed from a checkpoint starts with steps done: they do not count as the
    sweep's speed; its old sweep.log (an earlier sweep's) does not make it running."""
    specs = _sweep_specs(tmp_path / "out")[:1]
    _write_tables(specs[0].dir, [400, 500], [0.7])
    os.utime(specs[0].dir / "sweep.log", (time.time() - 3600,) * 2)
    stream, clock = io.StringIO(), Clock()
    progress = SweepProgress(specs, stream=stream, interval_s=0, clock=clock)
    clock.now = 10.0
    progress.update()
    assert stream.getvalue().splitlines() == [
        "sweep: 0 done, 0 running, 1 left of 1; ETA unknown (no steps yet)"
    ]
    _write_tables(specs[0].dir, [400, 500, 600], [0.7])  # started: 100 steps in 20 s
    clock.now = 20.0
    progress.update()
    assert stream.getvalue().splitlines()[1:] == [
        "sweep: 0 done, 1 running, 0 left of 1; 5.0 steps/s, ETA 0:01:20",
        "  cheetah-2to3/sail/s0: step 600/1000 (60.0 %), last W₁ 0.700",
    ]


def test_a_long_table_is_read_from_its_end(tmp_path):
    """A run's episodes.csv grows to megabytes: the last row is read from the tail."""
    spec = _sweep_specs(tmp_path / "out")[0]
    _write_tables(spec.dir, list(range(1, 20_001)), [0.5] * 3000)
    with (spec.dir / "episodes.csv").open("a") as f:
        f.write("20001,20001,0,0.")  # a row the run is writing right now: not complete
    assert (spec.dir / "episodes.csv").stat().st_size > 400_000
    assert run_progress(spec) == RunProgress(steps=20_000, total=1000, distance=0.5)


def test_sweep_progress_on_a_terminal_redraws_its_block(tmp_path):
    specs = _sweep_specs(tmp_path / "out")
    stream, clock = Terminal(), Clock()
    progress = SweepProgress(specs, stream=stream, interval_s=60, clock=clock)
    _write_tables(specs[0].dir, [100], [])
    clock.now = 1.0
    progress.update()  # two lines: the summary and the running run
    progress.update()  # a terminal redraws at every poll, over the two lines
    progress.say(stream.write, "a log line\n")
    text = stream.getvalue()
    assert text.count("\x1b[2F\x1b[J") == 2 and "a log line\n" in text
    assert text.endswith("  cheetah-2to3/sail/s0: step 100/1000 (10.0 %), last W₁ none yet\n")


def test_figures_only_without_finished_runs_is_an_error(tmp_path, capsys):
    for out in (tmp_path / "nothing", tmp_path):  # missing, and a folder without runs
        argv = ["reproduce", "cheetah", "--figures-only", "--out", str(out)]
        assert main([*argv, "--docs", str(tmp_path / "docs")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("coil reproduce: error: ")
        assert "--figures-only" in err and str(out) in err and "cheetah-2to3/coil/s0" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no table written


@pytest.mark.parametrize(
    ("module", "argv", "pip"),
    [
        ("ray", ["reproduce", "cheetah", "--out", "OUT"], 'pip install "coil-coimitation[ray]"'),
        ("ray", ["sweep", "--tasks", "cheetah-2to3", "--methods", "sail", "--out", "OUT"],
         'pip install "coil-coimitation[ray]"'),
    ],
)  # fmt: skip
def test_a_missing_extra_is_one_line_with_its_pip_install(tmp_path, capsys, monkeypatch, module,
                                                          argv, pip):  # fmt: skip
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert main([*argv, *(["--docs", str(tmp_path / "d")] if argv[0] == "reproduce" else [])]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"needs the package {module!r}" in err
    assert err.endswith(pip) and "internal error" not in err


@pytest.mark.slow
def test_a_tiny_sweep_shows_its_progress_and_its_runs_log_plain_lines(tmp_path, monkeypatch):
    pytest.importorskip("ray", reason="sweeps need the 'ray' extra")
    from helpers import record_gait_demos, tiny_config

    # The driver looks at running runs each time Ray's wait times out. At the default 5 s a tiny
    # run on a fast machine can start and end between two looks (CI, stop 31), so look often.
    monkeypatch.setattr("coil.train.sweep.POLL_S", 0.05)

    demos = record_gait_demos(tmp_path / "demos.npz")
    task = "cheetah-2to3"
    specs = plan([task], ["sail"], [0, 1], tmp_path / "out", base=tiny_config("sail"),
                 demos={task: str(demos)})  # fmt: skip
    stream = io.StringIO()
    result = run_sweep(
        specs, num_cpus=1, log=lambda t: print(t, file=stream), progress=stream,
        progress_interval_s=0,
    )  # fmt: skip
    assert len(result["ran"]) == 2 and not result["failed"]
    lines = stream.getvalue().splitlines()
    total = specs[0].config["schedule"]["total_steps"]
    assert [line for line in lines if line.startswith("sweep:")][-1] == (
        "sweep: 2 done, 0 running, 0 left of 2; ETA 0:00:00"
    )
    running = [line for line in lines if line.startswith(f"  {task}/sail/s")]
    assert any(f"/{total} (" in line for line in running)  # steps of a running run were shown
    for spec in specs:
        log = (spec.dir / "sweep.log").read_text()
        assert "\r" not in log and f"step {total}/{total} (100.0 %)" in log
