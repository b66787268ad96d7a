"""The progress bar draws only where it can redraw: tqdm on a terminal, plain lines elsewhere."""

from __future__ import annotations

import io
from types import SimpleNamespace

from coil.train.callbacks import ProgressBar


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
        "coil cheetah-2to3: step 80/1000 (8.0 %), episode 0, last distance none yet, "
        "8.0 steps/s, ETA 0:01:55",
        "coil cheetah-2to3: step 120/1000 (12.0 %), episode 1, last distance 0.512, "
        "8.0 steps/s, ETA 0:01:50",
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
        "expert cheetah2: step 1000/2000 (50.0 %), episode 1, last return -103.320, "
        "1000.0 steps/s, ETA 0:00:01\n"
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
