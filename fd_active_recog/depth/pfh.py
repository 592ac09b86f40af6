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

PFH_BINS = 125
FPFH_BINS = 33
_SPFH_BINS = 11
_PFH_SPLIT = 5


def pair_features(p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f1, f2, f3, f4) of point pairs (pcl::computePairFeatures), shape (P, 4), and which pairs
    are defined (coincident points or a normal along the line give none)."""
    dp = p2 - p1
    f4 = np.linalg.norm(dp, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        a1 = np.einsum("ij,ij->i", n1, dp) / f4
        a2 = np.einsum("ij,ij->i", n2, dp) / f4
    # The source of the frame is the point whose normal is closer to the line between them.
    swap = np.arccos(np.clip(np.abs(a1), 0, 1)) > np.arccos(np.clip(np.abs(a2), 0, 1))
    s = np.where(swap[:, None], n2, n1)
    t = np.where(swap[:, None], n1, n2)
    dp = np.where(swap[:, None], -dp, dp)
    f3 = np.where(swap, -a2, a1)
    v = np.cross(dp, s)
    v_norm = np.linalg.norm(v, axis=1)
    # A normal along the line leaves v at rounding level: PCL (float32) finds it exactly 0, where
    # float64 keeps a denormal remainder that would define the pair in one order and not the other.
    # Points closer than sqrt(float64 tiny) square to subnormals, and their norm loses its
    # precision (cosines past 1); PCL's float32 finds them coincident long before.
    ok = (f4 > np.sqrt(np.finfo(np.float64).tiny)) & (v_norm > 1e-12 * f4)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = v / v_norm[:, None]
    w = np.cross(s, v)
    f2 = np.einsum("ij,ij->i", v, t)
    f1 = np.arctan2(np.einsum("ij,ij->i", w, t), np.einsum("ij,ij->i", s, t))
    out = np.stack([f1, f2, f3, f4], axis=1)
    out[~ok] = 0.0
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
