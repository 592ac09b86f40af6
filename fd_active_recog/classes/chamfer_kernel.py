"""The compiled inner loop of `chamfer.oriented_chamfer_to_edges`: each point's nearest edge point
overall and within its neighbouring orientation channels, by exhaustive search.

A fitted silhouette has a few hundred edge points; numpy's pairwise version builds three
(N, M) temporaries per cost and spent 0.45 ms on them, which the fits of one query pay a few
thousand times. Compiled on first use and cached on disk.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def nearest_edges(points: np.ndarray, point_channel: np.ndarray, edges: np.ndarray, edge_channel: np.ndarray,
                  channels: int, spread: int) -> tuple[np.ndarray, np.ndarray]:
    """(index of the nearest edge point, squared distance to the nearest edge point whose channel is within
    `spread` of the point's, inf if none; spread < 0: any channel). The first of tied edge points is taken."""
    n, m = points.shape[0], edges.shape[0]
    nearest = np.zeros(n, np.int64)
    d2_channel = np.full(n, np.inf)
    for i in range(n):
        best = np.inf
        best_channel = np.inf
        for j in range(m):
            dx = points[i, 0] - edges[j, 0]
            dy = points[i, 1] - edges[j, 1]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
                nearest[i] = j
            if d2 < best_channel:
                step = (edge_channel[j] - point_channel[i]) % channels
                if spread < 0 or min(step, channels - step) <= spread:
                    best_channel = d2
        d2_channel[i] = best_channel
    return nearest, d2_channel
