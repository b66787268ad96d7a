"""What happens around a training loop without being part of it: logs, checkpoints, the
progress bar, timers. Each is a :class:`Callback`; the loop calls every hook of every callback in
order.

Hooks receive the loop as a :class:`Loop`: the view of it that callbacks read (its directory,
counters, what the progress bar says). :class:`~coil.train.loop.CoImitation` and
:class:`~coil.train.expert.ExpertTraining` both provide it, and this module imports neither, so
the imports go one way: loops → callbacks. The hooks that only the co-imitation loop calls (a
scored body, a probe, an evaluation, losses) receive a :class:`BodyLoop`, which adds the body
space and the history. A hook that raises stops the run; the run's ``finally`` still closes
every callback (:meth:`Callback.on_close`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol, TextIO

from tqdm.auto import tqdm

from coil.robots.morphology import MorphologySpace
from coil.runs.logger import RunLogger, read_table


class Counters(Protocol):
    """A loop's progress as callbacks read it."""

    steps: int
    episodes: int


class Loop(Protocol):
    """What every callback may read of the loop that calls it."""

    dir: Path  # the run directory
    resumed: bool  # whether the run continues from a checkpoint

    @property
    def state(self) -> Counters: ...

    @property
    def title(self) -> str:
        """What the progress bar calls the run (``coil cheetah-2to3``, ``expert cheetah2``)."""
        ...

    @property
    def total_steps(self) -> int: ...

    def episode_note(self, row: dict[str, Any]) -> str:
        """The progress bar's note on a finished episode (its row)."""
        ...

    def rows_to_redo(self) -> dict[str, set[int]]:
        """On resume, per table, the episodes whose rows this run writes again (beyond those
        after the checkpoint, which every table loses)."""
        ...

    def checkpoint_due(self) -> bool: ...

    def save_checkpoint(self) -> None: ...


class History(Counters, Protocol):
    """The co-imitation loop's progress: also the scored bodies, ``[[ξ, y, measured], ...]``."""

    history: list[list]


class BodyLoop(Loop, Protocol):
    """What the hooks only the co-imitation loop calls read beyond :class:`Loop`."""

    @property
    def state(self) -> History: ...

    @property
    def space(self) -> MorphologySpace: ...

    @property
    def baseline(self) -> float: ...


class Callback:
    """Override the hooks you need; every hook is a no-op by default."""

    def on_run_start(self, loop: Loop) -> None:
        """After the run directory is ready (fresh or resumed), before the first episode."""

    def on_step(self, loop: Loop) -> None:
        """After every environment step and its learning step."""

    def on_episode(self, loop: Loop, row: dict[str, Any]) -> None:
        """When an episode's row (co-imitation: with its distance) is ready, in episode order."""

    def on_morphology(self, loop: BodyLoop, xi: list[float], y: float) -> None:
        """When a body's block is scored: ``y(ξ)`` joined the history."""

    def on_probe(self, loop: BodyLoop, row: dict[str, Any]) -> None:
        """When a probed candidate body is scored (``row``: its ``probes.csv`` row; a probe
        round runs between a block's score and the next body, see coil/train/probes.py)."""

    def on_evaluation(self, loop: BodyLoop, result: dict[str, Any]) -> None:
        """When a periodic (or the final) evaluation of the best body is scored (its distances
        are computed beside the learner): ``result`` has its ``episode``, ``steps``, ``xi``."""

    def on_losses(self, loop: BodyLoop, losses: dict[str, float]) -> None:
        """At an episode's end, with the latest losses read from the learning step."""

    def on_episode_end(self, loop: Loop) -> None:
        """After an episode's bookkeeping (its block scored, evaluations done): checkpoints."""

    def on_checkpoint(self, loop: Loop) -> None:
        """After a checkpoint was written."""

    def on_close(self, loop: Loop) -> None:
        """When the run stops, finished or not (flush files, close bars)."""


def _every(hook: str) -> Callable[..., None]:
    """:class:`Callbacks`' ``hook``: the hook of every callback, in order."""

    def call(self: Callbacks, *args: Any) -> None:
        for cb in self.callbacks:
            getattr(cb, hook)(*args)

    call.__name__ = call.__qualname__ = hook
    call.__doc__ = getattr(Callback, hook).__doc__
    return call


class Callbacks(Callback):
    """Several callbacks as one: each hook calls every callback's, in order."""

    def __init__(self, callbacks: Sequence[Callback] = ()) -> None:
        self.callbacks = list(callbacks)

    def __iter__(self) -> Iterator[Callback]:
        return iter(self.callbacks)

    on_run_start = _every("on_run_start")
    on_step = _every("on_step")
    on_episode = _every("on_episode")
    on_morphology = _every("on_morphology")
    on_probe = _every("on_probe")
    on_evaluation = _every("on_evaluation")
    on_losses = _every("on_losses")
    on_episode_end = _every("on_episode_end")
    on_checkpoint = _every("on_checkpoint")
    on_close = _every("on_close")


class SectionClock:
    """Wall time per named section of the loop (``learn``, ``env``, ``evaluate``, …).

    The loop always keeps one (``loop.clock``): two ``perf_counter`` calls per section cost
    well under a microsecond, so benchmarks and profiles read real runs, not patched ones.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.started = time.perf_counter()

    @contextmanager
    def section(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds

    def reset(self) -> None:
        self.seconds.clear()
        self.started = time.perf_counter()

    @property
    def wall(self) -> float:
        """Seconds since the clock started (or was reset)."""
        return time.perf_counter() - self.started

    def shares(self) -> dict[str, float]:
        """Each section's share of the wall time since the start (or last reset)."""
        wall = max(self.wall, 1e-12)
        return {name: s / wall for name, s in sorted(self.seconds.items())}


class ProgressBar(Callback):
    """The run's progress on stderr: a tqdm bar over environment steps on a terminal (or in a
    notebook), else one plain line at most every ``interval_s`` seconds and one at the end.

    A bar redraws itself many times a second; sent to a file (``nohup coil train ... > log``)
    every redraw stays there, hundreds of KB of them. The plain line says what the bar says:
    steps of the total, the episode, the last episode's ``headline`` (a column of its row: the
    co-imitation loop's distance, an expert's return), the rate and the time left. ``stream``
    (default ``sys.stderr`` when the run starts) and ``clock`` are there for tests.
    """

    def __init__(
        self,
        enabled: bool = True,
        stream: TextIO | None = None,
        interval_s: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
        headline: str = "distance",
    ) -> None:
        self.enabled, self.stream, self.headline = enabled, stream, headline
        self.interval_s, self.clock = interval_s, clock
        self.bar: tqdm | None = None
        self._plain: TextIO | None = None  # the stream of plain lines, when not a terminal
        self._value: float | None = None  # the last episode's headline

    def on_run_start(self, loop: Loop) -> None:
        if not self.enabled:
            return
        stream = self.stream if self.stream is not None else sys.stderr
        if interactive(stream):
            self.bar = tqdm(
                total=loop.total_steps,
                initial=loop.state.steps,
                unit="step",
                desc=loop.title,
                file=stream,
                smoothing=0.05,
                dynamic_ncols=True,
            )
            return
        self._plain = stream
        self._started = self._last = self.clock()
        self._first_step = loop.state.steps

    def on_step(self, loop: Loop) -> None:
        if self.bar is not None:
            self.bar.update(1)
        elif self._plain is not None and self.clock() - self._last >= self.interval_s:
            self._line(loop)

    def on_episode(self, loop: Loop, row: dict[str, Any]) -> None:
        self._value = float(row[self.headline])
        if self.bar is not None:
            self.bar.set_postfix_str(loop.episode_note(row), refresh=False)

    def on_close(self, loop: Loop) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self._plain is not None:
            self._line(loop)  # where the run stopped, finished or not
            self._plain = None

    def _line(self, loop: Loop) -> None:
        """One plain progress line: steps, episodes, last headline, rate and ETA."""
        now, st, total = self.clock(), loop.state, loop.total_steps
        self._last = now
        done = st.steps - self._first_step
        rate = done / (now - self._started) if now > self._started else 0.0
        eta = duration((total - st.steps) / rate) if rate > 0 else "unknown"
        value = "none yet" if self._value is None else f"{self._value:.3f}"
        self._plain.write(
            f"{loop.title}: step {st.steps}/{total} ({100 * st.steps / total:.1f} %), "
            f"episode {st.episodes}, last {self.headline} {value}, {rate:.1f} steps/s, "
            f"ETA {eta}\n"
        )
        self._plain.flush()


def interactive(stream: TextIO) -> bool:
    """Whether a progress bar can redraw on ``stream``: a terminal, or a Jupyter kernel's."""
    try:
        if stream.isatty():
            return True
    except (AttributeError, ValueError):  # no isatty, or a closed file
        return False
    return "ipykernel" in sys.modules and stream is sys.stderr


def duration(seconds: float) -> str:
    """``seconds`` as ``H:MM:SS`` (an ETA)."""
    whole = max(0, round(seconds))
    return f"{whole // 3600}:{whole % 3600 // 60:02d}:{whole % 60:02d}"


#: The columns of an episode's row that are also TensorBoard scalars (those the row has).
EPISODE_SCALARS = ("distance", "env_return", "return", "steps_per_s")


class RunFiles(Callback):
    """The run's CSV tables and TensorBoard scalars (:class:`~coil.runs.logger.RunLogger`).

    On a resumed run, rows and scalars the killed run wrote after its checkpoint are dropped
    first, and the rows it will write again (:meth:`Loop.rows_to_redo`), so nothing is lost or
    duplicated.
    """

    def __init__(self) -> None:
        self.logger: RunLogger | None = None

    def on_run_start(self, loop: Loop) -> None:
        st = loop.state
        self.logger = RunLogger(loop.dir, purge_step=st.steps + 1 if loop.resumed else None)
        self.logger.truncate_after(st.episodes)
        self._truncate_probes(st.episodes)
        for table, episodes in loop.rows_to_redo().items():
            self.logger.drop_rows(table, episodes)

    def _truncate_probes(self, episode: int) -> None:
        """Drop ``probes.csv`` rows of rounds after ``episode`` (a killed run's, after its
        checkpoint; a run without probes has no such table)."""
        path = self.logger.path("probes")
        if path.exists():
            later = {int(r["episode"]) for r in read_table(path) if int(r["episode"]) > episode}
            self.logger.drop_rows("probes", later)

    def on_episode(self, loop: Loop, row: dict[str, Any]) -> None:
        self.logger.row("episodes", **row)
        scalars = {k: float(row[k]) for k in EPISODE_SCALARS if k in row}
        self.logger.scalars(row["steps"], "episode", scalars)

    def on_losses(self, loop: BodyLoop, losses: dict[str, float]) -> None:
        st = loop.state
        flat = {k.replace("/", "_"): v for k, v in sorted(losses.items())}
        self.logger.row("losses", lenient=True, episode=st.episodes, steps=st.steps, **flat)
        self.logger.scalars(st.steps, "train", losses)

    def on_morphology(self, loop: BodyLoop, xi: list[float], y: float) -> None:
        st, names = loop.state, loop.space.names
        body = dict(zip(names, xi, strict=True))
        self.logger.row(
            "morphologies",
            episode=st.episodes,
            steps=st.steps,
            index=len(st.history),
            y=y,
            measured=int(loop.state.history[-1][2]),
            **{f"xi_{n}": v for n, v in body.items()},
        )
        self.logger.scalars(st.steps, "morphology", {"y": y, **body})

    def on_probe(self, loop: BodyLoop, row: dict[str, Any]) -> None:
        self.logger.row("probes", **row)
        if row["used"]:  # one tag per candidate: a round's probes share their step
            self.logger.scalars(row["steps"], "probe", {f"y_{row['probe']}": row["y"]})

    def on_evaluation(self, loop: BodyLoop, result: dict[str, Any]) -> None:
        xi, episode, steps = result["xi"], result["episode"], result["steps"]
        ev = {k: v for k, v in result.items() if k not in ("xi", "episode", "steps")}
        self.logger.row(
            "evaluations",
            episode=episode,
            steps=steps,
            **ev,
            baseline=loop.baseline,
            **{f"xi_{n}": v for n, v in zip(loop.space.names, xi, strict=True)},
        )
        self.logger.scalars(steps, "eval", {**ev, "baseline": loop.baseline})

    def on_close(self, loop: Loop) -> None:
        if self.logger is not None:
            self.logger.close()


class Checkpoints(Callback):
    """A checkpoint at the episode ends the schedule names, and at the last one."""

    def on_episode_end(self, loop: Loop) -> None:
        if loop.checkpoint_due():
            loop.save_checkpoint()
