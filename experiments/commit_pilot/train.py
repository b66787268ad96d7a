"""Pilot the searches that commit: coil-pop and coil-commit, 100 000 steps, seeds 1 and 2.

    PYTHONPATH=/work/snap-commit python experiments/commit_pilot/train.py OUT [WORKERS]

The seeds are those on which the co-adaptation study's coil did not reach the demonstrator-like
body. Every run takes the study's schedule (``coil/data/reproduce/cheetah.json``) with each
method's own settings (one episode per body, the commit at 60 % of the run), on the frozen
snapshot named below (see ``experiments/snapshot.py``), each in a fresh process; a finished run is
skipped, one with a checkpoint resumes. Runs go to ``OUT/cheetah-2to3/METHOD/sSEED``.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(1, str(REPO / "experiments"))
from snapshot import require_snapshot  # noqa: E402

SNAPSHOT = "0eb97f5"
require_snapshot(SNAPSHOT)

from coil.config import RunConfig  # noqa: E402
from coil.train.sweep import execute, plan, run_status  # noqa: E402

SCHEDULE = REPO / "coil/data/reproduce/cheetah.json"
TASK, STEPS, SEEDS, METHODS = "cheetah-2to3", 100_000, (1, 2), ("coil-pop", "coil-commit")


def _one(spec) -> str:
    started = time.time()
    summary = execute(spec)
    minutes = (time.time() - started) / 60
    return f"{spec.dir}: final W1 {summary.get('final_distance')} ({minutes:.1f} min)"


def main(out: str, workers: int) -> None:
    base = RunConfig.load(SCHEDULE)
    specs = [
        spec
        for seed in SEEDS
        for spec in plan([TASK], METHODS, [seed], out, steps=STEPS, base=base)
    ]
    todo = [s for s in specs if run_status(s.dir) != "done"]
    print(f"[{time.strftime('%H:%M:%S')}] {len(specs) - len(todo)} done, {len(todo)} to train:",
          ", ".join(f"{s.method}/s{s.seed}" for s in todo), flush=True)  # fmt: skip
    with mp.get_context("spawn").Pool(workers, maxtasksperchild=1) as pool:
        for line in pool.imap_unordered(_one, todo, chunksize=1):
            print(f"[{time.strftime('%H:%M:%S')}] finished {line}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/commit-pilot",
         int(sys.argv[2]) if len(sys.argv) > 2 else 4)  # fmt: skip
