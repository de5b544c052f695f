"""The top-down projection of a map, shared by the map plot
(workflow/scripts/plot_map.py) and the service's web page (python/hybridmap):
along the mean camera up direction, so it needs no gravity."""

import numpy as np


def top_down_basis(rotations: list[np.ndarray], centres: np.ndarray) -> np.ndarray:
    """3x2 matrix projecting world points on the plane orthogonal to the mean camera up."""
    up = -np.mean([R[1] for R in rotations], axis=0)  # camera y axis points down in the image
    up /= np.linalg.norm(up) or 1.0
    spread = centres - centres.mean(axis=0)
    spread -= np.outer(spread @ up, up)
    if len(centres) > 1 and np.linalg.norm(spread) > 0:
        first = np.linalg.svd(spread, full_matrices=False)[2][0]
    else:
        first = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    first -= (first @ up) * up
    first /= np.linalg.norm(first)
    second = np.cross(up, first)
    return np.stack([first, second], axis=1)
