"""Geometric metrics of predicted assemblies (numpy reference implementations).

See :mod:`assembly_sim.metrics.assembly_metrics` for the exact definitions (DESIGN "Geometric metrics").
"""

from assembly_sim.metrics.assembly_metrics import (
    PA_THRESHOLD,
    aggregate,
    assembly_metrics,
    kendall_tau,
    matched_kendall_tau,
)
from assembly_sim.metrics.chamfer import chamfer, chamfer_matrix, nearest_sq_distances
from assembly_sim.metrics.matching import match_parts, match_points

__all__ = [
    "PA_THRESHOLD",
    "aggregate",
    "assembly_metrics",
    "chamfer",
    "chamfer_matrix",
    "kendall_tau",
    "match_parts",
    "matched_kendall_tau",
    "match_points",
    "nearest_sq_distances",
]
