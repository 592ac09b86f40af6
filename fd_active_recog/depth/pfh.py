"""PFH and FPFH (B): Darboux-frame angle triplets of point pairs, as PCL 1.13 computes them.

Every point of the cloud is a feature point (no keypoints). Bin layouts follow PCL:
PFH's 125 bins are 5 x 5 x 5 over (f1, f2, f3) with f1 the least significant index and the
histogram summing to 100; FPFH's 33 bins are three 11-bin histograms, each summing to 100, of
the neighbours' SPFHs weighted by 1 / squared distance (PCL leaves the point's own SPFH out).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from .cloud import Neighbourhoods
from .pair_kernel import pair_features_kernel

PFH_BINS = 125
FPFH_BINS = 33
_SPFH_BINS = 11
_PFH_SPLIT = 5


def pair_features(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f1, f2, f3, f4) of point pairs (pcl::computePairFeatures), shape (P, 4), and which pairs
    are defined (coincident points or a normal along the line give none; their features are 0).
    Inputs broadcast against each other (one source against many points, as VFH's centroid)."""
    arrays = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in (p1, n1, p2, n2)))
    p1, n1, p2, n2 = (np.ascontiguousarray(a.reshape(-1, 3)) for a in arrays)
    out = np.empty((len(p1), 4))
    ok = np.empty(len(p1), np.bool_)
    pair_features_kernel(p1, n1, p2, n2, out, ok)
    return out, ok


def angle_bin(f: np.ndarray, bins: int) -> np.ndarray:
    """PCL's bin of the angle f1 in [-pi, pi]."""
    return np.clip(np.floor(bins * ((f + np.pi) / (2 * np.pi))), 0, bins - 1).astype(np.int64)


def cosine_bin(f: np.ndarray, bins: int) -> np.ndarray:
    """PCL's bin of a cosine f2 or f3 in [-1, 1]."""
    return np.clip(np.floor(bins * ((f + 1.0) * 0.5)), 0, bins - 1).astype(np.int64)


def pfh_histograms(points: np.ndarray, normals: np.ndarray, neighbourhoods: Neighbourhoods) -> np.ndarray:
    """PFH (N, 125) of every point: all pairs inside its radius neighbourhood (pcl::PFHEstimation)."""
    n_points = len(points)
    counts = neighbourhoods.counts
    owners, firsts, seconds = [], [], []
    # Pairs (i, j), j < i, of each neighbourhood's list; neighbourhoods of one size share a pattern.
    for k in np.unique(counts):
        if k < 2:
            continue
        who = np.nonzero(counts == k)[0]
        ii, jj = np.tril_indices(int(k), -1)
        base = neighbourhoods.start[who][:, None]
        owners.append(np.repeat(who, len(ii)))
        firsts.append(neighbourhoods.index[(base + ii).ravel()])
        seconds.append(neighbourhoods.index[(base + jj).ravel()])
    if not owners:
        return np.zeros((n_points, PFH_BINS))
    owner, a, b = (np.concatenate(x) for x in (owners, firsts, seconds))
    # A pair's features do not depend on its order (the frame's source is the point whose
    # normal is closer to the line), and neighbourhoods share most of their pairs: the
    # features are computed once per distinct pair and looked up.
    key = np.minimum(a, b) * n_points + np.maximum(a, b)
    distinct, which = np.unique(key, return_inverse=True)
    lo, hi = distinct // n_points, distinct % n_points
    f, ok = pair_features(points[lo], normals[lo], points[hi], normals[hi])
    index = (angle_bin(f[:, 0], _PFH_SPLIT) + _PFH_SPLIT * cosine_bin(f[:, 1], _PFH_SPLIT)
             + _PFH_SPLIT**2 * cosine_bin(f[:, 2], _PFH_SPLIT))
    which = which.ravel()
    live = ok[which]
    # PCL divides by all pairs of the neighbourhood, the undefined ones included.
    incr = 100.0 / (counts * (counts - 1) // 2).clip(min=1)
    flat = np.bincount(owner[live] * PFH_BINS + index[which[live]], incr[owner[live]],
                       minlength=n_points * PFH_BINS)
    return flat.reshape(n_points, PFH_BINS)


def spfh_histograms(points: np.ndarray, normals: np.ndarray, neighbourhoods: Neighbourhoods) -> np.ndarray:
    """Simplified PFH (N, 33) of every point against its neighbours (FPFHEstimation::computePointSPFHSignature)."""
    n_points = len(points)
    owner = neighbourhoods.owner
    other = neighbourhoods.index
    pair = owner != other
    p, q = owner[pair], other[pair]
    f, ok = pair_features(points[p], normals[p], points[q], normals[q])
    counts = neighbourhoods.counts
    incr = 100.0 / (counts - 1).clip(min=1)
    p, f = p[ok], f[ok]
    hist = np.zeros(n_points * FPFH_BINS)
    for part, bins in enumerate((angle_bin(f[:, 0], _SPFH_BINS), cosine_bin(f[:, 1], _SPFH_BINS),
                                 cosine_bin(f[:, 2], _SPFH_BINS))):
        hist += np.bincount(p * FPFH_BINS + part * _SPFH_BINS + bins, incr[p], minlength=n_points * FPFH_BINS)
    return hist.reshape(n_points, FPFH_BINS)


def fpfh_histograms(points: np.ndarray, normals: np.ndarray, neighbourhoods: Neighbourhoods) -> np.ndarray:
    """FPFH (N, 33): neighbours' SPFHs weighted by 1/d^2, each 11-bin part scaled to sum 100
    (pcl::FPFHEstimation::weightPointSPFHSignature)."""
    spfh = spfh_histograms(points, normals, neighbourhoods)
    owner, other, d2 = neighbourhoods.owner, neighbourhoods.index, neighbourhoods.sq_distance
    keep = d2 > 0
    n = len(points)
    W = sparse.csr_matrix((1.0 / d2[keep], (owner[keep], other[keep])), shape=(n, n))
    fpfh = np.asarray(W @ spfh)
    parts = fpfh.reshape(n, 3, _SPFH_BINS)
    sums = parts.sum(axis=2, keepdims=True)
    parts = np.divide(parts * 100.0, sums, out=np.zeros_like(parts), where=sums != 0)
    return parts.reshape(n, FPFH_BINS)
