"""What ``coil train``, ``imitate``, ``demo`` and ``evaluate`` print about a run's result."""

from __future__ import annotations

import numpy as np

from coil.tasks import get_method


def print_report(summary: dict, out: str, wall: float) -> None:
    """The closing lines of a finished run: its size, best body, final distance and files."""
    morph = " ".join(f"{k}={v:.3g}" for k, v in summary["best_morphology"].items())
    final = summary["final_distance"]
    print(
        f"\nrun finished in {wall / 60:.1f} min: {summary['steps']} steps, "
        f"{summary['episodes']} episodes, {bodies_text(summary)}"
    )
    print(f"best morphology: {morph}")
    if final is not None:
        print(
            "final evaluation's distance to the demonstrations (the best body, deterministic "
            f"episodes; W, {summary['ground']}, positions '{summary['position_features']}'): "
            f"{final:.4f}  (demonstrations baseline "
            f"{baseline_text(summary['demonstrations_baseline'])})"
        )
        note = below_baseline_note(final, summary["demonstrations_baseline"])
        if note:
            print(note)
    print(f"results: {out}/summary.json, metrics: {out}/*.csv, TensorBoard: {out}/tensorboard")


def below_baseline_note(final: float, baseline: float | None) -> str:
    """What a distance below the demonstrations baseline means (empty when it is not below):
    the baseline is the demonstrations' distance to each other, loose where they are few or
    short, not a bound an imitator can beat by imitating better than its demonstrator."""
    if baseline is None or not np.isfinite(baseline) or final >= baseline:
        return ""
    return (
        f"note: the final distance is below the demonstrations baseline ({final:.4f} < "
        f"{baseline:.4f}): the demonstrations differ from each other more than the imitation "
        "does from them (few or short demonstration episodes make a loose baseline); it does "
        "not mean the imitator is better than its demonstrator"
    )


def bodies_text(summary: dict) -> str:
    """What the run scored: its bodies, or for a method that keeps one body its blocks on it
    (``summary["morphologies"]`` counts scored blocks, one per body an adaptive method tries)."""
    blocks = summary["morphologies"]
    if get_method(summary["method"]).adapts_morphology:
        return f"{blocks} morphologies scored"
    return f"one body, fixed by method {summary['method']} ({blocks} blocks scored on it)"


def baseline_text(baseline: float | None) -> str:
    """The baseline as a report prints it (none with a single demonstration episode)."""
    if baseline is None or not np.isfinite(baseline):
        return "none: a single demonstration episode"
    return f"{baseline:.4f}"
