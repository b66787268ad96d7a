"""Train the co-adaptation study's missing runs, two (or WORKERS) at a time, in a fixed order.

    PYTHONPATH=/work/snap-coadapt python experiments/coadaptation/train.py runs/coadapt [WORKERS]

Runs on a frozen snapshot of the code (``PYTHONPATH``; see README.md here), each in a fresh
process (``coil.experiment.sweep.execute``: finished runs are skipped, a run with a checkpoint
resumes from it), the ceiling controls first, then seed by seed coil and sail, then coil-rs
seed by seed (the probe study reads coil and sail at 60 000 steps; the order changes no run).
Seeds a new machine's ``OUT`` with the committed finished runs so that only what is missing
trains. WORKERS (default 2) runs that many at once: each run uses about one core, so three runs
left on 2 cores finish sooner three at a time than two and then one alone.
"""

from __future__ import annotations

import multiprocessing as mp
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(1, str(Path(__file__).resolve().parents[1]))  # experiments/: the guard
from snapshot import require_snapshot  # noqa: E402

require_snapshot("5acb458")

from coil.experiment.reproduce import get_reproduction, plan_runs  # noqa: E402
from coil.experiment.sweep import execute, run_status  # noqa: E402

# the committed runs (artefacts stay in the results folder)
COMMITTED = (
    Path(__file__).resolve().parents[2] / "docs" / "results" / "coadaptation" / "cheetah-2to3"
)
ORDER = {"sail-demonstrator-body": 0, "coil": 1, "sail": 2, "coil-rs": 3}


def _one(spec) -> str:
    started = time.time()
    summary = execute(spec)
    minutes = (time.time() - started) / 60
    return f"{spec.dir}: final W1 {summary.get('final_distance')} ({minutes:.1f} min)"


def main(out: str, workers: int = 2) -> None:
    specs = plan_runs(get_reproduction("coadaptation"), out)
    for spec in specs:  # a new machine: the committed finished runs are not trained again
        committed = COMMITTED / spec.dir.parent.name / spec.dir.name
        if run_status(spec.dir) == "new" and run_status(committed) == "done":
            shutil.copytree(committed, spec.dir, dirs_exist_ok=True)
    specs.sort(key=lambda s: (s.dir.parent.name != "sail-demonstrator-body",
                              s.dir.parent.name == "coil-rs", s.seed,
                              ORDER[s.dir.parent.name]))  # fmt: skip
    todo = [s for s in specs if run_status(s.dir) != "done"]
    print(f"[{time.strftime('%H:%M:%S')}] {len(specs) - len(todo)} done, {len(todo)} to train:",
          ", ".join(f"{s.dir.parent.name}/s{s.seed}" for s in todo), flush=True)  # fmt: skip
    with mp.get_context("spawn").Pool(workers, maxtasksperchild=1) as pool:
        for line in pool.imap_unordered(_one, todo, chunksize=1):
            print(f"[{time.strftime('%H:%M:%S')}] finished {line}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/coadapt",
         int(sys.argv[2]) if len(sys.argv) > 2 else 2)  # fmt: skip
