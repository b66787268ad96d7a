"""The progress ETA comes from the recent rate of the run's current phase and names it: an
expert's random-action steps (no update) run many times faster than its SAC steps, so a rate
averaged over both is far off once SAC updates start."""

from __future__ import annotations

import io
import re
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from coil.train.callbacks import ProgressBar
from coil.train.expert import ExpertTraining
from coil.train.loop import CoImitation

HOPPER = str(Path(__file__).resolve().parents[1] / "examples" / "hopper" / "hopper.toml")


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _seconds(eta: str) -> int:
    h, m, s = (int(x) for x in eta.split(":"))
    return 3600 * h + 60 * m + s


def _expert(total: int, start: int) -> SimpleNamespace:
    """What the bar reads of an expert's training, with its own phases."""
    loop = SimpleNamespace(
        title="expert ant",
        total_steps=total,
        state=SimpleNamespace(steps=0, episodes=0, start_steps=start),
        episode_note=lambda row: "",
    )
    loop.progress_phase = lambda: ExpertTraining.progress_phase(loop)
    return loop


def test_the_eta_after_the_random_actions_is_within_a_quarter_of_the_time_left():
    # the case: step 1 233 of an Ant expert whose first 1 000 steps act randomly
    stream, clock = io.StringIO(), Clock()
    loop = _expert(total=3000, start=1000)
    cost = {"random actions": 0.001, "SAC updates": 0.3}  # seconds a step in each phase
    bar = ProgressBar(stream=stream, interval_s=30.0, clock=clock, headline="return")
    bar.on_run_start(loop)
    seen: list[tuple[int, float, str]] = []
    while loop.state.steps < loop.total_steps:
        clock.now += cost[loop.progress_phase()[0]]
        loop.state.steps += 1
        bar.on_step(loop)
        text = stream.getvalue()
        if text.count("\n") > len(seen):
            seen.append((loop.state.steps, clock.now, text.splitlines()[-1]))
    end = clock.now
    lines = [(steps, now, line) for steps, now, line in seen if "ETA 0" in line]
    assert lines, seen
    for steps, now, line in lines:
        assert "phase SAC updates" in line, line
        eta = _seconds(re.search(r"ETA (\d+:\d\d:\d\d)", line).group(1))
        assert abs(eta - (end - now)) <= 0.25 * (end - now), (steps, eta, end - now)
    # the old rate (steps over the whole run) said 1:41 at step 1 233, with 8:50 to go
    at_1233 = 1233 * 1.0 / (1.0 + 233 * 0.3)
    assert (3000 - 1233) / at_1233 < 0.25 * (end - (1.0 + 233 * 0.3))


def test_during_a_phase_that_ends_before_the_run_the_time_left_in_it_is_given():
    stream, clock = io.StringIO(), Clock()
    loop = _expert(total=3000, start=1000)
    bar = ProgressBar(stream=stream, interval_s=0.2, clock=clock, headline="return")
    bar.on_run_start(loop)
    for _ in range(500):
        clock.now += 0.001
        loop.state.steps += 1
        bar.on_step(loop)
    line = stream.getvalue().splitlines()[-1]
    assert "phase random actions" in line and "1000.0 steps/s" in line
    assert "ends in 0:00:01, run ETA after it" in line


def test_the_co_imitation_loops_phases_follow_its_schedule():
    schedule = SimpleNamespace(random_action_steps=10_000, rewarder_warmup_steps=20_000)
    loop = SimpleNamespace(config=SimpleNamespace(schedule=schedule), state=SimpleNamespace())
    loop._learning_phase = lambda steps: CoImitation._learning_phase(loop, steps)
    phases = {}
    for steps in (0, 9_999, 10_000, 19_999, 20_000, 1_000_000):
        loop.state.steps = steps
        phases[steps] = CoImitation.progress_phase(loop)
    assert phases == {
        0: ("random actions", 10_000),
        9_999: ("random actions", 10_000),
        10_000: ("rewarder warm-up", 20_000),
        19_999: ("rewarder warm-up", 20_000),
        20_000: ("imitation", None),
        1_000_000: ("imitation", None),
    }


class _Timed(io.StringIO):
    """A log that notes when each line was written, in this process's CPU seconds (the run's
    own work: other processes on the machine slow the wall clock unevenly)."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: list[tuple[float, str]] = []

    def write(self, text: str) -> int:
        self.lines.append((time.process_time(), text))
        return super().write(text)


@pytest.mark.slow
def test_a_real_experts_eta_is_within_a_quarter_of_the_time_left(tmp_path):
    """Measured on a run: a hopper expert's 400 random-action steps, then 800 SAC steps, the bar
    and the log on the process's CPU clock (the estimator's input and its target alike)."""
    from coil.train.expert import expert_env

    env = expert_env(HOPPER)
    training = ExpertTraining(env, "hopper", tmp_path / "run", 1200, start_steps=400)
    log = _Timed()
    bars = training.callbacks.callbacks
    bars[[isinstance(cb, ProgressBar) for cb in bars].index(True)] = ProgressBar(
        stream=log, interval_s=1.0, clock=time.process_time, headline="return"
    )
    training.run()
    end = log.lines[-1][0]
    checked = 0
    for at, line in log.lines[:-1]:
        eta = re.search(r"phase SAC updates, .* ETA (\d+:\d\d:\d\d)", line)
        if eta is None or end - at < 4.0:
            continue
        left = end - at
        assert abs(_seconds(eta.group(1)) - left) <= 0.25 * left + 1.0, (line, left)
        checked += 1
    assert checked >= 2, log.getvalue()
