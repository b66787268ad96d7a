"""Evaluation metrics: exact Wasserstein distances between marker-feature samples."""

from coil.metrics.wasserstein import (
    GROUNDS,
    PLAIN_RULE,
    EarlyEnd,
    NotConvergedError,
    absorbing_cost,
    cost_matrix,
    demonstrations_baseline,
    episode_distances,
    feature_columns,
    morphology_distance,
    wasserstein,
)

__all__ = [
    "GROUNDS",
    "EarlyEnd",
    "PLAIN_RULE",
    "NotConvergedError",
    "absorbing_cost",
    "cost_matrix",
    "demonstrations_baseline",
    "episode_distances",
    "feature_columns",
    "morphology_distance",
    "wasserstein",
]
