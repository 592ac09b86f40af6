"""The compiled split search of `forest.py`: the best split of every node of a level, by one walk
through each (node, feature) pair's samples in code order.

Walking a node's samples of one feature in code order moves them one at a time from the right
side to the left. With c_l the left side's class counts, v = Pi c_l, q_l = c_l^T Pi c_l and
cross = (Pi c_n)^T c_l, adding a sample of class k is

    q_l += 2 v_k + Pi_kk,   v += Pi[:, k],   cross += (Pi c_n)_k,

(Gini, Pi = 1 - I: q_l += 2 (n_l - c_l[k]), no vector), and at the last sample of each code b the
split "code <= b goes left" scores q_l / n_l + (Q - 2 cross + q_l) / n_r, with Q = c_n^T Pi c_n,
the weighted child index n_l C(l) + n_r C(r) of eq. 8. That is O(C) per sample and feature
instead of the histogram search's products with Pi over every (node, feature, bin) cell, and no
(classes x cells) arrays. Ties keep the histogram search's order: the first feature drawn, then
the lowest code (scores within `TIE` * n of each other tie). Compiled on first use and cached on disk.
"""

from __future__ import annotations

import numba
import numpy as np

SMALL_NODE = 48  # nodes up to this many samples are sorted by insertion
# Two splits of a node of n samples tie when their scores differ by less than TIE * n. Scores
# n_l C(l) + n_r C(r) lie in [0, n]; summing sample by sample leaves errors of order 1e-16 n per
# term, while two different child compositions differ by far more than 1e-9 n.
TIE = 1e-9


@numba.njit(cache=True, nogil=True)
def level_best_splits(codes: np.ndarray, rows: np.ndarray, node_start: np.ndarray, F: np.ndarray, y: np.ndarray,
                      counts: np.ndarray, Pi: np.ndarray, gini: bool, n_bins: int,
                      min_leaf: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(score, slot, code) of each node's best split; score inf where none leaves min_leaf a side.

    codes (n, D) uint8; rows (m,) the level's samples sorted by node, node l holding
    rows[node_start[l]:node_start[l + 1]], y (m,) their labels; F (L, f) each node's features;
    counts (L, C) each node's class counts.
    """
    L, f = F.shape
    C = Pi.shape[0]
    best = np.full(L, np.inf)
    best_slot = np.zeros(L, np.int64)
    best_code = np.zeros(L, np.int64)
    size = 0
    for node in range(L):
        size = max(size, node_start[node + 1] - node_start[node])
    g = np.empty(size, np.int64)
    cls = np.empty(size, np.int64)
    tally = np.zeros(n_bins + 1, np.int64)
    order = np.empty(size, np.int64)
    c_l = np.zeros(C, np.int64)
    v = np.zeros(C)
    W = np.zeros(C)
    for node in range(L):
        s0 = node_start[node]
        m = node_start[node + 1] - s0
        n = 0.0
        Q = 0.0
        for i in range(C):
            w = 0.0
            for j in range(C):
                w += Pi[i, j] * counts[node, j]
            W[i] = w
            Q += w * counts[node, i]
            n += counts[node, i]
        for slot in range(f):
            feature = F[node, slot]
            for t in range(m):
                g[t] = codes[rows[s0 + t], feature]
                cls[t] = y[s0 + t]
            if m <= SMALL_NODE:
                # Insertion sort: below some dozens of samples cheaper than the bins' prefix sum.
                for t in range(m):
                    order[t] = t
                    u = t
                    while u > 0 and g[order[u - 1]] > g[t]:
                        order[u] = order[u - 1]
                        u -= 1
                    order[u] = t
            else:
                # Counting sort by code (codes < n_bins).
                tally[:] = 0
                for t in range(m):
                    tally[g[t] + 1] += 1
                for b in range(n_bins):
                    tally[b + 1] += tally[b]
                for t in range(m):
                    order[tally[g[t]]] = t
                    tally[g[t]] += 1
            c_l[:] = 0
            v[:] = 0.0
            q_l = 0.0
            cross = 0.0
            n_l = 0.0
            for t in range(m):
                i = order[t]
                k = cls[i]
                if gini:
                    q_l += 2.0 * (n_l - c_l[k])
                else:
                    q_l += 2.0 * v[k] + Pi[k, k]
                    for j in range(C):
                        v[j] += Pi[j, k]
                cross += W[k]
                c_l[k] += 1
                n_l += 1.0
                if t + 1 < m and g[order[t + 1]] != g[i]:
                    n_r = n - n_l
                    if n_l >= min_leaf and n_r >= min_leaf:
                        score = q_l / n_l + (Q - 2.0 * cross + q_l) / n_r
                        # Equal scores must tie whatever order the sums ran in: a candidate
                        # replaces the best only when lower by more than the rounding.
                        if score < best[node] - TIE * n:
                            best[node] = score
                            best_slot[node] = slot
                            best_code[node] = g[i]
    return best, best_slot, best_code


@numba.njit(cache=True, nogil=True)
def bin_codes(X: np.ndarray, edges: np.ndarray, n_edges: np.ndarray, block: int = 256) -> np.ndarray:
    """(n, D) uint8 codes: code = the number of finite edges of the feature <= x (a binary search over
    `edges[d, :n_edges[d]]`, compared in float64; as numpy's searchsorted(side="right")).

    Features go in blocks of `block`, whose edges stay in cache while every row's values of the
    block are looked up, row by row (X is row-major).
    """
    n, D = X.shape
    codes = np.empty((n, D), np.uint8)
    for d0 in range(0, D, block):
        d1 = min(D, d0 + block)
        for i in range(n):
            for d in range(d0, d1):
                x = np.float64(X[i, d])
                lo = 0
                hi = n_edges[d]
                while lo < hi:
                    mid = (lo + hi) // 2
                    if edges[d, mid] <= x:
                        lo = mid + 1
                    else:
                        hi = mid
                codes[i, d] = lo
    return codes
