"""Train sail pinned on the final body of each co-adaptation study run (the found-body controls).

    PYTHONPATH=/work/snap-coadapt python experiments/found_bodies/train.py OUT [WORKERS] [METHODS]

Each control is the ceiling control's schedule (sail, 60 000 steps, the reproduction's
``cheetah.json``) with the body of the adaptive run's last evaluation (its
``final_morphology.json``) and that run's seed, on the snapshot the study and its ceiling
trained on, so that control − ceiling measures the body alone and run − control what training
on many bodies costs. Runs go to ``OUT/cheetah-2to3/found-METHOD/sSEED``; a finished run is
skipped and one with a checkpoint resumes. METHODS (default ``coil,coil-rs``) are the study's
adaptive methods whose bodies are controlled, in that order, seed by seed.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(1, str(REPO / "experiments"))
from snapshot import require_snapshot  # noqa: E402

require_snapshot("5acb458")

from coil.experiment.config import RunConfig  # noqa: E402
from coil.experiment.sweep import execute, plan, run_status  # noqa: E402

STUDY = REPO / "docs/results/coadaptation/cheetah-2to3"
SCHEDULE = REPO / "coil/data/reproduce/cheetah.json"
TASK, STEPS, SEEDS = "cheetah-2to3", 60_000, (0, 1, 2)


def found_body(method: str, seed: int) -> str:
    """The adaptive run's final body as a ``--morphology`` string (full precision)."""
    body = json.loads((STUDY / method / f"s{seed}" / "final_morphology.json").read_text())
    return ",".join(f"{name}={value!r}" for name, value in body.items())


def _one(spec) -> str:
    started = time.time()
    summary = execute(spec)
    minutes = (time.time() - started) / 60
    return f"{spec.dir}: final W1 {summary.get('final_distance')} ({minutes:.1f} min)"


def main(out: str, workers: int, methods: list[str]) -> None:
    base = RunConfig.load(SCHEDULE)
    specs = []
    for method in methods:
        for seed in SEEDS:
            (spec,) = plan([TASK], ["sail"], [seed], out, steps=STEPS, base=base,
                           overrides={"morphology": found_body(method, seed)})  # fmt: skip
            spec.dir = Path(out) / TASK / f"found-{method}" / f"s{seed}"
            specs.append(spec)
    todo = [s for s in specs if run_status(s.dir) != "done"]
    print(f"[{time.strftime('%H:%M:%S')}] {len(specs) - len(todo)} done, {len(todo)} to train:",
          ", ".join(str(s.dir) for s in todo), flush=True)  # fmt: skip
    with mp.get_context("spawn").Pool(workers, maxtasksperchild=1) as pool:
        for line in pool.imap_unordered(_one, todo, chunksize=1):
            print(f"[{time.strftime('%H:%M:%S')}] finished {line}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/found-bodies",
         int(sys.argv[2]) if len(sys.argv) > 2 else 3,
         (sys.argv[3] if len(sys.argv) > 3 else "coil,coil-rs").split(","))  # fmt: skip
