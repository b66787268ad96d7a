"""Copy the finished found-body controls into the study's folder and regenerate its report.

    python experiments/found_bodies/collect.py runs/found-bodies

Runs with today's package (not the snapshot): finished runs are copied without checkpoints,
replays or large policies (``coil.reproduce.collect.collect_runs``) into
``docs/results/coadaptation/cheetah-2to3/found-METHOD/sSEED``, then
``coil reproduce coadaptation --figures-only`` rewrites ``docs/results/coadaptation.md`` with
the split of the gap to the ceiling.
"""

from __future__ import annotations

import sys
from pathlib import Path

from coil.reproduce.coadaptation_report import found_body_specs
from coil.reproduce.collect import collect_runs
from coil.reproduce.pipeline import reproduce

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def main(source: str) -> None:
    collected = collect_runs(found_body_specs(RESULTS / "coadaptation"), source)
    print(f"copied {len(collected['copied'])}, kept {len(collected['kept'])}, "
          f"unfinished {len(collected['unfinished'])}")  # fmt: skip
    reproduce("coadaptation", figures_only=True, results=RESULTS)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/found-bodies")
