"""Histogram distances of paper B, (1)-(6), vectorised over whole databases.

`pairwise(kind, P, Q)` gives the (len(P), len(Q)) matrix of the symmetric form (6) of one base
distance (1)-(4) in one array operation; `class_distance` is (5), the minimum over the views of
the object and of the model. The base distances are symmetric except chi-squared as some
authors write it, (p - q)^2 / q; (6) makes any of them symmetric, and for the symmetric ones it
is sqrt(2) times the base distance, which ranks the same.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from scipy.spatial.distance import cdist


class Distance(StrEnum):
    """The base distances (1)-(4)."""

    L1 = "l1"
    L2 = "l2"
    CHI2 = "chi2"
    HELLINGER = "hellinger"


_CHUNK = 1 << 22  # elements of the (p, q, bins) intermediate per chunk


def _base(kind: Distance, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """One base distance (1)-(4) for every row pair: (len(P), len(Q))."""
    if kind is Distance.L2:
        # cdist, not the Gram identity |p|^2 + |q|^2 - 2 p.q, which cancels to ~1e-5 between
        # identical histograms of large counts.
        return cdist(P, Q, "euclidean")
    if kind is Distance.HELLINGER:
        # Histograms are non-negative; sqrt of a mass-normalised histogram is the Bhattacharyya map.
        return _base(Distance.L2, np.sqrt(np.maximum(P, 0)), np.sqrt(np.maximum(Q, 0))) / np.sqrt(2.0)
    if kind is Distance.L1:
        return cdist(P, Q, "cityblock")  # a C loop: no (p, q, bins) intermediate
    out = np.empty((len(P), len(Q)))
    step = max(1, _CHUNK // max(1, Q.size))
    for s in range(0, len(P), step):
        diff = P[s:s + step, None, :] - Q[None, :, :]
        total = P[s:s + step, None, :] + Q[None, :, :]
        out[s:s + step] = np.divide(diff * diff, total, out=np.zeros_like(diff), where=total > 0).sum(axis=2)
    return out


def pairwise(kind: Distance | str, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Symmetric distance (6), sqrt(d(p, q)^2 + d(q, p)^2), between every row of P and of Q."""
    kind = Distance(kind)
    P = np.atleast_2d(np.asarray(P, float))
    Q = np.atleast_2d(np.asarray(Q, float))
    d = _base(kind, P, Q)
    # Every base distance here is symmetric, so (6) is sqrt(2) d; it is written out for clarity.
    return np.sqrt(d * d + d * d)


def distance(kind: Distance | str, p: np.ndarray, q: np.ndarray) -> float:
    """One base distance (1)-(4) between two histograms."""
    return float(_base(Distance(kind), np.atleast_2d(np.asarray(p, float)), np.atleast_2d(np.asarray(q, float)))[0, 0])


def grouped_min(D: np.ndarray, groups: np.ndarray, n_groups: int, axis: int = 1) -> np.ndarray:
    """Minimum of D's columns (axis=1) or rows (axis=0) within each group label; inf for empty groups."""
    D = D if axis == 1 else D.T
    out = np.full((D.shape[0], n_groups), np.inf)
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    present = np.unique(g)
    reduced = np.minimum.reduceat(D[:, order], np.searchsorted(g, present), axis=1)
    out[:, present] = reduced
    return out if axis == 1 else out.T


def class_distance(kind: Distance | str, object_views: np.ndarray, model_views: np.ndarray,
                   model_of_view: np.ndarray, n_models: int) -> np.ndarray:
    """(5): for each model, the minimum of (6) over the object's views and the model's views."""
    D = pairwise(kind, object_views, model_views)
    return grouped_min(D.min(axis=0, keepdims=True), model_of_view, n_models)[0]
