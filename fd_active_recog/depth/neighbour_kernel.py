"""Compiled inner loops of the depth cue's clouds: radius neighbourhoods on a uniform grid and
each neighbourhood's covariance.

A view's cloud has 300-1,100 points after the voxel grid and every radius is a few leaves, so a
grid of radius-sized cells holds each neighbourhood in the 27 cells around its point. numpy's
versions of these steps (cKDTree's pair list, then nine bincounts) cost 2.5 ms each on 700
points, nearly all of it fixed per-call costs and temporaries; these loops do the same
arithmetic in about a tenth of that. Compiled on first use and cached on disk (`cache=True`).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def radius_neighbours(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start, index, sq_distance): every point's neighbours within `radius` (inclusive: squared
    distance <= radius^2), itself included, as CSR grouped by point (each group in grid order).
    Finite points and a positive radius only (ValueError otherwise): cells are indexed unchecked."""
    n = points.shape[0]
    if not (radius > 0 and np.isfinite(radius)) or not np.isfinite(points).all():
        raise ValueError("radius_neighbours needs finite points and a positive, finite radius")
    start = np.zeros(n + 1, np.int64)
    if n == 0:
        return start, np.zeros(0, np.int64), np.zeros(0)
    lo = np.empty(3)
    for k in range(3):
        lo[k] = points[:, k].min()
    cell = np.empty((n, 3), np.int64)
    for i in range(n):
        for k in range(3):
            cell[i, k] = int((points[i, k] - lo[k]) / radius)
    dims = np.empty(3, np.int64)
    for k in range(3):
        dims[k] = cell[:, k].max() + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="mergesort")  # points of a cell together, in index order
    n_cells = dims[0] * dims[1] * dims[2]
    cell_start = np.zeros(n_cells + 1, np.int64)
    for i in range(n):
        cell_start[key[i] + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
    r2 = radius * radius
    # Two passes over the 27 cells around each point: count, then fill.
    for p in range(2):
        if p == 1:
            for i in range(n):
                start[i + 1] += start[i]
            index = np.empty(start[n], np.int64)
            sq = np.empty(start[n])
        for i in range(n):
            fill = start[i]
            count = 0
            for a in range(max(cell[i, 0] - 1, 0), min(cell[i, 0] + 2, dims[0])):
                for b in range(max(cell[i, 1] - 1, 0), min(cell[i, 1] + 2, dims[1])):
                    for c in range(max(cell[i, 2] - 1, 0), min(cell[i, 2] + 2, dims[2])):
                        kc = (a * dims[1] + b) * dims[2] + c
                        for s in range(cell_start[kc], cell_start[kc + 1]):
                            j = order[s]
                            dx = points[j, 0] - points[i, 0]
                            dy = points[j, 1] - points[i, 1]
                            dz = points[j, 2] - points[i, 2]
                            d2 = dx * dx + dy * dy + dz * dz
                            if d2 <= r2:
                                if p == 0:
                                    count += 1
                                else:
                                    index[fill] = j
                                    sq[fill] = d2
                                    fill += 1
            if p == 0:
                start[i + 1] = count
    return start, index, sq


@numba.njit(cache=True, nogil=True)
def neighbourhood_covariances(points: np.ndarray, start: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(N, 3, 3) covariance of each CSR neighbourhood about its mean (divided by its size), the
    two-pass form numpy's version computes; zeros for an empty neighbourhood."""
    n = start.shape[0] - 1
    cov = np.zeros((n, 3, 3))
    for i in range(n):
        m = start[i + 1] - start[i]
        if m == 0:
            continue
        mean = np.zeros(3)
        for s in range(start[i], start[i + 1]):
            for k in range(3):
                mean[k] += points[index[s], k]
        for k in range(3):
            mean[k] /= m
        for s in range(start[i], start[i + 1]):
            j = index[s]
            d0 = points[j, 0] - mean[0]
            d1 = points[j, 1] - mean[1]
            d2 = points[j, 2] - mean[2]
            cov[i, 0, 0] += d0 * d0
            cov[i, 0, 1] += d0 * d1
            cov[i, 0, 2] += d0 * d2
            cov[i, 1, 1] += d1 * d1
            cov[i, 1, 2] += d1 * d2
            cov[i, 2, 2] += d2 * d2
        for a in range(3):
            for b in range(a, 3):
                cov[i, a, b] /= m
                cov[i, b, a] = cov[i, a, b]
    return cov


# A grid finer than this many cells per point costs more to sweep than it saves.
MAX_CELLS_PER_POINT = 64


def grid_suits(points: np.ndarray, radius: float) -> bool:
    """True when `radius_neighbours` applies: a positive radius whose grid over the points' box
    stays within MAX_CELLS_PER_POINT cells per point (radii of a few leaves always do)."""
    if not (np.isfinite(radius) and radius > 0) or len(points) == 0 or not np.isfinite(points).all():
        return False
    dims = np.floor((points.max(axis=0) - points.min(axis=0)) / radius) + 1
    return float(np.prod(dims)) <= MAX_CELLS_PER_POINT * len(points) + 4096
