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
def _grid(points: np.ndarray, side: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lo, dims, cell, order, cell_start) of a uniform grid of cells of `side` over finite
    points (n > 0): each point's cell, and the points of cell c as
    order[cell_start[c]:cell_start[c + 1]], in index order."""
    n = points.shape[0]
    lo = np.empty(3)
    for k in range(3):
        lo[k] = points[:, k].min()
    cell = np.empty((n, 3), np.int64)
    for i in range(n):
        for k in range(3):
            cell[i, k] = int((points[i, k] - lo[k]) / side)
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
    return lo, dims, cell, order, cell_start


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
    _, dims, cell, order, cell_start = _grid(points, radius)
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


def max_grid_cells(n_points: int) -> int:
    """The most cells a grid over n points may have (MAX_CELLS_PER_POINT each, plus 4,096)."""
    return MAX_CELLS_PER_POINT * n_points + 4096


def grid_cells(extent: np.ndarray, side: float) -> float:
    """Cells of a grid of `side` over a box of `extent` (as a float: no integer overflow)."""
    return float(np.prod(np.floor(np.asarray(extent, float) / side) + 1))


def coarsened_side(extent: np.ndarray, side: float, n_points: int) -> float:
    """`side`, doubled until a grid of it over the box stays within max_grid_cells."""
    while grid_cells(extent, side) > max_grid_cells(n_points):
        side *= 2.0
    return side


def grid_suits(points: np.ndarray, radius: float) -> bool:
    """True when `radius_neighbours` applies: a positive radius whose grid over the points' box
    stays within max_grid_cells (radii of a few leaves always do)."""
    if not (np.isfinite(radius) and radius > 0) or len(points) == 0 or not np.isfinite(points).all():
        return False
    return grid_cells(points.max(axis=0) - points.min(axis=0), radius) <= max_grid_cells(len(points))


# -- voxel grid, k-nearest distances, normals and smooth regions ------------------------------
# numpy's forms of these cost 0.6-1.5 ms each on a view's 700-7,000 points (np.unique's sort,
# cKDTree's build and query, batched LAPACK eigh, an arccos and a sparse graph), almost all
# fixed costs; the loops below give the same results in a tenth of that.

# The voxel grid accumulates into a dense array of the occupied box while it stays this small.
MAX_DENSE_VOXELS = 1 << 22


@numba.njit(cache=True, nogil=True)
def voxel_centroids(points: np.ndarray, leaf: float, max_cells: int) -> tuple[np.ndarray, bool]:
    """(centroids, done): the centroid of each occupied voxel of side `leaf`, in the order of the
    voxels' row-major key (as np.unique orders them), summed in point order as np.bincount sums;
    done False (and no centroids) when the voxels' box has more than `max_cells` cells."""
    n = points.shape[0]
    lo = np.empty(3, np.int64)
    span = np.empty(3, np.int64)
    cells = np.empty((n, 3), np.int64)
    for i in range(n):
        for k in range(3):
            cells[i, k] = int(np.floor(points[i, k] / leaf))
    for k in range(3):
        lo[k] = cells[:, k].min()
        span[k] = cells[:, k].max() - lo[k] + 1
    if float(span[0]) * float(span[1]) * float(span[2]) > max_cells:  # in float: no int64 wrap
        return np.zeros((0, 3)), False
    sums = np.zeros((span[0] * span[1] * span[2], 4))
    for i in range(n):
        key = ((cells[i, 0] - lo[0]) * span[1] + cells[i, 1] - lo[1]) * span[2] + cells[i, 2] - lo[2]
        for k in range(3):
            sums[key, k] += points[i, k]
        sums[key, 3] += 1.0
    m = 0
    for c in range(sums.shape[0]):
        if sums[c, 3] > 0:
            m += 1
    out = np.empty((m, 3))
    m = 0
    for c in range(sums.shape[0]):
        if sums[c, 3] > 0:
            for k in range(3):
                out[m, k] = sums[c, k] / sums[c, 3]
            m += 1
    return out, True


@numba.njit(cache=True, nogil=True)
def knn_mean_distances(points: np.ndarray, k: int, cell: float) -> np.ndarray:
    """Mean distance of each point to its k nearest other points (cKDTree.query(points, k + 1)
    less the point itself), exact for any positive `cell`: the search grows ring by ring of
    cells until the k-th distance is inside the rings searched. Needs more than k finite points."""
    n = points.shape[0]
    _, dims, cl, order, cell_start = _grid(points, cell)
    widest = max(dims[0], max(dims[1], dims[2]))
    best = np.empty(k)  # the k smallest squared distances so far, ascending
    out = np.empty(n)
    for i in range(n):
        found = 0
        r = 0
        while True:
            for a in range(max(cl[i, 0] - r, 0), min(cl[i, 0] + r + 1, dims[0])):
                for b in range(max(cl[i, 1] - r, 0), min(cl[i, 1] + r + 1, dims[1])):
                    for c in range(max(cl[i, 2] - r, 0), min(cl[i, 2] + r + 1, dims[2])):
                        if max(abs(a - cl[i, 0]), max(abs(b - cl[i, 1]), abs(c - cl[i, 2]))) != r:
                            continue  # an inner ring, searched already
                        kc = (a * dims[1] + b) * dims[2] + c
                        for s in range(cell_start[kc], cell_start[kc + 1]):
                            j = order[s]
                            if j == i:
                                continue
                            dx = points[j, 0] - points[i, 0]
                            dy = points[j, 1] - points[i, 1]
                            dz = points[j, 2] - points[i, 2]
                            d2 = dx * dx + dy * dy + dz * dz
                            if found < k:
                                found += 1
                            elif d2 >= best[k - 1]:
                                continue
                            t = found - 1  # insert d2 into the sorted list
                            while t > 0 and best[t - 1] > d2:
                                best[t] = best[t - 1]
                                t -= 1
                            best[t] = d2
            # Points outside the rings searched are at least r cells away along some axis.
            if (found == k and best[k - 1] <= (r * cell) ** 2) or r >= widest:
                break
            r += 1
        total = 0.0
        for t in range(k):
            total += np.sqrt(best[t])
        out[i] = total / k
    return out


@numba.njit(cache=True, nogil=True)
def smallest_eigenpairs(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vector, smallest, trace) of each symmetric 3x3 matrix: the unit eigenvector of its
    smallest eigenvalue, that eigenvalue, and the sum of all three, by cyclic Jacobi rotations
    (converged to rounding; eigenvectors to rounding, up to sign)."""
    n = cov.shape[0]
    vec = np.empty((n, 3))
    small = np.empty(n)
    trace = np.empty(n)
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for i in range(n):
        for p in range(3):
            for q in range(3):
                a[p, q] = cov[i, p, q]
                v[p, q] = 1.0 if p == q else 0.0
        for _sweep in range(32):
            off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
            diag = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
            if off <= 1e-36 * diag or off == 0.0:
                break
            for p in range(2):
                for q in range(p + 1, 3):
                    apq = a[p, q]
                    if apq == 0.0:
                        continue
                    theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                    c = 1.0 / np.sqrt(t * t + 1.0)
                    s = t * c
                    for r in range(3):  # a <- a J (columns p, q)
                        arp, arq = a[r, p], a[r, q]
                        a[r, p] = c * arp - s * arq
                        a[r, q] = s * arp + c * arq
                    for r in range(3):  # a <- J^T a (rows p, q)
                        apr, aqr = a[p, r], a[q, r]
                        a[p, r] = c * apr - s * aqr
                        a[q, r] = s * apr + c * aqr
                    for r in range(3):
                        vrp, vrq = v[r, p], v[r, q]
                        v[r, p] = c * vrp - s * vrq
                        v[r, q] = s * vrp + c * vrq
        m = 0
        for p in range(1, 3):
            if a[p, p] < a[m, m]:
                m = p
        norm = np.sqrt(v[0, m] * v[0, m] + v[1, m] * v[1, m] + v[2, m] * v[2, m])
        for p in range(3):
            vec[i, p] = v[p, m] / norm
        small[i] = a[m, m]
        trace[i] = a[0, 0] + a[1, 1] + a[2, 2]
    return vec, small, trace


@numba.njit(cache=True, nogil=True)
def smooth_components(normals: np.ndarray, start: np.ndarray, index: np.ndarray, eps_angle: float) -> np.ndarray:
    """Component of each point in the graph joining CSR neighbours whose normals differ by less
    than eps_angle, numbered in the order of each component's first point. The dot product is
    clamped to [-1, 1]: parallel unit normals round to just past 1, where PCL's acos gives NaN
    and joins nothing, and whether they do depends on the order of the sum."""
    n = start.shape[0] - 1
    parent = np.arange(n)
    for i in range(n):
        for s in range(start[i], start[i + 1]):
            j = index[s]
            if j == i:
                continue
            dot = normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1] + normals[i, 2] * normals[j, 2]
            if not np.arccos(min(max(dot, -1.0), 1.0)) < eps_angle:
                continue
            ri = i
            while parent[ri] != ri:
                ri = parent[ri]
            rj = j
            while parent[rj] != rj:
                rj = parent[rj]
            if ri != rj:  # the smaller index is the root
                if ri < rj:
                    parent[rj] = ri
                else:
                    parent[ri] = rj
            # compress both paths
            for x in (i, j):
                root = ri if ri < rj else rj
                while parent[x] != root and x != root:
                    nxt = parent[x]
                    parent[x] = root
                    x = nxt
    label = np.full(n, -1, np.int64)
    count = 0
    for i in range(n):
        root = i
        while parent[root] != root:
            root = parent[root]
        if label[root] < 0:
            label[root] = count
            count += 1
        label[i] = label[root]
    return label


# -- nearest model sample within a bound (ICP and the roll search) ---------------------------
# cKDTree's bounded query was most of a view's ICP (0.2-0.6 ms a call, 8-14 calls); the model's
# samples are fixed, so they are put on a grid once and each query searches outwards from its
# cell, stopping as soon as nothing outside the rings searched can be nearer.


@numba.njit(cache=True, nogil=True)
def sample_grid(points: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lo, dims, order, cell_start) of a uniform grid of side `cell` over finite points: the
    points of cell c are order[cell_start[c]:cell_start[c + 1]], in index order."""
    lo, dims, _, order, cell_start = _grid(points, cell)
    return lo, dims, order, cell_start


@numba.njit(cache=True, nogil=True)
def _nearest(points, lo, dims, order, cell_start, empty_rings, cell, q0, q1, q2, bound2):
    """(squared distance, index) of the nearest grid point closer than sqrt(bound2), or (inf, -1).
    empty_rings[c]: the chessboard distance, in cells, from cell c to the nearest occupied one."""
    c0 = int(np.floor((q0 - lo[0]) / cell))
    c1 = int(np.floor((q1 - lo[1]) / cell))
    c2 = int(np.floor((q2 - lo[2]) / cell))
    best, arg = bound2, -1
    r_max = int(np.sqrt(bound2) / cell) + 1
    r_min = 0
    if 0 <= c0 < dims[0] and 0 <= c1 < dims[1] and 0 <= c2 < dims[2]:
        # The rings nearer than the nearest occupied cell hold nothing, and every point lies
        # more than (k - 1) cells away: a query in empty space is answered at once.
        r_min = empty_rings[(c0 * dims[1] + c1) * dims[2] + c2]
        if (r_min - 1) * cell >= np.sqrt(bound2):
            return np.inf, -1
    for r in range(r_min, r_max + 1):
        # A cell (or a slab of them) whose box is no nearer than the best so far is skipped.
        for a in range(max(c0 - r, 0), min(c0 + r + 1, dims[0])):
            x0 = lo[0] + a * cell
            ex = max(x0 - q0, q0 - x0 - cell, 0.0)
            ex2 = ex * ex
            if ex2 >= best:
                continue
            for b in range(max(c1 - r, 0), min(c1 + r + 1, dims[1])):
                y0 = lo[1] + b * cell
                ey = max(y0 - q1, q1 - y0 - cell, 0.0)
                exy2 = ex2 + ey * ey
                if exy2 >= best:
                    continue
                for c in range(max(c2 - r, 0), min(c2 + r + 1, dims[2])):
                    if max(abs(a - c0), max(abs(b - c1), abs(c - c2))) != r:
                        continue
                    z0 = lo[2] + c * cell
                    ez = max(z0 - q2, q2 - z0 - cell, 0.0)
                    if exy2 + ez * ez >= best:
                        continue
                    kc = (a * dims[1] + b) * dims[2] + c
                    for s in range(cell_start[kc], cell_start[kc + 1]):
                        j = order[s]
                        dx, dy, dz = points[j, 0] - q0, points[j, 1] - q1, points[j, 2] - q2
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 < best or (d2 == best and arg >= 0 and j < arg):
                            best, arg = d2, j
        # Points outside the rings searched are at least r cells away along some axis.
        if arg >= 0 and best <= (r * cell) ** 2:
            break
    if arg < 0:
        return np.inf, -1
    return best, arg


@numba.njit(cache=True, nogil=True)
def nearest_within(points: np.ndarray, lo: np.ndarray, dims: np.ndarray, order: np.ndarray, cell_start: np.ndarray,
                   empty_rings: np.ndarray, cell: float, queries: np.ndarray,
                   bound: float) -> tuple[np.ndarray, np.ndarray]:
    """(distance, index) of each query's nearest grid point closer than `bound`; (inf, len(points))
    where there is none, as cKDTree.query with distance_upper_bound answers."""
    m = queries.shape[0]
    dist = np.empty(m)
    index = np.empty(m, np.int64)
    for i in range(m):
        d2, j = _nearest(points, lo, dims, order, cell_start, empty_rings, cell, queries[i, 0], queries[i, 1],
                         queries[i, 2],
                         bound * bound)
        if j < 0:
            dist[i], index[i] = np.inf, points.shape[0]
        else:
            dist[i], index[i] = np.sqrt(d2), j
    return dist, index


@numba.njit(cache=True, nogil=True)
def point_to_plane_system(points: np.ndarray, normals: np.ndarray, lo: np.ndarray, dims: np.ndarray,
                          order: np.ndarray, cell_start: np.ndarray, empty_rings: np.ndarray, cell: float,
                          queries: np.ndarray, bound: float) -> tuple[np.ndarray, np.ndarray, int, float]:
    """(A^T A (6, 6), A^T b (6,), pairs, sum of squared residuals) of the linearised point-to-plane
    problem of queries (model frame) paired with their nearest samples closer than `bound`:
    rows (q x n, n) and right-hand sides -(q - m) . n, for the update q -> q + omega x q + t."""
    AtA = np.zeros((6, 6))
    Atb = np.zeros(6)
    row = np.empty(6)
    pairs = 0
    ss = 0.0
    for i in range(queries.shape[0]):
        q0, q1, q2 = queries[i, 0], queries[i, 1], queries[i, 2]
        _, j = _nearest(points, lo, dims, order, cell_start, empty_rings, cell, q0, q1, q2, bound * bound)
        if j < 0:
            continue
        n0, n1, n2 = normals[j, 0], normals[j, 1], normals[j, 2]
        row[0], row[1], row[2] = q1 * n2 - q2 * n1, q2 * n0 - q0 * n2, q0 * n1 - q1 * n0
        row[3], row[4], row[5] = n0, n1, n2
        r = (q0 - points[j, 0]) * n0 + (q1 - points[j, 1]) * n1 + (q2 - points[j, 2]) * n2
        for a in range(6):
            Atb[a] -= row[a] * r
            for b in range(a, 6):
                AtA[a, b] += row[a] * row[b]
        pairs += 1
        ss += r * r
    for a in range(6):
        for b in range(a):
            AtA[a, b] = AtA[b, a]
    return AtA, Atb, pairs, ss
