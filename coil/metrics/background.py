"""Exact episode distances computed beside the learner, on the second core.

The loop needs a training episode's distance to the demonstrations only when its body's block
ends (for ``y(ξ)``) or a checkpoint is written, so each one can be computed while the next
episode trains. POT's network simplex and the cost matrix release the GIL, so a single worker
thread keeps a second core busy without a second process (and without copying the demonstration
frames to one). The numbers are exactly those computed inline: the same function, the same
inputs, collected in episode order.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from coil.metrics.wasserstein import EarlyEnd, Ground, episode_distances


class EpisodeDistances:
    """Queue of ``(record, distance)`` pairs: ``submit`` an episode, ``collect`` them in order.

    ``record`` is whatever the caller wants back with the distance (its log row); an episode with
    no positions to measure (diverged) is queued with ``positions=None`` and comes back with NaN.
    ``background=False`` computes each distance at ``submit`` (the inline reference);
    ``early_end``: how an episode that ends early is scored (terminating tasks, see
    :class:`~coil.metrics.wasserstein.EarlyEnd`).
    """

    def __init__(
        self,
        demo_positions: list[np.ndarray],
        ground: Ground,
        background: bool = True,
        early_end: EarlyEnd | None = None,
    ) -> None:
        self.demo_positions = demo_positions
        self.ground = ground
        self.early_end = early_end
        self._pool = (
            ThreadPoolExecutor(1, thread_name_prefix="coil-distance") if background else None
        )
        self._queue: list[tuple[Any, Future | None]] = []

    def __len__(self) -> int:
        return len(self._queue)

    @property
    def measured(self) -> int:
        """Queued episodes that will get a distance (not diverged)."""
        return sum(future is not None for _, future in self._queue)

    def submit(self, record: Any, positions: np.ndarray | None, early: bool = True) -> None:
        """Queue an episode; ``early=False`` scores it without the early-end rule (an episode
        the run's step budget cut short did not fall: it is scored as a time limit's)."""
        future = None
        if positions is not None:
            if self._pool is None:
                future = Future()
                future.set_result(self._distance(positions, early))
            else:
                future = self._pool.submit(self._distance, positions, early)
        self._queue.append((record, future))

    def collect(self, wait: bool = True) -> list[tuple[Any, float]]:
        """The queued episodes whose distance is ready, oldest first — all of them with
        ``wait`` (blocking), else only the leading run that is already done."""
        out = []
        while self._queue:
            record, future = self._queue[0]
            if future is not None and not wait and not future.done():
                break
            self._queue.pop(0)
            out.append((record, float("nan") if future is None else future.result()))
        return out

    def close(self) -> None:
        """Stop the worker; queued work not yet collected is dropped (it is redone after a
        resume, because it lies after the last checkpoint)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._queue.clear()

    def _distance(self, positions: np.ndarray, early: bool = True) -> float:
        early_end = self.early_end if early else None
        distances = episode_distances(
            [positions], self.demo_positions, self.ground, early_end=early_end
        )
        return float(distances[0])


class BackgroundScores:
    """Evaluation scores computed beside the learner: ``submit(record, fn, *args)`` queues
    ``fn(*args)`` on a worker thread, ``collect`` returns ``(record, result)`` pairs in the order
    they were submitted. The evaluation episodes themselves run on the caller's thread (they
    need the current policy); only their exact distances, the costly part, wait here.
    """

    def __init__(self, background: bool = True) -> None:
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="coil-eval") if background else None
        self._queue: list[tuple[Any, Future]] = []

    def __len__(self) -> int:
        return len(self._queue)

    def submit(self, record: Any, fn: Any, *args: Any) -> None:
        if self._pool is None:
            future: Future = Future()
            future.set_result(fn(*args))
        else:
            future = self._pool.submit(fn, *args)
        self._queue.append((record, future))

    def collect(self, wait: bool | Any = True) -> list[tuple[Any, Any]]:
        """Ready results, oldest first. ``wait``: True waits for all, False for none (only the
        leading run already done), a predicate ``wait(record)`` for the records it accepts."""
        out = []
        while self._queue:
            record, future = self._queue[0]
            must = wait(record) if callable(wait) else bool(wait)
            if not must and not future.done():
                break
            self._queue.pop(0)
            out.append((record, future.result()))
        return out

    def close(self) -> None:
        """Stop the worker; what was not collected is dropped (a resumed run redoes it)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._queue.clear()
