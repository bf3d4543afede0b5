"""Path pruning: drop grid-path points that a straight segment can skip.

The seed study "reduce[s] the number of waypoints by discarding intermediate points which do not
intersect with an obstacle": walking the grid path, a point is kept only where the straight
segment from the last kept point to the next point would cross an inflated obstacle or leave the
bounds. First and last points are always kept. The segment tests are exact (geometry's slab test).

If every step of the input path is collision-free, so is every pruned segment (each kept segment
was tested), and by the triangle inequality the pruned path is never longer than the input.
"""

from __future__ import annotations

import numpy as np

from drake_quad.planning.geometry import segments_box_hits


def prune_path(path, lo, hi, bounds_min, bounds_max) -> np.ndarray:
    """Prunes a polyline against inflated boxes.

    Args:
        path: (M, 3) points, m, e.g. a grid search path (exact start, cell centres, exact goal).
        lo, hi: (N, 3) inflated obstacle corners, m.
        bounds_min, bounds_max: (3,) flight-volume corners, m.

    Returns:
        (K, 3) float array, K <= M, a subsequence of `path` that keeps path[0] and path[-1].
    """
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    lo = np.asarray(lo, dtype=float).reshape(-1, 3)
    hi = np.asarray(hi, dtype=float).reshape(-1, 3)
    bounds_min = np.asarray(bounds_min, dtype=float).reshape(3)
    bounds_max = np.asarray(bounds_max, dtype=float).reshape(3)
    count = len(path)
    if count <= 2:
        return path.copy()
    # Points outside the bounds: a segment ending there leaves the (convex) bounds.
    outside = np.any((path < bounds_min) | (path > bounds_max), axis=1)
    kept = [0]
    anchor = 0
    # The sequential rule "keep point i when anchor -> path[i+1] is blocked" keeps, for a fixed
    # anchor, the point just before the first blocked j > anchor. So one vectorized test of
    # anchor -> path[anchor+1:] per kept point finds the next one.
    while anchor < count - 1:
        targets = path[anchor + 1 :]
        blocked = outside[anchor + 1 :] | outside[anchor]
        if len(lo):
            blocked = blocked | segments_box_hits(path[anchor], targets, lo, hi).any(axis=1)
        # The first step anchor -> anchor+1 is never skipped, blocked or not.
        blocked[0] = False
        hits = np.flatnonzero(blocked)
        if len(hits) == 0:
            break
        anchor = anchor + int(hits[0])  # the point just before the first blocked target
        kept.append(anchor)
    if kept[-1] != count - 1:
        kept.append(count - 1)
    return path[kept].copy()
