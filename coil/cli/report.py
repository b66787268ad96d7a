"""What ``coil train``, ``imitate``, ``demo`` and ``evaluate`` print about a run's result."""

from __future__ import annotations

import numpy as np


def print_report(summary: dict, out: str, wall: float) -> None:
    """The closing lines of a finished run: its size, best body, final distance and files."""
    morph = " ".join(f"{k}={v:.3g}" for k, v in summary["best_morphology"].items())
    final = summary["final_distance"]
    print(
        f"\nrun finished in {wall / 60:.1f} min: {summary['steps']} steps, "
        f"{summary['episodes']} episodes, {summary['morphologies']} morphologies"
    )
    print(f"best morphology: {morph}")
    if final is not None:
        print(
            f"distance to the demonstrations (W, {summary['ground']}, positions "
            f"'{summary['position_features']}'): {final:.4f}  (demonstrations baseline "
            f"{baseline_text(summary['demonstrations_baseline'])})"
        )
    print(f"results: {out}/summary.json, metrics: {out}/*.csv, TensorBoard: {out}/tensorboard")


def baseline_text(baseline: float | None) -> str:
    """The baseline as a report prints it (none with a single demonstration episode)."""
    if baseline is None or not np.isfinite(baseline):
        return "none: a single demonstration episode"
    return f"{baseline:.4f}"
