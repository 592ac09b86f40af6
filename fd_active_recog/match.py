"""Matching a scene contour against database views: discrimination, identification, pose (A.2)."""

from __future__ import annotations

import numpy as np


def discriminate(
    z: np.ndarray, prototypes: np.ndarray, radii: np.ndarray, epsilon: float
) -> np.ndarray:
    """Clusters kept for a scene point `z` in the 3-modulus space (A.2 step 4).

    Criterion 1: D(p_k, z) < R_k. Criterion 2: |D(p_k, z) - D_min| < epsilon.
    """
    D = np.linalg.norm(prototypes - z, axis=1)
    return np.nonzero((D < radii) | (np.abs(D - D.min()) < epsilon))[0]


def identify(scene_moduli: np.ndarray, unit_moduli: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised J_r (eq. 8 over |Zh|^T |Zh|) and lambda_r (eq. 7) for all rows at once.

    `unit_moduli` rows are |S_r| / ||S_r||. Returns (J, lambda * ||S_r||); J is in [0, 1].
    """
    norm = float(np.linalg.norm(scene_moduli))
    cos = unit_moduli @ (scene_moduli / norm).astype(unit_moduli.dtype)
    J = 1.0 - np.clip(cos.astype(np.float64), 0.0, 1.0) ** 2
    return J, cos * norm


def _correlation(Zh: np.ndarray, S: np.ndarray, k_index: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """B = conj(S_r) Zh on the kept frequencies, and P_r(delta)^* Zh for every integer shift."""
    B = np.conj(S) * Zh
    A = np.zeros((len(S), n), dtype=np.complex128)
    A[:, k_index] = B
    return B, n * np.fft.ifft(A, axis=1)


def _peak(values: np.ndarray) -> np.ndarray:
    """Fractional argmax per row: a parabola through the best sample and its circular neighbours."""
    m, n = values.shape
    best = np.argmax(values, axis=1)
    rows = np.arange(m)
    p0, p1, p2 = values[rows, (best - 1) % n], values[rows, best], values[rows, (best + 1) % n]
    denom = p0 - 2 * p1 + p2
    frac = np.where(np.abs(denom) > 1e-300, 0.5 * (p0 - p2) / np.where(denom == 0, 1, denom), 0.0)
    return best + np.clip(frac, -0.5, 0.5)


def _correlation_at(B: np.ndarray, k_index: np.ndarray, delta: np.ndarray, n: int) -> np.ndarray:
    """P_r(delta)^* Zh at fractional shifts, summed directly from B = conj(S_r) Zh."""
    # Fractional shifts need signed frequencies: N-k is frequency -k, not N-k.
    k_signed = np.where(k_index > n // 2, k_index - n, k_index)
    k_abs = np.abs(k_signed)
    # w^k by repeated multiplication: a running product is several times cheaper than exp per
    # term, and |w| = 1 makes w^-k the conjugate of w^k.
    w = np.exp(2j * np.pi * np.asarray(delta, dtype=np.float64) / n)
    powers = np.ones((len(w), int(k_abs.max()) + 1), dtype=np.complex128)
    powers[:, 1:] = w[:, None]
    np.cumprod(powers, axis=1, out=powers)
    terms = powers[:, k_abs]
    np.conjugate(terms, out=terms, where=(k_signed < 0)[None, :])
    return np.einsum("ij,ij->i", B, terms)


def pose_search(
    Zh: np.ndarray, S: np.ndarray, k_index: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start-point shift delta, similarity q = lambda e^{j phi} and normalised f_r (eq. 9-11).

    P_r(delta)^* Zh for every shift is one inverse FFT of conj(S_r) Zh per candidate; the best
    integer shift is refined to a fraction of a sample by a parabola through |P^* Zh|^2, and
    q, f are evaluated there exactly. `S` is (m, 2K); returns arrays of shape (m,).
    """
    S = np.atleast_2d(S).astype(np.complex128)
    energy_S = np.sum(np.abs(S) ** 2, axis=1)
    energy_Z = float(np.sum(np.abs(Zh) ** 2))
    B, corr = _correlation(Zh, S, k_index, n)
    delta = _peak(np.abs(corr) ** 2)
    c = _correlation_at(B, k_index, delta, n)
    q = c / energy_S
    f = np.clip(1.0 - np.abs(c) ** 2 / (energy_S * energy_Z), 0.0, None)
    return delta, q, f


def constrained_fit(
    Zh: np.ndarray, S: np.ndarray, phi: np.ndarray, k_index: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cost (9) with the in-plane rotation fixed at `phi` per row: only delta and lambda are free.

    This is how a hypothesis' prediction is checked against a new view: its pose fixes phi,
    the start point is unknown. Maximises Re(e^{-j phi} P(delta)^* Zh); returns (delta, lambda, f).
    """
    S = np.atleast_2d(S).astype(np.complex128)
    energy_S = np.sum(np.abs(S) ** 2, axis=1)
    energy_Z = float(np.sum(np.abs(Zh) ** 2))
    B, corr = _correlation(Zh, S, k_index, n)
    turn = np.exp(-1j * np.asarray(phi))[:, None]
    delta = _peak((turn * corr).real)
    c = (turn[:, 0] * _correlation_at(B, k_index, delta, n)).real
    c = np.maximum(c, 0.0)
    return delta, c / energy_S, np.clip(1.0 - c**2 / (energy_S * energy_Z), 0.0, None)


def shift_contour(points: np.ndarray, delta: float) -> np.ndarray:
    """Contour with its start point moved by `delta` samples (fractional shifts via the spectrum)."""
    n = len(points)
    z = points[:, 0] + 1j * points[:, 1]
    k = np.fft.fftfreq(n, 1.0 / n)
    shifted = np.fft.ifft(np.fft.fft(z) * np.exp(-2j * np.pi * k * delta / n))
    return np.column_stack([shifted.real, shifted.imag])
