"""Train the probe study's runs that are missing (issue 23): coil-probe on cheetah-2to3, seeds
0, 1, 2, the reproduction schedule at 60 000 steps, one run at a time.

    PYTHONPATH=/work/snap-probe python experiments/probes/train.py runs/probes [WORKERS]

Runs on a frozen snapshot of the code (``PYTHONPATH``; the commit named in README.md here: its
runs without probes are bit-identical to the co-adaptation study's snapshot 5acb458,
``tests/test_same_behaviour.py``), each run in a fresh process
(``coil.train.sweep.execute``: finished runs are skipped, a run with a checkpoint resumes from
it). Seeds a new machine's ``OUT`` with the committed finished runs so only what is missing
trains. The schedule is ``coil/data/reproduce/cheetah.json``, the co-adaptation study's, so
these runs stand beside its coil and sail runs at their 60 000-step evaluations.
"""

from __future__ import annotations

import multiprocessing as mp
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(1, str(Path(__file__).resolve().parents[1]))  # experiments/: the guard
from snapshot import require_snapshot  # noqa: E402

require_snapshot("0585123")

from coil.config import RunConfig  # noqa: E402
from coil.train.sweep import execute, plan, run_status  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "docs" / "results" / "probes" / "cheetah-2to3"  # the committed runs
SCHEDULE = REPO / "coil" / "data" / "reproduce" / "cheetah.json"
SEEDS = [0, 1, 2]
STEPS = 60_000


def _one(spec) -> str:
    started = time.time()
    summary = execute(spec)
    minutes = (time.time() - started) / 60
    return f"{spec.dir}: final W1 {summary.get('final_distance')} ({minutes:.1f} min)"


def main(out: str, workers: int = 1) -> None:
    base = RunConfig.load(SCHEDULE)
    specs = plan(["cheetah-2to3"], ["coil-probe"], SEEDS, out, steps=STEPS, base=base)
    for spec in specs:  # a new machine: the committed finished runs are not trained again
        committed = COMMITTED / spec.dir.parent.name / spec.dir.name
        if run_status(spec.dir) == "new" and run_status(committed) == "done":
            shutil.copytree(committed, spec.dir, dirs_exist_ok=True)
    todo = [s for s in specs if run_status(s.dir) != "done"]
    print(f"[{time.strftime('%H:%M:%S')}] {len(specs) - len(todo)} done, {len(todo)} to train:",
          ", ".join(f"{s.dir.parent.name}/s{s.seed}" for s in todo), flush=True)  # fmt: skip
    with mp.get_context("spawn").Pool(workers, maxtasksperchild=1) as pool:
        for line in pool.imap_unordered(_one, todo, chunksize=1):
            print(f"[{time.strftime('%H:%M:%S')}] finished {line}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/probes",
         int(sys.argv[2]) if len(sys.argv) > 2 else 1)  # fmt: skip
