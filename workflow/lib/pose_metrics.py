"""Pose error metrics (visuallocalization.net conventions).

Position error is the distance between estimated and true camera centres (map
units: metres when the map is aligned to a metric reference); rotation error is
the angle of R_est R_true^T in degrees. A query that was not registered counts
as a failure at every recall threshold.
"""

from dataclasses import dataclass

import numpy as np

from text_formats import Pose


@dataclass(frozen=True)
class QueryError:
    name: str
    registered: bool
    position: float  # inf when not registered
    rotation_deg: float  # inf when not registered


def rotation_error_deg(R_est: np.ndarray, R_true: np.ndarray) -> float:
    cos = (np.trace(R_est @ R_true.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def pose_errors(estimates: dict[str, Pose], truth: dict[str, Pose], queries: list[str]) -> list[QueryError]:
    """Errors of every query in `queries` (all must have a true pose)."""
    missing = [name for name in queries if name not in truth]
    if missing:
        raise KeyError(f"no ground-truth pose for {len(missing)} queries: {', '.join(missing[:5])}")
    errors = []
    for name in queries:
        if name not in estimates:
            errors.append(QueryError(name, False, float("inf"), float("inf")))
            continue
        est, gt = estimates[name], truth[name]
        errors.append(
            QueryError(
                name,
                True,
                float(np.linalg.norm(est.center() - gt.center())),
                rotation_error_deg(est.rotation(), gt.rotation()),
            )
        )
    return errors


def recall(errors: list[QueryError], max_position: float, max_rotation_deg: float) -> float:
    """Fraction of all queries (registered or not) within both thresholds."""
    if not errors:
        return 0.0
    hits = sum(e.registered and e.position <= max_position and e.rotation_deg <= max_rotation_deg for e in errors)
    return hits / len(errors)


def percentiles(values, qs=(25, 50, 75, 90)) -> dict[str, float | None]:
    """Percentiles over registered queries only (None when there are none)."""
    finite = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    return {f"p{q}": (float(np.percentile(finite, q)) if finite.size else None) for q in qs}
