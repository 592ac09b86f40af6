"""Fourier descriptors of contours (eq. 2-6), their reduction by chi, and clustering features."""

from __future__ import annotations

import numpy as np


def fourier_descriptors(points: np.ndarray) -> np.ndarray:
    """Z(k) = sum_n z(n) exp(-j 2 pi k n / N) of z = x + j y (eq. 2, 3); points (..., N, 2)."""
    z = points[..., 0] + 1j * points[..., 1]
    return np.fft.fft(z, axis=-1)


def kept_indices(n: int, K: int) -> np.ndarray:
    """Coefficient indices kept by the reduction: k in [1, K] and [N-K, N-1]."""
    if not 1 <= K < n // 2:
        raise ValueError(f"K must be in [1, {n // 2 - 1}], got {K}")
    return np.concatenate([np.arange(1, K + 1), np.arange(n - K, n)])


def reconstruction_error(S: np.ndarray, K: np.ndarray | int) -> np.ndarray:
    """Mean per-point distance between contours (…, N) and their rebuilds from 2K coefficients."""
    S = np.atleast_2d(S)
    n = S.shape[-1]
    k = np.arange(n)
    Kb = np.broadcast_to(np.asarray(K).reshape(-1, 1), (S.shape[0], 1))
    keep = ((k >= 1) & (k <= Kb)) | (k >= n - Kb)
    z = np.fft.ifft(S * (k != 0), axis=-1)
    zk = np.fft.ifft(np.where(keep, S, 0), axis=-1)
    return np.abs(z - zk).mean(axis=-1)


def select_K(S: np.ndarray, chi: float, scale: np.ndarray | float = 1.0) -> np.ndarray:
    """Smallest K per contour whose rebuild error (times `scale`, to pixels) is below chi.

    Vectorised bisection over all contours at once; the error falls with K.
    """
    S = np.atleast_2d(S)
    v, n = S.shape
    scale = np.broadcast_to(np.asarray(scale, dtype=float), (v,))
    lo = np.zeros(v, dtype=np.int64)  # error(lo) >= chi (K=0 keeps nothing)
    hi = np.full(v, n // 2 - 1, dtype=np.int64)  # assumed to satisfy chi
    while np.any(hi - lo > 1):
        mid = (lo + hi) // 2
        ok = reconstruction_error(S, mid) * scale < chi
        active = hi - lo > 1
        hi = np.where(active & ok, mid, hi)
        lo = np.where(active & ~ok, mid, lo)
    return hi


def modulus_features(moduli: np.ndarray) -> np.ndarray:
    """Clustering space: |S(1)|, |S(2)|, |S(N-1)| over the norm of the kept spectrum (A.1).

    `moduli` are kept moduli in kept_indices order (k = 1..K then N-K..N-1), shape (..., 2K).
    Dividing by the spectrum norm makes the point invariant to scale as well as rotation and
    start point.
    """
    norm = np.linalg.norm(moduli, axis=-1, keepdims=True)
    picked = np.stack([moduli[..., 0], moduli[..., 1], moduli[..., -1]], axis=-1)
    return picked / np.maximum(norm, 1e-300)
