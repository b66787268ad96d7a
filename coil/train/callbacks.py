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

import os
import sys
import time
from collections import deque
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

    # Optional: ``progress_phase() -> (name, end step or None)``, the phase whose rate the
    # progress bar's ETA is measured in (see ProgressBar).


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
    steps of the total, the episode, the last training episode's ``headline`` (a column of its
    row: the co-imitation loop's distance, an expert's return; not the final evaluation's), the
    phase, its rate and the time left. A terminal that reports a width of 0 columns (some
    containers' pseudo-terminals) draws no bar: it gets the plain lines.

    The ETA comes from the rate of the last ``window_s`` seconds of the current phase (the
    loop's ``progress_phase()``, where it has one): steps cost differently in each (random
    actions take no update; SAC's take one each), so a rate averaged over the run is far off
    after a phase change. While a phase that ends before the run does is under way, the time
    left in it is known but not the run's (``ends in 0:00:05, run ETA after it``). The bar's
    note (the loop's ``episode_note``) is cut at its end to keep the line within the terminal's
    width. ``stream`` (default ``sys.stderr`` when the run starts), ``clock`` and ``columns``
    (default: the terminal's) are there for tests.
    """

    def __init__(
        self,
        enabled: bool = True,
        stream: TextIO | None = None,
        interval_s: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
        headline: str = "distance",
        window_s: float = 300.0,
        columns: int | None = None,
    ) -> None:
        self.enabled, self.stream, self.headline = enabled, stream, headline
        self.interval_s, self.clock, self.window_s = interval_s, clock, window_s
        self.columns = columns
        self.bar: tqdm | None = None
        self._plain: TextIO | None = None  # the stream of plain lines, when not a terminal
        self._value: float | None = None  # the last episode's headline
        self._note = ""  # the loop's note on the last episode (the bar's)
        self._phase: str | None = None  # the phase the rate is measured in
        self._samples: deque[tuple[float, int]] = deque()  # (time, steps) in this phase
        self._drawn = float("-inf")  # when the bar's postfix was last rewritten

    def on_run_start(self, loop: Loop) -> None:
        if not self.enabled:
            return
        stream = self.stream if self.stream is not None else sys.stderr
        self._sample(loop, force=True)
        self._last = self.clock()
        width = self.columns if self.columns is not None else terminal_width(stream)
        if interactive(stream) and width != 0:
            self.bar = tqdm(
                total=loop.total_steps,
                initial=loop.state.steps,
                unit="step",
                desc=loop.title,
                file=stream,
                ncols=width if self.columns is not None else None,
                dynamic_ncols=self.columns is None,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt}{postfix}",
            )
            return
        self._plain = stream

    def on_step(self, loop: Loop) -> None:
        if self.bar is None and self._plain is None:
            return  # disabled
        now = self._sample(loop)
        if self.bar is not None:
            self.bar.update(1)
            if now - self._drawn >= 0.5:
                self._postfix(loop, now)
        elif self._plain is not None and now - self._last >= self.interval_s:
            self._line(loop)

    def on_episode(self, loop: Loop, row: dict[str, Any]) -> None:
        self._value = float(row[self.headline])
        if self.bar is not None:
            self._note = loop.episode_note(row)
            self._postfix(loop, self.clock())

    def on_close(self, loop: Loop) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self._plain is not None:
            self._line(loop)  # where the run stopped, finished or not
            self._plain = None

    # ------------------------------------------------------------------ rate and ETA
    def _sample(self, loop: Loop, force: bool = False) -> float:
        """Note ``(now, steps)`` (at most one a second), starting afresh when the phase changes;
        returns now."""
        now, steps = self.clock(), loop.state.steps
        phase = _phase(loop)[0]
        if phase != self._phase:
            self._phase, force = phase, True
            self._samples.clear()
        if force or now - self._samples[-1][0] >= 1.0:
            self._samples.append((now, steps))
            while len(self._samples) > 2 and now - self._samples[1][0] >= self.window_s:
                self._samples.popleft()
        return now

    def _rate(self, loop: Loop, now: float) -> float:
        """Steps a second over the current phase's last ``window_s`` seconds (0: not known)."""
        t0, s0 = self._samples[0]
        return (loop.state.steps - s0) / (now - t0) if now > t0 else 0.0

    def _eta(self, loop: Loop, now: float, compact: bool = False) -> str:
        """The phase, its rate and the time left: ``phase imitation, 8.0 steps/s, ETA 0:01:55``
        (a phase that ends before the run: the time left in it, the run's ETA once the next
        phase's rate is known)."""
        phase, end = _phase(loop)
        st, total, rate = loop.state, loop.total_steps, self._rate(loop, now)
        named = "" if phase is None else f"phase {phase}, "
        if rate <= 0:
            return "ETA unknown" if compact else f"{named}ETA unknown"
        if end is not None and st.steps < end < total:  # short: it shares a bar's line
            left = duration((end - st.steps) / rate)
            return (
                "ETA later"
                if compact
                else f"{named}{rate:.1f} steps/s, ends in {left}, run ETA after it"
            )
        eta = f"ETA {duration((total - st.steps) / rate)}"
        return eta if compact else f"{named}{rate:.1f} steps/s, {eta}"

    # ------------------------------------------------------------------ what is written
    def _postfix(self, loop: Loop, now: float) -> None:
        """The bar's text after the counts: ETA first, then the note cut to the width left."""
        self._drawn = now
        eta = self._eta(loop, now)
        note = self._note
        width = self.columns if self.columns is not None else terminal_width(self.bar.fp)
        if width and note:
            room = self._room(width, eta)
            head = note.split(" ξ[")[0]  # the distance: never cut while the ETA can shrink
            if room < len(head):
                eta = self._eta(loop, now, compact=True)
                room = self._room(width, eta)
            note = note if len(note) <= room else note[: max(0, room - 1)] + "…"
        self.bar.set_postfix_str(f"{eta}, {note}" if note.strip("…") else eta, refresh=False)

    def _room(self, width: int, eta: str) -> int:
        """Columns left for the note on a bar line of ``width`` after the counts and ``eta``."""
        fixed = dict(self.bar.format_dict, ncols=None, postfix=f"{eta}, ")
        fixed["bar_format"] = fixed["bar_format"].replace("{bar}", "")
        return width - len(tqdm.format_meter(**fixed)) - MIN_BAR

    def _line(self, loop: Loop) -> None:
        """One plain progress line: steps, episodes, last headline, phase, rate and ETA."""
        now, st, total = self.clock(), loop.state, loop.total_steps
        self._last = now
        value = "none yet" if self._value is None else f"{self._value:.3f}"
        self._plain.write(
            f"{loop.title}: step {st.steps}/{total} ({100 * st.steps / total:.1f} %), "
            f"episode {st.episodes}, last training episode's {self.headline} {value}, "
            f"{self._eta(loop, now)}\n"
        )
        self._plain.flush()


#: Columns the terminal bar keeps for the bar itself when it cuts the note to fit.
MIN_BAR = 10


def _phase(loop: Loop) -> tuple[str | None, int | None]:
    """The loop's phase and the step it ends at (``None``: the run's end); ``(None, None)`` for
    a loop that names none."""
    phase = getattr(loop, "progress_phase", None)
    return phase() if callable(phase) else (None, None)


def terminal_width(stream: TextIO) -> int | None:
    """The columns of the terminal ``stream`` writes to (``None``: not known, e.g. a notebook)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return None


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
            # 1 from the first block on the committed body: the commit point (commit.*)
            **({"committed": int(st.committed is not None)} if loop.config.commit.enabled else {}),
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
