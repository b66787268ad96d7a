"""Evaluation metrics: exact Wasserstein distances between marker-feature samples."""

from coil.metrics.wasserstein import (
    GROUNDS,
    NotConvergedError,
    cost_matrix,
    demonstrations_baseline,
    episode_distances,
    feature_columns,
    morphology_distance,
    wasserstein,
)

__all__ = [
    "GROUNDS",
    "NotConvergedError",
    "cost_matrix",
    "demonstrations_baseline",
    "episode_distances",
    "feature_columns",
    "morphology_distance",
    "wasserstein",
]
